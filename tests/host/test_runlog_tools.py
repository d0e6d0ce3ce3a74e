"""Run logs as the lab's tools read them: pandas on the CSV (header on line 1, typed columns,
no name shadowing a DataFrame method), the mcap reader on the MCAP (Foxglove's schemas,
wall-clock timestamps), the format decided by the extension, version-1 logs still read."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mamr_host.cli import main
from mamr_host.errors import UserError
from mamr_host.runlog import RunLogWriter, data_rows, events, read_run_log, sidecars

pd = pytest.importorskip("pandas")
DATA = Path(__file__).parent / "data"
INT_COLUMNS = ("brake1", "brake2", "valid")


@pytest.fixture(scope="module")
def sim_logs(tmp_path_factory):
    """One simulated run (free_x, 25 s: ALIGN then PARKED) as CSV and as MCAP."""
    d = tmp_path_factory.mktemp("sim")
    before = time.time_ns()
    for name in ("run.csv", "run.mcap"):
        assert main(["sim", "--scenario", "free_x", "--duration", "25", "--log",
                     str(d / name)]) in (0, 1)
    return d, before, time.time_ns()


def test_pandas_reads_the_csv_as_is_with_integer_columns(sim_logs):
    d, _, _ = sim_logs
    df = pd.read_csv(d / "run.csv")  # no options: the header is line 1, nothing to skip
    assert list(df.columns[:5]) == ["t", "x", "y", "theta", "ctrl_mode"]
    for c in INT_COLUMNS:
        assert df[c].dtype == np.int64, c
    assert df["t"].is_monotonic_increasing and len(df) == 2501
    shadowing = [c for c in df.columns if hasattr(pd.DataFrame, c)]
    assert shadowing == [], shadowing  # df.mode etc. stay methods; every column is df.<name>
    assert set(df["ctrl_mode"]) == {"ALIGN", "PARKED"}
    ev = pd.read_csv(sidecars(d / "run.csv")[1])
    assert list(ev.columns) == ["t", "level", "event"] and ev["t"].is_monotonic_increasing
    assert list(ev["event"]) == ["mode ALIGN -> PARKED"]
    assert df["t"].searchsorted(ev["t"][0]) > 0  # inside the run, at the row where it changed


def test_sim_metadata_has_units_types_and_the_wall_clock(sim_logs):
    d, before, after = sim_logs
    meta = json.loads(sidecars(d / "run.csv")[0].read_text())
    cols = meta["columns"]
    assert (cols["t"]["unit"], cols["theta"]["unit"], cols["drive"]["unit"]) == ("s", "deg", "N")
    assert {c for c, info in cols.items() if info["type"] == "int"} == set(INT_COLUMNS)
    assert before <= meta["start_time_unix_ns"] <= after
    assert meta["source"] == "sim:sil" and meta["mamr-run-log"] == 2


def test_mcap_has_foxglove_schemas_and_wall_clock_timestamps(sim_logs):
    from mcap.reader import make_reader

    d, before, after = sim_logs
    with open(d / "run.mcap", "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert topics == {"/mamr/run": "mamr.RunRow", "/mamr/pose": "foxglove.PoseInFrame",
                          "/tf": "foxglove.FrameTransform", "/mamr/event": "foxglove.Log"}
        assert all(summary.schemas[c.schema_id].encoding == "jsonschema"
                   for c in summary.channels.values())
        by_topic: dict[str, list] = {}
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            by_topic.setdefault(channel.topic, []).append((message.log_time,
                                                           json.loads(message.data)))
    start = by_topic["/mamr/run"][0][0]
    assert before <= start <= after  # 2026, not 1970
    for topic, msgs in by_topic.items():
        times = [ns for ns, _ in msgs]
        assert times == sorted(times), topic  # never backwards
    pose_ns, pose = by_topic["/mamr/pose"][-1]
    assert pose["frame_id"] == "world"
    assert pose["timestamp"]["sec"] * 10**9 + pose["timestamp"]["nsec"] == pose_ns
    assert pose_ns - start == 25 * 10**9
    q = pose["pose"]["orientation"]
    row = by_topic["/mamr/run"][-1][1]
    assert math.degrees(2 * math.atan2(q["z"], q["w"])) == pytest.approx(row["theta"], abs=1e-9)
    assert isinstance(row["brake1"], int) and row["ctrl_mode"] == "PARKED"
    tf = by_topic["/tf"][-1][1]
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("world", "mamr")
    (log_ns, log), = by_topic["/mamr/event"]
    assert log["message"] == "mode ALIGN -> PARKED" and log["level"] == 2  # INFO
    assert start < log_ns < pose_ns


def test_format_is_the_extension_and_no_empty_file_without_mcap(tmp_path):
    with pytest.raises(UserError, match=r"mcap needs a \.mcap file"):
        RunLogWriter(tmp_path / "x.csv", {}, [], fmt="mcap")
    assert not (tmp_path / "x.csv").exists()
    code = ("import sys; sys.modules['mcap'] = None; sys.modules['mcap.writer'] = None\n"
            "from mamr_host.runlog import RunLogWriter\n"
            f"RunLogWriter({str(tmp_path / 'y.mcap')!r}, {{}}, [])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert "needs the mcap package" in out.stderr
    assert not (tmp_path / "y.mcap").exists()  # refused before any file was made


def test_event_times_never_go_back_and_int_cells_stay_int(tmp_path):
    path = tmp_path / "s.csv"
    with RunLogWriter(path, {}, ["seq", "valid"]) as w:
        w.write_row({"t": 0.0, "x": 0.0, "y": 0.0, "theta": 0.0, "brake1": 1.0, "seq": 1,
                     "valid": True})
        w.event("mode IDLE -> ALIGN", 0.05)  # a receive time, ahead of the row sent next
        w.write_row({"t": 0.01, "x": 0.0, "y": 0.0, "theta": 0.0, "brake1": 0, "seq": 2,
                     "valid": 1})
        w.event("warning: rate low")  # no time: the last row's, which is before 0.05
    text = path.read_text().splitlines()
    assert text[1].split(",")[5] == "1" and text[1].split(",")[-1] == "1"  # 1.0, True -> 1
    ev = sidecars(path)[1].read_text().splitlines()
    assert ev[1:] == ["0.05,info,mode IDLE -> ALIGN", "0.05,warning,warning: rate low"]


def test_version_1_logs_are_still_read(tmp_path):
    for name in ("v1_log.csv", "v1_log.mcap"):
        meta, rows = read_run_log(DATA / name)
        assert meta["mamr-run-log"] == 1 and meta["kind"] == "stream"
        mask = data_rows(rows)
        assert list(rows["seq"][mask]) == [0, 1, 2, 3, 4, 5] and rows["mode"][0] == "ALIGN"
        assert events(rows) == [(pytest.approx(0.035), "mode IDLE -> ALIGN")]
    from mamr_host.sources.replay import load_track

    new = tmp_path / "up.csv"
    assert main(["log", "convert", str(DATA / "v1_log.csv"), str(new)]) == 0
    track = load_track(new)  # a version-2 log replays as a version-1 log did
    assert len(track["t"]) == 6 and track["x"][0] == pytest.approx(-0.2)
