"""Certify a compiled table against the float design: the figures of ``mamr-codegen report``.

For each grid size: flash bytes, and over (a) uniform random inputs in the universe box and
(b) a dense lattice including the bounds: max and RMS crisp error of the LUT against the float
design, brake-decision agreement (Algorithm 1 from rest, thresholds +-threshold) and the largest
distance from a threshold of any disagreeing point's float F, plus the same two figures for the
hysteresis release level. Everything is seeded, so the figures are reproducible.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from . import algorithm1
from .inference import FloatInference
from .lut import Lut, compile_lut
from .model import Brake, Spec
from .paths import display

RANDOM_POINTS = 1_000_000
GRID_PER_AXIS = 101
SEED = 2
SIZE_OFFSETS = (-8, -4, 0, 4)


@dataclass(frozen=True)
class Accuracy:
    """LUT vs float on one input set."""

    points: int
    max_error: float
    rms_error: float
    agreement_percent: float
    disagreements: int
    max_disagreement_distance: float
    release_agreement_percent: float
    release_max_disagreement_distance: float


@dataclass(frozen=True)
class SizeReport:
    """One grid size: its cost and its accuracy on random inputs and on the dense grid."""

    points: tuple[int, int, int]
    entry_bits: int
    half_table: bool  # only the e_y >= 0 planes stored (Lut.half)
    table_bytes: int
    flash_bytes: int
    is_spec_size: bool
    random: Accuracy
    grid: Accuracy


def agreement(brake: Brake, f: np.ndarray, g: np.ndarray) -> tuple[float, int, float]:
    """(percent agreeing, count disagreeing, max |F| distance to threshold among disagreements)."""
    bad = algorithm1.decide(brake, f) != algorithm1.decide(brake, g)
    dist = float(np.max(np.abs(np.abs(f[bad]) - brake.threshold))) if bad.any() else 0.0
    return 100.0 * (1.0 - bad.mean()), int(bad.sum()), dist


def accuracy(spec: Spec, f: np.ndarray, g: np.ndarray) -> Accuracy:
    """Compare float outputs f with LUT outputs g at the same inputs."""
    err = g - f
    pct, count, dist = agreement(spec.brake, f, g)
    release = Brake(threshold=spec.brake.release) if spec.brake.hysteresis else spec.brake
    rpct, _, rdist = agreement(release, f, g)
    return Accuracy(
        points=int(f.size),
        max_error=float(np.max(np.abs(err))),
        rms_error=float(np.sqrt(np.mean(err * err))),
        agreement_percent=pct,
        disagreements=count,
        max_disagreement_distance=dist,
        release_agreement_percent=rpct,
        release_max_disagreement_distance=rdist,
    )


def input_sets(spec: Spec, random_points: int, grid_per_axis: int) -> dict[str, list[np.ndarray]]:
    """The seeded random inputs and the dense lattice, in physical units."""
    rng = np.random.default_rng(SEED)
    random = [rng.uniform(v.lo, v.hi, random_points) for v in spec.inputs]
    axes = [np.linspace(v.lo, v.hi, grid_per_axis) for v in spec.inputs]
    grid = [a.ravel() for a in np.meshgrid(*axes, indexing="ij")]
    return {"random": random, "grid": grid}


def candidate_sizes(spec: Spec) -> list[tuple[int, int, int]]:
    """The spec's grid and a few around it, so a user can trade flash for accuracy."""
    sizes = {tuple(max(3, n + d) for n in spec.lut.points) for d in SIZE_OFFSETS}
    return sorted(sizes, key=lambda p: p[0] * p[1] * p[2])


def measure(
    spec: Spec,
    sizes: list[tuple[int, int, int]] | None = None,
    random_points: int = RANDOM_POINTS,
    grid_per_axis: int = GRID_PER_AXIS,
    progress=None,
) -> list[SizeReport]:
    """Compile the table at each size and measure it against the float design;
    ``progress(done, total)`` after each step (the float truth, then each size)."""
    engine = FloatInference(spec)
    sizes = sizes or candidate_sizes(spec)
    step = progress or (lambda done, total: None)
    sets = input_sets(spec, random_points, grid_per_axis)
    truth = {name: engine(*inputs) for name, inputs in sets.items()}
    step(1, len(sizes) + 1)
    reports = []
    for i, points in enumerate(sizes):
        lut = compile_lut(spec, points=points, engine=engine)
        reports.append(measure_lut(lut, sets, truth))
        step(i + 2, len(sizes) + 1)
    return reports


def measure_lut(lut: Lut, sets: dict, truth: dict) -> SizeReport:
    """Figures of one compiled table on precomputed inputs and float outputs."""
    acc = {name: accuracy(lut.spec, truth[name], lut.eval(*sets[name])) for name in sets}
    return SizeReport(
        points=lut.points,
        entry_bits=lut.entry_bits,
        half_table=lut.half,
        table_bytes=lut.table_bytes,
        flash_bytes=lut.flash_bytes,
        is_spec_size=lut.points == tuple(lut.spec.lut.points),
        random=acc["random"],
        grid=acc["grid"],
    )


def as_dict(spec: Spec, reports: list[SizeReport]) -> dict:
    """JSON-ready report."""
    return {
        "spec": spec.name,
        "source": display(Path(spec.source)),
        "spec_hash": f"0x{spec.hash:08X}",
        "threshold": spec.brake.threshold,
        "hysteresis": spec.brake.hysteresis,
        "sizes": [asdict(r) for r in reports],
    }


def as_text(spec: Spec, reports: list[SizeReport]) -> str:
    """Human-readable report (Markdown table, pasted as is into the README)."""
    head = [
        (
            f"spec {spec.name} ({display(Path(spec.source))}), hash 0x{spec.hash:08X}; "
            f"Algorithm 1 threshold {spec.brake.threshold:g}, release {spec.brake.release:g}"
        ),
        "",
        "| grid | flash B | set | points | max err | RMS err | agree % | max dist | release agree % | release max dist |",
        "| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    rows = []
    for r in reports:
        grid = "x".join(str(n) for n in r.points) + (" (spec)" if r.is_spec_size else "")
        for name, a in (("random", r.random), ("grid", r.grid)):
            rows.append(
                f"| {grid} | {r.flash_bytes} | {name} | {a.points} | {a.max_error:.4f} | "
                f"{a.rms_error:.5f} | {a.agreement_percent:.4f} | {a.max_disagreement_distance:.4f} | "
                f"{a.release_agreement_percent:.4f} | {a.release_max_disagreement_distance:.4f} |"
            )
    foot = [
        "",
        "max/RMS err: |F_lut - F_float| in output units; agree: same Algorithm-1 decision;",
        "max dist: largest |F_float| distance from the threshold among disagreeing points.",
    ]
    return "\n".join(head + rows + foot)
