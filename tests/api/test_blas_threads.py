"""numpy's BLAS runs one thread in the service's workers unless the environment says otherwise
(app.runtime.configure, TRIFOCAL_BLAS_THREADS): a second OpenBLAS thread doubled a bulk
check's CPU for no time saved. Importing the app sets nothing."""

from __future__ import annotations

import glob
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
CONFIGURED = ("from app.runtime import configure; from app.settings import Settings; "
              "configure(Settings({settings})); ")


def run(code: str, **env: str) -> str:
    base = {k: v for k, v in os.environ.items()
            if k not in VARIABLES and not k.startswith("TRIFOCAL_")}
    out = subprocess.run([sys.executable, "-c", code], env={**base, **env}, cwd=ROOT,
                         capture_output=True, text=True, timeout=120, check=True)
    return out.stdout.strip()


def _openblas() -> str | None:
    import numpy

    libs = Path(numpy.__file__).resolve().parent.parent / "numpy.libs"
    found = glob.glob(str(libs / "libscipy_openblas*.so"))
    return found[0] if found else None


def threads_of_openblas(before: str) -> str:
    lib = _openblas()
    return run(before + "import ctypes, app.main, numpy; lib = ctypes.CDLL(" + repr(lib)
               + "); print(getattr(lib, 'scipy_openblas_get_num_threads64_')())")


class TestConfigure:
    def test_it_sets_the_threads_before_numpy_loads(self) -> None:
        got = run(CONFIGURED.format(settings="") + "import os, numpy; print([os.environ[v] for v"
                  f" in {VARIABLES!r}])")
        assert got == str(["1", "1", "1"])

    def test_the_setting_and_the_environment(self) -> None:
        code = CONFIGURED.format(settings="blas_threads=2") + (
            "import os; print(os.environ['OPENBLAS_NUM_THREADS'], os.environ['OMP_NUM_THREADS'])")
        assert run(code, OMP_NUM_THREADS="3") == "2 3"

    def test_importing_the_app_sets_nothing(self) -> None:
        assert run("import os, app.main; print([v in os.environ for v in "
                   f"{VARIABLES!r}])") == str([False] * 3)

    @pytest.mark.skipif(_openblas() is None, reason="numpy without its bundled OpenBLAS")
    def test_openblas_really_runs_one_thread_in_a_worker(self) -> None:
        # what the library itself reports, in a process configured as a worker is
        assert threads_of_openblas(CONFIGURED.format(settings="")) == "1"
        # the harm it avoids: without it, the library's own default, a thread per CPU
        if len(os.sched_getaffinity(0)) > 1:
            assert threads_of_openblas("") != "1"
