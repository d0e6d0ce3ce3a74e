"""mamr_host.tuning.compare: the side-by-side page names what the second design loses."""

from __future__ import annotations

from mamr_host.tuning import compare


def _design(parked: int, paper_ok: dict[str, bool]) -> dict:
    s = {"parked": parked, "runs": 10, "ci95": [0.5, 1.0], "t_park_p50": 50.0,
         "switches_p50": 100.0}
    out = {name: {**s, "classes": {} if parked == 10 else {"overshoot": 10 - parked}}
           for name in compare.SETS}
    out["prototype sweep"] = dict(s)
    out["paper"] = {**s, "scenarios": {n: {"parked": ok, "t_park": 20.0 if ok else None,
                                           "brake_switches": 9} for n, ok in paper_ok.items()}}
    return out


def test_the_page_names_lost_scenarios_and_failure_classes(tmp_path):
    hand = _design(10, {"full_parking": True, "beta22": True})
    tuned = _design(9, {"full_parking": True, "beta22": False})
    page = compare.markdown(("hand", "tuned"), (hand, tuned), 10, 7)
    assert "Paper scenarios tuned loses: beta22." in page
    assert "| lab: parked | 10/10 (100.0 %" in page and "9/10 (90.0 %" in page
    assert "{'overshoot': 1}" in page and "| beta22 | 20.0 s / 9 | n/a / 9 |" in page
    assert compare.figure(("hand", "tuned"), (hand, tuned), tmp_path / "c.png").stat().st_size
    same = compare.markdown(("hand", "tuned"), (hand, hand), 10, 7)
    assert "Paper scenarios tuned loses: none." in same
