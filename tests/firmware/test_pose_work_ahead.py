"""The core's work ahead on a POSE (MAMR_CORE_WORK_AHEAD: the step's head, the heading tracker,
run on a copy of the controller while x and y arrive, the rest once they are in, taken at the
frame's end) changes when the work is done, never what comes out: the core built with it and
without it answer the same byte stream with the same bytes and the same outputs, however the
stream is cut into calls. And TELEMETRY_COMPACT loses nothing: completed by the host's reader,
the default build's replies are, field for field, the full ones of a build that sends the full
TELEMETRY every step (MAMR_TELEMETRY_FULL_EVERY=1, protocol 4's reply)."""

from __future__ import annotations

import random

import pytest

from mamr_codegen import protocol as definition
from mamr_host import protocol as proto
from mamr_host.firmware_build import build_core_library
from mamr_host.sil.hostcore import HostCore
from mamr_host.wire import FrameSender


@pytest.fixture(scope="module")
def cores(tmp_path_factory):
    out = tmp_path_factory.mktemp("work-ahead")
    return (build_core_library(out / "ahead"),
            build_core_library(out / "plain", defines=("-DMAMR_CORE_WORK_AHEAD=0",)))


@pytest.fixture(scope="module")
def full_every_step(tmp_path_factory):
    return build_core_library(tmp_path_factory.mktemp("full-telemetry"),
                              defines=("-DMAMR_TELEMETRY_FULL_EVERY=1",))


def _with_crc(head: bytes) -> bytes:
    return head + proto.crc16(head).to_bytes(2, "little")


def _bad_crc(payload: bytes) -> bytes:
    return bytes([payload[0] ^ 0x01]) + payload[1:]


def _frame_of(payload: bytes) -> bytes:
    return proto.cobs_encode(payload) + bytes([definition.FRAME_DELIMITER])


def _stream(seed: int) -> list[tuple[bytes, int, bool]]:
    """(bytes, HAL time of their arrival, calm) of a driven run that exercises the tracker's every
    path: steady 10 ms poses with noise, yaw jumps (the wide gain), gaps past 65 ms and past
    the tracker's 0.5 s, a stale stream (pose timeout), invalid poses, positions out of range,
    timestamps that do not increase, a GET_PARAM and a torn frame between poses, and every
    TELEMETRY tail value changing (a CRC error, an unknown message, a seq gap; the UART's,
    reported by the HAL in _run; a halt for no progress, stall_ms shortened to 300, while the
    poses hold still, then START again; the poses of the hold are calm: _run cuts no halting
    fault or stale stream into them). Cut into random pieces, the
    stream also meets a halting fault or a pose timeout between two pieces of a frame."""
    rng = random.Random(seed)
    send = FrameSender(first=1)
    now, t, x, y, yaw = 1_000_000, 5_000_000, -600_000, 300_000, 3000
    stall = proto.param_by_name("stall_ms").id
    out = [(send.frame("SET_PARAM", param_id=stall, value=300), now, False),
           (send.frame("START"), now, False)]
    for i in range(700):
        gap = rng.choice([10_000] * 30 + [3_000, 70_000, 120_000, 600_000])
        if 240 <= i < 300:
            gap = 10_000  # (no pose timeout meanwhile)
        now += gap + rng.randrange(0, 300)
        t += gap
        if not 250 <= i < 300:  # held still: HALTED (no progress) until START again
            x += 4_000 + rng.randrange(-300, 300)
            y -= rng.randrange(0, 600)
        if i in (240, 320):
            out.append((send.frame("START"), now, False))
        yaw = (yaw + rng.randrange(-200, 200) + (rng.choice([0] * 40 + [9000, -12000]))) & 0xFFFF
        if i == 400:
            now += 400_000  # longer than the pose timeout: SAFE, a stale stream
        valid = 0 if rng.random() < 0.02 else 1
        # refused on what arrives last (the position out of range: the step's head has run on
        # the copy by then) or on what arrives first (a timestamp that does not increase)
        fx = x if rng.random() > 0.02 else rng.choice([1, -1]) * (definition.POSE_LIMIT_UM + 1)
        ft = t if rng.random() > 0.02 else t - gap
        frame = send.frame("POSE", t_us=ft & 0xFFFFFFFF, x_um=fx, y_um=y, yaw_bam=yaw, valid=valid)
        if rng.random() < 0.03:
            out.append((frame[: rng.randrange(1, len(frame) - 1)], now, False))  # torn, then resent
        if rng.random() < 0.02:
            out.append((send.frame("GET_PARAM", param_id=17), now, False))
        if rng.random() < 0.01:  # a CRC error, an unknown message, a lost pose (a seq gap)
            out.append((_frame_of(_bad_crc(proto.encode_payload("STOP", send.take()))), now, False))
        if rng.random() < 0.01:
            out.append((_frame_of(_with_crc(bytes([0x7E, *send.take().to_bytes(2, "little")]))),
                        now, False))
        if rng.random() < 0.01:
            send.take()
        out.append((frame, now + 88, 240 <= i < 300))
    return out


