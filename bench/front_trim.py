"""What the memory settings cost a large request (issue 26's memory bounds), in turns.

Three 1-worker servers, started anew each turn in an alternating order:

- ``default``: TRIFOCAL_MALLOC_ARENA_MAX=1 and TRIFOCAL_TRIM_AFTER_BYTES=1 MiB (the service's
  settings: one malloc arena, its freed memory given back once the requests of 1 MiB or more
  are over);
- ``no-trim``: one arena, never trimmed (TRIFOCAL_TRIM_AFTER_BYTES=0);
- ``before``: glibc's arenas and no trim (TRIFOCAL_MALLOC_ARENA_MAX=0, TRIFOCAL_TRIM_AFTER_BYTES=0),
  what the service did before.

On each, ``--requests`` check/batch requests one after another (``--n`` tensors in .npy with the
distance, and ``--n-json`` in JSON without it, the two kinds alternating), then 4 concurrent
clients of the .npy body; the median wall time per request, the worker's CPU per request, and
its RSS before, 0.5 s after the last and 0.5 s after the concurrent burst (the trim's idle is
set to 0.25 s there, as it was). Writes bench/results/front_trim.json.

``--part spaced``: the harm of the trim when large requests are spaced out (each trim makes
the next request fault its pages in again). Servers of one arena: ``no-trim``, ``idle-0.25``
(TRIFOCAL_TRIM_IDLE_S=0.25, the idle before it was a setting), ``idle-2`` and ``default`` (the
service's settings), started anew each turn in an alternating order. On each, ``--spaced``
.npy check/batch requests of ``--n-spaced`` tensors with the distance at each gap of
``--gaps`` seconds (from one answer to the next request); per gap the worker's median CPU per
request (its threads' schedstat, in ns), its mean user and system CPU (in 10 ms ticks), its
median minor page faults per request and its RSS just before each request; and its RSS once
the default idle has passed after the last. Writes bench/results/front_trim_spaced.json.

    .venv/bin/python bench/front_trim.py [--turns 3] [--requests 8]
    .venv/bin/python bench/front_trim.py --part spaced [--turns 2] [--spaced 4]
"""

from __future__ import annotations

import argparse
import http.client
import io
import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from _common import RESULTS, machine, median, now, realistic_tensors, write_json  # noqa: E402

from bench.load.service import HOST, rss_kib, running_service  # noqa: E402

MODES = {"default": {"TRIFOCAL_TRIM_IDLE_S": "0.25"},
         "no-trim": {"TRIFOCAL_TRIM_AFTER_BYTES": "0"},
         "before": {"TRIFOCAL_MALLOC_ARENA_MAX": "0", "TRIFOCAL_TRIM_AFTER_BYTES": "0"}}
SPACED_MODES = {"no-trim": {"TRIFOCAL_TRIM_AFTER_BYTES": "0"},
                "idle-0.25": {"TRIFOCAL_TRIM_IDLE_S": "0.25"},
                "idle-2": {"TRIFOCAL_TRIM_IDLE_S": "2"},
                "default": {}}
BATCH = "/v1/trifocal/check/batch"


def _stat(pid: int) -> list[str]:
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()


def cpu_s(pid: int) -> float:
    fields = _stat(pid)
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def usage(pid: int) -> tuple[float, float, int, float]:
    """The process's user and system CPU seconds (in clock ticks, 10 ms), its minor page
    faults, and its CPU seconds to the nanosecond (the schedstat of its threads)."""
    fields = _stat(pid)
    tick = os.sysconf("SC_CLK_TCK")
    run_ns = 0
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            run_ns += int((task / "schedstat").read_text().split()[0])
        except (FileNotFoundError, ProcessLookupError):
            pass                                  # a thread that ended meanwhile
    return int(fields[11]) / tick, int(fields[12]) / tick, int(fields[7]), run_ns / 1e9


def _settings(cfg: argparse.Namespace) -> dict[str, Any]:
    return {k: str(v) if isinstance(v, Path) else v for k, v in vars(cfg).items()}


