"""EXCITE, the host-driven open-loop mode (docs/protocol.md), through the core's byte interface.

The state machine (tests/reliability/test_protocol_state_machine.py) checks these rules in
random interleavings; here each is shown once, by name.
"""

from __future__ import annotations

from mamr_host import protocol as proto

from core_host import CoreHost, mode

B1, B2 = proto.enum_value("OUTPUT", "BRAKE1"), proto.enum_value("OUTPUT", "BRAKE2")


def nak_reason(frames) -> str | None:
    (f,) = frames
    return proto.enum_name("NAK_REASON", f.fields["reason"]) if f.name == "NAK" else None


def outs(link: CoreHost) -> tuple[int, int, int, str]:
    o = link.core.outputs()
    return o.brake1, o.brake2, o.drive_mN, proto.enum_name("MODE", o.mode)


def tel(frames) -> dict:
    (t,) = [f for f in frames if f.name == "TELEMETRY"]
    return t.fields


def armed(link: CoreHost, max_mN: int = 6000) -> CoreHost:
    assert link.set_param("excite_max_mN", max_mN).name == "ACK"
    return link


def excite(link: CoreHost, brakes: int, drive_mN: int, duration_ms: int):
    return link.send("EXCITE", brakes=brakes, drive_mN=drive_mN, duration_ms=duration_ms)


def test_excite_is_refused_until_armed_and_outside_its_limits(link):
    assert proto.param_by_name("excite_max_mN").default == 0  # shipped disarmed
    assert nak_reason(excite(link, B1, 1000, 100)) == "DISARMED"
    armed(link, 6000)
    assert nak_reason(excite(link, B1, 6001, 100)) == "OUT_OF_RANGE"
    assert nak_reason(excite(link, B1, -6001, 100)) == "OUT_OF_RANGE"
    assert nak_reason(excite(link, 4, 0, 100)) == "OUT_OF_RANGE"
    assert nak_reason(excite(link, 0, 0, 0)) == "OUT_OF_RANGE"
    limit = proto.param_by_name("excite_max_ms").default
    assert nak_reason(excite(link, 0, 0, limit + 1)) == "OUT_OF_RANGE"
    assert outs(link) == (0, 0, 0, "IDLE")  # a refused EXCITE changes nothing
    assert nak_reason(excite(link, B1 | B2, -6000, limit)) is None


def test_excite_is_busy_while_the_closed_loop_drives(link):
    armed(link)
    link.send("START")
    link.pose(0, 300_000, 0)
    assert nak_reason(excite(link, B1, 1000, 100)) == "BUSY"
    assert outs(link)[3] == "ALIGN"
    link.send("STOP")
    assert nak_reason(excite(link, B1, 1000, 100)) is None


def test_commands_apply_at_the_next_step_hold_for_their_duration_then_stop(link):
    armed(link)
    link.pose(0, 0, 0)
    assert nak_reason(excite(link, B2, -2500, 100)) is None
    assert outs(link) == (0, 0, 0, "EXCITE")  # nothing moves before a control step
    t = tel(link.pose(0, 0, 0))  # this step applies it
    assert (t["mode"], t["outputs"], t["drive_mN"]) == (mode("EXCITE"), B2, -2500)
    for _ in range(9):  # 90 ms more of capture time: still held
        t = tel(link.pose(1000, 0, 0))
        assert (t["outputs"], t["drive_mN"]) == (B2, -2500)
    excite(link, B1, 4000, 30)  # the next command replaces it at the next step
    assert outs(link)[:3] == (0, 1, -2500)
    t = tel(link.pose(2000, 0, 0))
    assert (t["outputs"], t["drive_mN"]) == (B1, 4000)
    tel(link.pose(3000, 0, 0))
    tel(link.pose(4000, 0, 0))
    t = tel(link.pose(5000, 0, 0))  # 30 ms after it was applied, with no successor: stop
    assert (t["mode"], t["outputs"], t["drive_mN"]) == (mode("STOPPED"), B1 | B2, 0)


def test_pose_timeout_stop_and_the_stall_watchdog_apply(link):
    armed(link)
    excite(link, 0, 3000, 2000)
    link.pose(0, 0, 0)
    assert outs(link) == (0, 0, 3000, "EXCITE")
    link.now_us += 260_000  # no pose for more than timeout_ms
    link.core.poll(link.now_us)
    assert outs(link) == (1, 1, 0, "SAFE")
    # EXCITE frames without poses never move the robot: the outputs change only at a step,
    # and a repeated EXCITE does not restart the pose timeout (it lapses again: SAFE)
    excite(link, 0, 3000, 2000)
    modes = []
    for _ in range(12):
        link.now_us += 50_000
        link.core.poll(link.now_us)
        modes.append(outs(link)[3])
        excite(link, 0, 3000, 2000)
        assert outs(link)[:3] == (1, 1, 0)
    assert "SAFE" in modes
    link.pose(0, 0, 0)
    assert outs(link) == (0, 0, 3000, "EXCITE")
    (ack,) = link.send("STOP")
    assert ack.name == "ACK" and outs(link) == (1, 1, 0, "STOPPED")
    # driven without moving for stall_ms: HALTED (NO_PROGRESS), as in ALIGN
    link.set_param("stall_ms", 100)
    excite(link, 0, 3000, 2000)
    for _ in range(12):
        t = tel(link.pose(0, 0, 0))
    assert (t["mode"], proto.enum_name("HALT_REASON", t["halt_reason"])) == \
        (mode("HALTED"), "NO_PROGRESS")
    assert outs(link) == (1, 1, 0, "HALTED")


def test_configuration_is_refused_in_excite(link):
    armed(link)
    excite(link, 0, 1000, 500)
    (nak,) = link.send("SET_PARAM", param_id=proto.param_by_name("excite_max_mN").id,
                       value=32000)
    assert nak.name == "NAK" and nak_reason([nak]) == "BUSY"
    (nak,) = link.send("SAVE_PARAMS")
    assert nak_reason([nak]) == "BUSY"
