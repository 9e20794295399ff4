"""``python -m app``: serve with uvicorn, configured by the TRIFOCAL_* environment.

Flags override the server-level settings for one run: --host, --port, --workers,
--log-level.
"""

from __future__ import annotations

import argparse

import uvicorn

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
    flags = {"host": args.host, "port": args.port, "workers": args.workers,
             "log_level": args.log_level}
    uvicorn.run(**configure(settings.model_copy(update=flags)))


if __name__ == "__main__":
    main()
