"""How well the stream's heading check tells a wrong heading from a right one.

    python3 scripts/heading_check.py                       # lab_any_goal, 60 samples, seed 5
    python3 scripts/heading_check.py --set lab_bad_mocap --samples 100 --biases 0,10,30,90,180

Each sample of an uncertainty set runs in closed loop (SIL) with the mocap's heading biased by
each angle: the controller sees the biased heading, as it would on a robot whose calibration's
body_yaw is that far off. The check is fed what the stream would log: the poses the mocap model
delivered (noise, latency and dropouts of the sample) with the board's answer to each. For bias
0 every finding is a false alarm; for the others, the share of runs where it fires and the run
time at which it does. The table goes into docs/streaming.md ("The heading check") by hand, with
this command line.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from statistics import median


def run_one(exp, bias_deg: float, duration: float | None) -> dict:
    from mamr_host.heading_check import HeadingCheck
    from mamr_host.sil import closed_loop

    seen: list = []  # (k, pose) of every pose delivered to the engine, biased as it was sent

    def biased(sample):
        if sample.valid:
            sample = replace(sample, theta=sample.theta + math.radians(bias_deg))
        seen.append(sample)
        return [sample]

    res = closed_loop.run(exp.scenario, "sil", seed=exp.seed, mocap=exp.mocap,
                          robot_params=exp.robot, pose_filter=biased, duration=duration)
    r = res.rows
    check = HeadingCheck()
    # The row at time t holds the outputs after the last pose delivered by then: pair each
    # delivered pose with the outputs of the row of its delivery (poses are delivered in order).
    times = r["t"]
    k = 0
    for pose in seen:
        if not pose.valid:
            continue
        t_arr = pose.t_arrival if pose.t_arrival is not None else pose.t
        while k + 1 < len(times) and times[k + 1] <= t_arr + 1e-9:
            k += 1
        check.feed(float(times[k]), pose.x, pose.y, math.degrees(pose.theta),
                   float(r["drive"][k]), int(r["brake1"][k]), int(r["brake2"][k]))
        if check.finding is not None:
            break
    s = check.summary()
    return {"fired": check.finding is not None,
            "t": check.finding.t if check.finding else None,
            "offset": check.finding.offset_deg if check.finding else None,
            "segments": s["segments"], "worst": s["worst_deg"],
            "parked": res.summary()["converged"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", default="lab_any_goal")
    ap.add_argument("--samples", type=int, default=60)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--biases", default="0,10,20,30,45,90,180")
    ap.add_argument("--duration", type=float, help="s of each run (default: the set's)")
    ap.add_argument("--jobs", type=int, default=2, help="processes (default 2)")
    args = ap.parse_args()
    from mamr_host.heading_check import circular_mean_deg
    from mamr_host.robustness import sampling
    from mamr_host.robustness.uncertainty import load_set

    uset = load_set(args.set)
    exps = sampling.experiments(uset, sampling.draw(uset, args.samples, seed=args.seed), {})
    biases = [float(b) for b in args.biases.split(",")]
    print(f"`python3 scripts/heading_check.py --set {args.set} --samples {args.samples} "
          f"--seed {args.seed} --biases {args.biases}"
          + (f" --duration {args.duration:g}" if args.duration else "") + "`\n")
    print("| heading bias | runs | check fired | median time to fire | mean offset found | "
          "worst run judged: median / max over runs | runs parked (SIL) |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    from concurrent.futures import ProcessPoolExecutor

    for b in biases:
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(run_one, exps, [b] * len(exps), [args.duration] * len(exps)))
        fired = [x for x in rows if x["fired"]]
        t = f"{median(x['t'] for x in fired):.1f} s" if fired else "-"
        off = f"{circular_mean_deg([x['offset'] for x in fired]):+.0f} deg" if fired else "-"
        worst = [abs(x["worst"]) for x in rows if x["worst"] is not None]
        w = f"{median(worst):.0f} / {max(worst):.0f} deg" if worst else "-"
        print(f"| {b:g} deg | {len(rows)} | {len(fired)} | {t} | {off} | {w} | "
              f"{sum(x['parked'] for x in rows)} |", flush=True)
        if b == 0 and fired:
            for i, x in enumerate(rows):
                if x["fired"]:
                    print(f"  false alarm: sample {i}: {x}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
