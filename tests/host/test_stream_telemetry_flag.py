"""Stream logs say which rows carry telemetry: ``telemetry`` is 0/1 on every row (never blank),
0 exactly where no control step answered the pose, and ``api.log_frame`` keeps the integer
columns integer (``Int64``, ``<NA>`` in those rows)."""

from __future__ import annotations

import pytest
from mamr_host import api
from mamr_host.stream import StreamConfig, Streamer


def stream_track(vb, tmp_path, n: int, invalid: tuple[int, ...]):
    """Stream n poses 10 ms apart along y = 0.6 to the virtual board, those in ``invalid``
    marked invalid; returns the run log's path."""
    track = tmp_path / "t.csv"
    lines = ["t,x,y,theta,valid"] + [
        f"{i * 0.01:.2f},{-0.2 + 0.002 * i:.4f},0.6,0,{0 if i in invalid else 1}"
        for i in range(n)]
    track.write_text("\n".join(lines) + "\n")
    log = tmp_path / "run.csv"
    Streamer(StreamConfig(port=f"pty:{vb.path}", source=f"replay:{track}", log_path=str(log),
                          goal=(2.3, 0.0, 0.0))).run()
    return log


def test_invalid_poses_are_flagged_and_stay_typed(vb, tmp_path):
    pd = pytest.importorskip("pandas")
    log = stream_track(vb, tmp_path, 50, (5, 6, 30))
    plain = pd.read_csv(log)  # no options: the flag is an integer column with no blanks
    assert str(plain["telemetry"].dtype) == "int64"
    assert ((plain["telemetry"] == 0) == (plain["valid"] == 0)).all()  # only invalid ones here
    assert plain.loc[plain.telemetry == 0, "brake1"].isna().all()
    df = api.log_frame(log)
    assert str(df["brake1"].dtype) == str(df["law_out_raw"].dtype) == "Int64"
    got = (df.valid == 1) & (df.reason.fillna("").astype(str) != "no telemetry")
    assert ((df.telemetry == 1) == got).all() and int(df.telemetry.sum()) >= 40
    answered = df[df.telemetry == 1]
    assert answered["brake1"].notna().all() and answered["ctrl_mode"].ne("").all()
    assert df.loc[df.telemetry == 0, "brake1"].isna().all()
    assert df.attrs["meta"]["columns"]["telemetry"]["type"] == "int"


def test_rows_say_whether_their_counters_came_with_them(vb, tmp_path):
    """``full_telemetry`` marks the rows whose TELEMETRY was the full one: the first answer,
    every answer after a counter rose (an invalid pose is counted in pose_rejects), and at least
    every tenth (MAMR_TELEMETRY_FULL_EVERY); the others were TELEMETRY_COMPACT, whose counters
    the reader carried forward. Blank where no telemetry came."""
    pytest.importorskip("pandas")
    df = api.log_frame(stream_track(vb, tmp_path, 70, (12, 13, 40)))
    assert str(df["full_telemetry"].dtype) == "Int64"
    assert df.attrs["meta"]["columns"]["full_telemetry"]["unit"] == "0/1"
    assert df.loc[df.telemetry == 0, "full_telemetry"].isna().all()
    answered = df[df.telemetry == 1].reset_index(drop=True)
    full = answered["full_telemetry"].astype(int).tolist()
    assert set(full) == {0, 1} and full[0] == 1
    run = 0
    for f in full:  # never more than 9 compact ones in a row
        run = 0 if f else run + 1
        assert run < 10
    # the first answer after each counter rise is a full one, and it shows the rise
    rose = answered.index[answered["pose_rejects"].diff().fillna(0) > 0].tolist()
    assert len(rose) == 2  # 12-13 and 40 (rows 12 and 13 fall between the same two answers)
    assert all(full[i] == 1 for i in rose)
    # a compact row's counters are the last full row's
    for i, f in enumerate(full):
        if not f:
            last = max(j for j in range(i) if full[j])
            assert answered.loc[i, "pose_rejects"] == answered.loc[last, "pose_rejects"]
