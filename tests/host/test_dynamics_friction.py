"""The exact implicit Coulomb step against brute-force minimisation and closed-form cases."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mamr_host.dynamics import friction, implicit_coulomb_step, regularised_coulomb
from scipy.optimize import minimize


def objective(q, q_star, a, contacts):
    d = np.asarray(q) - np.asarray(q_star)
    return 0.5 * (a[0] * d[0] ** 2 + a[1] * d[1] ** 2) + sum(
        w * abs(j0 * q[0] + j1 * q[1]) for j0, j1, w in contacts)


def test_no_contact_leaves_velocity_unchanged():
    assert implicit_coulomb_step((0.3, -0.2), (6.8, 1.0), []) == (0.3, -0.2)
    assert implicit_coulomb_step((0.3, -0.2), (6.8, 1.0), [(1.0, -0.155, 0.0)]) == (0.3, -0.2)


def test_sliding_contact_removes_exactly_its_impulse():
    # A pure x_r contact (J = (1, 0)) with impulse w slows xdot_r by w/m and nothing else.
    u, r = implicit_coulomb_step((1.0, 0.5), (2.0, 1.0), [(1.0, 0.0, 0.5)])
    assert u == 1.0 - 0.5 / 2.0 and r == 0.5


def test_contact_within_capacity_sticks_exactly():
    u, r = implicit_coulomb_step((0.01, 0.0), (2.0, 1.0), [(1.0, 0.0, 0.5)])
    assert u == 0.0 and r == 0.0


def test_one_brake_sticks_and_pivots():
    # Slip u - y*r of the stuck contact must vanish while r keeps the momentum it can.
    y = 0.155
    u, r = implicit_coulomb_step((0.01, 0.0), (6.8, 1.06), [(1.0, -y, 1.0)])
    assert abs(u - y * r) < 1e-15 and r > 0.0


def test_two_brakes_hold_a_push_below_their_sum():
    contacts = [(1.0, -0.155, 0.010), (1.0, 0.155, 0.010)]
    assert implicit_coulomb_step((0.019 / 6.8, 0.0), (6.8, 1.0), contacts) == (0.0, 0.0)
    u, _ = implicit_coulomb_step((0.021 / 6.8, 0.0), (6.8, 1.0), contacts)
    assert u > 0.0


contact = st.tuples(st.just(1.0), st.floats(-0.5, 0.5).filter(lambda v: abs(v) > 0.01),
                    st.floats(0.0, 0.1))


@settings(max_examples=60, deadline=None)
@given(q_star=st.tuples(st.floats(-2, 2), st.floats(-4, 4)),
       a=st.tuples(st.floats(0.5, 20), st.floats(0.05, 10)),
       ys=st.lists(contact, min_size=1, max_size=2, unique_by=lambda c: round(c[1], 2)),
       with_drive=st.booleans(), w_drive=st.floats(0.0, 0.05))
def test_step_is_the_global_minimiser(q_star, a, ys, with_drive, w_drive):
    contacts = list(ys) + ([(1.0, 0.0, w_drive)] if with_drive else [])
    q = implicit_coulomb_step(q_star, a, contacts)
    ours = objective(q, q_star, a, contacts)
    # Brute force from several starts; the exact step can never be worse than any of them.
    for start in ([0.0, 0.0], list(q_star), [q_star[0] / 2, q_star[1] / 2]):
        res = minimize(objective, start, args=(q_star, a, contacts), method="Nelder-Mead",
                       options={"xatol": 1e-12, "fatol": 1e-15, "maxiter": 4000})
        assert ours <= res.fun + 1e-12


def test_regularised_coulomb_saturates_and_is_odd():
    assert regularised_coulomb(1.0, 10.0, 1e-4) == -10.0 * 1.0 / np.sqrt(1.0 + 1e-8)
    assert regularised_coulomb(0.0, 10.0, 1e-4) == 0.0
    assert regularised_coulomb(-0.3, 2.0, 1e-3) == -regularised_coulomb(0.3, 2.0, 1e-3)


velocity = st.floats(-2.0, 2.0, allow_nan=False)
impulse = st.floats(0.0, 0.05, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(u=velocity, r=velocity, wg=impulse, wr=impulse, lever=st.floats(-0.5, -0.05),
       m=st.floats(1.0, 10.0), ib=st.floats(0.1, 3.0))
def test_separable_shortcut_equals_the_enumeration(u, r, wg, wr, lever, m, ib):
    """Both brakes released: the gearbox acts on xdot_r, the rollers on thetadot, so the step
    splits into two soft thresholds; it must be the minimiser the general search finds."""
    contacts = [(1.0, 0.0, wg), (0.0, lever, wr)]
    live = [c for c in contacts if c[2] > 0.0]
    fast = implicit_coulomb_step((u, r), (m, ib), contacts)
    slow = friction._enumerate((u, r), (m, ib), live) if live else (u, r)
    # The objective compares candidates in floating point, so with a tiny impulse the search can
    # pick a neighbour 1e-10 away; the closed form is exact. It is never worse, and close.
    assert objective(fast, (u, r), (m, ib), contacts) <= \
        objective(slow, (u, r), (m, ib), contacts) + 1e-15
    assert fast == pytest.approx(slow, abs=1e-8)
    # and it is the soft threshold, stopping at exactly zero
    assert fast[0] == 0.0 or abs(fast[0]) == pytest.approx(abs(u) - wg / m)
    assert fast[1] == 0.0 or abs(fast[1]) == pytest.approx(abs(r) - wr * abs(lever) / ib)


def test_shortcut_is_not_taken_when_a_brake_couples_the_coordinates():
    contacts = [(1.0, -0.155, 0.01), (1.0, 0.0, 0.0015), (0.0, -0.28, 0.0004)]
    assert friction._separable_step((0.1, 0.2), (6.8, 1.06), contacts) is None
    assert implicit_coulomb_step((0.1, 0.2), (6.8, 1.06), contacts) == \
        friction._enumerate((0.1, 0.2), (6.8, 1.06), contacts)


def test_at_rest_with_nothing_pushing_stays_exactly_at_rest():
    contacts = [(1.0, -0.155, 0.01), (1.0, 0.155, 0.01), (1.0, 0.0, 0.0015), (0.0, -0.28, 0.0004)]
    assert implicit_coulomb_step((0.0, 0.0), (6.8, 1.06), contacts) == (0.0, 0.0)
    assert friction._enumerate((0.0, 0.0), (6.8, 1.06), contacts) == (0.0, 0.0)
