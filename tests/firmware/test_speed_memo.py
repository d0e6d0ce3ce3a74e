"""The speed loop's memo (mamr_ctrl.c, MAMR_CTRL_SPEED_MEMO: the reference speed by the force
and its parameters, the reference path by the pose interval too) changes what a step costs,
never what it computes: the core built with it and without it answer the same streams with the
same bytes and outputs. The streams are what a real capture sends: a 120 Hz one whose
timestamps, rounded to the microsecond, alternate 8,333 and 8,334 us apart (the path's memo
misses, the speed's holds), dropped frames (twice the interval), an approach whose force
changes every step, and the reference-speed parameters changed between runs."""

from __future__ import annotations

import random

import pytest

from mamr_host import protocol as proto
from mamr_host.firmware_build import build_core_library
from mamr_host.sil.hostcore import HostCore
from mamr_host.wire import FrameSender


@pytest.fixture(scope="module")
def cores(tmp_path_factory):
    out = tmp_path_factory.mktemp("speed-memo")
    return (build_core_library(out / "memo"),
            build_core_library(out / "plain", defines=("-DMAMR_CTRL_SPEED_MEMO=0",)))


def _stream(seed: int) -> list[tuple[bytes, int]]:
    """(bytes, HAL time) of three runs along the axis of a goal 0.5 m ahead (aligned, so the
    brakes stay off and the speed loop integrates), each after new reference-speed parameters,
    with ALIGN's dwell 3 s, so ALIGN's steady force meets the interval's changes: 120 Hz
    capture times rounded to the microsecond, ~2 % of the frames lost. The first two runs stop
    in ALIGN (~2 s), so the second, which changes vref_mm_s_per_N alone, finds the memo keyed by
    the same force; the third goes on into APPROACH_X."""
    rng = random.Random(seed)
    send = FrameSender(first=1)
    out, now, k = [], 1_000_000, 0
    for vref, dead, poses in ((40, 1500, 250), (65, 1500, 250), (20, 3000, 700)):
        for name, value in (("vref_mm_s_per_N", vref), ("vref_dead_mN", dead),
                            ("dwell_ms", 3000)):  # ALIGN (a steady force) for 3 s
            out.append((send.frame("SET_PARAM", param_id=proto.param_by_name(name).id,
                                   value=value), now))
        out.append((send.frame("GOAL", x_um=500_000, y_um=0, beta_bam=0, free_x=0), now))
        out.append((send.frame("START"), now))
        # about the reference speed of ALIGN's force (4,500 mN by default), so the lag stays
        # small and the trim follows it
        per_frame = (4500 - dead) * vref / 1000 * 1000 / 120  # [um]
        x = 0
        for _ in range(poses):
            k += 1
            t_us = round(k * 1e6 / 120)
            now = 1_000_000 + t_us + rng.randrange(0, 200)
            x += round(per_frame * rng.uniform(0.6, 1.4))
            frame = send.frame("POSE", t_us=t_us, x_um=x, y_um=rng.randrange(-1_500, 1_500),
                               yaw_bam=rng.randrange(-20, 20) & 0xFFFF, valid=1)
            if rng.random() > 0.02:
                out.append((frame, now))
        out.append((send.frame("STOP"), now + 500))
    return out


def _run(lib, stream, rng: random.Random | None = None) -> tuple[bytes, list]:
    """Bytes out and outputs after each frame. With rng, each frame is cut into random pieces
    and the core's spare-time call (HostCore.idle, the firmware's loop after each reply) is
    made at random between them and after the reply."""
    core, tx, outs = HostCore(lib), b"", []
    for data, now in stream:
        i = 0
        while i < len(data):
            n = rng.randrange(1, len(data) - i + 1) if rng else len(data)
            core.rx(data[i:i + n], now)
            i += n
            if rng and rng.random() < 0.5:
                core.idle()
        core.poll(now + 100)
        tx += core.tx()
        if rng and rng.random() < 0.5:
            core.idle()
        o = core.outputs()
        outs.append((o.brake1, o.brake2, o.drive_mN, o.mode))
    return tx, outs


@pytest.mark.parametrize("seed", [1, 2])
def test_speed_memo_changes_no_byte_and_no_output(cores, seed):
    memo, plain = cores
    stream = _stream(seed)
    want_tx, want_outs = _run(plain, stream)
    telemetry = [f for f in proto.FrameReader().feed(want_tx) if f.name == "TELEMETRY"]
    assert len(telemetry) > 1000  # the runs really stepped,
    modes = {proto.enum_name("MODE", f.fields["mode"]) for f in telemetry}
    assert {"ALIGN", "APPROACH_X"} <= modes, modes  # in both driving modes,
    align = [f for f in telemetry if proto.enum_name("MODE", f.fields["mode"]) == "ALIGN"]
    assert len(align) > 700, len(align)
    free = [f for f in telemetry if f.fields["outputs"] == 0]
    assert len(free) > len(telemetry) // 2  # mostly with the brakes off,
    assert len({f.fields["drive_mN"] for f in free}) > 100  # the speed loop trimming the drive
    tx, outs = _run(memo, stream)
    assert outs == want_outs
    assert tx == want_tx


@pytest.mark.parametrize("seed", [3, 4])
def test_when_the_speed_loop_integrates_changes_no_byte_and_no_output(cores, seed):
    # A step's command takes the lag the intervals before it left; its own interval is
    # integrated later (mamr_ctrl_catch_up: the firmware's idle loop, or the next frame first).
    # Whether and where the spare-time call comes must not matter.
    memo, _ = cores
    stream = _stream(seed)
    want_tx, want_outs = _run(memo, stream)  # never idle: each next frame catches up
    assert len({o[2] for o in want_outs}) > 100  # the loop trims: there is a lag to get wrong
    for k in range(2):
        tx, outs = _run(memo, stream, random.Random(seed * 10 + k))
        assert outs == want_outs
        assert tx == want_tx