def spaced(cfg: argparse.Namespace) -> None:
    from app.settings import Settings
    idle_default = Settings().trim_idle_s
    buf = io.BytesIO()
    np.save(buf, realistic_tensors(cfg.n_spaced))
    kind = (BATCH, buf.getvalue(), "application/x-npy")
    rows: list[dict[str, Any]] = []
    for turn in range(cfg.turns):
        order = cfg.modes if turn % 2 == 0 else cfg.modes[::-1]
        for mode in order:
            with running_service(1, port=cfg.port, env=SPACED_MODES[mode]) as service:
                pid = service.worker_pids()[0]
                for _ in range(2):
                    post(service.port, *kind)                       # warm-up
                row: dict[str, Any] = {"mode": mode, "turn": turn,
                                       "rss_idle_mib": (rss_kib(pid) or 0) / 1024}
                for gap in cfg.gaps:
                    user, system, faults, rss, cpu = [], [], [], [], []
                    time.sleep(gap)
                    for _ in range(cfg.spaced):
                        rss.append((rss_kib(pid) or 0) / 1024)
                        u0, s0, f0, c0 = usage(pid)
                        post(service.port, *kind)
                        u1, s1, f1, c1 = usage(pid)
                        user.append(u1 - u0)
                        system.append(s1 - s0)
                        faults.append(f1 - f0)
                        cpu.append(c1 - c0)
                        time.sleep(gap)
                    row[f"gap {gap}"] = {"user_s": sum(user) / len(user),
                                         "sys_s": sum(system) / len(system),
                                         "cpu_s": median(cpu),
                                         "minflt": median(faults),
                                         "rss_between_mib": median(rss)}
                time.sleep(idle_default + 1)
                row["rss_settled_mib"] = (rss_kib(pid) or 0) / 1024
                rows.append(row)
                print(f"  turn {turn} {mode:9s} " + "; ".join(
                    f"{g} s: {row[f'gap {g}']['cpu_s'] * 1e3:4.0f} ms "
                    f"{row[f'gap {g}']['minflt']:6.0f} flt "
                    f"{row[f'gap {g}']['rss_between_mib']:4.0f} MiB" for g in cfg.gaps)
                    + f"; settled {row['rss_settled_mib']:.0f} MiB", flush=True)
    summary: dict[str, Any] = {}
    for mode in cfg.modes:
        mine = [r for r in rows if r["mode"] == mode]
        summary[mode] = {"rss_idle_mib": median([r["rss_idle_mib"] for r in mine]),
                         "rss_settled_mib": median([r["rss_settled_mib"] for r in mine])}
        for gap in cfg.gaps:
            summary[mode][f"gap {gap}"] = {k: median([r[f"gap {gap}"][k] for r in mine])
                                           for k in mine[0][f"gap {gap}"]}
    base = summary["no-trim"]
    for mode, s in summary.items():
        print(f"{mode:9s} CPU per request against no-trim's: " + ", ".join(
            f"{g} s {s[f'gap {g}']['cpu_s'] / base[f'gap {g}']['cpu_s']:.2f}x "
            f"({s[f'gap {g}']['minflt']:.0f} faults, RSS {s[f'gap {g}']['rss_between_mib']:.0f})"
            for g in cfg.gaps) + f"; RSS idle {s['rss_idle_mib']:.0f}, settled "
            f"{s['rss_settled_mib']:.0f} MiB")
    write_json(cfg.out_spaced, {"when": now(), "machine": machine(),
                                "settings": {**_settings(cfg),
                                             "default_trim_idle_s": idle_default},
                                "modes": SPACED_MODES, "summary": summary, "rows": rows})


