"""ctypes view of the firmware core built for the host (:func:`firmware_build.build_core_library`).

:class:`HostCore` is one robot's firmware in-process: bytes in, time, bytes out, actuator
outputs, the same four calls the UNO sketch makes. SIL runs and tests drive it in lockstep with a
simulated clock; poses must go through :meth:`HostCore.rx` as encoded frames, exactly as on the
wire. The struct mirrors below follow ``mamr_core.h`` (a test checks their sizes).
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

from mamr_codegen import protocol as definition

from ..wire import CORE_COUNTERS


class OutputsC(ctypes.Structure):
    """``mamr_outputs_t``."""

    _fields_ = [("brake1", ctypes.c_uint8), ("brake2", ctypes.c_uint8),
                ("drive_mN", ctypes.c_int16), ("mode", ctypes.c_uint8)]


class CountersC(ctypes.Structure):
    """``mamr_counters_t``."""

    _fields_ = [(name, ctypes.c_uint16) for name in CORE_COUNTERS]


class BoardC(ctypes.Structure):
    """``mamr_board_t``."""

    _fields_ = [("uart_overruns", ctypes.c_uint16), ("uart_frame_errors", ctypes.c_uint16),
                ("bus_recoveries", ctypes.c_uint16), ("reset_flags", ctypes.c_uint8),
                ("protection", ctypes.c_uint8)]


ParamsC = ctypes.c_int32 * len(definition.PARAMS)  # mamr_params_t


class ErrorsC(ctypes.Structure):
    """``mamr_ctrl_errors_t``."""

    _fields_ = [("e_x_um", ctypes.c_int32), ("e_y_um", ctypes.c_int32),
                ("e_theta_bam", ctypes.c_int16), ("de_theta_bam_s", ctypes.c_int16),
                ("law_out_raw", ctypes.c_int16)]


@dataclass(frozen=True)
class Outputs:
    """Actuator commands: brakes 0/1, drive force in mN, mode number (MODE enum)."""

    brake1: int
    brake2: int
    drive_mN: int
    mode: int


_LIBS: dict[str, ctypes.CDLL] = {}

_SIGNATURES = {
    "mamr_core_sizeof": (ctypes.c_size_t, []),
    "mamr_core_init": (None, [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_uint16]),
    "mamr_core_rx": (None, [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_uint16, ctypes.c_uint32]),
    "mamr_core_poll": (None, [ctypes.c_void_p, ctypes.c_uint32]),
    "mamr_core_idle": (None, [ctypes.c_void_p]),
    "mamr_core_faults": (None, [ctypes.c_void_p, ctypes.c_uint8]),
    "mamr_core_set_board": (None, [ctypes.c_void_p, ctypes.POINTER(BoardC)]),
    "mamr_core_tx": (ctypes.c_uint16, [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_uint16]),
    "mamr_core_outputs": (None, [ctypes.c_void_p, ctypes.POINTER(OutputsC)]),
    "mamr_core_set_compute_us": (None, [ctypes.c_void_p, ctypes.c_uint16]),
    "mamr_core_steps": (ctypes.c_uint16, [ctypes.c_void_p]),
    "mamr_core_step_waiting": (ctypes.c_uint8, [ctypes.c_void_p]),
    "mamr_core_eeprom_dirty": (ctypes.c_uint8, [ctypes.c_void_p]),
    "mamr_core_eeprom_image": (ctypes.c_uint16, [ctypes.c_void_p, ctypes.c_char_p,
                                                 ctypes.c_uint16]),
    "mamr_core_mode": (ctypes.c_uint8, [ctypes.c_void_p]),
    "mamr_core_eeprom_status": (ctypes.c_uint8, [ctypes.c_void_p]),
    "mamr_core_counters": (None, [ctypes.c_void_p, ctypes.POINTER(CountersC)]),
    "mamr_core_param": (ctypes.c_uint8, [ctypes.c_void_p, ctypes.c_uint8,
                                         ctypes.POINTER(ctypes.c_int32)]),
    # Pure helpers of the core, exported for unit tests and analysis.
    "mamr_crc16": (ctypes.c_uint16, [ctypes.c_char_p, ctypes.c_uint16]),
    "mamr_frame_encode": (ctypes.c_uint16, [ctypes.c_char_p, ctypes.c_uint16, ctypes.c_uint8,
                                            ctypes.c_uint16, ctypes.c_char_p, ctypes.c_uint8]),
    "mamr_ctrl_algorithm1": (ctypes.c_int8, [ctypes.c_int8, ctypes.c_int16, ctypes.c_int32,
                                             ctypes.c_int32]),
    "mamr_ctrl_approach_drive": (ctypes.c_int16, [ctypes.c_int32, ctypes.POINTER(ParamsC)]),
    "mamr_ctrl_speed_loop": (ctypes.c_int16, [ctypes.POINTER(ctypes.c_int32),
                                              ctypes.POINTER(ParamsC), ctypes.c_int16,
                                              ctypes.c_int32, ctypes.c_int32, ctypes.c_uint32,
                                              ctypes.c_uint16]),
    "mamr_ctrl_sin_rough_q14": (ctypes.c_int16, [ctypes.c_uint16]),
    "mamr_ctrl_goal_errors": (None, [ctypes.POINTER(ParamsC), ctypes.c_int32, ctypes.c_int32,
                                     ctypes.c_uint16, ctypes.POINTER(ErrorsC)]),
    "mamr_params_defaults": (None, [ctypes.POINTER(ParamsC)]),
    "mamr_sin_q14": (ctypes.c_int16, [ctypes.c_uint16]),
    "mamr_lut_eval": (ctypes.c_int16, [ctypes.c_int16, ctypes.c_int16, ctypes.c_int16]),
}


#: Exported by newer cores than some this host still loads (tests/host runs the protocol-4
#: core against it): declared where the library has them; calling one it lacks raises
#: AttributeError naming the symbol.
_NOT_IN_EVERY_CORE = {"mamr_core_step_waiting", "mamr_core_idle"}


def load_library(path: Path | str) -> ctypes.CDLL:
    """Load (once per path) the host core library and declare every exported signature."""
    key = str(path)
    if key not in _LIBS:
        lib = ctypes.CDLL(key)
        for name, (restype, argtypes) in _SIGNATURES.items():
            if name in _NOT_IN_EVERY_CORE and not hasattr(lib, name):
                continue
            fn = getattr(lib, name)
            fn.restype = restype
            fn.argtypes = argtypes
        _LIBS[key] = lib
    return _LIBS[key]


class HostCore:
    """One instance of the firmware core (``mamr_core_t``) in this process."""

    def __init__(self, library: Path | str, eeprom_image: bytes | None = None):
        self.lib = load_library(library)
        self._mem = ctypes.create_string_buffer(self.lib.mamr_core_sizeof())
        self.init(eeprom_image)

    @property
    def _self(self) -> int:
        return ctypes.addressof(self._mem)

    def init(self, eeprom_image: bytes | None = None) -> None:
        """Reset, as at power-up, loading parameters from ``eeprom_image`` (None = blank)."""
        image = eeprom_image if eeprom_image is not None else b""
        self.lib.mamr_core_init(self._self, image if image else None, len(image))

    def rx(self, data: bytes, now_us: int) -> None:
        """Serial bytes arriving at HAL time ``now_us`` (fed in chunks of <= 65535)."""
        for i in range(0, max(len(data), 1), 0xFFFF):
            chunk = bytes(data[i:i + 0xFFFF])
            self.lib.mamr_core_rx(self._self, chunk, len(chunk), now_us & 0xFFFFFFFF)

    def poll(self, now_us: int) -> None:
        self.lib.mamr_core_poll(self._self, now_us & 0xFFFFFFFF)

    def idle(self) -> None:
        """Spare time: the work the last step left for later (the firmware's loop runs it once
        the reply is in the UART ring; the next frame runs it first if this was not called).
        A core older than the call leaves nothing for later: then nothing to do."""
        if hasattr(self.lib, "mamr_core_idle"):
            self.lib.mamr_core_idle(self._self)

    def faults(self, active: int) -> None:
        """The board's fault conditions present now (MAMR_FAULT_* bits), as the HAL reports
        them; the core latches each and goes SAFE on a halting one."""
        self.lib.mamr_core_faults(self._self, active & 0xFF)

    def set_board(self, **fields: int) -> None:
        """What the HAL knows about the board (``mamr_board_t`` fields; the others 0), as it
        reports it every housekeeping pass: the UART counters go into TELEMETRY."""
        self.lib.mamr_core_set_board(self._self, ctypes.byref(BoardC(**fields)))

    def tx(self, cap: int = 4096) -> bytes:
        """Everything the core wants to send (up to ``cap`` bytes)."""
        buf = ctypes.create_string_buffer(cap)
        n = self.lib.mamr_core_tx(self._self, buf, cap)
        return buf.raw[:n]

    def outputs(self) -> Outputs:
        o = OutputsC()
        self.lib.mamr_core_outputs(self._self, ctypes.byref(o))
        return Outputs(o.brake1, o.brake2, o.drive_mN, o.mode)

    def set_compute_us(self, us: int) -> None:
        self.lib.mamr_core_set_compute_us(self._self, us)

    @property
    def steps(self) -> int:
        return self.lib.mamr_core_steps(self._self)

    @property
    def step_waiting(self) -> bool:
        """A POSE's step is being worked ahead (from its valid flag to its frame's end)."""
        return bool(self.lib.mamr_core_step_waiting(self._self))

    @property
    def mode(self) -> int:
        return self.lib.mamr_core_mode(self._self)

    @property
    def eeprom_status(self) -> int:
        return self.lib.mamr_core_eeprom_status(self._self)

    @property
    def eeprom_dirty(self) -> bool:
        return bool(self.lib.mamr_core_eeprom_dirty(self._self))

    def eeprom_image(self) -> bytes:
        """The image a SAVE_PARAMS asks the HAL to persist (clears the dirty flag)."""
        buf = ctypes.create_string_buffer(definition.eeprom_image_len())
        n = self.lib.mamr_core_eeprom_image(self._self, buf, len(buf))
        return buf.raw[:n]

    def counters(self) -> dict[str, int]:
        c = CountersC()
        self.lib.mamr_core_counters(self._self, ctypes.byref(c))
        return {name: getattr(c, name) for name, _t in CountersC._fields_}

    def param(self, param_id: int) -> int:
        v = ctypes.c_int32()
        if not self.lib.mamr_core_param(self._self, param_id, ctypes.byref(v)):
            raise KeyError(f"no parameter with id {param_id}")
        return v.value
