"""Build the service's image and run it as a read-only, non-root container, with exactly the
commands of docker/README.md.

Each ``<!-- container: NAME -->`` block of docker/README.md is run as written, by bash from the
repository's root, after three substitutions that let runs at the same time coexist: the
image ``localhost/trifocal:latest`` becomes a tag of this run's own, the container ``trifocal``
a name of its own, and port 8000 a free loopback port. Nothing else of the text changes, so a
flag the README lacks (podman's ``--ulimit`` and ``--health-interval disable`` on these
machines) fails this test as it would fail a reader.

Where there is no Docker daemon (this project's machines and CI) the podman/buildah blocks
run, and the Docker blocks are skipped, saying so; where a daemon answers, the Docker blocks
run too. The podman path skips only when buildah cannot be installed or used (not root, or
``scripts/build_base_image`` exits 3); anything else failing fails it. The test removes the
container and the image it made (the README's last block); the base image stays, made once
per machine.
"""

from __future__ import annotations

import http.client
import json
import os
import re
import shutil
import socket
import subprocess
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.marked_blocks import marked_blocks

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1500)]

REPO = Path(__file__).resolve().parents[2]
README = REPO / "docker" / "README.md"
BLOCK = re.compile(r"<!-- container: (?P<name>[\w-]+) -->\n```sh\n(?P<command>.*?)\n```\n", re.S)
IMAGE = "localhost/trifocal:latest"
BASE_IMAGE = "localhost/trifocal-base:bookworm"


def blocks() -> dict[str, str]:
    """``name -> command`` of every marked block of docker/README.md."""
    return marked_blocks(BLOCK, README, "command")


@dataclass(frozen=True)
class Names:
    """This run's own image tag, container name and host port."""

    image: str
    container: str
    port: int


def personal(command: str, names: Names) -> str:
    """The README's command with this run's image, container and port."""
    command = command.replace(IMAGE, names.image)
    command = re.sub(r"(?<=\s)trifocal(?=\s|$)", names.container, command)
    command = command.replace("127.0.0.1:8000", f"127.0.0.1:{names.port}")
    return command.replace("TRIFOCAL_PORT=8000", f"TRIFOCAL_PORT={names.port}")


def _report(config: pytest.Config, line: str) -> None:
    """A line on the terminal even when output is captured (timings, how it ran)."""
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    capture = config.pluginmanager.get_plugin("capturemanager")
    if reporter is None or capture is None:
        print(f"[container] {line}")
        return
    with capture.global_and_fixture_disabled():
        reporter.write_line(f"[container] {line}")


def _run(cmd: list[str], timeout: float, **kw: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kw)  # type: ignore[call-overload, no-any-return]


