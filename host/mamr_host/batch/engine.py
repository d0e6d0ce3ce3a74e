"""The batch SIL engine: N firmware cores, N mocap models and N robots stepped together.

Each experiment gets its own instance of the firmware core (the very library SilEngine loads,
or a candidate spec's: the same C, the same generated table; the driver,
:func:`mamr_host.firmware_build.build_batch_library`, calls it through its public API),
configured by :class:`mamr_host.sil.sil_engine.SilEngine` itself (SET_PARAM frames, then START,
NAKs refused), and its own robot parameters, mocap model and seed. Then
``mb_run`` (``mamr_batch.c``) advances every experiment period by period: sensor, POSE frames
into the core, poll, outputs, dynamics, and the summary's figures, with no Python in the loop.

The random numbers of a noisy or lossy mocap come from the experiment's own ``numpy``
Generator (seeded as the single run seeds it), drawn in C through numpy's C random API in the
very order :class:`~mamr_host.dynamics.MocapSensor` draws them (one uniform, then three
normals, per frame), so a seed gives the same run as :func:`mamr_host.sil.closed_loop.run`
with that seed. A noiseless, lossless mocap draws nothing: its draws would be multiplied by
zero, so they could not change a frame.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable, Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np

from .. import protocol
from ..dynamics import MocapSensor, Robot, get_preset
from ..errors import UserError
from ..sil.hostcore import load_library
from ..sil import closed_loop
from ..sil.core import library_path as core_library_path
from ..sil.sil_engine import SilEngine
from ..wire import Telemetry, decode_telemetry, mode_name
from . import cbatch, features
from .experiment import Experiment, substep_of

#: Memory for the rows of one chunk of experiments stepped together (bytes).
CHUNK_ROW_BYTES = 96 << 20
_ROW_BYTES = 4 * 8 + 3  # x, y, theta, drive as doubles; mode, brake1, brake2 as bytes


@lru_cache(maxsize=16)
def _times(n: int, period: float) -> np.ndarray:
    """The t column of n + 1 rows, rounded as closed_loop.run rounds it (shared, read-only)."""
    t = np.array([round(k * period, 6) for k in range(n + 1)])
    t.flags.writeable = False
    return t


@lru_cache(maxsize=1)
def _mode_names() -> np.ndarray:
    """Mode name by MODE number (a number the enum lacks shows as MODE_<n>)."""
    names = []
    for v in range(256):
        try:
            names.append(mode_name(v))
        except Exception:  # noqa: BLE001 - the protocol's own error type for an unknown value
            names.append(f"MODE_{v}")
    return np.array(names)


class _Prepared:
    """One experiment made ready for the C loop (owns the buffers the struct points into)."""

    def __init__(self, e: Experiment, substep: float | None, lib_path: str,
                 api: cbatch.CoreApiC) -> None:
        sc = e.scenario
        substep = substep_of(e, substep)
        duration = sc.duration
        if not (math.isfinite(duration) and 0 < duration <= 3600):
            raise UserError(f"--duration must be in (0, 3600] s, got {duration}")
        params = e.robot or get_preset(sc.preset)
        robot = Robot(params, substep=substep)  # validates the substep as the single run does
        mocap = e.mocap or closed_loop.mocap_for(sc)
        sensor = MocapSensor(mocap, rng=np.random.default_rng(e.seed))
        self.experiment, self.period = e, 1.0 / mocap.rate_hz
        self.n = int(round(duration / self.period))
        x0, y0, th0 = sc.c0_rad
        c = cbatch.ExpC()
        c.robot = cbatch.robot_struct(params, robot.substep)
        c.state = cbatch.state_struct(robot.at_rest(x=x0, y=y0, theta=th0))
        self._mocap(c.mocap, sensor)
        # The single run's own engine object sets the parameters and the goal and STARTs
        # (frames in, NAKs refused), then hands its core and frame counter to the C loop.
        self.engine = SilEngine(library=lib_path)
        self.engine.configure(sc.goal, dict(sc.params), t=0.0)
        c.core = ctypes.addressof(self.engine.core._mem)
        c.api = ctypes.pointer(api)
        c.seq = self.engine.sender.seq
        c.n, c.period = self.n, self.period
        self._buffers(c)
        self.c = c

    def _mocap(self, m: cbatch.MocapC, sensor: MocapSensor) -> None:
        """The sensor model's figures (its own derived ones: period, burst chain) for C."""
        p = sensor.params
        m.period, m.latency = sensor._period, p.latency
        m.sigma_xy, m.sigma_theta = p.sigma_xy, p.sigma_theta
        m.p_leave, m.p_enter = sensor._p_leave, sensor._p_enter
        if p.sigma_xy != 0.0 or p.sigma_theta != 0.0 or p.dropout_prob != 0.0:
            self.rng = sensor.rng  # drawn from in C; kept alive here for the run
            m.bitgen = self.rng.bit_generator.ctypes.bit_generator.value

    def _buffers(self, c: cbatch.ExpC) -> None:
        """The arrays the C loop writes every row into, and the last TELEMETRY's buffer."""
        rows = self.n + 1
        self.raw = {k: np.zeros(rows, np.float64) for k in ("x", "y", "theta", "drive")}
        self.raw.update({k: np.zeros(rows, np.uint8) for k in ("mode", "brake1", "brake2")})
        c.row_x, c.row_y, c.row_th, c.row_drive = (
            self.raw[k].ctypes.data_as(cbatch.DP) for k in ("x", "y", "theta", "drive"))
        c.row_mode, c.row_b1, c.row_b2 = (
            self.raw[k].ctypes.data_as(cbatch.U8P) for k in ("mode", "brake1", "brake2"))
        self.tel = ctypes.create_string_buffer(512)
        c.last_tel = ctypes.cast(self.tel, cbatch.U8P)
        c.last_tel_cap, c.last_tel_k = len(self.tel), -1

    def rows(self) -> dict[str, np.ndarray]:
        """The rows in closed_loop.run's units (theta in deg, modes by name)."""
        r = self.raw
        return {"t": _times(self.n, self.period), "x": r["x"], "y": r["y"],
                "theta": np.degrees(r["theta"]), "mode": _mode_names()[r["mode"]],
                "brake1": r["brake1"].astype(np.int64), "brake2": r["brake2"].astype(np.int64),
                "drive": r["drive"]}

    def telemetry(self) -> list[Telemetry]:
        """The last TELEMETRY the core sent (what RunResult.summary reads of the telemetry)."""
        c = self.c
        if c.last_tel_k < 0:
            return []
        # The last full one first, so a compact last one is completed with its tail as a
        # host's reader completes it.
        half = len(self.tel) // 2
        raw = self.tel.raw[half:half + c.last_full_len] + self.tel.raw[:c.last_tel_len]
        frame = protocol.FrameReader().feed(raw)[-1]
        return [decode_telemetry(c.last_tel_k * self.period, frame.fields,
                                      self.engine.out_scale)]

    def result(self) -> dict:
        """RunResult.summary of the rows, plus the features: the single run's definitions."""
        c, sc = self.c, self.experiment.scenario
        if c.error:
            raise UserError(f"batch experiment {sc.name!r}: {cbatch.ERRORS.get(c.error, c.error)}")
        rows = self.rows()
        out = closed_loop.RunResult(sc, "sil", rows, self.telemetry()).summary()
        out["features"] = features.from_rows(sc.goal, rows["t"], rows["x"], rows["y"],
                                             rows["mode"], period=self.period)
        return out


