"""ctypes view of ``mamr_batch.c``: the structs (mirrored field for field) and the library.

:func:`robot_struct` and :func:`state_struct` turn the Python model's objects into the C ones,
taking every derived quantity (inertia about the brake axle, capacities, x_drive) from
:class:`~mamr_host.dynamics.RobotParams` itself, so the formulas live in one place.
"""

from __future__ import annotations

import ctypes
from functools import lru_cache

from ..dynamics import DCMotorDrive, RobotParams
from ..dynamics.state import BrakeState, State
from ..errors import UserError

MAX_EDGES, QUEUE = 32, 512  # MB_MAX_EDGES, MB_QUEUE
D, I64, P = ctypes.c_double, ctypes.c_int64, ctypes.c_void_p
DP, IP = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int64)

ERRORS = {1: "more brake edges in flight than the batch engine holds (brake delays too long)",
          2: "more mocap frames in flight than the batch engine holds (latency x rate too big)",
          4: "the state became non-finite"}


class RobotC(ctypes.Structure):
    _fields_ = [(n, D) for n in (
        "m", "ib", "alpha", "y1", "y2", "x_drive", "cap1", "cap2", "roller", "static_ratio",
        "dc", "force_max", "damping", "stiction", "delay_on", "delay_off", "tau_on", "tau_off",
        "substep")]


class EdgeC(ctypes.Structure):
    _fields_ = [("t_eff", D), ("i", I64), ("value", I64)]


class StateC(ctypes.Structure):
    _fields_ = [("x", D), ("y", D), ("th", D), ("u", D), ("r", D), ("t", D),
                ("stuck", I64 * 2), ("command", I64 * 2), ("target", I64 * 2),
                ("engagement", D * 2), ("n_pending", I64), ("pending", EdgeC * MAX_EDGES)]


class MocapC(ctypes.Structure):
    _fields_ = [("period", D), ("latency", D), ("sigma_xy", D), ("sigma_theta", D),
                ("p_leave", D), ("p_enter", D), ("bitgen", P)]


class FrameC(ctypes.Structure):
    _fields_ = [("t", D), ("x", D), ("y", D), ("th", D), ("arrival", D), ("valid", I64)]


class SensorC(ctypes.Structure):
    _fields_ = [("next_frame", I64), ("have_last", I64), ("dropping", I64), ("head", I64), ("count", I64), ("last_t", D), ("last_pose", D * 3),
                ("queue", FrameC * QUEUE)]


class CoreApiC(ctypes.Structure):
    """``mb_core_api_t``: the core library's public entry points."""

    _fields_ = [(n, P) for n in ("rx", "poll", "tx", "outputs", "mode", "frame_encode")]


CORE_SYMBOLS = {"rx": "mamr_core_rx", "poll": "mamr_core_poll", "tx": "mamr_core_tx",
                "outputs": "mamr_core_outputs", "mode": "mamr_core_mode",
                "frame_encode": "mamr_frame_encode"}


def core_api(core_library: ctypes.CDLL) -> CoreApiC:
    """The entry points of a loaded core library (keep the library loaded while in use)."""
    return CoreApiC(**{field: ctypes.cast(getattr(core_library, sym), P).value
                       for field, sym in CORE_SYMBOLS.items()})


U8P = ctypes.POINTER(ctypes.c_uint8)


class ExpC(ctypes.Structure):
    _fields_ = [
        ("robot", RobotC), ("mocap", MocapC), ("api", ctypes.POINTER(CoreApiC)), ("core", P),
        ("seq", I64), ("n", I64), ("period", D),
        ("row_x", DP), ("row_y", DP), ("row_th", DP), ("row_drive", DP),
        ("row_mode", U8P), ("row_b1", U8P), ("row_b2", U8P),
        ("state", StateC), ("sensor", SensorC),
        ("error", I64), ("last_tel_k", I64), ("last_tel_len", I64),
        ("last_tel", U8P), ("last_tel_cap", I64), ("last_full_len", I64)]


@lru_cache(maxsize=1)
def library_path():
    from .. import firmware_build
    from ..sil.core import build_dir

    return firmware_build.build_batch_library(build_dir())


@lru_cache(maxsize=8)
def library(path: str | None = None) -> ctypes.CDLL:
    """The batch library (``path``: one built from another table, e.g. a tuning candidate's)."""
    path = path or str(library_path())
    lib = ctypes.CDLL(path)
    lib.mb_exp_size.restype = ctypes.c_size_t
    lib.mb_state_size.restype = ctypes.c_size_t
    lib.mb_step.restype = ctypes.c_int
    lib.mb_step.argtypes = [ctypes.POINTER(RobotC), ctypes.POINTER(StateC), I64, I64, D, D]
    lib.mb_run.restype = I64
    lib.mb_run.argtypes = [ctypes.POINTER(ExpC), I64, I64, I64]
    lib.mb_encode_pose.restype = ctypes.c_uint16
    lib.mb_encode_pose.argtypes = [P, ctypes.c_char_p, ctypes.c_uint16, ctypes.c_uint16, D, D, D,
                                   D, I64]
    for name, cls in (("mb_exp_size", ExpC), ("mb_state_size", StateC)):
        if getattr(lib, name)() != ctypes.sizeof(cls):
            raise UserError(f"{path}: {name} = {getattr(lib, name)()} bytes but the "
                            f"ctypes mirror has {ctypes.sizeof(cls)}: update cbatch.py")
    return lib


def robot_struct(p: RobotParams, substep: float) -> RobotC:
    cap1, cap2 = p.brake_capacity
    dc = isinstance(p.drive, DCMotorDrive)
    b = p.brake
    return RobotC(m=p.m, ib=p.inertia_b, alpha=p.alpha, y1=p.y1, y2=p.y2, x_drive=p.x_drive,
                  cap1=cap1, cap2=cap2, roller=p.roller_capacity, static_ratio=p.static_ratio,
                  dc=1.0 if dc else 0.0, force_max=p.drive.force_max if dc else 0.0,
                  damping=p.drive.damping if dc else 0.0,
                  stiction=p.drive.stiction if dc else 0.0, delay_on=b.delay_on,
                  delay_off=b.delay_off, tau_on=b.tau_on, tau_off=b.tau_off, substep=substep)


def state_struct(s: State) -> StateC:
    b = s.brakes
    if len(b.pending) > MAX_EDGES:
        raise UserError(ERRORS[1])
    c = StateC(x=s.x, y=s.y, th=s.theta, u=s.xdot_r, r=s.thetadot, t=s.t)
    c.stuck[:] = list(s.stuck)
    c.command[:] = list(b.command)
    c.target[:] = list(b.target)
    c.engagement[:] = list(b.engagement)
    c.n_pending = len(b.pending)
    for j, (t_eff, i, value) in enumerate(b.pending):
        c.pending[j] = EdgeC(t_eff, i, value)
    return c


def state_from_struct(c: StateC) -> State:
    pending = tuple((c.pending[j].t_eff, int(c.pending[j].i), int(c.pending[j].value))
                    for j in range(c.n_pending))
    brakes = BrakeState(command=(int(c.command[0]), int(c.command[1])),
                        engagement=(c.engagement[0], c.engagement[1]),
                        target=(int(c.target[0]), int(c.target[1])), pending=pending)
    return State(x=c.x, y=c.y, theta=c.th, xdot_r=c.u, thetadot=c.r, t=c.t, brakes=brakes,
                 stuck=(int(c.stuck[0]), int(c.stuck[1])))
