"""Build the service's image from docker/Dockerfile and run it as a read-only, non-root container.

How it runs on a machine with no Docker engine and no reachable image registry (as CI's):

1. ``scripts/build_base_image`` makes the base image, a debootstrapped Debian bookworm with its
   Python 3.11, in podman's local storage (``localhost/trifocal-base:bookworm``; it installs
   debootstrap, buildah, podman and runc with apt-get when missing). Made once per machine:
   later runs find it there.
2. ``buildah bud --isolation chroot --layers`` builds docker/Dockerfile with
   ``--build-arg BASE_IMAGE=<that image>``, the host's CA bundle handed to pip as the build secret
   ``pip_ca`` (this machine's HTTPS goes through an intercepting proxy). Layer caching makes a
   rebuild with an unchanged lock take seconds.
3. ``podman --runtime runc run --read-only`` starts it: no capability, no new privileges, a tmpfs
   on /tmp only, the image's non-root user, the container's port 8000 published on a loopback
   port of the host. runc rather than podman's default crun, which refuses the hybrid cgroup
   v1/v2 layout of these machines; explicit ulimits, because podman's own defaults exceed what
   the process may set here (no CAP_SYS_RESOURCE); ``--health-interval disable``, since podman
   schedules health checks with systemd timers and there is no systemd here (the image's
   HEALTHCHECK is run with ``podman healthcheck run`` instead). If publishing a port fails, the
   container is run in the host's network namespace on that loopback port instead.

The test skips only when buildah cannot be installed or used; anything else failing fails it.
"""

from __future__ import annotations

import http.client
import json
import os
import resource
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

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1500)]

REPO = Path(__file__).resolve().parents[2]
IMAGE_REPO = "localhost/trifocal"
CA_CANDIDATES = (
    os.environ.get("PIP_CERT", ""),
    os.environ.get("SSL_CERT_FILE", ""),
    "/etc/ssl/certs/ca-certificates.crt",
)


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


def _tail(text: str, n: int = 40) -> str:
    return "\n".join(text.splitlines()[-n:])


@pytest.fixture(scope="module")
def base_image(request: pytest.FixtureRequest) -> str:
    if os.geteuid() != 0 and shutil.which("buildah") is None:
        reason = "buildah is not installed and cannot be installed without root"
        _report(request.config, f"SKIP: {reason}")
        pytest.skip(reason)
    start = time.monotonic()
    proc = _run([str(REPO / "scripts" / "build_base_image")], timeout=1200)
    if proc.returncode == 3:
        reason = f"buildah cannot be installed or used here: {_tail(proc.stderr, 5)}"
        _report(request.config, f"SKIP: {reason}")
        pytest.skip(reason)
    assert proc.returncode == 0, f"scripts/build_base_image failed:\n{_tail(proc.stderr)}"
    name = proc.stdout.strip().splitlines()[-1]
    _report(request.config, f"base image {name}: {time.monotonic() - start:.1f} s")
    return name


@pytest.fixture(scope="module")
def image(request: pytest.FixtureRequest, base_image: str) -> Iterator[str]:
    # A tag of this run's own, so that runs at the same time do not race; the layers stay
    # cached in local storage for the next run.
    tag = f"{IMAGE_REPO}:test-{uuid.uuid4().hex[:12]}"
    cmd = [
        "buildah",
        "bud",
        "--isolation",
        "chroot",
        "--format",
        "docker",
        "--layers",
        # Remove the intermediate containers of a failed build too.
        "--force-rm",
        "-f",
        str(REPO / "docker" / "Dockerfile"),
        "--build-arg",
        f"BASE_IMAGE={base_image}",
        "-t",
        tag,
    ]
    ca = next((c for c in CA_CANDIDATES if c and Path(c).is_file()), None)
    if ca:
        cmd += ["--secret", f"id=pip_ca,src={ca}"]
    start = time.monotonic()
    proc = _run([*cmd, str(REPO)], timeout=1200)
    assert proc.returncode == 0, f"buildah bud failed:\n{_tail(proc.stdout + proc.stderr, 60)}"
    _report(request.config, f"image {tag} built in {time.monotonic() - start:.1f} s")
    try:
        yield tag
    finally:
        _run(["buildah", "rmi", tag], timeout=120)


@dataclass
class Service:
    name: str
    port: int
    how: str
    runtime: list[str]

    def url(self, path: str) -> str:
        return f"http://127.0.0.1:{self.port}{path}"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _limit(kind: int, cap: int) -> int:
    hard = resource.getrlimit(kind)[1]
    return cap if hard == resource.RLIM_INFINITY else min(hard, cap)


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


def _logs(runtime: list[str], name: str) -> str:
    proc = _run(["podman", *runtime, "logs", "--tail", "60", name], timeout=30)
    return proc.stdout + proc.stderr


