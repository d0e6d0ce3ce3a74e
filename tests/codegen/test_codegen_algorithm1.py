"""Algorithm 1: crisp F -> brake states, with and without hysteresis."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from mamr_codegen import algorithm1
from mamr_codegen.model import Brake

BRAKE = Brake(threshold=0.2, hysteresis=0.05)


def test_band_and_signs():
    f = np.array([-1.0, -0.2, -0.19, 0.0, 0.19, 0.2, 1.0])
    assert list(algorithm1.decide(BRAKE, f)) == [-1, -1, 0, 0, 0, 1, 1]
    b1, b2 = algorithm1.brake_bits(algorithm1.decide(BRAKE, f))
    assert list(b1) == [0, 0, 0, 0, 0, 1, 1] and list(b2) == [1, 1, 0, 0, 0, 0, 0]


def test_hysteresis_holds_until_release():
    f = [0.25, 0.16, 0.151, 0.149, -0.16, -0.25, -0.16, -0.1]
    assert list(algorithm1.decide_sequence(BRAKE, f)) == [1, 1, 1, 0, 0, -1, -1, 0]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=1, max_size=50))
def test_never_both_brakes_and_no_hysteresis_means_stateless(values):
    seq = algorithm1.decide_sequence(BRAKE, values)
    b1, b2 = algorithm1.brake_bits(seq)
    assert not np.any(b1 & b2)
    plain = Brake(threshold=0.2)
    assert list(algorithm1.decide_sequence(plain, values)) == list(algorithm1.decide(plain, values))
