"""The tools of bench/inflation_bench.py: its control computes a real tensor, and the
instrumented server times the geometry without changing its answers."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))

from _control import CONTROL_CAMERAS, control  # noqa: E402

from app.geometry import three_views  # noqa: E402


def test_the_control_is_the_trifocal_tensor_of_its_cameras() -> None:
    got = np.asarray(control(CONTROL_CAMERAS)).reshape(-1)
    want = three_views(CONTROL_CAMERAS).views.tensor.reshape(-1)
    cosine = got @ want / np.linalg.norm(got) / np.linalg.norm(want)
    assert abs(abs(cosine) - 1) < 1e-12
    other = np.array(CONTROL_CAMERAS)
    other[2, 0, 0] += 1.0
    moved = three_views(other).views.tensor.reshape(-1)
    assert abs(abs(got @ moved / np.linalg.norm(got) / np.linalg.norm(moved)) - 1) > 1e-6


def test_the_instrumented_server_times_without_changing_answers(tmp_path: Path) -> None:
    out = tmp_path / "sums.json"
    script = f"""
import sys, json
sys.path.insert(0, {str(ROOT / 'bench')!r})
import _instrumented_server
from app import geometry
cams = _instrumented_server.CONTROL_CAMERAS
results = [geometry.three_views(cams).views.tensor.tolist() for _ in range(500)]
print(json.dumps(results[-1]))
"""
    p = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True,
                       text=True, timeout=120,
                       env={"BENCH_INFLATION_OUT": str(out), "PATH": "/usr/bin:/bin"})
    assert p.returncode == 0, p.stderr
    np.testing.assert_array_equal(np.array(json.loads(p.stdout)),
                                  three_views(CONTROL_CAMERAS).views.tensor)
    sums = json.loads(out.read_text())
    assert sums["three_views"]["calls"] == 500
    assert sums["three_views"]["geometry_cpu_s"] > 0 and sums["three_views"]["control_cpu_s"] > 0
    assert sums["check_tensors"]["calls"] == 0
