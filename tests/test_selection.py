"""Knee point, preference weights and index selection on hand-made fronts; parse errors."""

from __future__ import annotations

import numpy as np
import pytest

from missionplanner.errors import InputError
from missionplanner.selection import knee_point, normalise_front, parse_selection, select, weighted_choice

# four members, objectives (risk, radio, energy, noise); after min-max normalisation:
#   0: (0, 1, 1, 1)   1: (1, 0, 1, 0)   2: (.2, .2, .2, .3)   3: (1, 1, 0, 1)
FRONT = np.array([
    [10.0, 300.0, 5000.0, 9.0],
    [20.0, 100.0, 5000.0, 1.0],
    [12.0, 140.0, 4200.0, 3.4],
    [20.0, 300.0, 4000.0, 9.0],
])


def test_normalisation():
    N = normalise_front(FRONT)
    np.testing.assert_allclose(N[2], [0.2, 0.2, 0.2, 0.3])
    assert N.min() == 0 and N.max() == 1
    # a constant objective normalises to 0 instead of dividing by zero
    assert (normalise_front(np.array([[1.0, 5], [2, 5]]))[:, 1] == 0).all()


def test_knee_is_nearest_to_the_ideal_point():
    assert knee_point(FRONT) == 2
    assert select(FRONT, "knee") == 2


@pytest.mark.parametrize("rule, expected", [
    ("weights:risk=1", 0),
    ("weights:radio=1", 1),
    ("weights:energy=1", 3),
    ("weights:noise=1", 1),
    ("weights:risk=2,noise=1", 2),     # 0: 0*2 + 1 = 1; 1: 2 + 0 = 2; 2: .4 + .3 = .7; 3: 3
    ("weights:energy=5,radio=1", 3),   # 0: 6; 1: 5; 2: 1 + .2 = 1.2; 3: 0 + 1 = 1
])
def test_weights(rule, expected):
    assert select(FRONT, rule) == expected


def test_weighted_sum_by_hand():
    w = np.array([2.0, 0, 0, 1])
    sums = normalise_front(FRONT) @ w
    assert weighted_choice(FRONT, w) == int(np.argmin(sums))


def test_index_and_feasibility_pool():
    assert select(FRONT, "index:3") == 3
    with pytest.raises(InputError, match="out of range"):
        select(FRONT, "index:4")
    feasible = np.array([True, True, False, True])
    # the knee among feasible members only (normalised over them)
    assert select(FRONT, "knee", feasible=feasible) != 2


@pytest.mark.parametrize("text, match", [
    ("kneee", "unknown selection"),
    ("best:1", "unknown selection"),
    ("weights:", "at least one"),
    ("weights:safety=1", "unknown objective 'safety'"),
    ("weights:risk", "needs a weight"),
    ("weights:risk=abc", "not a number"),
    ("weights:risk=-1", "≥ 0"),
    ("weights:risk=0,noise=0", "all weights are zero"),
    ("index:x", "integer"),
    ("index:-1", "≥ 0"),
])
def test_parse_errors(text, match):
    with pytest.raises(InputError, match=match):
        parse_selection(text)


def test_parse_round_trip():
    assert str(parse_selection("weights:risk=2,noise=1")) == "weights:risk=2,noise=1"
    assert parse_selection(" knee ").kind == "knee"
    assert parse_selection("index:7").index == 7


def test_named_weights_for_the_log():
    from missionplanner.selection import parse_selection

    assert parse_selection("weights:risk=2,noise=1").named_weights == {
        "risk": 2.0, "radio": 0.0, "energy": 0.0, "noise": 1.0}
    assert parse_selection("knee").named_weights is None
