"""The long fuzzing run behind ``scripts/fuzz``; records its rows in RELIABILITY.md.

1. ``schemathesis run`` (tests/reliability/schemathesis.toml: every check, ours too) of the
   committed openapi.json against a live 2-worker ``python -m app`` on loopback, with
   ``--max-examples`` per operation;
2. the Hypothesis numeric fuzz (tests/reliability/test_numeric_fuzz.py) with
   ``--hypothesis-examples`` per test, counting every request and every answer;
3. the hostile-input tests (tests/api/test_hostile.py, test_live.py, test_access.py,
   test_deadline.py, test_npy.py, tests/reliability/test_hostile_bodies.py), counted.

    scripts/fuzz [--max-examples 300] [--hypothesis-examples 300] [--no-record]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path
from typing import Any

from bench.load.record import record, row
from bench.load.service import ROOT, running_service

CONFIG = ROOT / "tests" / "reliability" / "schemathesis.toml"
HOSTILE = ["tests/api/test_hostile.py", "tests/api/test_live.py", "tests/api/test_access.py",
           "tests/api/test_deadline.py", "tests/api/test_npy.py", "tests/api/test_npy_transfer.py",
           "tests/reliability/test_hostile_bodies.py"]


def schemathesis_run(max_examples: int, seed: int, tmp: Path) -> dict[str, Any]:
    report = tmp / "schemathesis.json"
    started = time.monotonic()
    with running_service(workers=2) as service:
        command = [str(Path(sys.executable).with_name("schemathesis")), "--config-file",
                   str(CONFIG), "run", str(ROOT / "openapi.json"), "--url", service.url,
                   "--checks", "all", "--max-examples", str(max_examples), "--seed", str(seed),
                   "--report", "json", "--report-json-path", str(report)]
        done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=7200)
    out: dict[str, Any] = json.loads(report.read_text()) if report.exists() else {}
    out["returncode"] = done.returncode
    out["seconds"] = round(time.monotonic() - started, 1)
    out["summary"] = done.stdout[-3000:]
    return out


def pytest_run(paths: list[str], env: dict[str, str], tmp: Path, name: str,
               ) -> dict[str, Any]:
    junit = tmp / f"{name}.xml"
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
               f"--junitxml={junit}", *paths]
    started = time.monotonic()
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=7200,
                          env={**os.environ, **env})
    suite = ET.parse(junit).getroot()
    suite = suite if suite.tag == "testsuite" else suite[0]
    counts = {k: int(suite.get(k, "0")) for k in ("tests", "failures", "errors", "skipped")}
    return {**counts, "returncode": done.returncode,
            "seconds": round(time.monotonic() - started, 1), "tail": done.stdout[-3000:]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/fuzz", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--max-examples", type=int, default=300,
                    help="schemathesis examples per operation and phase")
    ap.add_argument("--hypothesis-examples", type=int, default=300,
                    help="examples per numeric fuzz test")
    ap.add_argument("--seed", type=int, default=20261213)
    ap.add_argument("--no-record", action="store_true", help="leave RELIABILITY.md alone")
    args = ap.parse_args(argv)
    ok = True
    with tempfile.TemporaryDirectory(prefix="trifocal-fuzz-") as tmp_name:
        tmp = Path(tmp_name)

        st = schemathesis_run(args.max_examples, args.seed, tmp)
        cases = st.get("test_cases", {})
        ops = st.get("operations", {})
        st_ok = (st["returncode"] == 0 and cases.get("with_failures", 1) == 0
                 and cases.get("errored", 1) == 0 and not st.get("errors"))
        ok &= st_ok
        st_line = (f"{cases.get('generated', 0)} cases on {ops.get('tested', 0)}/"
                   f"{ops.get('total', 0)} operations, {cases.get('with_failures', '?')} "
                   f"failures, {cases.get('errored', '?')} errors ({st['seconds']:.0f} s)")
        print(f"{'PASS' if st_ok else 'FAIL'}: schemathesis: {st_line}")
        if not st_ok:
            print(st["summary"])

        counts = tmp / "counts.json"
        nf = pytest_run(["tests/reliability/test_numeric_fuzz.py"],
                        {"TRIFOCAL_FUZZ_EXAMPLES": str(args.hypothesis_examples),
                         "TRIFOCAL_FUZZ_COUNTS": str(counts)}, tmp, "numeric")
        tallies = json.loads(counts.read_text()) if counts.exists() else {}
        requests = sum(tallies.get("requests", {}).values())
        by_status: Counter[str] = Counter()
        for key, n in tallies.get("outcomes", {}).items():
            by_status[key.split(" ", 1)[1]] += n
        nf_ok = nf["returncode"] == 0 and nf["failures"] == 0 and nf["errors"] == 0
        ok &= nf_ok
        top = ", ".join(f"{k}: {v}" for k, v in by_status.most_common())
        nf_line = (f"{requests} requests from {nf['tests']} tests, {nf['failures']} failures; "
                   f"answers {top}")
        print(f"{'PASS' if nf_ok else 'FAIL'}: numeric fuzz: {nf_line}")
        if not nf_ok:
            print(nf["tail"])

        ho = pytest_run(HOSTILE, {}, tmp, "hostile")
        ho_ok = ho["returncode"] == 0 and ho["failures"] == 0 and ho["errors"] == 0
        ok &= ho_ok
        ho_line = (f"{ho['tests']} hostile-input cases, {ho['failures']} failures, "
                   f"{ho['errors']} errors")
        print(f"{'PASS' if ho_ok else 'FAIL'}: hostile inputs: {ho_line}")
        if not ho_ok:
            print(ho["tail"])

    if not args.no_record:
        command = (f"scripts/fuzz --max-examples {args.max_examples} "
                   f"--hypothesis-examples {args.hypothesis_examples}")
        record("schemathesis", [row(
            "fuzz", f"schemathesis {st.get('schemathesis_version', '?')} CLI, every check "
            f"(`--checks all` + 3 of st_hooks.py), positive and negative data, "
            f"{args.max_examples} examples per operation, seed {args.seed}, "
            "against a live 2-worker server", st_line, st_ok, command)],
            {k: v for k, v in st.items() if k != "summary"})
        record("numeric-fuzz", [row(
            "fuzz", "Hypothesis through the ASGI app: arbitrary finite doubles (subnormals, "
            "±0, ±1e308) on every route, near-coincident and near-collinear centres, points "
            "near the trifocal plane, lines near epipolar, points near an epipole, scale "
            f"1e-300..1e300; {args.hypothesis_examples} examples per test", nf_line, nf_ok,
            command)], {"pytest": nf, "tallies": tallies})
        record("hostile", [row(
            "hostile input", "non-finite and non-numbers, wrong shapes, empty and non-object "
            "bodies, malformed JSON, 1e308, rank-deficient, zero vectors, limits, oversized "
            "and stalled bodies, idle keep-alive, API key, CORS, deadline, .npy bodies",
            ho_line, ho_ok, ".venv/bin/pytest " + " ".join(HOSTILE))],
            {"pytest": ho})
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
