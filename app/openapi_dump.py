"""The committed openapi.json, as text: ``python -m app.openapi_dump [PATH]`` writes it.

The document does not depend on the settings (API key, CORS, limits), so the committed file
describes every deployment.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .main import create_app
from .settings import Settings


def openapi_text() -> str:
    schema = create_app(Settings()).openapi()
    return json.dumps(schema, indent=2, sort_keys=True, ensure_ascii=False) + "\n"


def main(argv: list[str]) -> None:
    path = Path(argv[0] if argv else "openapi.json")
    path.write_text(openapi_text(), encoding="utf-8")
    print(f"wrote {path}")


if __name__ == "__main__":
    main(sys.argv[1:])
