"""pose_gaps counts POSE seq numbers that never arrived: once each, whatever order frames take."""

from __future__ import annotations

import pytest

from mamr_host import protocol as proto


def send_seqs(core, seqs) -> int:
    """Feed POSE frames with these seq numbers (timestamps always increasing); pose_gaps after."""
    for i, seq in enumerate(seqs):
        t = 1_000 * (i + 1)
        core.rx(proto.encode_frame("POSE", seq & 0xFFFF, t_us=t, x_um=0, y_um=0, yaw_bam=0,
                                   valid=1), t)
        core.tx()
    return core.counters()["pose_gaps"]


@pytest.mark.parametrize("seqs, gaps", [
    ([1, 2, 3, 4, 5, 6], 0),
    ([1, 2, 3, 5, 4, 6, 7], 1),           # 4 late: it was missing when 5 came, not again at 6
    ([1, 2, 4, 3, 5, 6], 1),
    ([1, 2, 3, 4, 5, 3, 4, 5, 6], 0),     # a replayed burst counts nothing
    ([1, 2, 3, 3, 3, 4], 0),              # repeats
    ([1, 2, 6, 7], 3),                    # a real jump counts the numbers skipped
    ([65534, 65535, 0, 1], 0),            # across the wrap
    ([65534, 1, 0, 2], 2),                # 65535 and 0 skipped at 1; 0 late afterwards
])
def test_reorders_and_replays_are_not_gaps(core, seqs, gaps):
    assert send_seqs(core, seqs) == gaps


def test_a_restarted_sender_is_followed_from_its_new_count(core):
    # the host program restarted: seq 30000.. then 1.. (far behind, not a late frame)
    seqs = list(range(30000, 30010)) + list(range(1, 10)) + [12]
    assert send_seqs(core, seqs) == 2