def _run(lib, stream, cut: str, seed: int) -> tuple[bytes, list]:
    core, rng, tx, outs = HostCore(lib), random.Random(seed), b"", []
    rng_board, board = random.Random(seed + 1000), {"uart_overruns": 0, "uart_frame_errors": 0}
    for data, now, calm in stream:
        if cut == "frame":
            pieces = [data]
        elif cut == "byte":
            pieces = [data[i:i + 1] for i in range(len(data))]
        else:
            cuts = sorted(rng.sample(range(1, len(data)), min(3, len(data) - 1)))
            pieces = [data[a:b] for a, b in zip([0, *cuts], [*cuts, len(data)])]
        late = cut == "random" and len(data) > 20 and rng.random() < 0.1 and not calm
        if late:
            pieces = [data[:-2], data[-2:]]  # all but its last CRC byte and the delimiter
        fault = late and rng.random() < 0.5
        for k, piece in enumerate(pieces):
            core.rx(piece, now + 4 * k)  # a piece's bytes arrive over a few us
            if late and k == 0:
                # the HAL's housekeeping between the two pieces, after the work ahead and
                # before the frame ends, finds a halting fault (SAFE, brakes on: the tracker's
                # known input changes) or a stale stream: the memo must not be taken
                if fault:
                    core.faults(proto.enum_value("FAULT", "DRIVE"))
                else:
                    core.poll(now + 1_000_000)
        if fault:
            core.faults(0)
            core.rx(proto.encode_frame("CLEAR_FAULTS", 0), now + 300)
        if late:
            core.rx(proto.encode_frame("START", 0), now + 300)  # and the host starts again
        core.poll(now + 500)
        # the HAL reports UART errors now and then (latched as a fault, cleared at times)
        uart = rng_board.random() < 0.02
        if uart:
            board["uart_overruns" if rng_board.random() < 0.5 else "uart_frame_errors"] += 1
        core.set_board(**board)
        core.faults(proto.enum_value("FAULT", "UART") if uart else 0)
        if rng_board.random() < 0.01:
            core.rx(proto.encode_frame("CLEAR_FAULTS", 0), now + 600)
        tx += core.tx()
        o = core.outputs()
        outs.append((o.brake1, o.brake2, o.drive_mN, o.mode))
    return tx, outs


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_work_ahead_changes_no_byte_and_no_output(cores, seed):
    ahead, plain = cores
    stream = _stream(seed)
    for cut in ("frame", "byte", "random"):  # the same calls to both builds
        want_tx, want_outs = _run(plain, stream, cut, seed)
        telemetry = [f for f in proto.FrameReader().feed(want_tx) if f.name == "TELEMETRY"]
        assert len(telemetry) > 500, cut  # the run really stepped
        assert len({f.fields["outputs"] for f in telemetry}) > 1, cut  # and switched brakes
        tx, outs = _run(ahead, stream, cut, seed)
        assert outs == want_outs, cut
        assert tx == want_tx, cut


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_compact_telemetry_completed_by_the_host_is_the_full_one(cores, full_every_step, seed):
    ahead, _plain = cores
    stream = _stream(seed)
    want_tx, want_outs = _run(full_every_step, stream, "random", seed)
    tx, outs = _run(ahead, stream, "random", seed)
    assert outs == want_outs
    want = proto.FrameReader().feed(want_tx)
    assert not any(f.compact for f in want)  # that build sends no compact one
    reader = proto.FrameReader()
    got = reader.feed(tx)
    assert [(f.name, f.seq, f.fields) for f in got] == [(f.name, f.seq, f.fields) for f in want]
    telemetry = [f for f in got if f.name == "TELEMETRY"]
    compact = [f for f in telemetry if f.compact]
    # mostly compact, and a full one wherever the counters changed (the rejected poses, the
    # GET_PARAMs between poses do not change them; the torn frames do)
    assert len(compact) > len(telemetry) // 2
    tail = ("pose_rejects", "framing_errors", "crc_errors", "unknown_msgs", "pose_gaps",
            "uart_overruns", "uart_frame_errors", "faults", "halt_reason")
    for name in tail:
        rose = [b for a, b in zip(telemetry, telemetry[1:]) if a.fields[name] != b.fields[name]]
        assert rose and not any(f.compact for f in rose), name
    # at least every MAMR_TELEMETRY_FULL_EVERY-th (10) step is full
    run = 0
    for f in telemetry:
        run = run + 1 if f.compact else 0
        assert run < 10
    assert len(tx) < 0.8 * len(want_tx)  # what it is for: fewer bytes on the wire


