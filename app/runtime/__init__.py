"""How ``python -m app`` runs the service: uvicorn's options from the settings.

``configure(settings)`` returns the keyword arguments of ``uvicorn.run``; ``create_app``
itself changes nothing in the process. The HTTP protocol is the service's own
(``protocol.FrontProtocol``: uvicorn's httptools protocol with head and body timeouts and a
connection cap).
"""

from __future__ import annotations

from typing import Any

from app.settings import Settings

PROTOCOL = "app.runtime.protocol:FrontProtocol"


def configure(settings: Settings, *, workers: int, balance: bool) -> dict[str, Any]:
    """uvicorn.run's options for ``settings`` (every knob is a setting, README's table)."""
    return {
        "http": PROTOCOL,
        "ws": "none",                 # no route is a websocket; an upgrade is not honoured
        "loop": "app.accepting:new_event_loop" if balance else "uvloop",
        "server_header": False,
        "timeout_keep_alive": settings.keep_alive_s,
        # SIGTERM: stop accepting, let in-flight requests finish (they are bounded by the
        # request deadline), then exit.
        "timeout_graceful_shutdown": int(settings.request_timeout_s) + 5,
        # The supervisor pings each worker and kills one that does not answer in time; a
        # worker inside a long numpy or pydantic call holds the GIL for seconds, so the
        # grace must cover the longest computation the deadline allows.
        "timeout_worker_healthcheck": int(settings.request_timeout_s) + 5,
        "workers": workers,
    }
