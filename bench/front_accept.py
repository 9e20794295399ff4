"""Several workers, four ways to share their connections (issue 30 item 5), in turns.

- ``board`` (until 58c3a3b, where it was removed): ``python -m app --workers N`` with the
  accept board (app/accepting.py: a worker left a new connection to an idle or lighter one);
- ``shared``: ``python -m app --workers N``: uvicorn's own accepting on the supervisor's one
  socket, whichever worker wakes first takes what is pending;
- ``reuseport``: N single-worker processes, each listening on its own SO_REUSEPORT socket of
  the same port: the kernel spreads new connections over the sockets by a hash;
- ``nginx``: N single-worker processes on ports of their own behind nginx (Debian's, on the
  host: the topology of docker/compose.yaml, one worker per replica behind nginx, with the
  proxy's CPU on the same machine), round robin over keep-alive upstream connections.

The N processes of every topology share one session (``one_session``): this machine's kernel
shares a busy CPU fairly between sessions (autogroup scheduling), and N processes in sessions
of their own got about twice the CPU of one ``python -m app``'s N workers in a first run
(bench/results/front_accept.json at 39c54a6), a difference of the machine, not of the
topology.

Each turn starts every topology anew in an order that alternates, and measures with ``hey``
for ``--duration`` s: from-cameras over 16 keep-alive connections, and with a new connection
per request; then ``--trials`` pairs of bulk clients (each opens its connection at the same
moment and sends check/batch of ``--n`` tensors without the distance): the pair's wall time,
and whether each worker did at least a quarter of the work (its CPU from /proc). Writes
bench/results/front_accept.json; prints the medians and spreads per topology.

    .venv/bin/python bench/front_accept.py [--turns 4] [--duration 4] [--workers 2]
"""

from __future__ import annotations

import contextlib
import http.client
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from _common import RESULTS, machine, median, now, write_json  # noqa: E402
from front_bench import cpu_s, hey, hey_parser, stop  # noqa: E402
from http_bench import dumps, realistic_tensors, single_bodies  # noqa: E402

from bench.faults import running_nginx  # noqa: E402
from bench.load.service import HOST, children, request, running_service  # noqa: E402

TOPOLOGIES = ("shared", "reuseport", "nginx")
# One process of the reuseport topology: uvicorn served on a socket of its own, bound with
# SO_REUSEPORT to the shared port, with the options python -m app gives one worker.
REUSEPORT_WORKER = """
import socket, sys, uvicorn
from app.runtime import configure
from app.settings import get_settings
sock = socket.socket()
sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
sock.bind(("127.0.0.1", int(sys.argv[1])))
options = {**configure(get_settings()), "workers": 1, "log_level": "warning"}
config = uvicorn.Config(**options)
uvicorn.Server(config).run(sockets=[sock])
"""


@contextlib.contextmanager
def one_session(commands: list[list[str]], envs: list[dict[str, str]]
                ) -> Iterator[tuple[int, list[Path]]]:
    """``commands`` started together in one new session (one process group), as a
    supervisor's workers are: with the kernel's autogroup scheduling (on here), each session
    gets a fair share of a busy machine's CPUs, so that processes in sessions of their own
    would get more of it than the workers of one ``python -m app``. Yields the session's
    leader (whose children they are) and their logs."""
    logs = [Path(tempfile.mkstemp(prefix="accept-", suffix=".log")[1]) for _ in commands]
    script = " ".join(
        f"env {' '.join(shlex.quote(f'{k}={v}') for k, v in env.items())} "
        f"{' '.join(shlex.quote(c) for c in command)} > {shlex.quote(str(log))} 2>&1 &"
        for command, env, log in zip(commands, envs, logs, strict=True)) + " wait"
    base = {k: v for k, v in os.environ.items() if not k.startswith("TRIFOCAL_")}
    shell = subprocess.Popen(["sh", "-c", script], cwd=ROOT, env=base, start_new_session=True)
    try:
        yield shell.pid, logs
    finally:
        with contextlib.suppress(ProcessLookupError):
            stop(shell)
        for log in logs:
            log.unlink(missing_ok=True)


def _wait_ready(leader: int, ports: list[int], logs: list[Path]) -> list[int]:
    """Once /healthz answers on each of ``ports``: the pids of the session's processes."""
    deadline = time.monotonic() + 60
    for port in ports:
        while True:
            with contextlib.suppress(OSError):
                if request(port, "GET", "/healthz", timeout=2)[0] == 200:
                    break
            if time.monotonic() > deadline:
                raise RuntimeError("\n".join(log.read_text()[-2000:] for log in logs))
            time.sleep(0.1)
    return children(leader)


@contextlib.contextmanager
def reuseport(workers: int, port: int) -> Iterator[list[int]]:
    """``workers`` processes, each serving its own SO_REUSEPORT socket of ``port``."""
    commands = [[sys.executable, "-c", REUSEPORT_WORKER, str(port)]] * workers
    with one_session(commands, [{}] * workers) as (leader, logs):
        pids = _wait_ready(leader, [port], logs)
        time.sleep(3)                    # /healthz answered by one: give the other its start
        yield pids


@contextlib.contextmanager
def one_worker_processes(ports: list[int]) -> Iterator[list[int]]:
    """``python -m app`` with one worker on each of ``ports``, in one session."""
    envs = [{"TRIFOCAL_PORT": str(p), "TRIFOCAL_LOG_LEVEL": "warning"} for p in ports]
    with one_session([[sys.executable, "-m", "app"]] * len(ports), envs) as (leader, logs):
        yield _wait_ready(leader, ports, logs)


