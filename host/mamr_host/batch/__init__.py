"""Many closed loops at once: a set of experiments in, one summary per experiment out.

An :class:`Experiment` is everything one closed-loop run needs (scenario: start, goal, preset,
duration and firmware parameters; optionally its own robot parameters, mocap model and seed).
:func:`run_batch` runs a sequence of them and returns, in order, exactly the keys of
:meth:`mamr_host.sil.closed_loop.RunResult.summary` plus ``"features"`` (see
:mod:`.features`).

Engines: ``"sil"`` steps N firmware cores and N robots together (:mod:`.engine`);
``"reference"`` loops over :func:`mamr_host.sil.closed_loop.run`, one run after another: it is
the definition the batch engine is tested against, and what the other controllers (``float``)
run on. Both give the same dicts for the same experiments.
"""

from __future__ import annotations

from .experiment import Experiment, run_batch

__all__ = ["Experiment", "run_batch"]
