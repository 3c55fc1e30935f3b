"""MAVLink frames of a raw buffer, for the ``/mavlink`` topic of the logs."""

from __future__ import annotations


def _split_frames(raw: bytes) -> list[bytes]:
    """MAVLink 1/2 frames of a buffer, by their length bytes; bytes that do not start a frame stay
    together as one (logged as they came, never dropped).

    Not pymavlink's parser, on purpose: it drops what is not a good frame (line noise, a frame with a bad
    CRC or one it cannot unsign, a frame cut by a short read) and only hands back the messages it decoded.
    This log is the raw traffic, kept to find out afterwards what went wrong on a link, so every byte
    goes in as it came; the replay and the reader decode the frames with pymavlink.

    Examples
    --------
    Two MAVLink 1 frames with empty payloads (start byte, length, seq, sysid, compid, msgid, CRC) and
    three bytes of line noise after them:

    >>> frame = bytes([0xFE, 0, 0, 1, 1, 0, 0x12, 0x34])
    >>> [len(f) for f in _split_frames(frame + frame + b"xyz")]
    [8, 8, 3]
    >>> _mavlink_header(frame)
    (0, 1, 1)
    """
    frames: list[bytes] = []
    pos = 0
    while pos < len(raw):
        if raw[pos] == 0xFD and pos + 3 <= len(raw):
            n = 12 + raw[pos + 1] + (13 if raw[pos + 2] & 0x01 else 0)  # header 10, CRC 2, signature 13
        elif raw[pos] == 0xFE and pos + 2 <= len(raw):
            n = 8 + raw[pos + 1]
        else:
            n = len(raw) - pos
        frames.append(raw[pos:pos + n])
        pos += n
    return frames


def _mavlink_header(raw: bytes) -> tuple[int, int, int]:
    """(msgid, sysid, compid) from a MAVLink 1 or 2 frame header; -1 where the frame is too short."""
    if len(raw) >= 10 and raw[0] == 0xFD:
        return raw[7] | (raw[8] << 8) | (raw[9] << 16), raw[5], raw[6]
    if len(raw) >= 6 and raw[0] == 0xFE:
        return raw[5], raw[3], raw[4]
    return -1, -1, -1


_MAV_NAMES: dict[int, str] | None = None


def _mavlink_name(msgid: int) -> str:
    global _MAV_NAMES
    if _MAV_NAMES is None:
        try:
            from pymavlink.dialects.v20 import ardupilotmega  # common's messages and ArduPilot's own

            _MAV_NAMES = {k: v.msgname for k, v in ardupilotmega.mavlink_map.items()}
        except Exception:  # pragma: no cover - pymavlink is a dependency; names are a convenience
            _MAV_NAMES = {}
    return _MAV_NAMES.get(msgid, f"MSG_{msgid}")
