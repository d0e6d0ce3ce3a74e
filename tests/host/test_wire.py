"""mamr_host.wire: the host's one place for wire units, the POSE encoder, the TELEMETRY decoder,
the law output's scale, the counter names and the seq counter."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from mamr_codegen import protocol as definition
from mamr_host import pose as mamr_pose
from mamr_host import protocol, wire
from mamr_host.dynamics.sensor import PoseSample
from mamr_host.sources import Pose

ROOT = Path(__file__).resolve().parents[2]
finite = st.floats(-150.0, 150.0, allow_nan=False)
angle = st.floats(-50.0, 50.0, allow_nan=False)


@given(x=finite, y=finite, th=angle, t=st.floats(0, 5000, allow_nan=False))
def test_pose_encoder_rounds_as_the_engines_always_did(x, y, th, t):
    """Half-even rounding of um, rad/(2 pi) * 65536 modulo a turn; beyond the limit: invalid."""
    f = wire.sample_pose_fields(PoseSample(t=t, x=x, y=y, theta=th, t_arrival=t))
    x_um, y_um = int(round(x * 1e6)), int(round(y * 1e6))
    inside = max(abs(x_um), abs(y_um)) <= definition.POSE_LIMIT_UM
    assert f["valid"] == int(inside) and f["t_us"] == int(round(t * 1e6)) & 0xFFFFFFFF
    if inside:
        assert (f["x_um"], f["y_um"]) == (x_um, y_um)
        assert f["yaw_bam"] == int(round(th / (2 * math.pi) * 65536)) % 65536
    else:
        assert (f["x_um"], f["y_um"], f["yaw_bam"]) == (0, 0, 0)
    protocol.encode_frame("POSE", 1, **f)  # always packable


@given(th=st.floats(-720, 720, allow_nan=False))
def test_degrees_in_give_the_fuzz_seeds_rounding(th):
    got = wire.pose_fields(5, 0.1, 0.2, th, deg=True)["yaw_bam"]
    assert got == round(th / 360.0 * 65536) % 65536


@pytest.mark.parametrize("bad", [dict(valid=False), dict(x=math.nan), dict(theta=math.inf)])
def test_an_invalid_pose_goes_out_invalid_and_empty(bad):
    kw = {"x": 1.0, "y": 2.0, "theta": 0.5, "valid": True, **bad}
    f = wire.pose_fields(77, kw["x"], kw["y"], kw["theta"], kw["valid"])
    assert f == {"t_us": 77, "x_um": 0, "y_um": 0, "yaw_bam": 0, "valid": 0}


def test_a_source_pose_and_a_model_sample_are_one_type_and_encode_alike():
    assert PoseSample is Pose is mamr_pose.Pose  # the model's name for the one pose type
    p = Pose(1.5, 0.25, -0.5, 1.0)
    s = PoseSample(t=1.5, x=0.25, y=-0.5, theta=1.0, valid=True, t_arrival=1.6)
    assert p.yaw == p.theta == 1.0 and s.t_arrival == 1.6 and p.t_arrival is None
    assert wire.sample_pose_fields(p) == wire.sample_pose_fields(s)
    assert dataclasses.replace(s, t_arrival=None) == p  # the model only adds its arrival time


def test_telemetry_decodes_to_physical_units():
    fields = {f.name: 0 for f in protocol.message_by_name("TELEMETRY").fields}
    fields.update(mode=protocol.enum_value("MODE", "ALIGN"), outputs=2, drive_mN=-1500,
                  e_y_um=-250_000, e_theta_bam=-16384, de_theta_bam_s=8192,
                  **{wire.LAW_OUT_FIELD: 4096}, crc_errors=3, compute_us=290)
    raw = protocol.decode_frame(protocol.encode_frame("TELEMETRY", 9, **fields)).fields
    t = wire.decode_telemetry(2.0, raw, out_scale=16384)
    assert (t.mode, t.brake1, t.brake2, t.drive, t.e_y) == ("ALIGN", 0, 1, -1.5, -0.25)
    assert (t.e_theta, t.de_theta, t.F, t.law_out_raw) == (-90.0, 45.0, 0.25, 4096)
    assert t.counters["crc_errors"] == 3 and set(t.counters) == set(wire.TELEMETRY_COUNTERS)


def test_the_fuzzy_scale_is_the_generated_headers_without_reading_it():
    header = (ROOT / "firmware/include/mamr_lut_table.h").read_text()
    want = int(re.search(r"#define\s+MAMR_LUT_OUT_SCALE\s+(\d+)", header).group(1))
    assert wire.law_out_scale() == wire.law_out_scale("FUZZY") == want
    assert wire.law_out_scale("SMC") == 65536 / 360


def test_core_counters_are_the_c_structs_fields_in_order():
    text = (ROOT / "firmware/lib/mamr_core/mamr_core.h").read_text()
    body = text[:text.index("} mamr_counters_t;")].rsplit("typedef struct {", 1)[1]
    assert tuple(re.findall(r"uint16_t (\w+);", body)) == wire.CORE_COUNTERS
    telemetry = {f.name for f in protocol.message_by_name("TELEMETRY").fields}
    assert set(wire.TELEMETRY_COUNTERS) <= telemetry


def test_the_seq_counter_wraps_and_frames_carry_it():
    s = wire.FrameSender(first=0xFFFF)
    a, b = s.frame("STOP"), s.frame("STOP")
    assert [protocol.decode_frame(f).seq for f in (a, b)] == [0xFFFF, 0]
    assert wire.FrameSender(first=1).take() == 1
