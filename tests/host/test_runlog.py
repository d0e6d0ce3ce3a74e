"""Run log writer and reader: header, metadata, flushing, truncation, events, MCAP."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from mamr_host.errors import UserError
from mamr_host.runlog import RunLogWriter, data_rows, events, read_run_log, sidecars

META = {"firmware": {"fw_version": "1.0"}, "spec_hash": "0x335109ED", "command": "mamr-host x",
        "parameters": {"kp_x_mN_per_m": 4000}}


def _row(i):
    return {"t": i * 0.01, "x": -0.2 + i * 1e-3, "y": 0.6, "theta": 1.5, "mode": "ALIGN",
            "brake1": i % 2, "brake2": 0, "drive": 4.0, "F": 0.25, "seq": i,
            "latency_ms": 1.25}


def test_roundtrip_header_metadata_and_columns(tmp_path):
    path = tmp_path / "run.csv"
    with RunLogWriter(path, META, ["seq", "latency_ms"]) as w:
        for i in range(5):
            w.write_row(_row(i))
        w.event("START (ACK)")
        w.write_row({**_row(5), "x": math.nan})
    lines = path.read_text().splitlines()
    assert lines[0].split(",")[:9] == ["t", "x", "y", "theta", "ctrl_mode", "brake1", "brake2",
                                       "drive", "F"]  # the header on line 1, nothing before it
    assert len(lines) == 7 and not any(line.startswith("#") for line in lines)
    meta_path, events_path = sidecars(path)
    assert json.loads(meta_path.read_text())["mamr-run-log"] == 2
    assert events_path.read_text().splitlines() == ["t,level,event", "0.04,info,START (ACK)"]
    meta, rows = read_run_log(path)
    assert meta["firmware"] == {"fw_version": "1.0"} and meta["parameters"]["kp_x_mN_per_m"] == 4000
    assert meta["columns"]["ctrl_mode"]["type"] == "str" and meta["columns"]["drive"]["unit"] == "N"
    assert len(rows["t"]) == 7
    mask = data_rows(rows)
    assert mask.sum() == 6 and events(rows) == [(pytest.approx(0.04), "START (ACK)")]
    assert list(rows["seq"][mask]) == [0, 1, 2, 3, 4, 5]
    assert rows["mode"][0] == "ALIGN" and rows["brake1"][1] == 1.0
    assert math.isnan(rows["x"][-1]) and rows["x"][4] == pytest.approx(-0.196)
    assert list(rows["t"]) == sorted(rows["t"])  # the event sits after the sample of its time


def test_unknown_column_is_refused(tmp_path):
    with RunLogWriter(tmp_path / "r.csv", {}, []) as w, \
            pytest.raises(ValueError, match="unknown column"):
        w.write_row({"t": 0, "speed": 3})


def test_every_line_is_on_disk_before_close(tmp_path):
    path = tmp_path / "live.csv"
    w = RunLogWriter(path, META, ["seq", "latency_ms"])
    for i in range(3):
        w.write_row(_row(i))
        _meta, rows = read_run_log(path)  # another process would see exactly this
        assert len(rows["t"]) == i + 1
    w.close()


def test_killed_writer_leaves_a_readable_log(tmp_path):
    path = tmp_path / "killed.csv"
    script = textwrap.dedent(f"""
        import os
        from mamr_host.runlog import RunLogWriter
        w = RunLogWriter({str(path)!r}, {{"command": "test"}}, ["seq"])
        for i in range(100):
            w.write_row({{"t": i * 0.01, "x": 0, "y": 0, "theta": 0, "mode": "ALIGN", "seq": i}})
        w._fh.write("1.00,0.5,0.")  # half a line, then die without closing anything
        w._fh.flush()
        os._exit(9)
    """)
    subprocess.run([sys.executable, "-c", script], check=False)
    meta, rows = read_run_log(path)
    assert meta["command"] == "test"
    assert list(rows["seq"]) == list(range(100))  # the torn line is dropped, nothing else


def test_bad_header_is_named(tmp_path):
    (tmp_path / "x.csv").write_text("# a: 1\ntime,x,y\n0,0,0\n")
    with pytest.raises(UserError, match="expected t,x,y,theta,ctrl_mode"):
        read_run_log(tmp_path / "x.csv")
    with pytest.raises(UserError, match="not found"):
        read_run_log(tmp_path / "none.csv")


def test_unwritable_path_is_a_user_error(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(UserError, match="cannot create"):
        RunLogWriter(tmp_path / "file" / "r.csv", {}, [])  # a file where a folder should be


def test_mcap_roundtrip(tmp_path):
    pytest.importorskip("mcap")
    path = tmp_path / "run.mcap"
    with RunLogWriter(path, META, ["seq", "latency_ms"]) as w:
        for i in range(4):
            w.write_row(_row(i))
        w.event("mode ALIGN -> PARKED")
    meta, rows = read_run_log(path)
    assert meta["spec_hash"] == "0x335109ED"
    mask = data_rows(rows)
    assert list(rows["seq"][mask]) == [0, 1, 2, 3]
    assert np.allclose(rows["x"][mask], [-0.2, -0.199, -0.198, -0.197])
    assert events(rows)[0][1] == "mode ALIGN -> PARKED"


def test_a_full_disk_is_one_user_error_and_keeps_what_was_written(tmp_path):
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full on this system")
    with pytest.raises(UserError, match=r"run log /dev/full: disk full \(No space left"):
        RunLogWriter("/dev/full", META, [])
    # Mid-run: the first failing flush becomes the error; later writes repeat it, close is quiet.
    path = tmp_path / "r.csv"
    w = RunLogWriter(path, META, ["seq", "latency_ms"])
    w.write_row(_row(0))
    real = w._fh
    w._fh = open("/dev/full", "w", encoding="utf-8")  # noqa: SIM115 - the disk fills up here
    w._csv = __import__("csv").writer(w._fh, lineterminator="\n")
    with pytest.raises(UserError, match="disk full"):
        w.write_row(_row(1))
    with pytest.raises(UserError, match="disk full"):
        w.event("STOP (ACK)")
    w.close()
    real.close()
    _meta, rows = read_run_log(path)
    assert list(rows["seq"]) == [0]
