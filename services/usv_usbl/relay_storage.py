"""The relay's stored upload on disk, taken up by a restarted usv_usbl process (coopnav.runstate).

The relay answered the ground station's upload with MISSION_ACK ACCEPTED ("stored for the UUV"): a restarted
process that forgot it would break that word, and the ground station would never learn. So the upload on its
way to the UUV is kept in `<run dir>/state/usv_usbl.json` from when it is stored until its delivery ends
(delivered, refused or failed: then the file holds none); a restarted relay hands it on again from the start
(MISSION_COUNT), at its first clock tick. If the UUV had taken it already (its ACK lost with the process), it
takes the same mission again without a change (services/uuv_autopilot/mission_server.py).
"""

from __future__ import annotations

import dataclasses
import json

from coopnav import mission as M
from services.usv_usbl.upload_store import StoredUpload


def encode(upload: StoredUpload | None, run_key: str) -> bytes:
    if upload is None:
        return json.dumps({"run_key": run_key, "upload": None}).encode()
    stored = {"items": [dataclasses.asdict(it) for it in upload.items], "mission_type": upload.mission_type,
              "source": list(upload.source), "stored_ns": upload.stored_ns}  # fmt: skip
    return json.dumps({"run_key": run_key, "upload": stored}).encode()


def decode(data: bytes) -> dict:
    """{"upload": StoredUpload or None} (ValueError or KeyError on a malformed file)."""
    state = json.loads(data)
    u = state["upload"]
    if u is not None:
        items = [M.MissionItem(**it) for it in u["items"]]
        state["upload"] = StoredUpload(items, int(u["mission_type"]), tuple(u["source"]), int(u["stored_ns"]))
    return state
