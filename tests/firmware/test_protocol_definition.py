"""The one protocol definition: consistent, and its generated files are current."""

from __future__ import annotations

import configparser

from mamr_codegen import protocol as P
from mamr_codegen import protocol_emit as E
from mamr_host import protocol as proto
from mamr_host.firmware_build import ROOT


def test_definition_is_consistent():
    assert P.validate() == []


def test_committed_header_and_doc_are_current():
    # Fails when protocol.py changed without `python -m mamr_codegen.protocol`.
    for path, text in E.expected_files(ROOT).items():
        assert path.read_text() == text, f"{path} is stale: run python -m mamr_codegen.protocol"


def test_emission_is_deterministic_and_timestamp_free():
    first = E.emit_header()
    assert first == E.emit_header()
    assert first.startswith("/* DO NOT EDIT")
    assert "20" + "26" not in first  # no date sneaks in


def test_header_carries_hash_and_layout():
    text = E.emit_header()
    assert f"#define MAMR_PROTOCOL_HASH 0x{P.protocol_hash():08X}UL" in text
    for m in P.MESSAGES:
        assert f"#define MAMR_MSG_{m.name} 0x{m.id:02X}u" in text
        assert f"#define MAMR_MSG_{m.name}_LEN {m.body_len}u" in text


def test_hash_changes_with_a_layout_change(monkeypatch):
    before = P.protocol_hash()
    pose = P.MESSAGES[0]
    changed = P.Message(pose.name, pose.id, pose.direction, pose.doc, pose.fields[:-1])
    monkeypatch.setattr(P, "MESSAGES", (changed,) + P.MESSAGES[1:])
    assert P.protocol_hash() != before


def test_validate_names_the_culprit(monkeypatch):
    bad = P.Message("BOGUS", 0x01, P.H2R, "dup id", (P.Field("default", "u8", "", ""),))
    monkeypatch.setattr(P, "MESSAGES", P.MESSAGES + (bad,))
    problems = P.validate()
    assert "duplicate message id" in problems
    assert any("BOGUS.default" in p for p in problems)


def test_crc_check_value_on_both_sides(core_lib):
    from mamr_host.sil.hostcore import load_library

    assert proto.crc16(b"123456789") == P.CRC16_CHECK
    assert load_library(core_lib).mamr_crc16(b"123456789", 9) == P.CRC16_CHECK


def test_baud_is_documented_once_and_exact_at_16_mhz():
    cp = configparser.ConfigParser(interpolation=None)
    cp.read(ROOT / "platformio.ini")
    assert int(cp["env"]["monitor_speed"]) == P.DEFAULT_BAUD
    # UBRR = F_CPU / (16 * baud) - 1 must be an integer for a 0 % baud error.
    assert 16_000_000 % (16 * P.DEFAULT_BAUD) == 0


def test_bodies_fit_the_frame_buffers():
    assert max(m.body_len for m in P.MESSAGES) <= P.FRAME_MAX_BODY


def test_compact_telemetry_must_be_the_full_ones_head(monkeypatch):
    import dataclasses
    msgs = list(P.MESSAGES)
    i = next(k for k, m in enumerate(msgs) if m.name == "TELEMETRY_COMPACT")
    full = next(m for m in msgs if m.name == "TELEMETRY")
    # the first fields in another order: same size, but not the full body's head
    swapped = (full.fields[1], full.fields[0]) + full.fields[2:len(msgs[i].fields)]
    msgs[i] = dataclasses.replace(msgs[i], fields=swapped)
    monkeypatch.setattr(P, "MESSAGES", tuple(msgs))
    assert any("TELEMETRY_COMPACT: must be TELEMETRY's first fields" in p for p in P.validate())


def test_pose_sends_what_the_tracker_needs_before_the_position():
    pose = next(m for m in P.MESSAGES if m.name == "POSE")
    names = [f.name for f in pose.fields]
    assert names[:3] == ["t_us", "yaw_bam", "valid"] and set(names[3:]) == {"x_um", "y_um"}
