"""benchmarks/batch_speed.py runs in a tiny configuration and reports sane figures."""

from __future__ import annotations


def test_batch_speed_tiny():
    import batch_speed  # benchmarks/ is on pytest's pythonpath (pyproject.toml)
    assert len(batch_speed.starts(1000)) == 1000
    assert len(set(batch_speed.starts(1000))) == 1000
    r = batch_speed.measure(n_starts=4, duration=1.0, n_single=2)
    assert r["starts"] == 4 and r["single_run"]["runs_timed"] == 2
    assert r["sample_equal_to_single_run"] is True
    assert all(v["wall_s"] > 0 for v in r["batch"].values())
    assert r["single_run"]["wall_s_per_run"] > 0
