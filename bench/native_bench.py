"""Compiled baselines for the geometry core: the C floor and BoofCV, in one run.

    .venv/bin/python bench/native_bench.py [--n 1 100 10000 100000] [--quick] [--skip-java]

Builds bench/native/trifocal_floor.c with the system C compiler and the BoofCV harness in
bench/native/java with Maven (offline once its first build has downloaded what it needs), runs
both for the requested N, checks that BoofCV's tensor is ours (mapping and scale) and writes
bench/results/native.json, then prints a table of nanoseconds per item. Needs cc, and for
BoofCV java and mvn; nothing from the Python environment but the standard library (the numpy
core, when importable, is only used for one more agreement check).

Ops, and what each times per item:
  c       construct  tensor of a camera triple (eq. 22 of docs/conventions.md)
  c       check      the 42 constraints of docs/conventions.md §2 on T / ||T||_F
  boofcv  construct  MultiViewOps.createTrifocal(P1, P2, P3)
  boofcv  transfer_points                 TrifocalTransfer.transfer_1_to_3, one tensor
  boofcv  transfer_points_perpendicular   the service's transfer built from BoofCV's pieces
  boofcv  extract_epipoles_fundamentals   e2, e3, F21, F31 of a tensor (one extractor)
  boofcv  extract_epipoles_fundamentals_static   the same through MultiViewOps' statics
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

from _host import cpu_model  # bench/ is this script's directory, first on sys.path

ROOT = Path(__file__).resolve().parent.parent
NATIVE = ROOT / "bench" / "native"
BUILD = ROOT / "bench" / "build"
RESULTS = ROOT / "bench" / "results"
C_SOURCE = NATIVE / "trifocal_floor.c"
C_BINARY = BUILD / "trifocal_floor"
JAVA_PROJECT = NATIVE / "java"
JAR = BUILD / "java" / "boofcv-harness.jar"
DEFAULT_N = (1, 100, 10000, 100000)
QUICK_N = (1, 100, 10000)
# -fno-math-errno changes no result; without it the errno branch after sqrt stops the
# vectoriser (see the head of trifocal_floor.c).
C_FLAGS = ("-O3", "-march=native", "-std=c11", "-fno-math-errno")


class BenchError(RuntimeError):
    """A tool is missing or a step failed; the message says which and what to do."""


def require(tool: str, hint: str) -> str:
    path = shutil.which(tool)
    if path is None:
        raise BenchError(f"'{tool}' not found on PATH: {hint}")
    return path


def c_build_command(output: Path, cc: str = "cc") -> list[str]:
    """The one command that builds the C floor (the agreement test uses it too)."""
    return [cc, *C_FLAGS, "-o", str(output), str(C_SOURCE), "-lm"]


def run(cmd: list[str], what: str, **kw: Any) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-15:]
        raise BenchError(f"{what} failed ({' '.join(cmd)}):\n  " + "\n  ".join(tail))
    return proc.stdout


def json_lines(text: str) -> list[dict[str, Any]]:
    return [json.loads(line) for line in text.splitlines() if line.startswith("{")]


def build_c() -> dict[str, Any]:
    cc = require("cc", "install a C compiler (apt-get install gcc)")
    BUILD.mkdir(parents=True, exist_ok=True)
    cmd = c_build_command(C_BINARY, cc)
    run(cmd, "compiling the C floor")
    info = json_lines(run([str(C_BINARY), "info"], "trifocal_floor info"))[0]
    selftest = json_lines(run([str(C_BINARY), "selftest"], "trifocal_floor selftest"))[0]
    version = run([cc, "--version"], "cc --version").splitlines()[0]
    return {"command": " ".join(["cc", *cmd[1:]]), "cc": version, **info,
            "selftest_max_relative_error": selftest["max_relative_error"]}


def _jar_is_fresh() -> bool:
    if not JAR.exists():
        return False
    sources = [JAVA_PROJECT / "pom.xml", *(JAVA_PROJECT / "src").rglob("*.java")]
    return JAR.stat().st_mtime >= max(p.stat().st_mtime for p in sources)


def build_java() -> dict[str, Any]:
    java = require("java", "install a JDK 17 (apt-get install openjdk-17-jdk-headless) "
                           "or pass --skip-java")
    how = "up to date"
    if not _jar_is_fresh():
        mvn = require("mvn", "install Maven (apt-get install maven) or pass --skip-java")
        base = [mvn, "-q", "-B", "-Dstyle.color=never", "-f", str(JAVA_PROJECT / "pom.xml"),
                "package"]
        try:
            run([base[0], "-o", *base[1:]], "offline Maven build")
            how = "mvn -o package"
        except BenchError:
            # first build on this machine: BoofCV and the plugins come from Maven Central
            run(base, "Maven build (online; needs Maven Central the first time)")
            how = "mvn package (online)"
    version = subprocess.run([java, "-version"], capture_output=True, text=True).stderr
    return {"jar": str(JAR.relative_to(ROOT)), "build": how,
            "java": version.splitlines()[0] if version else "unknown",
            "boofcv": "org.boofcv:boofcv-geo:1.2.2"}


def java_cmd(*args: str) -> list[str]:
    # A fixed heap, so that growing it is not timed; 100,000 items need well under 1 GB.
    return ["java", "-Xms1g", "-Xmx2g", "-jar", str(JAR), *args]


def _max_rel_diff_up_to_scale(a: list[float], b: list[float]) -> tuple[float, float]:
    """Least-squares scale s of b onto a, and max |a - s b| / max |a|."""
    ab = sum(x * y for x, y in zip(a, b, strict=True))
    bb = sum(y * y for y in b)
    s = ab / bb
    return s, max(abs(x - s * y) for x, y in zip(a, b, strict=True)) / max(map(abs, a))


def check_mapping() -> dict[str, Any]:
    """BoofCV's tensors against ours on the same 20 camera triples."""
    lines = json_lines(run(java_cmd("mapping"), "BoofCV mapping check"))
    by_check = {line["check"]: line for line in lines}
    items = by_check["tensors"]["items"]
    # Ours, from the C floor (itself checked against the numpy core by
    # tests/bench/test_native_agrees.py), and from the numpy core directly when importable.
    feed = "\n".join("C " + " ".join(repr(x) for x in it["cameras"]) for it in items)
    ours_c = [line["tensor"] for line in
              json_lines(run([str(C_BINARY), "eval"], "trifocal_floor eval", input=feed))]
    worst_c, scales = 0.0, []
    for it, t in zip(items, ours_c, strict=True):
        s, err = _max_rel_diff_up_to_scale(it["T1_T2_T3"], t)
        worst_c, scales = max(worst_c, err), [*scales, s]
    out: dict[str, Any] = {
        "mapping": by_check["tensor_mapping"]["best"].replace("getT", "TrifocalTensor.getT"),
        "java_check_max_rel_err": by_check["tensor_mapping"]["best_max_rel_err"],
        "vs_c_floor_max_rel_err": worst_c,
        "vs_c_floor_scale_range": [min(scales), max(scales)],
        "transfer_and_epipoles": {k: v for k, v in by_check["transfer_and_epipoles"].items()
                                  if k not in ("impl", "check")},
    }
    try:
        sys.path.insert(0, str(ROOT))
        import numpy as np

        from app.geometry.trifocal import tensor_from_cameras
    except ImportError as exc:
        out["vs_numpy_core"] = f"not checked: {exc}"
    else:
        P = np.array([it["cameras"] for it in items]).reshape(-1, 3, 3, 4)
        T = tensor_from_cameras(P[:, 0], P[:, 1], P[:, 2]).reshape(len(items), 27)
        B = np.array([it["T1_T2_T3"] for it in items])
        out["vs_numpy_core_max_rel_err"] = float(np.max(np.abs(B - T)) / np.max(np.abs(T)))
    finally:
        sys.path.remove(str(ROOT))
    return out


