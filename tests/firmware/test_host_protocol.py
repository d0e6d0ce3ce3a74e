"""Host protocol mirror: COBS, CRC, pack/unpack, stream reassembly."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mamr_codegen import protocol as P
from mamr_host import protocol as proto


def _field_values(msg):
    def limits(t):
        bits = P.TYPES[t][1] * 8
        return (0, 2**bits - 1) if t.startswith("u") else (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1)

    return st.fixed_dictionaries({f.name: st.integers(*limits(f.type)) for f in msg.fields})


@st.composite
def frames(draw):
    msg = draw(st.sampled_from(P.MESSAGES))
    return msg, draw(st.integers(0, 0xFFFF)), draw(_field_values(msg))


@given(st.binary(max_size=600))
def test_cobs_round_trip_and_no_zeros(data):
    enc = proto.cobs_encode(data)
    assert 0 not in enc
    assert len(enc) <= len(data) + len(data) // 254 + 1
    assert proto.cobs_decode(enc) == data


@given(frames())
def test_frame_round_trip(frame):
    msg, seq, fields = frame
    raw = proto.encode_frame(msg.name, seq, **fields)
    assert raw[-1] == 0 and 0 not in raw[:-1]
    got = proto.decode_frame(raw)
    assert (got.name, got.seq, got.fields) == (msg.name, seq, fields)


@given(frames(), st.data())
def test_any_single_byte_corruption_is_detected(frame, data):
    msg, seq, fields = frame
    payload = bytearray(proto.encode_payload(msg.name, seq, **fields))
    i = data.draw(st.integers(0, len(payload) - 1))
    payload[i] ^= data.draw(st.integers(1, 255))
    reader = proto.FrameReader()
    # A CRC-16 catches every error burst of up to 16 bits, so this frame can never pass.
    assert reader.feed(proto.cobs_encode(bytes(payload)) + b"\0") == []
    assert reader.crc_errors == 1


def test_reader_resynchronises_after_garbage():
    good = proto.encode_frame("STOP", 5)
    reader = proto.FrameReader()
    frames_ = reader.feed(b"\x13\x37garbage\x00" + good + b"\x00\x00" + good)
    assert [f.seq for f in frames_] == [5, 5]
    assert reader.framing_errors == 1


def test_pack_names_field_and_range():
    with pytest.raises(proto.ProtocolError, match=r"POSE.valid: expected an integer in \[0, 255\]"):
        proto.encode_frame("POSE", 1, t_us=0, x_um=0, y_um=0, yaw_bam=0, valid=256)
    with pytest.raises(proto.ProtocolError, match="missing fields"):
        proto.encode_frame("POSE", 1, t_us=0)
    with pytest.raises(proto.ProtocolError, match="unknown message"):
        proto.message_by_name("TELEPORT")


def test_lookups():
    assert proto.param_by_name("kp_x_mN_per_m").id == 1
    assert proto.enum_name("MODE", proto.enum_value("MODE", "PARKED")) == "PARKED"
    assert proto.enum_name("MODE", 200) == "?200"


def _telemetry(seq: int, **over) -> dict:
    full = proto.message_by_name("TELEMETRY")
    fields = {f.name: 0 for f in full.fields}
    fields.update(pose_seq=seq, mode=3, drive_mN=4500, e_y_um=-300_000, **over)
    return fields


def test_reader_completes_compact_telemetry_from_the_last_full_one():
    compact = proto.message_by_name("TELEMETRY_COMPACT")
    head = [f.name for f in compact.fields]
    first = _telemetry(1, crc_errors=3, pose_rejects=7, halt_reason=0, attempts=2)
    later = _telemetry(2, e_x_um=123, compute_us=250)
    reader = proto.FrameReader()
    out = reader.feed(proto.encode_frame("TELEMETRY", 10, **first) +
                      proto.encode_frame("TELEMETRY_COMPACT", 11,
                                         **{k: later[k] for k in head}))
    assert [(f.name, f.seq, f.compact) for f in out] == [("TELEMETRY", 10, False),
                                                         ("TELEMETRY", 11, True)]
    # the head is the compact frame's own, the tail the full one's, carried forward
    assert out[1].fields == {**{k: later[k] for k in head},
                             **{k: first[k] for k in first if k not in head}}
    assert out[1].fields["crc_errors"] == 3 and out[1].fields["attempts"] == 2


def test_compact_telemetry_before_any_full_one_carries_zeros():
    compact = proto.message_by_name("TELEMETRY_COMPACT")
    fields = {k: v for k, v in _telemetry(5).items() if k in {f.name for f in compact.fields}}
    (got,) = proto.FrameReader().feed(proto.encode_frame("TELEMETRY_COMPACT", 1, **fields))
    assert got.name == "TELEMETRY" and got.compact and got.fields["pose_rejects"] == 0
    # the stateless decoder gives the frame as it came
    assert proto.decode_frame(proto.encode_frame("TELEMETRY_COMPACT", 1, **fields)).name == \
        "TELEMETRY_COMPACT"