def post(port: int, path: str, body: bytes, ctype: str) -> float:
    conn = http.client.HTTPConnection(HOST, port, timeout=120)
    t0 = time.perf_counter()
    conn.request("POST", path, body=body, headers={"Content-Type": ctype})
    response = conn.getresponse()
    response.read()
    conn.close()
    if response.status != 200:
        raise RuntimeError(f"{path}: {response.status}")
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--turns", type=int, default=3)
    ap.add_argument("--requests", type=int, default=8)
    ap.add_argument("--n", type=int, default=20_000, help="tensors of the .npy body")
    ap.add_argument("--n-json", type=int, default=10_000, help="tensors of the JSON body")
    ap.add_argument("--port", type=int, default=8655)
    ap.add_argument("--out", type=Path, default=RESULTS / "front_trim.json")
    ap.add_argument("--part", choices=("back-to-back", "spaced"), default="back-to-back")
    ap.add_argument("--spaced", type=int, default=4, help="requests per gap")
    ap.add_argument("--n-spaced", type=int, default=10_000, help="tensors of the spaced body")
    ap.add_argument("--gaps", type=float, nargs="+", default=[0.25, 0.5, 1, 2, 5])
    ap.add_argument("--modes", nargs="+", choices=list(SPACED_MODES), default=list(SPACED_MODES),
                    help="the servers of --part spaced")
    ap.add_argument("--out-spaced", type=Path, default=RESULTS / "front_trim_spaced.json")
    cfg = ap.parse_args()
    if cfg.part == "spaced":
        spaced(cfg)
        return

    buf = io.BytesIO()
    np.save(buf, realistic_tensors(cfg.n))
    npy = buf.getvalue()
    as_json = json.dumps({"tensors": realistic_tensors(cfg.n_json, seed=5).tolist(),
                          "distance": False}).encode()
    kinds = {"npy": (BATCH, npy, "application/x-npy"),
             "json": (BATCH, as_json, "application/json")}
    rows: list[dict[str, Any]] = []
    for turn in range(cfg.turns):
        order = list(MODES) if turn % 2 == 0 else list(MODES)[::-1]
        for mode in order:
            with running_service(1, port=cfg.port, env=MODES[mode]) as service:
                pid = service.worker_pids()[0]
                for kind in kinds.values():
                    post(service.port, *kind)                       # warm-up
                rss0 = rss_kib(pid) or 0
                times: dict[str, list[float]] = {k: [] for k in kinds}
                cpus: dict[str, list[float]] = {k: [] for k in kinds}
                for k in range(cfg.requests):
                    name = list(kinds)[k % 2]
                    c0 = cpu_s(pid)
                    times[name].append(post(service.port, *kinds[name]))
                    cpus[name].append(cpu_s(pid) - c0)
                time.sleep(0.5)              # the worker trims once idle
                rss1 = rss_kib(pid) or 0
                threads = [threading.Thread(target=post, args=(service.port, *kinds["npy"]))
                           for _ in range(4)]
                for t in threads:
                    t.start()
                for t in threads:
                    t.join()
                time.sleep(0.5)
                rss2 = rss_kib(pid) or 0
                row = {"mode": mode, "turn": turn, "rss_idle_mib": rss0 / 1024,
                       "rss_after_mib": rss1 / 1024, "rss_after_burst_mib": rss2 / 1024,
                       **{f"{k}_s": median(v) for k, v in times.items()},
                       **{f"{k}_cpu_s": median(v) for k, v in cpus.items()}}
                rows.append(row)
                print(f"  turn {turn} {mode:8s} npy {row['npy_s'] * 1e3:6.0f} ms (CPU "
                      f"{row['npy_cpu_s'] * 1e3:5.0f}) json {row['json_s'] * 1e3:6.0f} ms (CPU "
                      f"{row['json_cpu_s'] * 1e3:5.0f}); RSS {row['rss_idle_mib']:.0f} -> "
                      f"{row['rss_after_mib']:.0f}, after 4 at once "
                      f"{row['rss_after_burst_mib']:.0f} MiB", flush=True)
    summary: dict[str, Any] = {}
    for mode in MODES:
        mine = [r for r in rows if r["mode"] == mode]
        summary[mode] = {k: median([r[k] for r in mine]) for k in mine[0]
                         if k not in ("mode", "turn")}
    base = summary["before"]
    for mode, s in summary.items():
        print(f"{mode:8s} npy {s['npy_s'] / base['npy_s']:.3f}x (CPU "
              f"{s['npy_cpu_s'] / base['npy_cpu_s']:.3f}x), json "
              f"{s['json_s'] / base['json_s']:.3f}x (CPU "
              f"{s['json_cpu_s'] / base['json_cpu_s']:.3f}x) the before's; RSS idle "
              f"{s['rss_idle_mib']:.0f}, after {s['rss_after_mib']:.0f}, after 4 at once "
              f"{s['rss_after_burst_mib']:.0f} MiB")
    write_json(cfg.out, {"when": now(), "machine": machine(),
                         "settings": _settings(cfg),
                         "modes": MODES, "summary": summary, "rows": rows})


if __name__ == "__main__":
    main()
