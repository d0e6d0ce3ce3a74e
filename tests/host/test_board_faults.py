"""What the host shows of the board's faults: INFO decoded for `mamr-host info`, NAK FAULT
explained, the stream's status line. (The faults themselves are raised on the AVR image in
tests/reliability/test_faults.py.)"""

from __future__ import annotations

from mamr_host import protocol as P
from mamr_host.board_client import BoardNak, _info, fault_warnings, flag_names


def _info_frame(**over) -> P.Frame:
    fields = {"fw_version": 0x0100, "protocol_version": P.definition.PROTOCOL_VERSION,
              "protocol_hash": 1, "lut_spec_hash": 2, "eeprom_status": 0, "mode": 1,
              "param_count": len(P.definition.PARAMS), "faults": 0, "reset_flags": 0,
              "protection": 0, "bus_recoveries": 0, "uart_overruns": 0,
              "uart_frame_errors": 0, "law_id": 0, **over}
    raw = P.encode_frame("INFO", 7, **fields)
    return P.FrameReader().feed(raw)[0]


def test_info_names_faults_reset_cause_and_protection():
    fault = {n: v for n, v, _d in P.enum("FAULT").values}
    info = _info(_info_frame(faults=fault["DRIVE"] | fault["BUS"], reset_flags=0x08,
                             protection=1, bus_recoveries=3, uart_overruns=2), 0.0, False)
    d = info.as_dict()
    assert d["faults"] == "DRIVE,BUS" and d["reset_cause"] == "WATCHDOG"
    assert d["protection"] == "PCA_OE" and d["bus_recoveries"] == 3 and d["uart_overruns"] == 2
    warnings = fault_warnings(info)
    assert len(warnings) == 1 and "DRIVE, BUS" in warnings[0] and "clear-faults" in warnings[0]


def test_an_unprotected_board_is_warned_about_only_on_hardware():
    info = _info(_info_frame(), 0.0, False)
    assert info.as_dict()["reset_cause"] == "unknown" and info.as_dict()["faults"] == "none"
    assert any("OE wire" in w for w in fault_warnings(info, hardware=True))
    assert fault_warnings(info, hardware=False) == []


def test_unknown_bits_are_shown_not_dropped():
    assert flag_names("FAULT", 0x81) == ["DRIVE", "?0x80"]


def test_nak_fault_says_what_to_do():
    from mamr_host.board_client import _NAK_HINTS

    err = BoardNak("START", "FAULT", _NAK_HINTS["FAULT"])
    assert "mamr-host info" in str(err) and "clear-faults" in str(err)
