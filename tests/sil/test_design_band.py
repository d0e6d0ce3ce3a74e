"""A property of the default design that a retune must keep (docs/robustness.md, "Weak corners"):
on the goal line and not turning, the brakes must engage before the heading error reaches ALIGN's
convergence gate (tol_theta).

Why: a robot whose rollers stop a coasting turn holds whatever heading the last brake pulse left
(paper.toml, A4). If F stays inside Algorithm 1's band up to an error beyond the gate, the robot
can drive along with its heading just outside the gate, no brake ever acting, and never leave
ALIGN. A retune of the de_theta terms (N/P centred at +-8 deg/s instead of 12) widened that band
to +-3.75 deg against the 3 deg gate; it parked more of the low-roller corner, and the float design
lost an envelope case that way (short 0.8 m, beta 135 deg, prototype: 7.6 m along the goal axis
at 3.5 deg, still in ALIGN at 80 s).
"""

from __future__ import annotations

import numpy as np

from mamr_codegen.inference import FloatInference
from mamr_codegen.spec import DEFAULT_SPEC, load_spec
from mamr_host.wire import BAM_PER_TURN, default_params


def _brake_onset_deg(spec) -> float:
    """Smallest |e_theta| (deg) at e_y = 0, de_theta = 0 where F reaches the brake threshold."""
    f = FloatInference(spec)
    grid = np.arange(0.0, 10.0, 0.01)
    on = [t for t in grid if f(t, 0.0, 0.0) >= spec.brake.threshold]
    assert on, "F never reaches the brake threshold within 10 deg"
    assert f(-on[0], 0.0, 0.0) <= -spec.brake.threshold + 1e-9  # the band is symmetric
    return float(on[0])


def test_brakes_engage_inside_the_align_gate_at_rest_on_the_line():
    spec = load_spec(DEFAULT_SPEC)
    gate_deg = default_params(DEFAULT_SPEC)["tol_theta_bam"] * 360.0 / BAM_PER_TURN
    onset = _brake_onset_deg(spec)
    assert onset <= 0.9 * gate_deg, (onset, gate_deg)


def test_the_property_catches_the_wide_band_retune(tmp_path):
    text = DEFAULT_SPEC.read_text(encoding="utf-8")
    for old in ('terms.N = { mf = "sigmf", params = [-0.25, -12.0] }',
                'terms.P = { mf = "sigmf", params = [0.25, 12.0] }'):
        assert old in text, "paper.toml's de_theta terms moved: update this test"
        text = text.replace(old, old.replace("12.0", "8.0"))
    f = tmp_path / "wide_band.toml"
    f.write_text(text, encoding="utf-8")
    gate_deg = default_params(DEFAULT_SPEC)["tol_theta_bam"] * 360.0 / BAM_PER_TURN
    assert _brake_onset_deg(load_spec(f)) > gate_deg