def run_block(name: str, names: Names, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """Run the README's block ``name`` as written (after ``personal``)."""
    return _run(["bash", "-euo", "pipefail", "-c", personal(blocks()[name], names)],
                timeout=timeout, cwd=REPO)


def _tail(text: str, n: int = 40) -> str:
    return "\n".join(text.splitlines()[-n:])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def names() -> Names:
    run = uuid.uuid4().hex[:12]
    return Names(image=f"localhost/trifocal:test-{run}", container=f"trifocal-test-{run}",
                 port=_free_port())


def test_the_readme_blocks_are_the_ones_run() -> None:
    """Every block this test runs is in the README, and the substitutions take: a block that
    stopped naming the image, the container or the port would run against the reader's."""
    found = blocks()
    assert set(found) == {"docker-build", "docker-run", "docker-check", "docker-stop",
                          "docker-compose-up", "docker-compose-check", "docker-compose-down",
                          "podman-base", "podman-build", "podman-run",
                          "podman-run-host-network", "podman-check", "podman-healthcheck",
                          "podman-stop", "podman-remove"}
    names = Names(image="IMG", container="CTR", port=1)
    for block in ("docker-build", "docker-run", "podman-build", "podman-run",
                  "podman-run-host-network", "podman-remove"):
        assert "IMG" in personal(found[block], names), block
    for block in ("docker-run", "docker-stop", "podman-run", "podman-run-host-network",
                  "podman-healthcheck", "podman-stop", "podman-remove", "docker-compose-up",
                  "docker-compose-down"):      # the compose project is named as a container
        assert "CTR" in personal(found[block], names), block
    for block in ("docker-run", "docker-check", "podman-run", "podman-run-host-network",
                  "podman-check", "docker-compose-up", "docker-compose-check"):
        assert "127.0.0.1:1" in personal(found[block], names) or "PORT=1" in personal(
            found[block], names), block
    assert f"BASE_IMAGE={BASE_IMAGE}" in found["podman-build"]
    for flag in ("--ulimit nproc=32768", "--health-interval disable", "--read-only"):
        assert flag in found["podman-run"] and flag in found["podman-run-host-network"]


@pytest.fixture(scope="module")
def base_image(request: pytest.FixtureRequest) -> str:
    if os.geteuid() != 0 and shutil.which("buildah") is None:
        reason = "buildah is not installed and cannot be installed without root"
        _report(request.config, f"SKIP: {reason}")
        pytest.skip(reason)
    start = time.monotonic()
    proc = _run(["bash", "-euo", "pipefail", "-c", blocks()["podman-base"]], timeout=1200,
                cwd=REPO)
    if proc.returncode == 3:
        reason = f"buildah cannot be installed or used here: {_tail(proc.stderr, 5)}"
        _report(request.config, f"SKIP: {reason}")
        pytest.skip(reason)
    assert proc.returncode == 0, f"scripts/build_base_image failed:\n{_tail(proc.stderr)}"
    name = proc.stdout.strip().splitlines()[-1]
    assert name == BASE_IMAGE, "the base image is not the one podman-build names"
    _report(request.config, f"base image {name}: {time.monotonic() - start:.1f} s")
    return name


@pytest.fixture(scope="module")
def image(request: pytest.FixtureRequest, base_image: str, names: Names) -> Iterator[str]:
    start = time.monotonic()
    proc = run_block("podman-build", names, timeout=1200)
    assert proc.returncode == 0, f"buildah bud failed:\n{_tail(proc.stdout + proc.stderr, 60)}"
    _report(request.config, f"image {names.image} built in {time.monotonic() - start:.1f} s")
    try:
        yield names.image
    finally:   # whatever failed: the README's last block removes them when it runs
        _run(["podman", "rm", "-f", names.container], timeout=120)
        _run(["podman", "rmi", "-f", names.image], timeout=120)


@dataclass
class Service:
    name: str
    port: int
    how: str

    def url(self, path: str) -> str:
        return f"http://127.0.0.1:{self.port}{path}"


def _request(
    port: int, method: str, path: str, body: object | None = None, timeout: float = 10
) -> tuple[int, dict[str, str], bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    try:
        headers = {"Content-Type": "application/json"} if body is not None else {}
        data = json.dumps(body).encode() if body is not None else None
        conn.request(method, path, body=data, headers=headers)
        resp = conn.getresponse()
        return resp.status, {k.lower(): v for k, v in resp.getheaders()}, resp.read()
    finally:
        conn.close()


def _logs(name: str) -> str:
    proc = _run(["podman", "logs", "--tail", "60", name], timeout=30)
    return proc.stdout + proc.stderr


@pytest.fixture(scope="module")
def service(request: pytest.FixtureRequest, image: str, names: Names) -> Iterator[Service]:
    start = time.monotonic()
    how = "podman-run (-p 127.0.0.1:PORT:8000)"
    proc = run_block("podman-run", names)
    if proc.returncode != 0:
        _report(request.config, f"podman-run failed, trying podman-run-host-network: "
                                f"{_tail(proc.stderr, 3)}")
        _run(["podman", "rm", "-f", names.container], timeout=60)
        how = "podman-run-host-network"
        first = proc.stderr
        proc = run_block("podman-run-host-network", names)
        assert proc.returncode == 0, (f"podman could not start the container:\n{first}\n"
                                      f"{proc.stderr}")
    check = run_block("podman-check", names, timeout=90)
    assert check.returncode == 0, f"no /healthz:\n{_logs(names.container)}"
    assert json.loads(check.stdout) == {"status": "ok"}
    _report(request.config, f"container {names.container} ({how}) serving after "
                            f"{time.monotonic() - start:.1f} s")
    yield Service(name=names.container, port=names.port, how=how)


def test_image_config(image: str) -> None:
    proc = _run(["podman", "image", "inspect", image], timeout=60)
    assert proc.returncode == 0, proc.stderr
    (info,) = json.loads(proc.stdout)
    cfg = info["Config"]
    assert cfg["User"] == "10001:10001"
    assert "8000/tcp" in cfg["ExposedPorts"]
    assert "TRIFOCAL_HOST=0.0.0.0" in cfg["Env"]
    assert "PYTHONDONTWRITEBYTECODE=1" in cfg["Env"]
    assert cfg["Entrypoint"] == ["python", "-m", "app"]
    health = info.get("Healthcheck") or cfg.get("Healthcheck")
    assert health and "/healthz" in " ".join(health["Test"]), info.keys()


def _exec_python(service: Service, probe: str) -> Any:
    """What ``probe``, run by the container's python, printed as JSON."""
    proc = _run(["podman", "exec", service.name, "python", "-c", probe], timeout=60)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_runs_unprivileged_on_a_read_only_root(service: Service) -> None:
    probe = (
        "import os, json, errno, importlib.util\n"
        "out = {'uid': os.getuid(), 'gid': os.getgid()}\n"
        "for path in ('/srv/trifocal/x', '/opt/venv/x', '/x', '/var/tmp/x'):\n"
        "    try:\n"
        "        open(path, 'w').close(); out[path] = 'written'\n"
        "    except OSError as e:\n"
        "        out[path] = errno.errorcode[e.errno]\n"
        "open('/tmp/x', 'w').close(); os.remove('/tmp/x')\n"
        "out['tests'] = os.path.exists('/srv/trifocal/tests')\n"
        "out['pip'] = importlib.util.find_spec('pip') is not None\n"
        "out['secrets'] = os.path.exists('/run/secrets/pip_ca')\n"
        "print(json.dumps(out))\n"
    )
    out = _exec_python(service, probe)
    assert out["uid"] == 10001 and out["gid"] == 10001
    for path in ("/srv/trifocal/x", "/opt/venv/x", "/x", "/var/tmp/x"):
        assert out[path] == "EROFS", (path, out[path])
    assert out["tests"] is False and out["pip"] is False and out["secrets"] is False


def test_both_workers_run_one_blas_thread(service: Service) -> None:
    """The supervisor's configure (app/runtime) reaches the 2 workers it spawns: their
    environment has TRIFOCAL_BLAS_THREADS's 1 for OpenBLAS, set before numpy loaded."""
    probe = (
        "import glob, json, os\n"
        "envs = []\n"
        "for d in glob.glob('/proc/[0-9]*'):\n"
        "    if d == f'/proc/{os.getpid()}':\n"
        "        continue  # this probe, whose own command line holds the word\n"
        "    try:\n"
        "        if b'spawn_main' in open(d + '/cmdline', 'rb').read():\n"
        "            envs.append(open(d + '/environ', 'rb').read().decode().split('\\0'))\n"
        "    except OSError:\n"
        "        pass\n"
        "print(json.dumps({'workers': len(envs),"
        " 'one': [('OPENBLAS_NUM_THREADS=1' in e) for e in envs]}))\n"
    )
    out = _exec_python(service, probe)
    assert out == {"workers": 2, "one": [True, True]}, out


def test_healthz(service: Service) -> None:
    status, headers, body = _request(service.port, "GET", "/healthz")
    assert status == 200
    assert headers["content-type"].startswith("application/json")
    assert json.loads(body) == {"status": "ok"}


def test_image_healthcheck_command(service: Service, names: Names) -> None:
    proc = run_block("podman-healthcheck", names, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    rot: np.ndarray = np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx
    return rot


def test_fundamental_from_cameras(service: Service) -> None:
    rng = np.random.default_rng(7)
    K = np.array([[800.0, 0, 320], [0, 780, 240], [0, 0, 1]])
    P1 = K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    R = _rot(np.array([0.2, 1.0, 0.1]), 0.3)
    t = np.array([[1.0], [0.2], [-0.1]])
    P2 = K @ np.hstack([R, t])
    body = {"cameras": [P1.tolist(), P2.tolist()]}
    status, headers, raw = _request(service.port, "POST", "/v1/fundamental/from-cameras", body)
    assert status == 200, raw[:2000]
    assert headers["content-type"].startswith("application/json")
    out = json.loads(raw)
    assert "diagnostics" in out
    F = np.array(out["F"], dtype=float)
    assert F.shape == (3, 3) and np.linalg.norm(F) > 0
    Fn = F / np.linalg.norm(F)
    # m2ᵀ F_12 m1 = 0 for the images of any space point.
    X = np.vstack([rng.normal(size=(3, 20)) + [[0], [0], [6]], np.ones((1, 20))])
    m1, m2 = P1 @ X, P2 @ X
    m1 /= np.linalg.norm(m1, axis=0)
    m2 /= np.linalg.norm(m2, axis=0)
    assert np.max(np.abs(np.einsum("in,ij,jn->n", m2, Fn, m1))) < 1e-9
    # F has rank 2; e_12 (image of C2 in view 1) spans its right kernel, e_21 its left one.
    e12 = np.array(out["epipoles"]["12"], dtype=float)
    e21 = np.array(out["epipoles"]["21"], dtype=float)
    assert np.linalg.norm(Fn @ e12) < 1e-9 * np.linalg.norm(e12)
    assert np.linalg.norm(Fn.T @ e21) < 1e-9 * np.linalg.norm(e21)
    C2 = np.append(-R.T @ t.ravel(), 1.0)
    want = P1 @ C2
    cosine = abs(want @ e12) / (np.linalg.norm(want) * np.linalg.norm(e12))
    assert cosine > 1 - 1e-12, "epipole 12 is not the image of the second centre"


def test_sigterm_stops_the_service_cleanly(service: Service, names: Names) -> None:
    # After the other tests of the service: podman stop sends SIGTERM; uvicorn drains and
    # exits 0 well within the grace period (no SIGKILL).
    start = time.monotonic()
    proc = run_block("podman-stop", names, timeout=90)
    took = time.monotonic() - start
    assert proc.returncode == 0, proc.stderr
    code = _run(["podman", "inspect", "-f", "{{.State.ExitCode}}", service.name],
                timeout=30).stdout.strip()
    assert took < 25, f"stop took {took:.1f} s"
    assert code == "0", f"exit code {code}:\n{_logs(service.name)}"


def test_remove_leaves_neither_container_nor_image(service: Service, names: Names) -> None:
    proc = run_block("podman-remove", names, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert _run(["podman", "container", "exists", names.container], timeout=30).returncode == 1
    assert _run(["podman", "image", "exists", names.image], timeout=30).returncode == 1


@pytest.fixture(scope="module")
def docker_daemon() -> None:
    if shutil.which("docker") is None:
        pytest.skip("docker is not installed here (the podman blocks ran instead)")
    if _run(["docker", "info"], timeout=60).returncode != 0:
        pytest.skip("no Docker daemon answers here (the podman blocks ran instead)")


def test_docker_blocks(docker_daemon: None, names: Names) -> None:
    docker = Names(image=names.image + "-docker", container=names.container + "-docker",
                   port=_free_port())
    try:
        for block in ("docker-build", "docker-run", "docker-check", "docker-stop",
                      "docker-compose-up", "docker-compose-check", "docker-compose-down"):
            proc = run_block(block, docker, timeout=1200)
            assert proc.returncode == 0, f"{block}:\n{_tail(proc.stdout + proc.stderr)}"
            if block.endswith("-check"):
                assert json.loads(proc.stdout) == {"status": "ok"}
    finally:
        _run(["docker", "rm", "-f", docker.container], timeout=120)
        _run(["docker", "rmi", "-f", docker.image], timeout=120)
        _run(["bash", "-c", personal(blocks()["docker-compose-down"], docker)], timeout=300,
             cwd=REPO)
