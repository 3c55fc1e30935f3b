"""Roof edges on SF: points 0.5 m inside each wall and 1 m / 3 m outside it (in the street, inside no
other building), read on the height map at the nearest node (the collision terms' default) and
bilinearly (``height_sampling="bilinear"``).

Run: ``python benchmarks/roof_edges.py`` (loads the SF city and its cached maps).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import shapely

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from missionplanner.city import load_city  # noqa: E402
from missionplanner.maps import load_or_build_maps, project  # noqa: E402


def main() -> int:
    import reproduce as rp

    _, source = rp.resolve_map("sf")
    maps = load_or_build_maps(source, cache_dir=REPO / "maps" / "cache")
    city = load_city(source)
    geoms = project(maps.frame, city.buildings.geometry.values)
    roofs = city.buildings.height.to_numpy(float)
    data = maps.height.data
    res = np.array(maps.height.spec.resolution[:2])
    ext = np.array(maps.spec.extent[:2])
    union = shapely.union_all(geoms)

    def nearest(p: np.ndarray) -> np.ndarray:
        i = np.clip(np.rint(p / res).astype(int), 0, np.array(data.shape) - 1)
        return data[i[:, 0], i[:, 1]]

    inside: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    street: dict[float, list[tuple[np.ndarray, np.ndarray]]] = {1.0: [], 3.0: []}
    for g, roof in zip(geoms, roofs, strict=True):
        for d in (-0.5, 1.0, 3.0):
            ring = g.buffer(d).boundary
            if ring.is_empty or ring.length < 1:
                continue
            pts = np.array([ring.interpolate(s).coords[0] for s in np.arange(0, ring.length, 2.0)])
            pts = pts[((pts >= 0) & (pts <= ext)).all(axis=1)]
            if d < 0:
                inside.append((nearest(pts), maps.height.sample(pts), np.full(len(pts), roof)))
            else:
                free = pts[~shapely.contains_xy(union, pts[:, 0], pts[:, 1])]
                street[d].append((nearest(free), maps.height.sample(free)))
    n, b, own = (np.concatenate(v) for v in zip(*inside, strict=True))
    print(f"0.5 m inside a wall ({len(n)} points): read below 0.9 x its roof: nearest {np.mean(n < 0.9 * own):.2%}, "
          f"bilinear {np.mean(b < 0.9 * own):.2%}")
    for d, parts in street.items():
        sn, sb = (np.concatenate(v) for v in zip(*parts, strict=True))
        print(f"{d:g} m outside a wall, in the street ({len(sn)} points): raised above 0: nearest {np.mean(sn > 0):.2%}, "
              f"bilinear {np.mean(sb > 0):.2%}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
