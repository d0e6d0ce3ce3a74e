"""The stream loop in-process, against the SIL firmware on a pty (or in-process ``sil:``)."""

from __future__ import annotations

import math
import threading

import numpy as np
from mamr_host.board_client import BoardClient
from mamr_host.link import open_link
from mamr_host.runlog import events, read_run_log, sample_rows
from mamr_host.stream import StreamConfig, Streamer


def _track(path, n=60, lost=(10, 11), nan_at=20):
    lines = ["t,x,y,theta,valid"]
    for i in range(n):
        x = "nan" if i == nan_at else f"{-0.2 + 0.002 * i:.4f}"
        lines.append(f"{i * 0.01:.2f},{x},{0.6 - 0.001 * i:.4f},{0.1 * i:.2f},"
                     f"{0 if i in lost else 1}")
    path.write_text("\n".join(lines) + "\n")
    return path


def _mode_of(vb) -> str:
    with open_link(f"pty:{vb.path}") as link:
        return BoardClient(link).handshake().mode


def test_every_pose_sent_is_one_row_in_order_with_its_telemetry(vb, tmp_path):
    log = tmp_path / "run.csv"
    cfg = StreamConfig(port=f"pty:{vb.path}", source=f"replay:{_track(tmp_path / 't.csv')}",
                       log_path=str(log), goal=(2.3, 0.0, 0.0), command_line="mamr-host test")
    r = Streamer(cfg).run()
    assert r.ended_by == "source finished" and r.stop_acked
    meta, rows = read_run_log(log)
    assert meta["command"] == "mamr-host test" and meta["firmware"]["mode"] == "IDLE"
    assert meta["parameters"]["goal_x_um"] == 2_300_000 and meta["source"]["kind"] == "replay"
    everything = sample_rows(rows)
    assert list(everything["seq"]) == list(range(1, r.poses_sent + 1))
    # A host stalled > 50 ms on a busy machine adds "stale" invalid poses; all else is the track.
    recorded = np.array([not str(x).startswith("stale") for x in everything["reason"]])
    d = {k: v[recorded] for k, v in everything.items()}
    assert len(d["seq"]) == 60 and np.all(np.diff(d["t"]) >= 0)
    invalid = np.flatnonzero(d["valid"] == 0)
    assert list(invalid) == [10, 11, 20]  # two lost frames and the NaN one, never held
    assert set(d["reason"][invalid]) == {"lost tracking (recorded)", "NaN or inf in pose"}
    assert all(m == "" for m in d["mode"][invalid])  # no control step ran for them
    ok = d["valid"] == 1
    assert d["mode"][0] == "IDLE"  # START follows the first valid pose
    assert all(m == "ALIGN" for m in d["mode"][ok][1:]) and np.all(d["latency_ms"][ok] > 0)
    assert np.allclose(d["e_y"][ok], -d["y"][ok], atol=2e-6)  # telemetry joined to its pose
    texts = [e for _t, e in events(rows)]
    assert texts[0] == "START (ACK)" and "STOP (ACK)" in texts and texts[-1].startswith("end:")
    assert _mode_of(vb) == "STOPPED"


def test_a_silent_source_sends_invalid_poses_not_the_last_one(tmp_path, udp_bridge):
    cfg = StreamConfig(port="sil:", source=udp_bridge.url, log_path=str(tmp_path / "stale.csv"),
                       duration=0.8)
    # five fresh frames, then the same values with fresh stamps, then silence
    frames = [{"t": i * 0.01, "x": 0.1 * i, "y": 0.5, "theta": 1.0 * i} for i in range(5)]
    frames += [{"t": i * 0.01, "x": 0.4, "y": 0.5, "theta": 4.0} for i in range(5, 10)]
    r, rows = udp_bridge.stream(cfg, frames, delay=0.2)
    d = sample_rows(rows)
    reasons = list(d["reason"])
    assert sum(d["valid"]) == 7  # 5 moving frames + the first 2 repeats of the frozen value
    assert any(x.startswith("frozen values") for x in reasons)
    assert sum(x.startswith("stale") for x in reasons) >= 5  # before and after the bridge
    assert r.poses_sent == len(reasons)


def _replayed_at(tmp_path, rate: float) -> dict:
    """The samples of a stream of the 100 Hz track (no losses) sent at a fixed ``rate``."""
    cfg = StreamConfig(port="sil:", source=f"replay:{_track(tmp_path / 't.csv', lost=())}",
                       log_path=str(tmp_path / "rate.csv"), rate=rate, arm=False)
    Streamer(cfg).run()
    return sample_rows(read_run_log(cfg.log_path)[1])


