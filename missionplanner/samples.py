"""Tiny sample cities for examples and tests: real OSM XML, small enough to build maps in a second.

The embedded Helsinki extract (``--city helsinki``) is the real sample city, but loading it takes seconds,
too slow for the docstring examples the suite runs; `block_osm` writes a 400 m × 220 m block instead.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from missionplanner.grids import MapSet

__all__ = ["BLOCK_OSM", "block_osm", "block_maps"]

#: Two buildings (an apartment block 30 m high, a school of four levels), a residential street along the
#: south edge and a communication mast, in central Helsinki.
BLOCK_OSM = """<osm version="0.6">
<bounds minlat="60.1700" minlon="24.9400" maxlat="60.1720" maxlon="24.9440"/>
<node id="1" lat="60.1706" lon="24.9405"/><node id="2" lat="60.1706" lon="24.9415"/>
<node id="3" lat="60.1712" lon="24.9415"/><node id="4" lat="60.1712" lon="24.9405"/>
<node id="5" lat="60.1706" lon="24.9425"/><node id="6" lat="60.1706" lon="24.9435"/>
<node id="7" lat="60.1712" lon="24.9435"/><node id="8" lat="60.1712" lon="24.9425"/>
<node id="9" lat="60.1703" lon="24.9400"/><node id="10" lat="60.1703" lon="24.9440"/>
<node id="11" lat="60.1716" lon="24.9420"><tag k="man_made" v="mast"/>
  <tag k="tower:type" v="communication"/></node>
<way id="20"><nd ref="1"/><nd ref="2"/><nd ref="3"/><nd ref="4"/><nd ref="1"/>
  <tag k="building" v="apartments"/><tag k="height" v="30"/></way>
<way id="21"><nd ref="5"/><nd ref="6"/><nd ref="7"/><nd ref="8"/><nd ref="5"/>
  <tag k="building" v="school"/><tag k="building:levels" v="4"/></way>
<way id="22"><nd ref="9"/><nd ref="10"/><tag k="highway" v="residential"/></way>
</osm>"""


def block_osm(folder: str | Path) -> Path:
    """Write `BLOCK_OSM` as ``block.osm`` into ``folder`` and return its path.

    Examples
    --------
    >>> import tempfile
    >>> from missionplanner.city import load_city
    >>> tmp = tempfile.TemporaryDirectory()
    >>> city = load_city(block_osm(tmp.name), progress=False)
    >>> len(city.buildings), len(city.streets)
    (2, 1)
    >>> tmp.cleanup()
    """
    path = Path(folder) / "block.osm"
    path.write_text(BLOCK_OSM, encoding="utf-8")
    return path


def block_maps(folder: str | Path) -> MapSet:
    """The grid maps of `BLOCK_OSM` (default settings), built once and cached in ``folder``.

    Examples
    --------
    >>> import tempfile
    >>> tmp = tempfile.TemporaryDirectory()
    >>> maps = block_maps(tmp.name)
    >>> maps.spec.shape
    (56, 56, 31)
    >>> tmp.cleanup()
    """
    from missionplanner.maps import load_or_build_maps  # maps imports the whole pipeline: only when asked

    return load_or_build_maps(block_osm(folder), cache_dir=Path(folder), progress=False)
