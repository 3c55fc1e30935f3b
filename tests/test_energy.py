"""Energy model (eq. 5) and flight time: properties that hold for any path, and the role of each factor.

Settings with distinct, non-default factors and speeds are used wherever a swap of two of them
(climb for descent, cruise for climb speed) would otherwise give the same number.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from missionplanner.objectives.energy import (
    JOULES_PER_WH,
    energy,
    energy_from_components,
    flight_time,
    joules_to_wh,
    path_components,
    path_energy,
)
from missionplanner.settings import DEFAULT

# every factor distinct, none equal to 1 or to another's default, so swapping any two shows
ODD = DEFAULT.replace(mass=2.0, cruise_speed=3.0, energy_per_metre=5.0, climb_factor=7.0, descent_factor=11.0,
                      climb_speed=1.5, descent_speed=0.5)
ODD_KINETIC = 0.5 * 2.0 * 3.0 ** 2

coords = st.floats(min_value=-500.0, max_value=500.0, allow_nan=False, allow_infinity=False)
paths = st.tuples(st.integers(1, 3), st.integers(2, 6)).flatmap(
    lambda shape: arrays(np.float64, shape + (3,), elements=coords))
few = settings(max_examples=40, deadline=None)


@few
@given(paths)
def test_components_bound_each_other(p: np.ndarray) -> None:
    c = path_components(p)
    tol = 1e-9 * (1 + np.abs(p).max())
    # the 3-D length lies between its horizontal projection and the sum of all three projections
    assert np.all(c["horizontal"] <= c["length"] + tol)
    assert np.all(c["length"] <= c["horizontal"] + c["climb"] + c["descent"] + tol)
    # ... and is at least the straight distance from start to end
    assert np.all(np.linalg.norm(p[:, -1] - p[:, 0], axis=1) <= c["length"] + tol)
    # climb and descent are non-negative and net out to the height gained
    assert np.all(c["climb"] >= 0) and np.all(c["descent"] >= 0)
    np.testing.assert_allclose(c["climb"] - c["descent"], p[:, -1, 2] - p[:, 0, 2], atol=tol)
    np.testing.assert_allclose(c["climb"] + c["descent"], np.abs(np.diff(p[..., 2], axis=1)).sum(axis=1),
                               atol=tol)


@few
@given(paths)
def test_reversing_a_path_swaps_climb_and_descent(p: np.ndarray) -> None:
    c, r = path_components(p), path_components(p[:, ::-1])
    np.testing.assert_allclose(r["climb"], c["descent"], atol=1e-9)
    np.testing.assert_allclose(r["descent"], c["climb"], atol=1e-9)
    np.testing.assert_allclose(r["horizontal"], c["horizontal"], atol=1e-9)
    np.testing.assert_allclose(r["length"], c["length"], atol=1e-9)
    # so flying it backwards changes the energy by c_E (factor_up − factor_down) per metre of net climb
    gain = p[:, -1, 2] - p[:, 0, 2]
    np.testing.assert_allclose(path_energy(p, settings=ODD) - path_energy(p[:, ::-1], settings=ODD),
                               5.0 * (7.0 - 11.0) * gain, atol=1e-6 * (1 + np.abs(p).max()))


@few
@given(paths, st.floats(-100, 100), st.floats(-100, 100), st.floats(-100, 100))
def test_horizontal_and_vertical_parts_are_independent(p: np.ndarray, dx: float, dy: float, dz: float) -> None:
    c = path_components(p)
    lifted = p.copy()
    lifted[:, 1:, 2] += dz                       # every point but the first moved up: one step more or less
    moved = p + np.array([dx, dy, 0.0])          # shifted sideways: nothing changes
    cl, cm = path_components(lifted), path_components(moved)
    np.testing.assert_allclose(cl["horizontal"], c["horizontal"], atol=1e-9)
    for key in ("horizontal", "climb", "descent", "length"):
        np.testing.assert_allclose(cm[key], c[key], atol=1e-6)


def test_each_projection_has_its_own_factor() -> None:
    unit = np.eye(3)
    e = energy_from_components(unit[0], unit[1], unit[2], settings=ODD) - ODD_KINETIC
    # (1 m level, 0, 0), (0, 1 m up, 0), (0, 0, 1 m down)
    np.testing.assert_allclose(e, [5.0, 5.0 * 7.0, 5.0 * 11.0])
    # linear: the energy of a sum of projections is the sum of their energies above the kinetic term
    h, c, d = np.array([3.0]), np.array([2.0]), np.array([4.0])
    np.testing.assert_allclose(energy_from_components(h, c, d, settings=ODD) - ODD_KINETIC,
                               5.0 * (3.0 + 7.0 * 2.0 + 11.0 * 4.0))
    assert energy_from_components(0.0, 0.0, 0.0, settings=ODD) == pytest.approx(ODD_KINETIC)


def test_vertical_legs_with_the_default_factors() -> None:
    h = 40.0
    up = np.array([[[0.0, 0, 0], [0, 0, h]]])
    kinetic = path_energy(np.zeros((1, 2, 3)))[0]
    assert kinetic == pytest.approx(0.5 * DEFAULT.mass * DEFAULT.cruise_speed ** 2)
    climb = path_energy(up)[0] - kinetic
    descent = path_energy(up[:, ::-1])[0] - kinetic
    assert climb == pytest.approx(DEFAULT.energy_per_metre * DEFAULT.climb_factor * h)
    assert descent == pytest.approx(DEFAULT.energy_per_metre * DEFAULT.descent_factor * h)
    assert descent > climb          # the paper weighs descent 15, climb 10


def test_joules_to_watt_hours() -> None:
    assert JOULES_PER_WH == 3600.0
    np.testing.assert_allclose(joules_to_wh(np.array([0.0, 3600.0, 7200.0])), [0.0, 1.0, 2.0])
    assert float(joules_to_wh(1800.0)) == pytest.approx(0.5)


def test_flight_time_of_single_legs() -> None:
    legs = np.array([
        [[0.0, 0, 0], [30, 40, 0]],        # 50 m level at 3 m/s
        [[0.0, 0, 0], [0, 0, 6]],          # 6 m up at 1.5 m/s
        [[0.0, 0, 6], [0, 0, 0]],          # 6 m down at 0.5 m/s
        [[0.0, 0, 0], [3, 0, 6]],          # diagonal: the climb (4 s) is slower than the 3 m (1 s)
        [[0.0, 0, 0], [30, 0, 1.5]],       # diagonal: the 30 m (10 s) is slower than the climb (1 s)
        [[0.0, 0, 0], [0, 0, 0.6]],        # a climb shorter than a metre is still a climb
        [[0.0, 0, 0.6], [0, 0, 0]],
    ])
    np.testing.assert_allclose(flight_time(legs, settings=ODD), [50 / 3, 4.0, 12.0, 4.0, 10.0, 0.4, 1.2])


@few
@given(paths)
def test_flight_time_is_bounded_by_its_axes(p: np.ndarray) -> None:
    t = flight_time(p, settings=ODD)
    c = path_components(p)
    t_xy = c["horizontal"] / 3.0
    t_z = c["climb"] / 1.5 + c["descent"] / 0.5
    tol = 1e-9 * (1 + np.abs(p).max())
    # each segment takes as long as its slower axis: at least either axis, at most both in turn
    assert np.all(t >= t_xy - tol) and np.all(t >= t_z - tol)
    assert np.all(t <= t_xy + t_z + tol)


def test_the_objective_reads_the_batch_settings() -> None:
    p = np.array([[[0.0, 0, 0], [0, 0, 10], [20, 0, 10], [20, 0, 4]]])
    batch = SimpleNamespace(components=path_components(p), settings=ODD)
    np.testing.assert_allclose(energy(batch), path_energy(p, settings=ODD))    # type: ignore[arg-type]
    np.testing.assert_allclose(energy(batch), ODD_KINETIC + 5.0 * (20 + 7.0 * 10 + 11.0 * 6))
