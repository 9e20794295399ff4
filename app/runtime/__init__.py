"""How ``python -m app`` runs the service: every change it makes to its processes, by setting.

``configure(settings)`` is called once, by ``python -m app``, before numpy is loaded: it sets
the BLAS threads of the workers (``blas_threads``, unless the environment already says) and
returns uvicorn's options, whose app is ``app.runtime.worker:serve``: each worker tunes its own
process there (malloc, the collector, the trim once large requests are over) and builds the app with
``app.main.create_app``, which itself changes nothing in the process. The HTTP protocol is the
service's own (``protocol.FrontProtocol``: uvicorn's httptools protocol with head and body
timeouts and a connection cap). docs/operations.md lists each setting with its figure.

With several workers they share the supervisor's listening socket, as uvicorn does; the
service had its own accepting (a board of connection counts, app/accepting.py), removed when
it won nothing against this, SO_REUSEPORT sockets or nginx in front of one-worker processes
(bench/front_accept.py, RELIABILITY.md).
"""

from __future__ import annotations

import os
from typing import Any

from app.settings import Settings

PROTOCOL = "app.runtime.protocol:FrontProtocol"
WORKER_APP = "app.runtime.worker:serve"
# Read by OpenBLAS (numpy's), OpenMP and MKL when the library loads, that is when numpy is
# first imported. The core's matrix products are short, and OpenBLAS's second thread spins on a
# CPU of its own beside them: measured in one process, a check with the distance of 10,000
# tensors took 97 ms with either setting, and 192 ms of CPU with two threads against 98 with
# one, CPU that another worker or the client on the same machine then lacks.
BLAS_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def configure(settings: Settings) -> dict[str, Any]:
    """Prepare this process to start the service's workers (they inherit its environment) and
    return ``uvicorn.run``'s arguments for ``settings``."""
    for variable in BLAS_VARIABLES:
        os.environ.setdefault(variable, str(settings.blas_threads))
    return {
        "app": WORKER_APP,
        "factory": True,
        "host": settings.host,
        "port": settings.port,
        "workers": settings.workers,
        "log_level": settings.log_level,
        "http": PROTOCOL,
        "ws": "none",                 # no route is a websocket; an upgrade is not honoured
        "loop": settings.event_loop,
        "server_header": False,
        "timeout_keep_alive": settings.keep_alive_s,
        # SIGTERM: stop accepting, let in-flight requests finish (they are bounded by the
        # request deadline), then exit.
        "timeout_graceful_shutdown": int(settings.request_timeout_s) + 5,
        # The supervisor pings each worker and kills one that does not answer in time; a
        # worker inside a long numpy or pydantic call holds the GIL for seconds, so the
        # grace must cover the longest computation the deadline allows.
        "timeout_worker_healthcheck": int(settings.request_timeout_s) + 5,
    }
