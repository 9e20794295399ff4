"""scripts/test: its closing summary (scripts/test_summary.py) on a real pytest run, its plan,
and that CI calls the full form."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

DEMO = '''
import pytest

def test_ok():
    pass

def test_skip():
    pytest.skip("no frobnicator here")

@pytest.mark.skipif(True, reason="never on Tuesdays")
def test_skipif():
    pass

def test_fail():
    assert 1 == 2, "one is not two"

class TestGrouped:
    def test_method(self):
        pass
'''


def summary(tmp_path: Path, *checks: str) -> subprocess.CompletedProcess[str]:
    (tmp_path / "tests" / "demo").mkdir(parents=True)
    (tmp_path / "tests" / "other").mkdir()
    (tmp_path / "tests" / "demo" / "test_demo.py").write_text(DEMO)
    (tmp_path / "tests" / "other" / "test_fine.py").write_text("def test_fine():\n    pass\n")
    junit = tmp_path / "junit.xml"
    subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                    f"--junitxml={junit}", "tests"], cwd=tmp_path, capture_output=True,
                   timeout=120)
    args = [a for c in checks for a in ("--check", c)]
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "test_summary.py"),
                           str(junit), *args], capture_output=True, text=True, timeout=60)


def test_summary_counts_each_suite_and_says_why_each_skip(tmp_path: Path) -> None:
    done = summary(tmp_path, "ruff=0", "mypy=0")
    out = done.stdout
    assert done.returncode == 1, out                      # a test failed
    lines = out.splitlines()
    demo = next(line for line in lines if line.startswith("tests/demo "))
    assert "2 passed, 1 failed, 2 skipped" in demo
    assert next(line for line in lines if line.startswith("tests/other ")).split()[1:3] == [
        "1", "passed"]
    assert "skipped 1: no frobnicator here" in out
    assert "skipped 1: never on Tuesdays" in out
    assert "FAILED tests.demo.test_demo::test_fail: AssertionError: one is not two" in out
    assert "ruff                         passed" in out
    assert "3 passed, 1 failed, 0 error, 2 skipped" in out
    assert lines[-1] == "result: FAILED"


def test_summary_fails_on_a_failed_check_alone(tmp_path: Path) -> None:
    (tmp_path / "t").mkdir()
    (tmp_path / "t" / "test_a.py").write_text("def test_a():\n    pass\n")
    junit = tmp_path / "j.xml"
    subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                    f"--junitxml={junit}", "t"], cwd=tmp_path, capture_output=True, timeout=120)
    script = str(ROOT / "scripts" / "test_summary.py")
    ok = subprocess.run([sys.executable, script, str(junit), "--check", "ruff=0"],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0 and ok.stdout.splitlines()[-1] == "result: passed", ok.stdout
    bad = subprocess.run([sys.executable, script, str(junit), "--check", "mypy=1"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1 and "mypy                         FAILED (exit 1)" in bad.stdout
    none = subprocess.run([sys.executable, script, str(tmp_path / "absent.xml")],
                          capture_output=True, text=True, timeout=60)
    assert none.returncode == 1 and "no JUnit report" in none.stdout


def test_plan_names_what_it_would_install_and_installs_nothing(tmp_path: Path) -> None:
    """With no tool on PATH, --plan lists each missing one with its Debian package and stops
    (nothing is installed: it exits before bootstrap)."""
    fake = tmp_path / "bin"
    fake.mkdir()
    (fake / "dirname").symlink_to("/usr/bin/dirname")
    done = subprocess.run(["/bin/bash", str(ROOT / "scripts" / "test"), "--plan"],
                          capture_output=True, text=True, timeout=60,
                          env={"PATH": str(fake), "HOME": str(tmp_path)})
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert "chromium     MISSING" in out and "Debian package chromium" in out
    assert "will install with apt-get" in out and "openjdk-17-jdk-headless" in out
    assert "Go >= 1.22" in out
    for place in ("~/.npm", "~/.m2/repository", "~/.cache/trifocal-tools"):
        assert place in out
    assert "base image" in out


def test_ci_runs_the_full_form() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    assert "scripts/test" in ci and "--quick" not in ci
    assert os.access(ROOT / "scripts" / "test", os.X_OK)
    text = (ROOT / "scripts" / "test").read_text()
    assert "targets=(tests/geometry tests/api)" in text and '-m "not slow"' in text
