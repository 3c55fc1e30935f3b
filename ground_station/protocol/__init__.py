"""The MAVLink mission protocol, ground-station side, in three modules:

* `ground_station.protocol.errors`: what can go wrong, each with its own exit code;
* `ground_station.protocol.codec`: `MissionItem` ↔ MISSION_ITEM_INT, what each firmware keeps of an
  item, and the checks every item passes before anything is sent (`item_problem`);
* `ground_station.protocol.client`: `MissionClient`, which uploads, downloads, verifies and clears
  missions, fences and rally points (its module docstring lists the rules it follows).

Everything is importable from here.
"""

from ground_station.protocol.client import (
    ITEM_TYPES,
    REQUEST_TYPES,
    MissionClient,
    Progress,
    TransferReport,
    VehicleInfo,
    explain_signing,
    firmware_of,
)
from ground_station.protocol.codec import (
    FRAME_CLASS,
    GLOBAL_FRAMES,
    LOCAL_FRAMES,
    MISSION_TYPE_NAMES,
    OPTIONAL_POSITION_COMMANDS,
    PLANE_TYPES,
    POSITION_COMMANDS,
    check_items,
    compare_items,
    decode_item,
    encode_item,
    item_problem,
    plan_from_wire,
)
from ground_station.protocol.errors import (
    CommandRejected,
    HeartbeatTimeout,
    MissionRejected,
    ProtocolError,
    TransferTimeout,
    VerifyError,
    result_name,
)

__all__ = [
    "FRAME_CLASS",
    "GLOBAL_FRAMES",
    "ITEM_TYPES",
    "LOCAL_FRAMES",
    "MISSION_TYPE_NAMES",
    "OPTIONAL_POSITION_COMMANDS",
    "PLANE_TYPES",
    "POSITION_COMMANDS",
    "REQUEST_TYPES",
    "CommandRejected",
    "HeartbeatTimeout",
    "MissionClient",
    "MissionRejected",
    "Progress",
    "ProtocolError",
    "TransferReport",
    "TransferTimeout",
    "VehicleInfo",
    "VerifyError",
    "check_items",
    "compare_items",
    "decode_item",
    "encode_item",
    "explain_signing",
    "firmware_of",
    "item_problem",
    "plan_from_wire",
    "result_name",
]