@pytest.fixture(scope="module")
def service(request: pytest.FixtureRequest, image: str) -> Iterator[Service]:
    runc = shutil.which("runc")
    runtime = ["--runtime", runc] if runc else []
    name = f"trifocal-test-{uuid.uuid4().hex[:12]}"
    port = _free_port()
    common = [
        "--name",
        name,
        "--read-only",
        "--read-only-tmpfs=false",
        "--tmpfs",
        "/tmp:rw,size=64m,mode=1777",
        "--cap-drop",
        "ALL",
        "--security-opt",
        "no-new-privileges",
        "--health-interval",
        "disable",
        "--ulimit",
        f"nofile={_limit(resource.RLIMIT_NOFILE, 1 << 20)}",
        "--ulimit",
        f"nproc={_limit(resource.RLIMIT_NPROC, 32768)}",
        "-e",
        "TRIFOCAL_WORKERS=2",
    ]
    attempts = [
        (f"podman bridge network, -p 127.0.0.1:{port}:8000", ["-p", f"127.0.0.1:{port}:8000"]),
        (
            f"podman host network, service on 127.0.0.1:{port}",
            ["--network", "host", "-e", "TRIFOCAL_HOST=127.0.0.1", "-e", f"TRIFOCAL_PORT={port}"],
        ),
    ]
    errors = []
    how = None
    for desc, extra in attempts:
        proc = _run(["podman", *runtime, "run", "-d", *common, *extra, image], timeout=120)
        if proc.returncode == 0:
            how = desc
            break
        errors.append(f"{desc}: {_tail(proc.stderr, 5)}")
        _run(["podman", *runtime, "rm", "-f", name], timeout=60)
    assert how is not None, "podman could not start the container:\n" + "\n".join(errors)
    for err in errors:
        _report(request.config, f"fell back: {err}")
    svc = Service(name=name, port=port, how=how, runtime=runtime)
    try:
        start = time.monotonic()
        deadline = start + 90
        while True:
            state = _run(
                ["podman", *runtime, "inspect", "-f", "{{.State.Running}}", name], timeout=30
            ).stdout.strip()
            assert state == "true", f"container exited:\n{_logs(runtime, name)}"
            try:
                status, _, _ = _request(port, "GET", "/healthz", timeout=2)
                if status == 200:
                    break
            except OSError:
                pass
            assert time.monotonic() < deadline, f"no /healthz in 90 s:\n{_logs(runtime, name)}"
            time.sleep(0.3)
        _report(
            request.config,
            f"container {name} ({' '.join(runtime) or 'default runtime'}, {how}) "
            f"serving after {time.monotonic() - start:.1f} s",
        )
        yield svc
    finally:
        _run(["podman", *runtime, "rm", "-f", "-t", "5", name], timeout=120)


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
    proc = _run(
        ["podman", *service.runtime, "exec", service.name, "python", "-c", probe], timeout=60
    )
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


def test_both_workers_are_on_the_accept_board(service: Service) -> None:
    """On the read-only root the supervisor still makes the board that spreads connections
    over the 2 workers (app/accepting.py), and each worker has taken a slot on it."""
    probe = (
        "import glob, json, os\n"
        "from app.accepting import Board\n"
        "paths = glob.glob('/dev/shm/trifocal-accept-*') + glob.glob('/tmp/trifocal-accept-*')\n"
        "print(json.dumps({'paths': paths,"
        " 'pids': sorted(Board(paths[0]).counts()) if paths else []}))\n"
    )
    out = _exec_python(service, probe)
    assert len(out["paths"]) == 1, out
    assert len(out["pids"]) == 2, out


def test_healthz(service: Service) -> None:
    status, headers, body = _request(service.port, "GET", "/healthz")
    assert status == 200
    assert headers["content-type"].startswith("application/json")
    assert json.loads(body) == {"status": "ok"}


def test_image_healthcheck_command(service: Service) -> None:
    proc = _run(["podman", *service.runtime, "healthcheck", "run", service.name], timeout=60)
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


def test_sigterm_stops_the_service_cleanly(service: Service) -> None:
    # Last in this module: podman stop sends SIGTERM; uvicorn drains and exits 0 well within
    # the grace period (no SIGKILL).
    start = time.monotonic()
    proc = _run(["podman", *service.runtime, "stop", "-t", "30", service.name], timeout=90)
    took = time.monotonic() - start
    assert proc.returncode == 0, proc.stderr
    code = _run(
        ["podman", *service.runtime, "inspect", "-f", "{{.State.ExitCode}}", service.name],
        timeout=30,
    ).stdout.strip()
    assert took < 25, f"stop took {took:.1f} s"
    assert code == "0", f"exit code {code}:\n{_logs(service.runtime, service.name)}"
