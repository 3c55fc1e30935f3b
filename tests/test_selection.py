"""Knee point, preference weights and index selection on hand-made fronts; parse errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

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
    # the knee among feasible members only, normalised over them: 0 → (0, 1, 1, 1), 1 → (1, 0, 1, 0),
    # 3 → (1, 1, 0, 1), so member 1 is nearest to the ideal point (√2 against √3)
    assert select(FRONT, "knee", feasible=feasible) == 1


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


# --- found by mutation testing (benchmarks/mutation.py) ---------------------------------------------

def test_knee_is_euclidean_not_l1_or_chebyshev():
    # two extremes span [0, 1]²; the two candidates in the middle are ranked differently by the norms
    l2_vs_linf = np.array([[0.0, 1.0], [1.0, 0.0], [0.05, 0.6], [0.45, 0.45]])
    # member 2: L2 0.602, L∞ 0.60; member 3: L2 0.636, L∞ 0.45
    assert knee_point(l2_vs_linf) == 2
    l2_vs_l1 = np.array([[0.0, 1.0], [1.0, 0.0], [0.3, 0.3], [0.0, 0.5]])
    # member 2: L2 0.424, L1 0.6; member 3: L2 0.5, L1 0.5
    assert knee_point(l2_vs_l1) == 2


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(2, 6), st.just(3)),
              elements=st.integers(0, 20).map(float), unique=True),
       st.lists(st.floats(0.5, 4.0), min_size=3, max_size=3), st.lists(st.floats(-50, 50), min_size=3, max_size=3),
       st.randoms(use_true_random=False))
def test_selection_ignores_units_and_member_order(F, scale, shift, rnd):
    # min–max normalisation: rescaling or shifting an objective changes nothing, and reordering
    # the members reorders the answer with them (ties between members are broken by order, so
    # they are compared by value)
    N = normalise_front(F)
    knee = knee_point(F)
    scaled = knee_point(F * np.array(scale) + np.array(shift))
    assert np.linalg.norm(N[scaled]) == pytest.approx(np.linalg.norm(N[knee]))
    order = list(range(len(F)))
    rnd.shuffle(order)
    picked = knee_point(F[order])
    assert np.linalg.norm(N[order][picked]) == pytest.approx(np.linalg.norm(N[knee]))
    w = [1.0, 0.0, 2.0]
    wpick = weighted_choice(F[order], w)
    assert (N[order][wpick] @ w) == pytest.approx(N[weighted_choice(F, w)] @ w)


@pytest.mark.parametrize("rule", ["knee", "index:0", "index:3", "weights:risk=2,noise=1", "weights:energy=0.5"])
def test_text_form_parses_back_to_the_same_rule(rule):
    sel = parse_selection(rule)
    assert parse_selection(str(sel)) == sel


def test_index_zero_is_the_first_member():
    assert parse_selection("index:0").index == 0
    assert select(FRONT, "index:0") == 0


def test_a_weight_named_twice_is_an_error():
    with pytest.raises(InputError):
        parse_selection("weights:risk=1,risk=2")


@pytest.mark.parametrize("F", [np.empty((0, 4)), np.array([1.0, 2.0, 3.0])])
def test_select_rejects_an_empty_or_flat_set(F):
    for rule in ("knee", "weights:risk=1", "index:0"):
        with pytest.raises(InputError):
            select(F, rule)


def test_one_member_and_no_feasible_member():
    one = FRONT[:1]
    assert select(one, "knee") == 0 and select(one, "weights:noise=1") == 0
    # no member feasible: the whole set is the pool, as if feasibility were not given
    none = np.zeros(len(FRONT), dtype=bool)
    assert select(FRONT, "knee", feasible=none) == select(FRONT, "knee") == 2
    assert select(FRONT, "weights:energy=1", feasible=none) == 3
