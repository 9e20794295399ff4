"""Demo of the client that openapi-python-client generates from openapi.json.

Run from a folder holding the generated package ``trifocal_client`` and cases.json, with the
service in TRIFOCAL_URL and its key in TRIFOCAL_API_KEY (tests/clients/README-section.md).
Prints, as its last line, the typed answer to each case re-serialised by the client's models.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from trifocal_client import AuthenticatedClient
from trifocal_client.api.trifocal import trifocal_from_cameras, trifocal_transfer_lines
from trifocal_client.models import (
    LineTransferRequest,
    LineTransferResponse,
    Problem,
    TensorCheckResponse,
    TensorFromCamerasResponse,
    TrifocalFromCamerasRequest,
)


def check_tensor(
    base_url: str, api_key: str, tensor: list[list[list[float]]]
) -> TensorCheckResponse:
    # README excerpt begin
    from trifocal_client import AuthenticatedClient
    from trifocal_client.api.trifocal import trifocal_check
    from trifocal_client.models import TensorCheckRequest, TensorCheckResponse

    client = AuthenticatedClient(base_url=base_url, token=api_key)
    answer = trifocal_check.sync(client=client, body=TensorCheckRequest(tensor=tensor))
    assert isinstance(answer, TensorCheckResponse), answer  # a Problem otherwise
    print(answer.is_trifocal, answer.distance, answer.nearest.tensor[0][0])
    # README excerpt end
    return answer


def main() -> None:
    cases: dict[str, Any] = json.loads(Path("cases.json").read_text())
    base_url, api_key = os.environ["TRIFOCAL_URL"], os.environ["TRIFOCAL_API_KEY"]
    client = AuthenticatedClient(base_url=base_url, token=api_key)
    out: dict[str, Any] = {}

    cameras = trifocal_from_cameras.sync(
        client=client, body=TrifocalFromCamerasRequest.from_dict(cases["from_cameras"]))
    assert isinstance(cameras, TensorFromCamerasResponse), cameras
    out["from_cameras"] = cameras.to_dict()

    out["check"] = check_tensor(base_url, api_key, cases["check"]["tensor"]).to_dict()

    lines = trifocal_transfer_lines.sync(
        client=client, body=LineTransferRequest.from_dict(cases["transfer_lines"]))
    assert isinstance(lines, LineTransferResponse), lines
    # lines_i is list[list[float] | None]: the undefined transfer is None, not [] or a float.
    assert any(item is None for item in lines.lines_i), lines.lines_i
    out["transfer_lines"] = lines.to_dict()

    invalid = trifocal_from_cameras.sync_detailed(
        client=client, body=TrifocalFromCamerasRequest.from_dict(cases["invalid_from_cameras"]))
    # The 422 comes back typed: the generated Problem model, not a dict or bytes.
    assert isinstance(invalid.parsed, Problem), invalid
    out["invalid_from_cameras"] = {"status": int(invalid.status_code),
                                   "problem": invalid.parsed.to_dict()}

    print(json.dumps(out))


if __name__ == "__main__":
    main()
