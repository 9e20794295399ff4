"""``python -m app``: serve with uvicorn, configured by the TRIFOCAL_* environment.

Flags override the server-level settings for one run: --host, --port, --workers,
--log-level.
"""

from __future__ import annotations

import argparse

import uvicorn

from .accepting import board_for_workers
from .runtime import configure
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
        log_level=args.log_level,
        **configure(settings, workers=args.workers, balance=board is not None),
    )


if __name__ == "__main__":
    main()
