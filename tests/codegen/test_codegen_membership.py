"""Membership functions: MATLAB's definitions, spot values computed by hand, skfuzzy as oracle."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import skfuzzy
from hypothesis import given, settings
from hypothesis import strategies as st
from mamr_codegen import membership

# (kind, params, x, expected) -- each expected value worked out by hand from MATLAB's formula.
SPOT_VALUES = [
    ("trimf", (3, 6, 8), 5.0, 2 / 3),  # (5-3)/(6-3)
    ("trimf", (3, 6, 8), 7.0, 0.5),  # (8-7)/(8-6)
    ("trimf", (3, 6, 8), 6.0, 1.0),
    ("trimf", (3, 6, 8), 2.0, 0.0),
    ("trimf", (3, 3, 8), 3.0, 1.0),  # vertical left edge: peak included
    ("trimf", (3, 3, 8), 2.9, 0.0),
    ("trapmf", (1, 5, 7, 8), 3.0, 0.5),  # (3-1)/(5-1)
    ("trapmf", (1, 5, 7, 8), 6.0, 1.0),
    ("trapmf", (1, 5, 7, 8), 7.5, 0.5),  # (8-7.5)/(8-7)
    ("trapmf", (1, 5, 7, 8), 9.0, 0.0),
    ("gaussmf", (2, 5), 5.0, 1.0),
    ("gaussmf", (2, 5), 7.0, math.exp(-0.5)),  # one sigma away
    ("gaussmf", (2, 5), 1.0, math.exp(-2.0)),  # two sigmas
    ("sigmf", (2, 4), 4.0, 0.5),
    ("sigmf", (2, 4), 5.0, 1 / (1 + math.exp(-2))),
    ("sigmf", (-2, 4), 5.0, 1 / (1 + math.exp(2))),  # negative slope falls
    ("sigmf", (0.5, 0), -2000.0, 0.0),  # no overflow far out
    ("smf", (1, 8), 3.0, 2 * (2 / 7) ** 2),  # 0.163265...
    ("smf", (1, 8), 6.0, 1 - 2 * (2 / 7) ** 2),
    ("smf", (1, 8), 4.5, 0.5),
    ("smf", (1, 8), 0.0, 0.0),
    ("smf", (1, 8), 9.0, 1.0),
    ("smf", (5, 5), 5.0, 1.0),  # a >= b: MATLAB's step at (a + b) / 2
    ("smf", (5, 5), 4.9, 0.0),
    ("zmf", (3, 7), 4.0, 1 - 2 * (1 / 4) ** 2),  # 0.875
    ("zmf", (3, 7), 6.0, 2 * (1 / 4) ** 2),  # 0.125
    ("zmf", (3, 7), 5.0, 0.5),
    ("zmf", (3, 7), 2.0, 1.0),
    ("zmf", (3, 7), 8.0, 0.0),
    ("gbellmf", (2, 3, 1), 3.0, 0.5),  # |(3-1)/2| = 1
    ("gbellmf", (2, 3, 1), 5.0, 1 / (1 + 2**6)),
    ("gbellmf", (2, 0, 1), 1.0, 0.5),  # b = 0 at the centre: MATLAB's 0.5
    ("gbellmf", (2, -1, 1), 1.0, 0.0),  # b < 0 at the centre: MATLAB's 0
    ("pimf", (1, 4, 6, 9), 5.0, 1.0),
    ("pimf", (1, 4, 6, 9), 2.0, 2 * (1 / 3) ** 2),  # smf rising half
    ("pimf", (1, 4, 6, 9), 8.0, 2 * (1 / 3) ** 2),  # zmf falling half
    ("pimf", (1, 6, 4, 9), 5.0, (1 - 2 * (1 / 5) ** 2) * (1 - 2 * (1 / 5) ** 2)),  # b > c: the product
    ("dsigmf", (2, 1, 2, 5), 3.0, 1 / (1 + math.exp(-4)) - 1 / (1 + math.exp(4))),
    ("dsigmf", (2, 5, 2, 1), 3.0, 1 / (1 + math.exp(-4)) - 1 / (1 + math.exp(4))),  # |.|, not < 0
    ("psigmf", (2, 1, -2, 5), 3.0, 1 / (1 + math.exp(-4)) ** 2),
    ("gauss2mf", (1, 2, 3, 6), 4.0, 1.0),  # flat between the centres
    ("gauss2mf", (1, 2, 3, 6), 1.0, math.exp(-0.5)),
    ("gauss2mf", (1, 2, 3, 6), 9.0, math.exp(-0.5)),
    ("gauss2mf", (1, 2, 3, -2), 0.0, math.exp(-2.0) * math.exp(-4 / 18)),  # c1 > c2: both sides act
]


@pytest.mark.parametrize("kind, params, x, expected", SPOT_VALUES)
def test_matlab_spot_values(kind, params, x, expected):
    assert membership.evaluate(kind, params, np.array([x]))[0] == pytest.approx(expected, abs=1e-15)


def _skfuzzy(kind, p, x):
    """The same function from scikit-fuzzy (independent code; its own parameter order)."""
    if kind == "trimf":
        return skfuzzy.trimf(x, list(p))
    if kind == "trapmf":
        return skfuzzy.trapmf(x, list(p))
    if kind == "gaussmf":
        return skfuzzy.gaussmf(x, p[1], p[0])
    if kind == "sigmf":
        return skfuzzy.sigmf(x, p[1], p[0])
    if kind == "smf":
        return skfuzzy.smf(x, p[0], p[1])
    if kind == "gbellmf":
        return skfuzzy.gbellmf(x, *p)
    if kind == "pimf":
        return skfuzzy.pimf(x, *p)
    if kind == "dsigmf":  # scikit-fuzzy's is signed; MATLAB's and fuzzylite's take |.|
        return np.abs(skfuzzy.dsigmf(x, p[1], p[0], p[3], p[2]))
    if kind == "psigmf":
        return skfuzzy.psigmf(x, p[1], p[0], p[3], p[2])
    if kind == "gauss2mf":
        return skfuzzy.gauss2mf(x, p[1], p[0], p[3], p[2])
    assert kind == "zmf"
    return skfuzzy.zmf(x, p[0], p[1])


def _params(kind):
    """Hypothesis strategy for valid, non-degenerate parameter vectors of ``kind``."""
    v = st.floats(-50, 50, allow_nan=False)
    if kind in ("trimf", "trapmf"):
        n = 3 if kind == "trimf" else 4
        return st.lists(v, min_size=n, max_size=n, unique=True).map(sorted).map(tuple)
    if kind == "pimf":  # scikit-fuzzy's wants a <= b <= c <= d; spline halves not degenerate
        ordered = st.lists(v, min_size=4, max_size=4).map(sorted).map(tuple)
        return ordered.filter(lambda t: t[1] - t[0] > 1e-3 and t[3] - t[2] > 1e-3)
    if kind in ("smf", "zmf"):
        return st.tuples(v, v).filter(lambda t: t[1] - t[0] > 1e-3)
    nonzero = st.floats(0.05, 10).flatmap(lambda m: st.sampled_from([m, -m]))
    if kind == "gaussmf":
        return st.tuples(st.floats(0.05, 20), v)
    if kind == "gbellmf":
        return st.tuples(nonzero, st.floats(0.2, 5), v)
    if kind in ("dsigmf", "psigmf"):
        return st.tuples(nonzero, v, nonzero, v)
    if kind == "gauss2mf":  # scikit-fuzzy's wants c1 <= c2 (the ordered case is checked by hand)
        return st.tuples(st.floats(0.05, 20), v, st.floats(0.05, 20), v).filter(lambda t: t[1] <= t[3])
    return st.tuples(nonzero, v)


@pytest.mark.filterwarnings("ignore:overflow encountered in exp:RuntimeWarning")  # inside skfuzzy
@pytest.mark.parametrize("kind", sorted(membership.FUNCTIONS))
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_agrees_with_scikit_fuzzy_and_stays_in_unit_interval(kind, data):
    params = data.draw(_params(kind))
    x = np.linspace(-80, 80, 1601)
    ours = membership.evaluate(kind, params, x)
    assert np.all((ours >= 0) & (ours <= 1))
    np.testing.assert_allclose(ours, _skfuzzy(kind, params, x), atol=1e-12)


@pytest.mark.parametrize(
    "kind, params, reason",
    [
        ("trimf", (3, 2, 8), "a <= b <= c"),
        ("trapmf", (1, 2), "4 numbers"),
        ("gaussmf", (0, 1), "sigma != 0"),
        ("sigmf", (0, 1), "a != 0"),
        ("gbellmf", (0, 2, 1), "a != 0"),
        ("dsigmf", (1, 0, 0, 1), "a2 != 0"),
        ("psigmf", (1, 0, 2), "4 numbers [a1 c1 a2 c2]"),
        ("gauss2mf", (1, 0, 0, 1), "sigma2 != 0"),
    ],
)
def test_bad_parameters_are_explained(kind, params, reason):
    assert reason in membership.check_params(kind, params)


@pytest.mark.parametrize("kind", sorted(membership.FUNCTIONS))
@settings(max_examples=20, deadline=None)
@given(data=st.data(), d=st.floats(-30, 30))
def test_shifted_parameters_move_the_function(kind, data, d):
    # What re-centres a .fis output range: mu'(x + d) = mu(x) for the moved parameters.
    # Float rounding of x + d against c + d must not decide the result: no corners that a shift
    # merges, and no bell with b < 0.5 (an infinitely steep cusp at its centre).
    ordered = kind in ("trimf", "trapmf", "pimf")
    params = data.draw(_params(kind).filter(
        lambda p: (not ordered or min(np.diff(p)) > 1e-3) and (kind != "gbellmf" or p[1] >= 0.5)))
    x = np.linspace(-60, 60, 241)
    moved = membership.evaluate(kind, membership.shifted(kind, params, d), x + d)
    np.testing.assert_allclose(moved, membership.evaluate(kind, params, x), atol=1e-9)


@pytest.mark.parametrize("kind", ["trimf", "trapmf"])
def test_points_far_outside_a_narrow_edge_raise_no_warning(kind):
    # A rising edge 1e-300 wide: dividing at 1e308 overflows. Only the points on the edge are
    # divided (hypothesis once found np.where's discarded overflow as a RuntimeWarning).
    params = (0.0, 1e-300, 1.0) if kind == "trimf" else (0.0, 1e-300, 1.0, 2.0)
    x = np.array([-1e308, 5e-301, 0.5, 1e308])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        y = membership.evaluate(kind, params, x)
    assert y[0] == 0.0 and y[1] == pytest.approx(0.5) and y[3] == 0.0
    assert y[2] == pytest.approx(0.5 if kind == "trimf" else 1.0, rel=1e-12)
