"""The service runs numpy's BLAS on one thread unless its environment says otherwise
(app/__init__.py): a second OpenBLAS thread doubled a bulk check's CPU for no time saved."""

from __future__ import annotations

import glob
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def run(code: str, **env: str) -> str:
    base = {k: v for k, v in os.environ.items() if k not in VARIABLES}
    out = subprocess.run([sys.executable, "-c", code], env={**base, **env}, cwd=ROOT,
                         capture_output=True, text=True, timeout=120, check=True)
    return out.stdout.strip()


def test_importing_the_service_sets_one_thread_before_numpy_loads() -> None:
    assert run("import os, app, numpy; print([os.environ[v] for v in "
               f"{VARIABLES!r}])") == str(["1", "1", "1"])


def test_the_environment_wins() -> None:
    assert run("import os, app; print(os.environ['OPENBLAS_NUM_THREADS'], "
               "os.environ['OMP_NUM_THREADS'])", OPENBLAS_NUM_THREADS="2") == "2 1"


def _openblas() -> str | None:
    import numpy

    libs = Path(numpy.__file__).resolve().parent.parent / "numpy.libs"
    found = glob.glob(str(libs / "libscipy_openblas*.so"))
    return found[0] if found else None


@pytest.mark.skipif(_openblas() is None, reason="numpy without its bundled OpenBLAS")
def test_openblas_really_runs_one_thread_in_a_worker() -> None:
    # what the library itself reports, in a process that imports the app as a worker does
    lib = _openblas()
    code = ("import ctypes, app.main, numpy; lib = ctypes.CDLL(" + repr(lib) + "); "
            "f = getattr(lib, 'scipy_openblas_get_num_threads64_'); print(f())")
    assert run(code) == "1"
    # without the app, the library's own default: a thread per CPU
    if len(os.sched_getaffinity(0)) > 1:
        assert run(code.replace("import ctypes, app.main, numpy", "import ctypes, numpy")) != "1"
