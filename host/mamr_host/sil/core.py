"""The firmware core as a host shared library, driven through ctypes.

The library is the portable C of ``firmware/lib/mamr_core`` and the generated headers, compiled
by :func:`mamr_host.firmware_build.build_core_library` with the same warning flags as the AVR
build and cached by content hash. Only the sketch's HAL is outside: callers pass the clock, feed
the serial bytes and read the actuator outputs, exactly as ``firmware/src`` does on the UNO.
"""

from __future__ import annotations

import ctypes
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from .. import firmware_build

U32 = 0xFFFFFFFF


class OutputsStruct(ctypes.Structure):
    """Mirror of ``mamr_outputs_t`` (mamr_core.h)."""

    _fields_ = [("brake1", ctypes.c_uint8), ("brake2", ctypes.c_uint8),
                ("drive_mN", ctypes.c_int16), ("mode", ctypes.c_uint8)]


@dataclass(frozen=True)
class Outputs:
    """Actuator commands of the core."""

    brake1: int  # 0/1
    brake2: int  # 0/1
    drive_mN: int  # mN
    mode: int  # MAMR_MODE_* value


def build_dir() -> Path:
    """Where host builds are cached: ``$MAMR_BUILD_DIR`` or ``build/host`` in the checkout."""
    return Path(os.environ.get("MAMR_BUILD_DIR", firmware_build.ROOT / "build")) / "host"


@lru_cache(maxsize=4)
def load_library(path: str | None = None) -> ctypes.CDLL:
    """Build (if needed) and load the core library; one handle per path per process."""
    lib = ctypes.CDLL(path or str(firmware_build.build_core_library(build_dir())))
    u8p = ctypes.POINTER(ctypes.c_uint8)
    sig = {
        "mamr_core_sizeof": (ctypes.c_size_t, []),
        "mamr_core_init": (None, [ctypes.c_void_p, u8p, ctypes.c_uint16]),
        "mamr_core_rx": (None, [ctypes.c_void_p, u8p, ctypes.c_uint16, ctypes.c_uint32]),
        "mamr_core_poll": (None, [ctypes.c_void_p, ctypes.c_uint32]),
        "mamr_core_tx": (ctypes.c_uint16, [ctypes.c_void_p, u8p, ctypes.c_uint16]),
        "mamr_core_outputs": (None, [ctypes.c_void_p, ctypes.POINTER(OutputsStruct)]),
        "mamr_core_set_compute_us": (None, [ctypes.c_void_p, ctypes.c_uint16]),
        "mamr_core_steps": (ctypes.c_uint16, [ctypes.c_void_p]),
        "mamr_core_eeprom_dirty": (ctypes.c_uint8, [ctypes.c_void_p]),
        "mamr_core_eeprom_image": (ctypes.c_uint16, [ctypes.c_void_p, u8p, ctypes.c_uint16]),
        "mamr_core_mode": (ctypes.c_uint8, [ctypes.c_void_p]),
    }
    for name, (res, args) in sig.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    return lib


def _bytes_arg(data: bytes):
    buf = (ctypes.c_uint8 * max(1, len(data))).from_buffer_copy(data or b"\0")
    return buf


class FirmwareCore:
    """One firmware instance (one robot) in this process; reentrant, no shared state."""

    TX_CHUNK = 256

    def __init__(self, eeprom: bytes | None = None, library: str | None = None) -> None:
        """``eeprom``: the EEPROM image to boot from (None = blank, i.e. defaults)."""
        self._lib = load_library(library)
        self._mem = ctypes.create_string_buffer(self._lib.mamr_core_sizeof())
        self._self = ctypes.cast(self._mem, ctypes.c_void_p)
        if eeprom is None:
            self._lib.mamr_core_init(self._self, None, 0)
        else:
            self._lib.mamr_core_init(self._self, _bytes_arg(eeprom), len(eeprom))
        self._out = OutputsStruct()
        self._tx = (ctypes.c_uint8 * self.TX_CHUNK)()

    def rx(self, data: bytes, now_us: int) -> None:
        """Serial bytes arriving at HAL time ``now_us`` (wrapped to 32 bits)."""
        for start in range(0, len(data), 0xFFFF):
            part = data[start:start + 0xFFFF]
            self._lib.mamr_core_rx(self._self, _bytes_arg(part), len(part), now_us & U32)

    def poll(self, now_us: int) -> None:
        self._lib.mamr_core_poll(self._self, now_us & U32)

    def tx(self) -> bytes:
        """Every byte the core wants to send now."""
        out = bytearray()
        while True:
            n = self._lib.mamr_core_tx(self._self, self._tx, self.TX_CHUNK)
            if not n:
                return bytes(out)
            out += bytes(self._tx[:n])

    def outputs(self) -> Outputs:
        self._lib.mamr_core_outputs(self._self, ctypes.byref(self._out))
        o = self._out
        return Outputs(o.brake1, o.brake2, o.drive_mN, o.mode)

    def set_compute_us(self, us: int) -> None:
        self._lib.mamr_core_set_compute_us(self._self, us)

    @property
    def steps(self) -> int:
        return self._lib.mamr_core_steps(self._self)

    @property
    def mode(self) -> int:
        return self._lib.mamr_core_mode(self._self)

    def take_eeprom(self) -> bytes | None:
        """The image to persist after SAVE_PARAMS (None when nothing is pending)."""
        if not self._lib.mamr_core_eeprom_dirty(self._self):
            return None
        buf = (ctypes.c_uint8 * 512)()
        n = self._lib.mamr_core_eeprom_image(self._self, buf, 512)
        return bytes(buf[:n])
