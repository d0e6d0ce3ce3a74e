"""CMA-ES over the knobs of :mod:`.space`, scored by the robustness map of an uncertainty set.

Every candidate runs the same samples with the same mocap seeds (common random numbers), so
the difference between two candidates is the design, not the luck of the draw. The score to
minimise is, first, the starts of the region-of-attraction constraint (:mod:`.roa`) it loses,
each weighted above everything else together (a candidate that loses one is worse than any
that keeps them all); then the failure rate over the set; then (with small weights that
cannot outvote one more parked sample) the mean time to park and the brake switch rate. The
optimiser's state is pickled after every generation, so a stopped run resumes where it was.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import pickle
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mamr_codegen.fis import spec_to_toml
from mamr_codegen.model import Spec

from ..errors import UserError
from ..robustness import runner, sampling
from ..robustness.uncertainty import UncertaintySet
from . import space

log = logging.getLogger(__name__)

#: Weights of the secondary objectives; with n samples one sample is worth 1/n, and these
#: stay below that for n up to a few hundred (both terms are in [0, 1]).
W_TIME, W_SWITCH = 0.002, 0.001
#: The comment line of every simulated candidate's spec text: equal designs, equal texts, one
#: build in the spec-library cache.
CANDIDATE_NOTE = "candidate of mamr-host tune"
#: Brake switches per second counted as "as bad as it gets" by the switch term.
SWITCH_SCALE = 10.0
#: Weight of one lost start of the region-of-attraction constraint: above the largest score a
#: candidate that keeps them all can have (1 + W_TIME + W_SWITCH).
W_ROA = 2.0


@dataclass
class Candidate:
    """One evaluated design."""

    generation: int
    values: list[float]  # physical, one per knob
    score: float
    park_rate: float
    t_park_median: float | None
    switch_rate: float
    roa_lost: int | None = None  # starts of the constraint sweep not parked (None: no constraint)


@dataclass
class TuneState:
    """Everything a resumed run needs: the optimiser, what was tried, and what it was for."""

    fingerprint: str
    es: object
    history: list[Candidate] = field(default_factory=list)
    generation: int = 0


def score(results: list[dict], duration: float,
          roa_results: list[dict] | None = None) -> tuple[float, float, float]:
    """(score, park rate, brake switches per second) of one candidate's results on the set
    (and on the constraint sweep, when there is one)."""
    n = len(results)
    parked = sum(bool(r["converged"]) for r in results)
    t = np.mean([(r["t_park"] if r["converged"] and r["t_park"] is not None else duration)
                 / duration for r in results])
    sw = float(np.mean([r["brake_switches"] / max(r["duration"], 1e-9) for r in results]))
    s = (1 - parked / n) + W_TIME * float(t) + W_SWITCH * min(sw / SWITCH_SCALE, 1.0)
    if roa_results is not None:
        s += W_ROA * sum(not r["converged"] for r in roa_results)
    return float(s), parked / n, sw


def spec_text(spec: Spec, note: str) -> str:
    return spec_to_toml(spec, note=note)


def fingerprint(uset: UncertaintySet, n: int, seed: int, knobs, start_text: str,
                start_params: dict, roa=None) -> str:
    """What must not change between a checkpoint and its resumption: the problem, and the code
    that scores it (table compiler, firmware core), or old and new scores would be mixed."""
    from .. import firmware_build
    from ..sil.spec_library import _compiler_digest

    code = hashlib.sha256(_compiler_digest())
    for path in sum(firmware_build.core_sources(), []):
        code.update(path.name.encode() + b"\0" + path.read_bytes())
    dists = sorted((k, repr(v)) for k, v in uset.uncertain.items())
    blob = json.dumps([uset.source, uset.name, uset.duration, dists, uset.goal_frame,
                       sorted(uset.fixed.items()), n, seed, [k.name for k in knobs],
                       start_text, sorted(start_params.items()), code.hexdigest(),
                       repr(roa)])
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def save(state: TuneState, path: Path) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_bytes(pickle.dumps(state))
    os.replace(tmp, path)  # atomic: an interrupted save leaves the previous checkpoint


def load(path: Path, expected: str) -> TuneState:
    try:
        state = pickle.loads(path.read_bytes())
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError) as exc:
        raise UserError(f"{path}: expected a tune checkpoint, found {exc}") from None
    if not isinstance(state, TuneState) or state.fingerprint != expected:
        raise UserError(f"{path}: checkpoint of another tuning run (set, samples, seed, knobs, "
                        f"start design or sweep constraint differ); delete it or pass another "
                        f"--checkpoint")
    return state


@dataclass
class Tuner:
    """The search: set, samples, start design, knobs, executor and budget."""

    uset: UncertaintySet
    start: Spec
    start_params: dict[str, int]
    knobs: tuple
    executor: object
    samples: int = 64
    seed: int = 0
    popsize: int = 8
    generations: int = 10
    sigma0: float = 0.15
    checkpoint: Path | None = None
    engine: str = "sil"
    progress: Callable[[str], None] | None = None
    roa: object | None = None  # a roa.RoaConstraint every candidate must park entirely

    def __post_init__(self) -> None:
        draws = sampling.draw(self.uset, self.samples, self.seed)
        # Common random numbers: these samples and seeds, for every candidate.
        self._base = sampling.experiments(self.uset, draws, {})
        self._roa = self.roa.experiments() if self.roa is not None else []
        self._start_text = spec_text(self.start, "start design")

    def design(self, values) -> tuple[Spec, dict[str, int], str]:
        spec, params = space.apply(self.start, self.start_params, self.knobs, values)
        return spec, params, spec_text(spec, CANDIDATE_NOTE)

    def _experiments(self, params: dict[str, int]):
        """The set's samples, then the constraint sweep's starts, with a design's params."""
        from dataclasses import replace

        return [replace(e, scenario=replace(e.scenario, params={**e.scenario.params, **params}))
                for e in self._base + self._roa]

    def split(self, results: list[dict]) -> tuple[list[dict], list[dict] | None]:
        """One design's results as (set samples, constraint sweep or None)."""
        n = len(self._base)
        return results[:n], (results[n:] if self.roa is not None else None)

    def evaluate_many(self, designs: list[tuple[dict, str]]) -> list[list[dict]]:
        """Run every design (params, spec text) on the common samples and the constraint sweep,
        all in one map (results: the samples', then the sweep's)."""
        texts = sorted({t for _p, t in designs})
        self.executor.map(_warm, texts)  # build each candidate's library once, in parallel
        work, owner = [], []
        for d, (params, text) in enumerate(designs):
            for c in runner.chunks(self._experiments(params), self.executor.workers,
                                   self.engine, text):
                work.append(c)
                owner.append(d)
        parts = self.executor.map(runner.run_chunk, work,
                                  weights=[len(c.experiments) for c in work],
                                  progress=self._bar)
        out: list[list[dict]] = [[] for _ in designs]
        for d, part in zip(owner, parts):
            out[d].extend(part)
        return out

    def _bar(self, done: int, total: int) -> None:
        if self.progress:
            self.progress(f"  runs {done}/{total}")

    def start_state(self) -> TuneState:
        import cma

        fp = fingerprint(self.uset, self.samples, self.seed, self.knobs, self._start_text,
                         self.start_params, self.roa)
        if self.checkpoint and self.checkpoint.is_file():
            state = load(self.checkpoint, fp)
            log.info("resuming from %s at generation %d", self.checkpoint, state.generation)
            return state
        x0 = [k.encode(space.current(self.start, self.start_params, k)) for k in self.knobs]
        opts = {"bounds": [0.0, 1.0], "seed": self.seed + 1, "popsize": self.popsize,
                "verbose": -9}
        return TuneState(fp, cma.CMAEvolutionStrategy(x0, self.sigma0, opts))

    def run(self) -> TuneState:
        """Search until ``generations`` generations are done (counting resumed ones)."""
        self._t0, self._gens_run = time.monotonic(), 0
        state = self.start_state()
        if state.generation == 0 and not state.history:
            self._record(state, [[space.current(self.start, self.start_params, k)
                                  for k in self.knobs]])
            self._say(state, "start design")
        while state.generation < self.generations:
            xs = state.es.ask()
            values = [[k.decode(u) for k, u in zip(self.knobs, x)] for x in xs]
            state.generation += 1
            scores = self._record(state, values)
            state.es.tell(xs, scores)
            self._gens_run += 1
            per = (time.monotonic() - self._t0) / self._gens_run
            eta = per * (self.generations - state.generation)
            self._say(state, f"generation {state.generation}/{self.generations} "
                      f"(eta {eta:.0f} s)")
            if self.checkpoint:
                save(state, self.checkpoint)
        return state

    def _record(self, state: TuneState, values) -> list[float]:
        designs = [self.design(v)[1:] for v in values]
        results = self.evaluate_many(designs)
        scores = []
        for v, both in zip(values, results):
            res, roa_res = self.split(both)
            s, rate, sw = score(res, self.uset.duration, roa_res)
            tp = [r["t_park"] for r in res if r["converged"] and r["t_park"] is not None]
            lost = None if roa_res is None else sum(not r["converged"] for r in roa_res)
            state.history.append(Candidate(state.generation, list(v), s, rate,
                                           float(np.median(tp)) if tp else None, sw, lost))
            scores.append(s)
        return scores

    def _say(self, state: TuneState, what: str) -> None:
        best = best_of(state)
        if self.progress:
            roa = "" if best.roa_lost is None else \
                f", sweep {len(self._roa) - best.roa_lost}/{len(self._roa)} parked"
            self.progress(f"{what}: best park rate {best.park_rate:.1%}{roa} (score "
                          f"{best.score:.4f}, generation {best.generation})")

    def ranked(self, state: TuneState) -> list[Candidate]:
        return sorted(state.history, key=lambda c: (c.score, c.generation))


def best_of(state: TuneState) -> Candidate:
    return min(state.history, key=lambda c: (c.score, c.generation))


def _warm(text: str) -> str:
    from ..robustness.candidate import library_for

    return str(library_for(text))

