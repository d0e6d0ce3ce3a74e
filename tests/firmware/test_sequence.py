"""Controller sequence and safety rules of the core, driven through the byte interface."""

from __future__ import annotations

import pytest

from mamr_host import protocol as proto

from core_host import CoreHost, mode


def mode_name(value: int) -> str:
    return proto.enum_name("MODE", value)

DEG = 65536 / 360
HALT = (1, 1, 0)
#: TELEMETRY.outputs in PARKED with the default parked_brakes.
PARKED_OUTPUTS = 3 if proto.param_by_name("parked_brakes").default else 0


def outs(link: CoreHost) -> tuple[int, int, int]:
    o = link.core.outputs()
    return o.brake1, o.brake2, o.drive_mN


def telemetry(frames) -> dict:
    (t,) = [f for f in frames if f.name == "TELEMETRY"]
    return t.fields


def converge(link: CoreHost, x_um: int = 0, n: int = 60) -> list:
    """Hold the robot on the goal line, aligned, for n poses (10 ms apart)."""
    frames = []
    for _ in range(n):
        frames += link.pose(x_um, 0, 0)
    return frames


def test_outputs_are_off_from_reset(link):
    assert outs(link) == (0, 0, 0)
    assert link.core.mode == mode("IDLE")


def test_nothing_moves_before_start(link):
    for y in (-800_000, 0, 600_000):
        t = telemetry(link.pose(0, y, int(-40 * DEG)))
        assert (t["mode"], t["outputs"], t["drive_mN"]) == (mode("IDLE"), 0, 0)
        assert t["e_y_um"] == -y  # the step still runs, so the setup can be checked
    assert outs(link) == (0, 0, 0)


def test_start_aligns_with_constant_drive_and_fuzzy_brakes(link):
    (ack,) = link.send("START")
    assert ack.name == "ACK"
    assert outs(link) == (0, 0, 0)  # nothing moves until a pose has run a step
    t = telemetry(link.pose(0, 630_000, 0))  # the paper's first experiment: y0 = 0.63 m
    assert t["mode"] == mode("ALIGN")
    assert t["drive_mN"] == proto.param_by_name("align_drive_mN").default
    # e_y < 0: F is N, so brake 2 (the one nearer the x axis) pivots the robot towards it.
    assert t["law_out_raw"] < 0 and t["outputs"] == proto.enum_value("OUTPUT", "BRAKE2")


def test_stop_wins_over_what_follows_it(link):
    link.send("START")
    link.pose(0, 300_000, 0)
    link.now_us += 10_000
    burst = proto.encode_frame("STOP", 50) + proto.encode_frame(
        "POSE", 51, t_us=link.now_us, x_um=0, y_um=300_000, yaw_bam=0, valid=1)
    link.core.rx(burst, link.now_us)
    assert link.core.mode == mode("STOPPED") and outs(link) == HALT
    for _ in range(5):
        assert telemetry(link.pose(0, 300_000, 0))["mode"] == mode("STOPPED")
    assert outs(link) == HALT
    link.send("START")
    link.pose(0, 300_000, 0)
    assert link.core.mode == mode("ALIGN")


@pytest.mark.parametrize("start_mode", ["IDLE", "ALIGN", "PARKED", "SAFE"])
def test_stop_is_accepted_in_every_mode(link, start_mode):
    if start_mode != "IDLE":
        link.send("GOAL", x_um=0, y_um=0, beta_bam=0, free_x=1)
        link.send("START")
        link.pose(0, 0, 0)
    if start_mode == "PARKED":
        converge(link)
    if start_mode == "SAFE":
        link.core.poll(link.now_us + 10_000_000)
    assert link.core.mode == mode(start_mode)
    (ack,) = link.send("STOP")
    assert ack.name == "ACK" and link.core.mode == mode("STOPPED") and outs(link) == HALT


def test_pose_timeout_goes_safe_until_rearmed(link):
    timeout_us = proto.param_by_name("timeout_ms").default * 1000
    link.send("START")
    link.pose(0, 300_000, 0)
    link.core.poll(link.now_us + timeout_us)
    assert link.core.mode == mode("ALIGN")  # exactly the timeout is still in time
    link.core.poll(link.now_us + timeout_us + 1)
    assert link.core.mode == mode("SAFE") and outs(link) == HALT
    link.pose(0, 300_000, 0, dt_us=timeout_us + 1000)
    assert link.core.mode == mode("SAFE") and outs(link) == HALT
    link.send("START")
    link.pose(0, 300_000, 0)
    assert link.core.mode == mode("ALIGN")