def test_step_waiting_spans_a_pose_frame_from_its_first_byte_to_its_end(cores):
    # The HAL holds its housekeeping back while this is 1 (firmware/src/main.cpp): from a POSE
    # frame's id byte (a pass of housekeeping just before the valid flag would push the step's
    # head, and so the body's last byte and the brakes, back as much), and it must end with
    # the frame, whatever the frame turns out to be. Other frames hold nothing.
    ahead, plain = cores
    send = FrameSender(first=1)
    for lib, works_ahead in ((ahead, True), (plain, False)):
        core = HostCore(lib)
        start = send.frame("START")
        for i in range(len(start)):
            core.rx(start[i:i + 1], 1_000 + 40 * i)
            assert not core.step_waiting
        for k, (x, valid) in enumerate([(0, 1), (0, 0), (definition.POSE_LIMIT_UM + 1, 1),
                                         (0, 1)]):
            frame = send.frame("POSE", t_us=10_000 * (k + 1), x_um=x, y_um=0, yaw_bam=0,
                               valid=valid)
            waiting = []
            for i in range(len(frame)):
                core.rx(frame[i:i + 1], 2_000 + 10_000 * k + 40 * i)
                waiting.append(core.step_waiting)
            assert not waiting[-1]  # the frame's end takes or drops the step
            if works_ahead:
                # byte 0 is COBS's code byte, byte 1 the message id
                assert waiting[:2] == [False, True] and all(waiting[1:-1]), waiting
            else:
                assert not any(waiting)  # no work ahead: nothing held
            core.poll(2_000 + 10_000 * k + 5_000)
            assert not core.step_waiting  # and not after it, while the link is quiet
        torn = send.frame("POSE", t_us=90_000, x_um=0, y_um=0, yaw_bam=0, valid=1)
        core.rx(torn[:-4], 95_000)
        assert core.step_waiting == works_ahead
        core.rx(b"\x00", 95_500)  # the torn frame ends (CRC error): nothing waits any more
        assert not core.step_waiting
