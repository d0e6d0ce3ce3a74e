"""The stream's status line shows where the robot is and what the controller sees: x, y, theta of
the last pose sent, e_y, e_theta and F of the last telemetry (no 29-column CSV needed)."""

from __future__ import annotations

import re

from mamr_host.stream import StreamConfig, Streamer


def test_status_line_carries_pose_errors_and_fuzzy_output(tmp_path):
    track = tmp_path / "t.csv"
    lines = ["t,x,y,theta,valid"]
    for i in range(160):  # 1.6 s at 100 Hz, standing still: every line must show these values
        lines.append(f"{i * 0.01:.2f},-0.2500,0.4000,12.00,1")
    track.write_text("\n".join(lines) + "\n")
    seen: list[str] = []
    cfg = StreamConfig(port="sil:", source=f"replay:{track}", log_path=str(tmp_path / "r.csv"),
                       goal=(2.3, 0.0, 0.0), arm=False)
    Streamer(cfg, status=seen.append).run()
    status = [s for s in seen if s.startswith("t ")]
    assert status, seen
    last = status[-1]
    num = r"\s*(-?\d+\.\d+)"
    m = re.search(rf"x{num} y{num} m theta{num} deg \| e_y{num} m e_theta{num} deg F{num}", last)
    assert m, last
    x, y, th, e_y, e_th, force = map(float, m.groups())
    assert (x, y, th) == (-0.25, 0.4, 12.0)
    assert abs(e_y - -0.4) < 1e-3 and abs(e_th - -12.0) < 0.1   # goal line y = 0, beta = 0
    assert force != 0.0  # off the line and rotated: the fuzzy law asks for a brake
