"""The stream's stateful parts on their own: rows joined with telemetry, START arming, the
capture clock and the link health (status line, counters, warnings)."""

from __future__ import annotations

import pytest
from mamr_host import protocol as P
from mamr_host.errors import UserError
from mamr_host.stream import StreamConfig, StreamResult
from mamr_host.stream_parts import CaptureClock, LinkHealth, RowJoiner, StartArming
from mamr_host.wire import Telemetry


def _cells(f, t_recv, lat):
    return {"mode": "ALIGN", "latency_ms": lat}


def test_rows_leave_in_send_order_joined_or_given_up():
    j, out = RowJoiner(), []
    j.sent(1, {"seq": 1}, True, t_send=0.00)
    j.sent(2, {"seq": 2}, False, t_send=0.01)  # invalid: no telemetry will come
    j.sent(3, {"seq": 3}, True, t_send=0.02)
    j.telemetry({"pose_seq": 3}, 0.025, _cells)  # out of order: held behind seq 1
    j.flush(out.append, force_before=-1.0)
    assert out == [] and j.waiting
    j.telemetry({"pose_seq": 1}, 0.004, _cells)
    j.telemetry({"pose_seq": 99}, 0.03, _cells)  # nobody's: ignored
    j.flush(out.append, force_before=-1.0)
    assert [r["seq"] for r in out] == [1, 2, 3] and j.joined == 2 and j.lost == 0
    assert [round(v, 6) for v in j.latencies] == [5.0, 4.0] and not j.waiting


def test_a_row_whose_telemetry_never_comes_is_written_bare_after_the_timeout():
    j, out = RowJoiner(), []
    j.sent(1, {"seq": 1}, True, t_send=0.0)
    j.flush(out.append, force_before=-1.0)
    assert out == []
    j.flush(out.append, force_before=0.5)
    assert out == [{"seq": 1, "reason": "no telemetry"}] and j.lost == 1
    j.telemetry({"pose_seq": 1}, 0.6, _cells)  # too late: its row is gone
    assert j.joined == 0


class _Client:
    class link:
        url = "sil:"

    def __init__(self):
        self.sent = 0

    def send(self, name):
        self.sent += 1
        return 40 + self.sent


def _answer(name, seq, msg="START", reason=0):
    fields = {"msg_id": P.message_by_name(msg).id, "msg_seq": seq}
    if name == "NAK":
        fields["reason"] = reason
    return P.Frame(P.message_by_name(name), 0, fields)


def test_start_is_resent_until_acknowledged_then_reported():
    a, c = StartArming(retry=0.3, tries=5), _Client()
    a.send(c, 0.0)
    assert c.sent == 0  # nothing owed
    a.owe("START (ACK)")
    a.send(c, 0.0)
    a.send(c, 0.1)  # not yet due
    a.send(c, 0.4)  # due: a second one
    assert c.sent == 2
    assert a.answer(_answer("ACK", 41)) is None  # the first one's late ACK
    assert a.answer(_answer("ACK", 42, msg="STOP")) is None
    assert a.answer(_answer("ACK", 42)) == ("ack", "START (ACK)") and a.owed is None


def test_start_gives_up_by_name_and_a_nak_says_why():
    a, c = StartArming(retry=0.1, tries=2), _Client()
    a.owe("START")
    for t in (0.0, 0.2):
        a.send(c, t)
    with pytest.raises(UserError, match="START not acknowledged after 2 tries on sil:"):
        a.send(c, 0.4)
    a.owe("START")
    a.send(c, 1.0)
    fault = P.enum_value("NAK_REASON", "FAULT")
    assert a.answer(_answer("NAK", c.sent + 40, reason=fault)) == ("nak", "FAULT")


def test_capture_times_map_onto_a_counter_that_only_moves_forward():
    c = CaptureClock(start_us=1000, restart_gap_us=1000)
    assert c.stamp(50.0, True) == 1000
    assert c.stamp(50.25, True) == 251_000
    assert c.stamp(50.1, False) == 101_000  # an invalid pose moves nothing forward
    assert c.stamp(3.0, True) == 252_000  # the bridge restarted: just after the last one
    assert c.stamp(3.5, True) == 752_000  # and counting from there
    big = CaptureClock(start_us=0)
    assert big.stamp(0.0, True) == 0 and big.stamp(4295.0, True) == 4_295_000_000 - 2**32


def _tel(**counters):
    return Telemetry(t=0.0, pose_seq=1, mode="ALIGN", brake1=1, brake2=0, drive=1.5, F=0.25,
                     e_x=0.1, e_y=-0.2, e_theta=3.0, de_theta=0.0, counters=counters)


def _health(**cfg):
    said, events = [], []
    c = StreamConfig(port="sil:", source="sim", log_path="-", **cfg)
    h = LinkHealth(c, status=said.append, warn=said.append, warnings=[])
    h.log_to(lambda text, t: events.append(text), t0=0.0)
    return h, said, events


def test_a_counter_that_rises_is_warned_once_per_repeat_and_logged():
    h, said, events = _health(warn_repeat=60.0)
    h.telemetry(_tel(crc_errors=0), outputs=1)
    h.telemetry(_tel(crc_errors=2), outputs=1)
    h.telemetry(_tel(crc_errors=3), outputs=1)  # same kind within warn_repeat: not repeated
    assert said == ["board counter crc_errors rose 0 -> 2"] == h.warnings
    assert events == ["warning: board counter crc_errors rose 0 -> 2"]
    assert h.counters == {"crc_errors": 3}


def test_the_status_line_shows_the_last_pose_and_telemetry_and_warns_of_silence():
    h, said, _ = _health(silent_warn=-1.0)  # any silence is too long
    rows = RowJoiner()
    h.source_pose(False, "stale: no frame for 50 ms")
    h.sent(0.0, None)
    h.sent(0.0, (0.5, -0.25, 12.0))
    h.telemetry(_tel(crc_errors=4), outputs=0b01)
    h.status_line("ALIGN", StreamResult("-", poses_sent=2, valid_sent=1), rows, nominal=None)
    line = said[0]
    assert "ALIGN" in line and "x  0.500 y -0.250 m theta   12.0 deg" in line
    assert "e_y -0.200 m e_theta    3.0 deg F  0.250" in line and "brakes 1 0" in line
    assert "invalid 1" in line and "crc 4" in line
    assert said[1].startswith("no valid pose from the source") and "stale: no frame" in said[1]
