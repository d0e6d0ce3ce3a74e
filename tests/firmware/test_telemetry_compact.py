"""When the core answers a step with the full TELEMETRY and when with TELEMETRY_COMPACT
(docs/protocol.md): the first step and the step after INFO_REQ are full, a changed tail calls
for a full one, a rise of tx_overruns alone does not, and at least every 10th step is full."""

from __future__ import annotations

from mamr_host import protocol as proto
from mamr_host.sil.hostcore import HostCore
from mamr_host.wire import FrameSender


def _pose(send: FrameSender, k: int, valid: int = 1) -> bytes:
    return send.frame("POSE", t_us=1_000_000 + 10_000 * k, x_um=-500_000 + 1000 * k,
                      y_um=200_000, yaw_bam=1000, valid=valid)


def _kinds(frames) -> list[str]:
    return ["full" if f.name == "TELEMETRY" and not f.compact else
            "compact" if f.name == "TELEMETRY" else f.name for f in frames]


def test_which_steps_get_the_full_telemetry(core_lib):
    core, send, reader = HostCore(core_lib), FrameSender(first=1), proto.FrameReader()
    now = 1_000_000

    def step(k: int, valid: int = 1, drain: bool = True) -> list:
        core.rx(_pose(send, k, valid), now + 10_000 * k)
        return reader.feed(core.tx()) if drain else []

    assert _kinds(step(0)) == ["full"]  # the first step: the host has no tail yet
    assert _kinds(step(1) + step(2)) == ["compact", "compact"]
    assert _kinds(step(3, valid=0) + step(4)) == ["full"]  # pose_rejects rose
    assert reader.feed(core.tx()) == []
    core.rx(send.frame("INFO_REQ"), now)
    assert _kinds(reader.feed(core.tx()) + step(5)) == ["INFO", "full"]  # a host (re)connected
    # two steps without draining: the first one's reply is lost, tx_overruns rises, and that
    # alone keeps the reply compact (a saturated link gets no longer replies)
    step(6, drain=False)
    got = step(7)
    assert _kinds(got) == ["compact"] and core.counters()["tx_overruns"] == 1
    assert got[0].fields["tx_overruns"] == 0  # carried forward: not yet told
    kinds = []
    for k in range(8, 30):
        kinds += step(k)
    full = [f for f in kinds if not f.compact]
    assert full and full[0].fields["tx_overruns"] == 1  # the periodic full one carries it
    run = 0
    for f in kinds:
        run = run + 1 if f.compact else 0
        assert run < 10  # at least every MAMR_TELEMETRY_FULL_EVERY-th (10) step is full