def test_timeout_holds_without_polling_and_for_invalid_poses(link):
    link.send("START")
    for _ in range(40):  # mocap lost the body: valid = 0 never refreshes the timeout
        link.pose(0, 300_000, 0, dt_us=10_000, valid=0)
    assert link.core.mode == mode("SAFE")
    assert link.core.counters()["pose_rejects"] == 40
    link.send("START")
    link.pose(0, 0, 0, dt_us=10_000_000)  # no poll in between: rx checks the clock first
    assert link.core.mode == mode("SAFE") and outs(link) == HALT


def test_start_without_poses_times_out(link):
    link.send("START")
    link.core.poll(link.now_us + 1_000_000)
    assert link.core.mode == mode("SAFE")


def test_align_then_approach_then_parked(link):
    p = {name: proto.param_by_name(name).default for name in (
        "dwell_ms", "kp_x_mN_per_m", "drive_max_mN", "drive_min_mN", "tol_x_um")}
    # The sequence's own forces: without the speed loop (test_speed_loop.py), which would
    # push harder on a robot that, as here, does not move.
    assert link.set_param("speed_gain_mN_per_mm", 0).name == "ACK"
    link.send("GOAL", x_um=2_300_000, y_um=0, beta_bam=0, free_x=0)
    link.send("START")
    n_dwell = p["dwell_ms"] // 10  # poses 10 ms apart
    modes = [telemetry(link.pose(0, 0, 0))["mode"] for _ in range(n_dwell + 2)]
    assert modes[: n_dwell] == [mode("ALIGN")] * n_dwell
    assert modes[-1] == mode("APPROACH_X")
    t = telemetry(link.pose(0, 0, 0))
    assert t["drive_mN"] == p["drive_max_mN"]  # 2.3 m * kp is beyond the saturation
    t = telemetry(link.pose(2_200_000, 0, 0))
    assert t["drive_mN"] == max(p["drive_min_mN"], 100 * p["kp_x_mN_per_m"] // 1000)
    t = telemetry(link.pose(2_300_000 - p["tol_x_um"] + 1, 0, 0))
    assert (t["mode"], t["drive_mN"], t["outputs"]) == (mode("PARKED"), 0, PARKED_OUTPUTS)
    assert telemetry(link.pose(2_300_000 - p["tol_x_um"], 0, 0))["mode"] == mode("PARKED")


def test_pushed_out_of_park_halts_and_says_so(link):
    """PARKED holds inside twice the parking tolerances; pushed beyond, the robot halts in
    HALTED (LEFT_PARK) instead of driving off on its own, and START parks again."""
    tol_x = proto.param_by_name("tol_x_um").default
    link.send("GOAL", x_um=0, y_um=0, beta_bam=0, free_x=0)
    link.send("START")
    converge(link, x_um=-tol_x // 2)
    assert link.core.mode == mode("PARKED")
    t = telemetry(link.pose(-2 * tol_x + 1000, 0, 0))
    assert t["mode"] == mode("PARKED")  # capture noise never trips it
    t = telemetry(link.pose(-2 * tol_x - 1000, 0, 0))
    assert (t["mode"], t["halt_reason"]) == (mode("HALTED"),
                                            proto.enum_value("HALT_REASON", "LEFT_PARK"))
    assert outs(link) == HALT
    link.send("START")
    assert telemetry(link.pose(-2 * tol_x - 1000, 0, 0))["halt_reason"] == 0


def test_missing_the_goal_realigns_then_gives_up(link):
    """At the goal's x but outside park_tol_y: ALIGN again, realign_max times, then HALTED
    (GAVE_UP) with brakes on."""
    link.set_param("realign_max", 2)
    tol_x = proto.param_by_name("tol_x_um").default
    off = proto.param_by_name("park_tol_y_um").default + 5000
    link.send("GOAL", x_um=0, y_um=0, beta_bam=0, free_x=0)
    link.send("START")
    seen = []
    for attempt in range(3):
        converge(link, x_um=-1_000_000)  # aligned 1 m before the goal
        assert link.core.mode == mode("APPROACH_X")
        t = telemetry(link.pose(-tol_x // 2, off, 0))  # at x, but off the line
        seen.append((mode_name(t["mode"]), t["attempts"]))
    assert seen == [("ALIGN", 1), ("ALIGN", 2), ("HALTED", 2)]
    assert t["halt_reason"] == proto.enum_value("HALT_REASON", "GAVE_UP") and outs(link) == HALT


def test_no_progress_watchdog_halts(link):
    """Driven without moving stall_um for stall_ms (a stuck brake, a dead drive): HALTED,
    NO_PROGRESS; creeping by less than stall_um counts as standing still."""
    stall_ms = proto.param_by_name("stall_ms").default
    link.send("GOAL", x_um=3_000_000, y_um=0, beta_bam=0, free_x=0)
    link.send("START")
    modes = [telemetry(link.pose(1000 * (k % 5), 400_000, 0))
             for k in range(stall_ms // 10 + 1)]
    assert [t["mode"] for t in modes[:-1]] == [mode("ALIGN")] * (len(modes) - 1)
    assert (modes[-1]["mode"], modes[-1]["halt_reason"]) == (
        mode("HALTED"), proto.enum_value("HALT_REASON", "NO_PROGRESS"))
    assert outs(link) == HALT


def test_moving_robot_never_trips_the_watchdog(link):
    link.send("GOAL", x_um=30_000_000, y_um=0, beta_bam=0, free_x=0)
    link.send("START")
    step = proto.param_by_name("stall_um").default // 10  # 0.2 m/s at 100 Hz
    for k in range(1000):
        assert telemetry(link.pose(k * step, 400_000, 0))["mode"] == mode("ALIGN")


@pytest.mark.parametrize("goal_x_um,direction", [(3_000_000, 1), (-3_000_000, -1)])
def test_align_drives_towards_the_goal_along_its_axis(link, goal_x_um, direction):
    link.send("GOAL", x_um=goal_x_um, y_um=0, beta_bam=0, free_x=0)
    link.send("START")
    t = telemetry(link.pose(0, 300_000, 0))
    assert t["drive_mN"] == direction * proto.param_by_name("align_drive_mN").default


def test_leaving_the_band_restarts_the_dwell(link):
    link.send("START")
    converge(link, n=30)
    link.pose(0, 500_000, 0)  # kicked off the line
    frames = converge(link, n=45)
    assert telemetry(frames[-1:])["mode"] == mode("ALIGN")
    assert telemetry(converge(link, n=10)[-1:])["mode"] == mode("APPROACH_X")


def test_free_x_stops_once_y_and_theta_converge(link):
    link.send("GOAL", x_um=0, y_um=0, beta_bam=0, free_x=1)
    link.send("START")
    frames = converge(link, x_um=-3_000_000)
    last = telemetry(frames[-1:])
    assert (last["mode"], last["drive_mN"], last["outputs"]) == (mode("PARKED"), 0, PARKED_OUTPUTS)
    assert mode("APPROACH_X") not in [f.fields["mode"] for f in frames]


@pytest.mark.parametrize("brakes", [0, 1])
def test_parked_brakes_option(link, brakes):
    link.set_param("parked_brakes", brakes)
    link.send("GOAL", x_um=0, y_um=0, beta_bam=0, free_x=1)
    link.send("START")
    converge(link)
    assert outs(link) == (brakes, brakes, 0) and link.core.mode == mode("PARKED")


def test_reversing_turns_the_heading_with_the_other_brake(link):
    """e_theta = +30 deg asks for a CCW turn: brake 1 pushing forward, brake 2 pushing back
    (a braked wheel turns the robot away from it when pushed backward)."""
    link.send("GOAL", x_um=1_000_000, y_um=0, beta_bam=0, free_x=0)
    link.send("START")
    converge(link)
    assert link.core.mode == mode("APPROACH_X")
    yaw = int(-30 * DEG)
    ahead = telemetry(link.pose(500_000, 0, yaw))
    behind = telemetry(link.pose(1_500_000, 0, yaw))
    assert ahead["drive_mN"] > 0 and ahead["outputs"] == proto.enum_value("OUTPUT", "BRAKE1")
    assert behind["drive_mN"] < 0 and behind["outputs"] == proto.enum_value("OUTPUT", "BRAKE2")
    # The law saw the forward mirror of the reversing robot: e_theta negated.
    assert ahead["law_out_raw"] > 0 > behind["law_out_raw"]


def test_reversing_keeps_the_lateral_loop_sign(link):
    """e_y > 0 (the axis lies to the robot's left) with e_theta = 0: forward, brake 1 turns it
    CCW and moves it towards the axis; backward, the same y correction needs a CW heading,
    which is brake 1 again. The pre-mirror firmware swapped it (positive feedback)."""
    link.send("GOAL", x_um=1_000_000, y_um=0, beta_bam=0, free_x=0)
    link.send("START")
    converge(link)
    ahead = telemetry(link.pose(500_000, -200_000, 0))
    behind = telemetry(link.pose(1_500_000, -200_000, 0))
    assert ahead["e_y_um"] == behind["e_y_um"] == 200_000
    assert ahead["drive_mN"] > 0 > behind["drive_mN"]
    assert ahead["outputs"] == behind["outputs"] == proto.enum_value("OUTPUT", "BRAKE1")


def test_configuration_is_refused_while_driving(link):
    link.send("START")
    link.pose(0, 0, 0)
    busy = proto.enum_value("NAK_REASON", "BUSY")
    for name, fields in (("GOAL", dict(x_um=0, y_um=0, beta_bam=0, free_x=0)),
                         ("SET_PARAM", dict(param_id=0, value=1000)),
                         ("SAVE_PARAMS", {}), ("LOAD_DEFAULTS", {})):
        (nak,) = link.send(name, **fields)
        assert nak.name == "NAK" and nak.fields["reason"] == busy, name
    assert not link.core.eeprom_dirty
    link.send("STOP")
    assert link.set_param("align_drive_mN", 1000).name == "ACK"


def test_pose_validation(link):
    link.pose(0, 0, 0)
    t0 = link.now_us
    assert link.pose(0, 0, 0, t_us=t0) == []                      # timestamp did not advance
    assert link.pose(100_000_001, 0, 0) == []                     # beyond the pose limit
    assert link.pose(0, -100_000_001, 0) == []
    assert link.pose(0, 0, 0, valid=2) == []                      # only 1 means tracked
    assert link.core.counters()["pose_rejects"] == 4
    assert link.pose(0, 0, 0, t_us=5) == []                       # older, stream still fresh
    assert telemetry(link.pose(0, 0, 0, dt_us=1_000_000, t_us=5))  # stale stream: restart ok


def test_pose_seq_gaps_and_telemetry_echo(link):
    link.core.rx(proto.encode_frame("POSE", 10, t_us=1, x_um=0, y_um=0, yaw_bam=0, valid=1), 0)
    link.core.rx(proto.encode_frame("POSE", 14, t_us=2, x_um=0, y_um=0, yaw_bam=0, valid=1), 10)
    frames = link.drain()
    assert link.core.counters()["pose_gaps"] == 3
    assert link.core.counters()["tx_overruns"] == 1  # first telemetry never left
    (t,) = frames
    assert (t.fields["pose_seq"], t.fields["pose_t_us"], t.fields["pose_gaps"]) == (14, 2, 3)


def test_compute_time_from_the_hal_lands_in_telemetry(link):
    link.core.rx(proto.encode_frame("POSE", 1, t_us=1, x_um=0, y_um=0, yaw_bam=0, valid=1), 0)
    assert link.core.steps == 1
    link.core.set_compute_us(321)
    assert telemetry(link.drain())["compute_us"] == 321


@pytest.mark.parametrize("rate_deg_s", [20.0, -45.0])
def test_heading_rate_estimate_across_the_wrap(link, rate_deg_s):
    yaw = 170 * DEG if rate_deg_s > 0 else -170 * DEG  # crosses +-180 deg on the way
    t = None
    for _ in range(800):  # the tracker's slow pole: ~1.3 s at the default gains
        yaw += rate_deg_s * DEG * 0.01
        t = telemetry(link.pose(0, 0, int(round(yaw))))
    want = -rate_deg_s * DEG  # de_theta = -theta_dot
    assert abs(t["de_theta_bam_s"] - want) <= 0.02 * abs(want)


def test_far_from_the_goal_line_the_approach_steepens(link):
    """3 m right of the goal line, heading 22.5 deg towards it (the table's own approach
    angle, where F is inside Algorithm 1's band): the steer shifts the heading error the
    table sees, so the left brake turns the robot further towards the line; without it
    (steer_bam_per_m = 0) no brake."""
    def first_step(steer: int) -> dict:
        assert link.set_param("steer_bam_per_m", steer).name == "ACK"
        link.send("GOAL", x_um=7_000_000, y_um=0, beta_bam=0, free_x=0)
        link.send("START")
        t = telemetry(link.pose(0, -3_000_000, int(22.5 * DEG)))
        link.send("STOP")
        return t

    flat = first_step(0)
    assert flat["outputs"] == 0
    steep = first_step(proto.param_by_name("steer_bam_per_m").default)
    assert steep["law_out_raw"] > flat["law_out_raw"]
    assert steep["outputs"] == proto.enum_value("OUTPUT", "BRAKE1")
