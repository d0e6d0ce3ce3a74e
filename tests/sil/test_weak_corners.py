"""The controller's weak corners (docs/robustness.md, "Weak corners"), as regression tests on the
batch engine: samples of the shipped corner sets that the design before the de_theta retune
failed, run with the committed table and with that old design.

The low-lateral-resistance corner: with omni rollers that hardly resist sliding sideways nothing
but the brakes damps the heading, so the law's rate term decides how fast the robot gets to its
goal. The de_theta N/P sigmoids centred at +-12 deg/s (the design before 2026-12-20) left the
robot limit-cycling slowly towards far goals; at +-8 deg/s (paper.toml) it parks them. The
poor-capture corner (20-100 ms latency, 0.1-0.6 deg noise, lost bursts) fails the same way.
"""

from __future__ import annotations

import pytest

from mamr_codegen.spec import DEFAULT_SPEC
from mamr_host.executor import LocalExecutor
from mamr_host.robustness import runner, sampling
from mamr_host.robustness.uncertainty import load_set

# 300 Latin-hypercube samples of each set, sampling seed 3 (the sets' documented command): the
# 15 samples the old design failed and the committed one parks. lab_low_roller: all still
# approaching x at 120 s (rollers 0-0.005), parked at 103-119 s. lab_bad_mocap: 13 of them the
# same, one parked off target, one still aligning; parked at 75-117 s.
FAILED_BEFORE = {
    "lab_low_roller": (38, 70, 97, 101, 104, 111, 116, 120, 126, 172, 179, 190, 203, 204, 230),
    "lab_bad_mocap": (1, 68, 88, 89, 91, 133, 139, 161, 224, 229, 231, 236, 284, 293, 295),
}


def _old_design_text() -> str:
    """paper.toml with the de_theta N/P sigmoids back at +-12 deg/s."""
    text = DEFAULT_SPEC.read_text(encoding="utf-8")
    new = ('terms.N = { mf = "sigmf", params = [-0.25, -8.0] }',
           'terms.P = { mf = "sigmf", params = [0.25, 8.0] }')
    assert all(n in text for n in new), "paper.toml's de_theta terms moved: update this test"
    for n in new:
        text = text.replace(n, n.replace("8.0", "12.0"))
    return text


def _parked(name: str, spec_text: str | None) -> list[bool]:
    uset = load_set(name)
    exps = sampling.experiments(uset, sampling.draw(uset, 300, seed=3))
    results = runner.run_experiments([exps[i] for i in FAILED_BEFORE[name]], LocalExecutor(1),
                                     spec_text=spec_text)
    return [bool(r["converged"]) for r in results]


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(FAILED_BEFORE))
def test_corner_samples_the_old_rate_term_failed_now_park(name):
    new = _parked(name, None)
    old = _parked(name, _old_design_text())
    assert sum(new) >= 13, new
    assert sum(old) <= 2, old
