"""EXCITE on the real UNO image (simavr): the same frames give the SIL core's TELEMETRY frame for
frame, and the brake pins and the motor driver follow the commanded outputs.

A compressed brake-pulse schedule (drive on, brake 1 and brake 2 pulses, the drive reversed, a
command left to run out) is sent before the poses it applies to, exactly as
``mamr-host experiment --port`` sends it.
"""

from __future__ import annotations

import pytest
from mamr_host import protocol
from mamr_host.pil import PilBoard, PilHost, uno_pin
from mamr_host.sil.core import FirmwareCore

BRAKE1, BRAKE2 = uno_pin(5), uno_pin(6)
PERIOD_US = 10_000
BOOT_US = 50_000
# (pose index, brakes, drive mN, duration ms): each sent just before that pose
SCHEDULE = [(2, 3, 0, 60), (7, 0, 4000, 120), (19, 1, 4000, 40), (23, 0, 4000, 90),
            (32, 2, 4000, 40), (36, 0, -6000, 150), (51, 3, 0, 80)]
N_POSES = 70  # the last command runs out at pose 59: STOPPED
IGNORED = ("compute_us", "uart_overruns", "uart_frame_errors")  # the HAL's own figures


def frames():
    """The host's frames in order: (name, fields)."""
    out = [("SET_PARAM", {"param_id": protocol.param_by_name("excite_max_mN").id,
                          "value": 8000})]
    cmds = {k: (b, f, ms) for k, b, f, ms in SCHEDULE}
    for k in range(N_POSES):
        if k in cmds:
            b, f, ms = cmds[k]
            out.append(("EXCITE", {"brakes": b, "drive_mN": f, "duration_ms": ms}))
        x = 0.003 * k * k if k < 40 else 4.8 - 0.02 * (k - 40)
        out.append(("POSE", {"t_us": 1_000_000 + k * PERIOD_US, "x_um": round(x * 1000),
                             "y_um": 100 * k, "yaw_bam": (37 * k * k) % 65536, "valid": 1}))
    return out


def telemetry_only(fs):
    return [{k: v for k, v in f.fields.items() if k not in IGNORED}
            for f in fs if f.name == "TELEMETRY"]


def test_excite_on_the_avr_image_equals_sil_and_drives_the_pins(firmware_elfs):
    sil = FirmwareCore()
    reader = protocol.FrameReader()
    now, seq, sil_frames = 0, 0, []
    for name, fields in frames():
        now += 1_000 if name != "POSE" else PERIOD_US - 1_000
        sil.rx(protocol.encode_frame(name, seq, **fields), now)
        seq += 1
        sil_frames += reader.feed(sil.tx())
    pins = []
    with PilBoard(firmware_elfs["uno"]) as board:
        link = PilHost(board)
        link.step(BOOT_US)
        pil_frames = []
        for name, fields in frames():
            got = link.send(name, 1_000 if name != "POSE" else PERIOD_US - 1_000, **fields)
            pil_frames += got
            tel = [f for f in got if f.name == "TELEMETRY"]
            if tel:
                pins.append((tel[-1].fields["outputs"], board.pin_level(BRAKE1),
                             board.pin_level(BRAKE2), tel[-1].fields["drive_mN"],
                             link.mirror.motor(1)))
    sil_tel, pil_tel = telemetry_only(sil_frames), telemetry_only(pil_frames)
    assert len(sil_tel) == len(pil_tel) == N_POSES
    assert sil_tel == pil_tel
    modes = [protocol.enum_name("MODE", t["mode"]) for t in pil_tel]
    assert modes[:2] == ["IDLE", "IDLE"] and set(modes[2:59]) == {"EXCITE"}
    assert set(modes[59:]) == {"STOPPED"}
    assert [t["drive_mN"] for t in pil_tel[36:51]] == [-6000] * 15
    for bits, p1, p2, drive, duty in pins:
        assert (p1, p2) == (bits & 1, bits >> 1 & 1)
        assert (duty > 0) == (drive > 0) and (duty < 0) == (drive < 0)
    acks = [f for f in pil_frames if f.name in ("ACK", "NAK")]
    assert [f.name for f in acks] == ["ACK"] * (1 + len(SCHEDULE))
    assert pytest.approx(0.0) == pins[-1][4]  # stopped: no duty