def machine() -> dict[str, Any]:
    cpu = cpu_model(platform.processor())
    return {"host": platform.node(), "system": platform.platform(), "cpu": cpu,
            "cores": os.cpu_count(), "python": platform.python_version()}


def table(rows: list[dict[str, Any]]) -> str:
    """Median wall ns per item, and in brackets this thread's CPU ns (they part under load)."""
    ns = sorted({r["n"] for r in rows})
    keys = list(dict.fromkeys((r["impl"], r["op"]) for r in rows))
    cell = {(r["impl"], r["op"], r["n"]): r for r in rows}
    width = max(len(f"{i} {o}") for i, o in keys)

    def fmt(r: dict[str, Any] | None) -> str:
        if r is None:
            return f"{'-':>20}"
        return f"{r['per_item_ns']:.1f} ({r['cpu_per_item_ns']:.1f})".rjust(20)

    head = f"{'ns/item wall (cpu)':<{width}}" + "".join(f"{'N=' + str(n):>20}" for n in ns)
    lines = [head, "-" * len(head)]
    for impl, op in keys:
        lines.append(f"{impl + ' ' + op:<{width}}"
                     + "".join(fmt(cell.get((impl, op, n))) for n in ns))
    return "\n".join(lines)


def write_atomic(path: Path, data: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    tmp.replace(path)


def bench(ns: list[int], quick: bool, skip_java: bool, argv: list[str]) -> dict[str, Any]:
    reps = "5" if quick else "11"
    started = dt.datetime.now(dt.UTC)
    build: dict[str, Any] = {"c": build_c()}
    if not skip_java:
        build["java"] = build_java()
    rows = json_lines(run([str(C_BINARY), "bench", "--reps", reps, *map(str, ns)],
                          "C floor benchmark"))
    checks: dict[str, Any] = {}
    if not skip_java:
        checks["boofcv_tensor"] = check_mapping()
        jargs = ["bench", "--rounds", reps, "--warmup-ms", "500" if quick else "1500"]
        rows += json_lines(run(java_cmd(*jargs, *map(str, ns)), "BoofCV benchmark"))
    return {
        "date": started.isoformat(timespec="seconds"),
        "command": " ".join([".venv/bin/python", "bench/native_bench.py", *argv]),
        "machine": machine(),
        "build": build,
        "checks": checks,
        "results": rows,
        "seconds_total": round((dt.datetime.now(dt.UTC) - started).total_seconds(), 1),
        "notes": [
            "seconds is the median wall time over repetitions of one pass over n items; "
            "per_item_ns = seconds / n; best_* is the fastest repetition; cpu_* is the "
            "timing thread's CPU time, which excludes time other processes took the core "
            "(and, for Java, GC and JIT threads)",
            "c: scalar C11, vectorised by the compiler across blocks of 4 items; check's "
            "epipolar null vectors are cross products refined by two power steps (equal to "
            "the SVD's near the manifold, not far from it)",
            "boofcv transfer_points moves both points onto their epipolar lines "
            "(Hartley-Sturm) before transferring; transfer_points_perpendicular does what "
            "the service's transfer does",
        ],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, nargs="+", help=f"batch sizes (default {DEFAULT_N})")
    ap.add_argument("--quick", action="store_true",
                    help=f"fewer repetitions, shorter warm-up, N = {QUICK_N} unless --n")
    ap.add_argument("--skip-java", action="store_true", help="only the C floor")
    ap.add_argument("--out", type=Path, default=RESULTS / "native.json")
    args = ap.parse_args(argv)
    ns = args.n or list(QUICK_N if args.quick else DEFAULT_N)
    if any(n <= 0 for n in ns):
        ap.error("--n takes positive integers")
    try:
        data = bench(ns, args.quick, args.skip_java,
                     sys.argv[1:] if argv is None else argv)
    except BenchError as exc:
        print(f"native_bench: {exc}", file=sys.stderr)
        return 1
    write_atomic(args.out, data)
    print(table(data["results"]))
    for name, check in data["checks"].items():
        print(f"{name}: {json.dumps(check)}")
    print(f"wrote {args.out} in {data['seconds_total']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
