"""``python -m app``: serve with uvicorn, configured by the TRIFOCAL_* environment.

Flags override the server-level settings for one run: --host, --port, --workers,
--log-level.
"""

from __future__ import annotations

import argparse

import uvicorn

from .accepting import board_for_workers
from .settings import get_settings


def main(argv: list[str] | None = None) -> None:
    settings = get_settings()
    parser = argparse.ArgumentParser(prog="python -m app", description=__doc__)
    parser.add_argument("--host", default=settings.host)
    parser.add_argument("--port", type=int, default=settings.port)
    parser.add_argument("--workers", type=int, default=settings.workers)
    parser.add_argument("--log-level", default=settings.log_level)
    args = parser.parse_args(argv)
    # several workers share the listening socket; the board spreads connections over them
    board = board_for_workers(args.workers) if settings.balance_connections else None
    uvicorn.run(
        "app.main:create_app",
        factory=True,
        host=args.host,
        port=args.port,
        workers=args.workers,
        log_level=args.log_level,
        http=settings.http,
        loop="uvloop" if board is None else "app.accepting:new_event_loop",
        server_header=False,
        timeout_keep_alive=settings.keep_alive_s,
        # SIGTERM: stop accepting, let in-flight requests finish (they are bounded by the
        # request deadline), then exit.
        timeout_graceful_shutdown=int(settings.request_timeout_s) + 5,
        # The supervisor pings each worker and kills one that does not answer in time; a
        # worker inside a long numpy or pydantic call holds the GIL for seconds, so the grace
        # must cover the longest computation the deadline allows.
        timeout_worker_healthcheck=int(settings.request_timeout_s) + 5,
    )


if __name__ == "__main__":
    main()
