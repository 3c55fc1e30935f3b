"""The local frame: round trips, box sizes, trimming, bad boxes."""

from __future__ import annotations

import numpy as np
import pytest

from missionplanner.errors import InputError
from missionplanner.geo import LocalFrame

SF = dict(west=-122.4112, south=37.7832, east=-122.3891, north=37.8014)


def test_round_trip_below_a_millimetre_within_5_km():
    frame = LocalFrame.from_bbox(**SF, top=300.0)
    rng = np.random.default_rng(0)
    x = rng.uniform(-5000, 5000, 2000) + frame.size[0] / 2
    y = rng.uniform(-5000, 5000, 2000) + frame.size[1] / 2
    z = rng.uniform(0, 300, 2000)
    lat, lon, alt = frame.to_geodetic(x, y, z)
    x2, y2, z2 = frame.to_local(lat, lon, alt)
    assert np.max(np.hypot(x2 - x, y2 - y)) < 1e-3
    np.testing.assert_array_equal(z2, z)


def test_sw_corner_is_origin_and_size_matches_the_box():
    frame = LocalFrame.from_bbox(**SF)
    # the centre parallel and meridian of the box map onto the middle of the local box
    x, y, _ = frame.to_local(frame.lat0, frame.lon0)
    assert abs(x - frame.size[0] / 2) < 1e-6 and abs(y - frame.size[1] / 2) < 1e-6
    x_w, _, _ = frame.to_local(frame.lat0, SF["west"])
    assert abs(x_w) < 1e-6
    _, y_n, _ = frame.to_local(SF["north"], (SF["west"] + SF["east"]) / 2)
    # the box is centred on the mid latitude; the meridian arc's curvature leaves < 1 mm at the edge
    assert abs(y_n - frame.size[1]) < 1e-3
    # ≈ 1.95 km × 2.02 km, as PROVENANCE.md measures the SF extract
    assert 1900 < frame.size[0] < 2000 and 1980 < frame.size[1] < 2060
    assert frame.size[2] == 300.0


def test_trim_to_a_multiple_of_the_resolution():
    frame = LocalFrame.from_bbox(**SF, multiple_of=(4.0, 4.0))
    assert frame.size[0] % 4 == 0 and frame.size[1] % 4 == 0
    full = LocalFrame.from_bbox(**SF)
    assert full.size[0] - 4 < frame.size[0] <= full.size[0]


def test_vectorised_and_broadcast_altitude():
    frame = LocalFrame.from_bbox(**SF)
    lat, lon, alt = frame.to_geodetic(np.zeros((3, 4)), np.ones((3, 4)), 5.0)
    assert lat.shape == lon.shape == alt.shape == (3, 4)
    assert np.all(alt == 5.0)


def test_contains_and_dict_round_trip():
    frame = LocalFrame.from_bbox(**SF)
    assert frame.contains([0, frame.size[0], -1], [0, frame.size[1], 5]).tolist() == [True, True, False]
    again = LocalFrame.from_dict(frame.as_dict())
    assert again == frame
    np.testing.assert_allclose(again.to_local(37.79, -122.40), frame.to_local(37.79, -122.40))


@pytest.mark.parametrize("kw, match", [
    (dict(SF, west=-122.3), "W < E"),
    (dict(SF, south=37.9), "S < N"),
    (dict(SF, north=95.0), "outside"),
    (dict(SF, top=0.0), "positive"),
    (dict(SF, multiple_of=(0.0, 4.0)), "resolution"),
    (dict(SF, multiple_of=(5000.0, 4.0)), "smaller than one cell"),
])
def test_bad_boxes_say_what_is_wrong(kw, match):
    # the project's InputError (exit 2 in the CLIs), still a ValueError for library callers
    with pytest.raises(InputError, match=match):
        LocalFrame.from_bbox(**kw)


def test_the_same_numbers_to_the_bit_as_transformers_from_epsg_4326():
    # the frame's transformers skip proj.db's lookups (geo._transformers): the reference is the
    # pipeline pyproj builds from EPSG:4326, as the frame did before, on many centres and points,
    # including far, non-finite and out-of-domain ones
    from pyproj import Transformer

    rng = np.random.default_rng(7)
    centres = [(float(a), float(b)) for a, b in zip(rng.uniform(-89, 89, 40), rng.uniform(-180, 180, 40), strict=True)]
    centres += [((37.7825 + 37.8005) / 2, (-122.4105 - 122.3895) / 2), (0.3, 1 / 3), (1e-20, 179.99999999999997),
                (0.0, -0.0), (37.80000000001, -122.39999999999), (60.1715, 24.944)]
    for lat0, lon0 in centres:
        frame = LocalFrame(lat0=lat0, lon0=lon0, x_offset=-1000.0, y_offset=-900.0, size=(2000.0, 1800.0, 300.0))
        crs = f"+proj=tmerc +lat_0={lat0!r} +lon_0={lon0!r} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        fwd = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
        inv = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
        assert frame._fwd.definition == fwd.definition and frame._inv.definition == inv.definition
        near, far = rng.uniform(-0.05, 0.05, (2, 2000)), rng.uniform(-100, 100, (2, 200))
        lat = lat0 + np.concatenate([near[0], far[0], [np.nan, 0.0, np.inf]])
        lon = lon0 + np.concatenate([near[1], 2 * far[1], [0.0, np.nan, 0.0]])
        e, n = fwd.transform(lon, lat)
        x, y, _ = frame.to_local(lat, lon)
        np.testing.assert_array_equal(x, np.asarray(e) + 1000.0)
        np.testing.assert_array_equal(y, np.asarray(n) + 900.0)
        xs = np.concatenate([rng.uniform(-3000, 3000, 2000), rng.uniform(-3e7, 3e7, 200), [np.nan, 0.0, -np.inf]])
        ys = np.concatenate([rng.uniform(-3000, 3000, 2000), rng.uniform(-3e7, 3e7, 200), [0.0, np.nan, 0.0]])
        lo, la = inv.transform(xs - 1000.0, ys - 900.0)
        got_lat, got_lon, _ = frame.to_geodetic(xs, ys)
        np.testing.assert_array_equal(got_lat, la)
        np.testing.assert_array_equal(got_lon, lo)


def test_frames_of_one_box_share_their_transformers_and_pickle():
    import pickle

    a, b = LocalFrame.from_bbox(**SF), LocalFrame.from_dict(LocalFrame.from_bbox(**SF).as_dict())
    assert a._fwd is b._fwd and a._inv is b._inv
    again = pickle.loads(pickle.dumps(a))
    assert again == a
    np.testing.assert_array_equal(again.to_local(37.79, -122.40), a.to_local(37.79, -122.40))
