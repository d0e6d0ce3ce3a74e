"""The dynamics model stepped from C: the batch engine's transcription of ``Robot.step``.

``mamr_host/batch/mamr_batch.c`` writes :meth:`mamr_host.dynamics.Robot.step` out in C, and
tests/host/test_batch_dynamics.py holds every field of every step bit for bit equal to the
Python model, so this is the same model, not a second one; the fit calls it once per log row
through ctypes, about 25x faster than the Python step at the same 1 ms sub-step.
"""

from __future__ import annotations

import ctypes

import numpy as np

from ..dynamics import Robot, RobotParams, State
from ..errors import UserError


class CRobot:
    """Robot.step through the batch engine's C (one ctypes call per log row)."""

    def __init__(self, params: RobotParams, substep: float) -> None:
        from ..batch import cbatch

        Robot(params, substep=substep)  # validates as the Python model does
        self.params = params
        self.lib = cbatch.library()
        self.cbatch = cbatch
        self.c = cbatch.robot_struct(params, substep)

    def run(self, st: State, lists, k0: int, n: int, name: str) -> np.ndarray:
        cs = self.cbatch.state_struct(st)
        step, rp, sp = self.lib.mb_step, ctypes.byref(self.c), ctypes.byref(cs)
        t, b1, b2, d = lists
        xs, ys, ths = [0.0], [0.0], [0.0]
        for k in range(k0, k0 + n - 1):
            err = step(rp, sp, b1[k], b2[k], d[k], t[k + 1] - t[k])
            if err:
                raise UserError(f"{name}: the model failed at t = {t[k]:.3f} s: "
                                f"{self.cbatch.ERRORS.get(err, err)}")
            xs.append(cs.x)
            ys.append(cs.y)
            ths.append(cs.th)
        return np.column_stack([xs, ys, ths])

    def replay(self, st: State, t, b1, b2, want: set[int], last: int):
        """(row, brake state) at the rows in ``want``, stepping at rest with the drive off."""
        cs = self.cbatch.state_struct(st)
        step, rp, sp = self.lib.mb_step, ctypes.byref(self.c), ctypes.byref(cs)
        for k in range(last + 1):
            if k in want:
                yield k, self.cbatch.state_from_struct(cs).brakes
            if k < last:
                step(rp, sp, b1[k], b2[k], 0.0, t[k + 1] - t[k])