def test_fixed_rate_sends_each_frame_at_most_once(tmp_path):
    d = _replayed_at(tmp_path, 40.0)
    caps = d["t_capture"][d["valid"] == 1]
    assert len(caps) == len(set(caps)) and 15 <= len(caps) <= 40
    assert np.all(np.diff(caps) > 0)
    assert set(d["mode"][d["valid"] == 1]) == {"IDLE"}  # --no-start: nothing armed


def test_pulled_cable_is_survived_and_rearmed(vb, tmp_path):
    log = tmp_path / "cable.csv"
    cfg = StreamConfig(port=f"pty:{vb.path}", source="sim?c0=0,0.3,0", log_path=str(log),
                       goal=(3.0, 0.0, 0.0), free_x=True, duration=2.5, reconnect_interval=0.2)
    streamer = Streamer(cfg)
    threading.Timer(0.8, vb.unplug, args=(0.4,)).start()
    r = streamer.run()
    assert r.reconnects == 1 and r.stop_acked and r.ended_by == "duration"
    _meta, rows = read_run_log(log)
    texts = [e for _t, e in events(rows)]
    lost = next(i for i, e in enumerate(texts) if e.startswith("link lost"))
    back = next(i for i, e in enumerate(texts) if e.startswith("link back"))
    assert lost < back < texts.index("START (ACK) after reconnect")
    d = sample_rows(rows)
    t_back = next(t for t, e in events(rows) if e.startswith("link back"))
    after = d["mode"][(d["t"] > t_back + 0.1) & (d["valid"] == 1)]
    assert len(after) > 20 and set(after) == {"ALIGN"}  # driving again after the replug
    assert np.all(np.diff(d["seq"]) == 1)  # rows stay in send order across the outage


def test_stop_request_ends_with_stop_and_a_closed_log(vb, tmp_path):
    log = tmp_path / "sigint.csv"
    cfg = StreamConfig(port=f"pty:{vb.path}", source="sim", log_path=str(log),
                       goal=(2.3, 0.0, 0.0))
    streamer = Streamer(cfg)
    threading.Timer(0.6, setattr, args=(streamer, "stop_requested", "SIGINT")).start()
    r = streamer.run()
    assert r.ended_by == "SIGINT" and r.stop_acked
    _meta, rows = read_run_log(log)
    assert events(rows)[-1][1] == "end: SIGINT"
    assert math.isfinite(rows["t"][-1]) and _mode_of(vb) == "STOPPED"


def test_a_restarted_bridge_clock_is_reanchored_not_rejected(vb, tmp_path, udp_bridge):
    cfg = StreamConfig(port=f"pty:{vb.path}", source=udp_bridge.url,
                       log_path=str(tmp_path / "restart.csv"), duration=0.9, stale_timeout=0.5)
    # The bridge starts 0.3 s late, longer than the firmware's 250 ms pose timeout: START
    # must follow the first pose, or the board would be SAFE before the first frame.
    # 10 frames, then the bridge restarts and its clock begins again at 0.
    ts = [50 + k * 0.01 for k in range(10)] + [k * 0.01 for k in range(10)]
    frames = [{"t": t, "x": 0.01 * i, "y": 0.3, "theta": 0.5 * i} for i, t in enumerate(ts)]
    _r, rows = udp_bridge.stream(cfg, frames, delay=0.3)
    d = sample_rows(rows)
    fresh = d["reason"] == ""
    modes = list(d["mode"][fresh])
    # The restarted clock is trusted from its 3rd advancing frame (PoseGuard.restart_frames):
    # the two before it go out invalid, as one stray old datagram would.
    assert fresh.sum() == 18 and modes[0] == "IDLE" and set(modes[1:]) == {"ALIGN"}
    assert sum("did not advance" in r for r in d["reason"]) == 2
    assert any("clock went back" in e for _t, e in events(rows))


def test_fixed_rate_above_the_source_rate_skips_ticks_instead_of_repeating(tmp_path):
    d = _replayed_at(tmp_path, 250.0)
    caps = d["t_capture"][d["valid"] == 1]
    assert len(caps) == len(set(caps))  # no frame sent twice
    assert sum(str(r).startswith("stale") for r in d["reason"]) <= 2  # ticks skipped, not stale
