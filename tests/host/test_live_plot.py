"""``--plot-live``: the live view gets every row of a real run, off-screen (Agg), and a view
that falls behind never holds the run up."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import numpy as np
from mamr_host import cli, live_plot
from mamr_host.live_plot import LivePlot
from mamr_host.runlog import data_rows, read_run_log, sample_rows
from mamr_host.stream import StreamConfig, Streamer

SPEC = str(Path(__file__).parents[2] / "codegen" / "mamr_codegen" / "specs" / "paper.toml")


def _track(path, n=80, lost=(10, 11)):
    lines = ["t,x,y,theta,valid"]
    for i in range(n):
        lines.append(f"{i * 0.01:.2f},{-0.2 + 0.003 * i:.4f},{0.6 - 0.002 * i:.4f},"
                     f"{0.1 * i:.2f},{0 if i in lost else 1}")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_stream_over_a_pty_draws_every_row_it_logs(vb, tmp_path):
    log, png = tmp_path / "run.csv", tmp_path / "live.png"
    live = LivePlot("test", goal=(2.3, 0.0, 0.0), backend="agg")
    cfg = StreamConfig(port=f"pty:{vb.path}", source=f"replay:{_track(tmp_path / 't.csv')}",
                       log_path=str(log), goal=(2.3, 0.0, 0.0), on_row=live.feed)
    r = Streamer(cfg).run()
    res = live.finish(save=str(png))
    live.join(10)
    assert r.stop_acked and "error" not in res, res
    _meta, rows = read_run_log(log)
    d = sample_rows(rows)
    assert res["rows"] == len(d["t"]) == r.poses_sent and res["dropped"] == 0
    ok = d["valid"] == 1
    # the path on the figure is the log's valid poses, point for point (the 2 lost frames, and
    # any "stale" invalid pose a host stall > 50 ms adds on a busy machine, left out)
    assert res["path_points"] == int(ok.sum()) == 78
    assert np.allclose(res["path_x"], d["x"][ok]) and np.allclose(res["path_y"], d["y"][ok])
    # the brake traces hold the rows the board answered; the modes are the log's, in order
    answered = np.array([m != "" for m in d["mode"]])
    assert res["brake_points"] == int(answered.sum()) > 0
    assert res["modes"] == list(dict.fromkeys(m for m in d["mode"] if m))
    assert res["draws"] >= 1 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_stalled_view_never_blocks_the_feed(monkeypatch):
    monkeypatch.setattr(live_plot, "QUEUE_BATCHES", 2)
    monkeypatch.setattr(live_plot, "SEND_INTERVAL", 0.0)
    monkeypatch.setattr(live_plot, "MAX_BACKLOG", 1000)
    live = LivePlot("stalled", backend="agg")
    os.kill(live._proc.pid, signal.SIGSTOP)  # the view stops taking anything
    try:
        for i in range(20_000):
            live.feed({"t": i * 0.01, "x": 0.001 * i, "y": 0.0, "theta": 0.0, "valid": 1,
                       "mode": "ALIGN", "brake1": 0, "brake2": 1, "drive": 4.5})
    finally:
        os.kill(live._proc.pid, signal.SIGCONT)
    # every row was taken at once; those beyond the backlog while the view stood still are
    # counted as dropped, the rest reach the figure
    assert live.rows_fed == 20_000 and live.dropped > 0
    res = live.finish()
    live.join(10)
    assert res["rows"] == 20_000 - live.dropped and res["dropped"] == live.dropped


def test_sim_plot_live_saves_the_last_frame_with_every_row(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MPLBACKEND", "agg")
    png, log = tmp_path / "live.svg", tmp_path / "sim.csv"
    code = cli.main(["sim", "--duration", "6", "--plot-live", str(png), "--log", str(log)])
    err = capsys.readouterr().err
    _meta, rows = read_run_log(log)
    n = int(data_rows(rows).sum())
    assert code == 1 and n == 601  # 6 s at 100 Hz, not parked yet: exit 1 as documented
    assert f"live view: {n} rows" in err and "<svg" in png.read_text()


def test_stream_plot_live_on_the_command_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MPLBACKEND", "agg")
    png, log = tmp_path / "s.png", tmp_path / "s.csv"
    code = cli.main(["stream", "--port", "sil:", "--source", "sim?c0=-0.2,0.6,0", "--goal",
                     "2.3,0,0", "--duration", "1.5", "--quiet", "--plot-live", str(png),
                     "--log", str(log)])
    err = capsys.readouterr().err
    _meta, rows = read_run_log(log)
    assert code == 0 and f"live view: {int(data_rows(rows).sum())} rows" in err
    assert png.stat().st_size > 1000


def test_plot_live_without_a_file_draws_and_saves_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MPLBACKEND", "agg")
    monkeypatch.chdir(tmp_path)
    assert cli.main(["sim", "--duration", "2", "--plot-live"]) == 1
    err = capsys.readouterr().err
    assert "live view: 201 rows" in err and "saved" not in err and not list(tmp_path.iterdir())


def test_plot_live_is_refused_with_compare(capsys):
    assert cli.main(["sim", "--compare", SPEC, SPEC, "--plot-live"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--plot-live draws one run" in err[0]


def test_a_view_that_cannot_start_is_reported_and_the_run_goes_on():
    warnings = []
    live = LivePlot("broken", backend="no_such_backend", warn=warnings.append)
    live._proc.join(60)  # the view fails at once: its backend does not exist
    for i in range(10):
        live.feed({"t": i * 0.01, "x": 0.0, "y": 0.0, "theta": 0.0, "valid": 1})
        live._last_put = 0.0  # the next feed tries to send at once
    res = live.finish()
    live.join(5)
    assert len(warnings) == 1 and "no_such_backend" in warnings[0]
    assert "error" in res and live.rows_fed == 10
