"""The C frame codec against the host's: byte-identical encoding, decoding of host frames, and
garbage that never crashes the core or moves an output."""

from __future__ import annotations

import ctypes

from hypothesis import given, settings
from hypothesis import strategies as st

from mamr_codegen import protocol as P
from mamr_host import protocol as proto
from mamr_host.sil.hostcore import HostCore, load_library

from core_host import CoreHost, mode


@given(st.integers(0, 255), st.integers(0, 0xFFFF), st.binary(max_size=P.FRAME_MAX_BODY))
def test_c_encoder_matches_host_encoder(core_lib, msg_id, seq, body):
    lib = load_library(core_lib)
    out = ctypes.create_string_buffer(128)
    n = lib.mamr_frame_encode(out, 128, msg_id, seq, body, len(body))
    head = bytes([msg_id]) + seq.to_bytes(2, "little") + body
    want = proto.cobs_encode(head + proto.crc16(head).to_bytes(2, "little")) + b"\0"
    assert out.raw[:n] == want


def test_c_encoder_refuses_small_buffers_and_long_bodies(core_lib):
    lib = load_library(core_lib)
    out = ctypes.create_string_buffer(128)
    assert lib.mamr_frame_encode(out, 6, 1, 1, b"abcd", 4) == 0
    assert lib.mamr_frame_encode(out, 128, 1, 1, b"x" * 49, 49) == 0


@given(st.integers(0, 0xFFFF), st.integers(0, 255))
def test_core_decodes_host_frames_and_echoes_seq(core_lib, seq, param_id):
    core = HostCore(core_lib)
    core.rx(proto.encode_frame("GET_PARAM", seq, param_id=param_id), 0)
    (reply,) = proto.FrameReader().feed(core.tx())
    if param_id < len(P.PARAMS):
        assert reply.name == "PARAM" and reply.fields["param_id"] == param_id
    else:
        assert reply.name == "NAK" and reply.fields["msg_seq"] == seq
        assert reply.fields["reason"] == proto.enum_value("NAK_REASON", "BAD_PARAM_ID")


@given(st.lists(st.binary(max_size=80), max_size=12))
@settings(max_examples=300)
def test_random_bytes_never_move_an_output(core_lib, chunks):
    core = HostCore(core_lib)
    for i, chunk in enumerate(chunks):
        core.rx(chunk, i * 1000)
        core.poll(i * 1000 + 500)
        core.tx()
        out = core.outputs()
        assert (out.brake1, out.brake2, out.drive_mN, out.mode) == (0, 0, 0, mode("IDLE"))


@given(st.binary(min_size=1, max_size=200))
@settings(max_examples=300)
def test_garbage_while_driving_changes_nothing(core_lib, garbage):
    link = CoreHost(HostCore(core_lib))
    link.send("START")
    link.pose(-500_000, 300_000, 0)
    before = link.core.outputs()
    if proto.FrameReader().feed(garbage + b"\0"):
        return  # hypothesis built a valid frame; that is not garbage
    link.core.rx(garbage + b"\0", link.now_us + 100)
    assert link.core.outputs() == before
    assert link.core.steps == 1


def test_errors_are_counted_by_kind(link):
    good = bytearray(proto.encode_payload("INFO_REQ", 3))
    bad_crc = bytes(good[:-1]) + bytes([good[-1] ^ 1])
    link.core.rx(proto.cobs_encode(bad_crc) + b"\0", 0)                 # CRC
    link.core.rx(b"\x05ab\0", 0)                                         # truncated COBS block
    link.core.rx(proto.cobs_encode(b"\x07\x01") + b"\0", 0)             # too short
    link.core.rx(b"\xff" + b"\x01" * 254 + b"\0", 0)                     # too long
    link.core.rx(proto.encode_frame("TELEMETRY", 9, **{f.name: 0 for f in
                                    proto.message_by_name("TELEMETRY").fields}), 0)  # wrong way
    c = link.core.counters()
    assert (c["crc_errors"], c["framing_errors"], c["unknown_msgs"]) == (1, 3, 1)
    (nak,) = link.drain()
    assert nak.name == "NAK"
    assert nak.fields["reason"] == proto.enum_value("NAK_REASON", "NOT_FOR_ROBOT")


def test_wrong_body_length_is_nakked(link):
    head = bytes([P.MESSAGES[0].id]) + (7).to_bytes(2, "little") + b"\x00" * 3
    link.core.rx(proto.cobs_encode(head + proto.crc16(head).to_bytes(2, "little")) + b"\0", 0)
    (nak,) = link.drain()
    assert nak.fields == {"msg_id": 1, "msg_seq": 7,
                          "reason": proto.enum_value("NAK_REASON", "BAD_LENGTH")}


def test_frames_split_anywhere_still_decode(link):
    raw = proto.encode_frame("INFO_REQ", 11) * 3
    for i in range(len(raw)):
        link.core.rx(raw[i:i + 1], 0)
    infos = link.drain()
    assert [f.name for f in infos] == ["INFO"] * 3


def test_tx_drains_in_small_pieces(link):
    for _ in range(3):
        link.core.rx(proto.encode_frame("INFO_REQ", 1), 0)
    pieces = b"".join(iter(lambda: link.core.tx(cap=5), b""))
    assert [f.name for f in proto.FrameReader().feed(pieces)] == ["INFO"] * 3
