"""The geofence and rally points of a mission: an inclusion fence of the operating box, exclusion
boxes around the tallest buildings the path does not cross, rally points over start and goal."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from missionplanner.mission.files import fence_items, rally_items
from missionplanner.mission.items import MissionItem


def _exclusion_boxes(maps: Any, flown: NDArray[np.float64], count: int, margin: float,
                     spacing: float) -> list[tuple[float, float, float, float]]:
    """Footprint boxes (x0, y0, x1, y1, local m) of the ``count`` tallest buildings whose box, grown by
    ``margin``, the flown path never crosses (a fence excludes every altitude)."""
    if count <= 0:
        return []
    # imported here: scipy.ndimage costs ~0.5 s CPU to import, and only a mission with exclusion boxes
    # needs it (not reading or uploading missions: issue 16)
    from scipy import ndimage

    labels, n = ndimage.label(np.asarray(maps.buildings, dtype=bool))
    if n == 0:
        return []
    heights = ndimage.maximum(maps.height.data, labels, index=np.arange(1, n + 1))
    slices = ndimage.find_objects(labels)
    rx, ry = maps.height.spec.resolution[:2]
    lx, ly = maps.frame.size[:2]
    seg = [flown[k] + np.linspace(0, 1, max(int(np.linalg.norm(flown[k + 1] - flown[k]) / spacing), 1) + 1)[:, None]
           * (flown[k + 1] - flown[k]) for k in range(len(flown) - 1)]
    xy = np.concatenate(seg)[:, :2]
    boxes = []
    for k in np.argsort(-np.asarray(heights), kind="stable"):
        sx, sy = slices[k]
        box = (max(sx.start * rx - rx / 2 - margin, 0.0), max(sy.start * ry - ry / 2 - margin, 0.0),
               min((sx.stop - 1) * rx + rx / 2 + margin, lx), min((sy.stop - 1) * ry + ry / 2 + margin, ly))
        inside = ((xy[:, 0] >= box[0]) & (xy[:, 0] <= box[2]) & (xy[:, 1] >= box[1]) & (xy[:, 1] <= box[3]))
        if not inside.any():
            boxes.append(box)
        if len(boxes) == count:
            break
    return boxes


def _box_polygon(frame: Any, box: tuple[float, float, float, float]) -> list[tuple[float, float]]:
    """Corners of a local box as (lat, lon), clockwise seen from above (QGroundControl's winding)."""
    x0, y0, x1, y1 = box
    lat, lon, _ = frame.to_geodetic(np.array([x0, x0, x1, x1]), np.array([y0, y1, y1, y0]), 0.0)
    return [(float(a), float(b)) for a, b in zip(lat, lon, strict=True)]


def fence_and_rally(maps: Any, flown: NDArray[np.float64], *, lat: NDArray[np.float64], lon: NDArray[np.float64],
                    rel: NDArray[np.float64], count: int, margin: float, spacing: float
                    ) -> tuple[list[MissionItem], list[MissionItem]]:
    """The fence (the box, and exclusion boxes around the ``count`` tallest buildings the flown path
    keeps ``margin`` m clear of) and rally points over the take-off and landing tops.

    ``lat``, ``lon`` and ``rel`` (altitude above home) are the flown polyline's points; ``spacing`` is
    how densely the path is sampled against the exclusion boxes.

    Examples
    --------
    The diagonal over the maps of a two-building block (`missionplanner.samples.block_osm`) crosses one
    building's box: the fence is the box and one exclusion box, four vertices each:

    >>> import tempfile
    >>> import numpy as np
    >>> from missionplanner.samples import block_maps
    >>> tmp = tempfile.TemporaryDirectory()
    >>> maps = block_maps(tmp.name)
    >>> flown = np.array([[10.0, 10, 0], [10, 10, 60], [210, 210, 60], [210, 210, 0]])
    >>> lat, lon, _ = maps.frame.to_geodetic(flown[:, 0], flown[:, 1], flown[:, 2])
    >>> fence, rally = fence_and_rally(maps, flown, lat=lat, lon=lon, rel=flown[:, 2], count=2, margin=5.0,
    ...                                spacing=2.0)
    >>> [it.params[0] for it in fence], [round(it.alt) for it in rally]
    ([4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0], [60, 60])
    >>> tmp.cleanup()
    """
    frame = maps.frame
    boxes = [(0.0, 0.0, float(frame.size[0]), float(frame.size[1]))]
    exclusions = _exclusion_boxes(maps, flown, int(count), float(margin), spacing)
    fence = fence_items([(True, _box_polygon(frame, boxes[0]))] + [(False, _box_polygon(frame, b))
                                                                    for b in exclusions])
    rally = rally_items([(float(lat[1]), float(lon[1]), float(rel[1])),
                         (float(lat[-2]), float(lon[-2]), float(rel[-2]))])
    return fence, rally