def run_experiments(experiments: Sequence[Experiment], substep: float | None, *, chunk: int = 250,
                    progress: Callable[[int], None] | None = None, record: bool = False,
                    library: str | Path | None = None
                    ) -> list[dict] | tuple[list[dict], list[dict]]:
    """Run the experiments in lockstep, up to ``chunk`` at a time (fewer when their rows would
    pass CHUNK_ROW_BYTES); ``progress(n)`` after each chunk with how many have finished.
    ``library``: the firmware core library to run (default: the current sources', as
    SilEngine). With ``record`` also returns each experiment's rows (and, under
    ``"last_telemetry"``, its last TELEMETRY as a one-item list)."""
    lib = cbatch.library()
    lib_path = str(library or core_library_path())
    try:
        api = cbatch.core_api(load_library(lib_path))
    except (OSError, AttributeError) as exc:
        raise UserError(f"run_batch: cannot use {lib_path} as the firmware core library: "
                        f"{exc}") from None
    out: list[dict] = []
    rows: list[dict] = []
    lo = 0
    while lo < len(experiments):
        prepared: list[_Prepared] = []
        size = 0
        while lo < len(experiments) and len(prepared) < chunk and (
                not prepared or size < CHUNK_ROW_BYTES):
            prepared.append(_Prepared(experiments[lo], substep, lib_path, api))
            size += (prepared[-1].n + 1) * _ROW_BYTES
            lo += 1
        array = (cbatch.ExpC * len(prepared))(*[p.c for p in prepared])
        lib.mb_run(array, len(prepared), 0, max(p.n for p in prepared) + 1)
        for i, p in enumerate(prepared):
            p.c = array[i]
            out.append(p.result())
            if record:
                rows.append({**p.rows(), "last_telemetry": p.telemetry()})
        if progress:
            progress(len(out))
    return (out, rows) if record else out