@contextlib.contextmanager
def topology(name: str, workers: int, port: int) -> Iterator[tuple[int, list[int]]]:
    """(the port clients use, the pids that serve) of topology ``name``."""
    if name == "shared":
        with running_service(workers, port=port) as service:
            yield port, service.worker_pids()
    elif name == "reuseport":
        with reuseport(workers, port) as pids:
            yield port, pids
    else:
        ports = [port + 1 + i for i in range(workers)]
        with one_worker_processes(ports) as pids, running_nginx(ports, port=port) as proxy:
            yield proxy.port, pids


def pair(port: int, body: bytes, pids: list[int]) -> dict[str, Any]:
    """Two clients connect at the same moment and send ``body`` twice each."""
    before = [cpu_s(p) for p in pids]
    start = threading.Barrier(2)
    statuses: list[int] = []

    def client() -> None:
        conn = http.client.HTTPConnection(HOST, port, timeout=120)
        start.wait()
        conn.connect()
        for _ in range(2):
            conn.request("POST", "/v1/trifocal/check/batch", body=body,
                         headers={"Content-Type": "application/json"})
            response = conn.getresponse()
            response.read()
            statuses.append(response.status)
        conn.close()

    t0 = time.perf_counter()
    threads = [threading.Thread(target=client) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    per = [cpu_s(p) - b for p, b in zip(pids, before, strict=True)]
    if statuses != [200] * 4:
        raise RuntimeError(f"pair: {statuses}")
    return {"wall_s": wall, "worker_cpu_s": per,
            "spread": min(per) >= 0.25 * sum(per) > 0}


def main() -> None:
    ap = hey_parser(__doc__)
    ap.add_argument("--turns", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--n", type=int, default=5000, help="tensors of a bulk client's body")
    ap.add_argument("--trials", type=int, default=4, help="bulk pairs per turn")
    ap.add_argument("--port", type=int, default=8640)
    ap.add_argument("--only", nargs="*", default=list(TOPOLOGIES))
    ap.add_argument("--out", type=Path, default=RESULTS / "front_accept.json")
    cfg = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="front-accept-"))
    single = tmp / "from_cameras.json"
    single.write_bytes(dumps(single_bodies()["from_cameras"]["body"]))
    bulk = dumps({"tensors": realistic_tensors(cfg.n).tolist(), "distance": False})
    rows: list[dict[str, Any]] = []
    try:
        for turn in range(cfg.turns):
            order = cfg.only if turn % 2 == 0 else cfg.only[::-1]
            for name in order:
                with topology(name, cfg.workers, cfg.port) as (port, pids):
                    url = f"http://{HOST}:{port}/v1/trifocal/from-cameras"
                    hey(url, single, 1.0, cfg.connections)          # warm-up
                    for keep in (True, False):
                        before = [cpu_s(p) for p in pids]
                        got = hey(url, single, cfg.duration, cfg.connections, keep_alive=keep)
                        per = [cpu_s(p) - b for p, b in zip(pids, before, strict=True)]
                        rows.append({"topology": name, "turn": turn, "load": "keep-alive"
                                     if keep else "close", **got, "worker_cpu_s": per})
                        print(f"  turn {turn} {name:9s} {rows[-1]['load']:10s} "
                              f"{got['rps']:7.0f} req/s p50 {got['p50_ms']:6.1f} p99 "
                              f"{got['p99_ms']:6.1f} ms, worker CPU "
                              f"{', '.join(f'{x:.2f}' for x in per)} s", flush=True)
                    for trial in range(cfg.trials):
                        got = pair(port, bulk, pids)
                        rows.append({"topology": name, "turn": turn, "load": "bulk pair",
                                     "trial": trial, **got})
                    spread = sum(r["spread"] for r in rows[-cfg.trials:])
                    walls = ", ".join(f"{r['wall_s']:.2f}" for r in rows[-cfg.trials:])
                    print(f"  turn {turn} {name:9s} bulk pairs: wall {walls} s, "
                          f"{spread}/{cfg.trials} spread over both workers", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    summary: dict[str, Any] = {}
    for name in cfg.only:
        mine = [r for r in rows if r["topology"] == name]
        entry: dict[str, Any] = {}
        for load in ("keep-alive", "close"):
            got = [r for r in mine if r["load"] == load]
            entry[load] = {k: {"median": median([r[k] for r in got]),
                               "min": min(r[k] for r in got), "max": max(r[k] for r in got)}
                           for k in ("rps", "p50_ms", "p99_ms")}
        pairs = [r for r in mine if r["load"] == "bulk pair"]
        entry["bulk pair"] = {"wall_s": {"median": median([r["wall_s"] for r in pairs]),
                                         "min": min(r["wall_s"] for r in pairs),
                                         "max": max(r["wall_s"] for r in pairs)},
                              "spread": f"{sum(r['spread'] for r in pairs)}/{len(pairs)}"}
        summary[name] = entry
        ka, cl, bp = entry["keep-alive"], entry["close"], entry["bulk pair"]
        print(f"{name:9s} keep-alive {ka['rps']['median']:6.0f} req/s "
              f"({ka['rps']['min']:.0f}-{ka['rps']['max']:.0f}) p99 "
              f"{ka['p99_ms']['median']:.1f} ms; close {cl['rps']['median']:6.0f} "
              f"({cl['rps']['min']:.0f}-{cl['rps']['max']:.0f}) p99 "
              f"{cl['p99_ms']['median']:.1f} ms; bulk pair {bp['wall_s']['median']:.2f} s "
              f"({bp['wall_s']['min']:.2f}-{bp['wall_s']['max']:.2f}), spread {bp['spread']}")
    write_json(cfg.out, {"when": now(), "machine": machine(), "settings": vars(cfg) | {
        "out": str(cfg.out)}, "summary": summary, "rows": rows})


if __name__ == "__main__":
    main()
