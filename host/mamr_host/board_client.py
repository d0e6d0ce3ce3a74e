"""Talking to a board over any :class:`~mamr_host.link.ByteLink`: handshake, commands, ACK/NAK.

Every command is one request frame and one answer: ACK/NAK matched by the echoed id and seq,
PARAM by parameter id, INFO by kind (the firmware numbers its own frames). A request that gets
no answer is re-sent a few times (a frame can be lost to line noise; every command here is
idempotent) before "no answer" is reported. A NAK raises :class:`BoardNak` naming the reason.

The handshake copes with the UNO's DTR reset: opening its USB port restarts the board into the
bootloader, which ignores the host for ~1.5 s and then starts the firmware. We send INFO_REQ
every 0.2 s until INFO comes back, and say whether the answer came at once (no reset: a pty, a
clone without auto-reset, or DTR held low) or after a pause (the board reset on open).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

from . import protocol as P
from .errors import UserError
from .link import ByteLink
from .wire import FrameSender, deg_to_bam, signed_bam

log = logging.getLogger(__name__)

RESET_THRESHOLD_S = 0.4  # an INFO later than this after opening means the board was rebooting


class BoardError(UserError):
    """The board did not answer, or answered something unexpected."""


class BoardNak(BoardError):
    """The board refused a command; ``reason`` is the NAK_REASON name."""

    def __init__(self, what: str, reason: str, hint: str = "") -> None:
        self.reason = reason
        super().__init__(f"{what} refused by the board: {reason}" + (f" ({hint})" if hint else ""))


_NAK_HINTS = {
    "BUSY": "the robot is driving: run `mamr-host stop` first",
    "OUT_OF_RANGE": "value outside the parameter's range: see `mamr-host params get`",
    "BAD_PARAM_ID": "this firmware has no such parameter: is it older than this host?",
    "UNKNOWN_MSG": "this firmware does not know the message: is it older than this host?",
    "BAD_LENGTH": "the firmware's layout differs: protocol mismatch, reflash",
    "FAULT": "a fault halts the robot: see `mamr-host info`, fix its cause, then "
             "`mamr-host clear-faults`",
    "EEPROM": "the EEPROM did not read back what was written: worn or disturbed; try again",
    "DISARMED": "the open-loop mode (EXCITE) is not armed: `mamr-host experiment --arm`, or "
                "`mamr-host params set excite_max_mN N` (docs/identification.md)",
}


def flag_names(enum: str, bits: int) -> list[str]:
    """Names of the bits set in a flags field (FAULT, RESET_FLAG); unknown bits as ?0xNN."""
    names = [n for n, v, _d in P.enum(enum).values if bits & v]
    rest = bits & ~sum(v for _n, v, _d in P.enum(enum).values)
    return names + ([f"?0x{rest:02X}"] if rest else [])


def fault_warnings(info: BoardInfo, hardware: bool = True) -> list[str]:
    """What a user must know before driving this board, one line each (``hardware``: a real
    serial port; a virtual board has no drive to protect)."""
    out = []
    if info.faults:
        out.append(f"board faults latched: {', '.join(info.faults)} (docs/safety.md); a halting "
                   "one refuses START until `mamr-host clear-faults`")
    if hardware and info.protection == "NONE":
        out.append("no drive protection fitted (INFO protection NONE): the motor shield keeps "
                   "its last duty through an MCU reset; fit the OE wire and flash uno_oe "
                   "(docs/hardware.md)")
    return out


@dataclass(frozen=True)
class BoardInfo:
    """What INFO says, decoded, plus how the handshake went."""

    fw_version: str  # "major.minor"
    protocol_version: int
    protocol_hash: int
    lut_spec_hash: int
    eeprom_status: str
    mode: str
    param_count: int
    answer_after_s: float  # s from the first INFO_REQ to the INFO
    reset_seen: bool  # True when the board was evidently rebooting (DTR reset)
    faults: tuple[str, ...] = ()  # latched FAULT names
    reset_flags: tuple[str, ...] = ()  # cause of the last reset (empty: unknown)
    protection: str = "NONE"  # PROTECTION of the build
    bus_recoveries: int = 0
    uart_overruns: int = 0
    uart_frame_errors: int = 0
    law: str = "FUZZY"  # LAW the image was built with (INFO.law_id)

    def as_dict(self) -> dict:
        return {"fw_version": self.fw_version, "protocol_version": self.protocol_version,
                "protocol_hash": f"0x{self.protocol_hash:08X}",
                "lut_spec_hash": f"0x{self.lut_spec_hash:08X}",
                "eeprom_status": self.eeprom_status, "mode": self.mode,
                "param_count": self.param_count, "answer_after_s": round(self.answer_after_s, 3),
                "reset_seen": self.reset_seen, "faults": ",".join(self.faults) or "none",
                "reset_cause": ",".join(self.reset_flags) or "unknown",
                "protection": self.protection, "bus_recoveries": self.bus_recoveries,
                "uart_overruns": self.uart_overruns,
                "uart_frame_errors": self.uart_frame_errors, "law": self.law}


def local_spec_hash(spec_path: str | None = None) -> tuple[int, str]:
    """(hash, path) of the local fuzzy spec (default: the shipped paper.toml)."""
    from mamr_codegen.spec import DEFAULT_SPEC, load_spec
    path = str(spec_path or DEFAULT_SPEC)
    return load_spec(path).hash, path


class BoardClient:
    """Request/answer over a link; telemetry that arrives meanwhile is kept in ``telemetry``."""

    def __init__(self, link: ByteLink, timeout: float = 0.3, retries: int = 3) -> None:
        self.link = link
        self.timeout = timeout
        self.retries = retries
        self.reader = P.FrameReader()
        self.sender = FrameSender(first=1)
        self.telemetry: list[P.Frame] = []  # TELEMETRY frames read while waiting for answers
        self.info: BoardInfo | None = None

    # --- frames -------------------------------------------------------------------------------
    def send(self, name: str, seq: int | None = None, **fields) -> int:
        """Encode and send one frame (with the next seq, unless ``seq`` is given); returns its
        seq."""
        seq = self.sender.take() if seq is None else seq
        self.link.write(P.encode_frame(name, seq, **fields))
        return seq

    def receive(self, timeout: float) -> list[P.Frame]:
        """Frames that arrive within ``timeout`` s (all of what one read returns)."""
        return self.reader.feed(self.link.read(timeout))

    def _await(self, match, timeout: float) -> P.Frame | None:
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            for fr in self.receive(min(left, 0.05)):
                if fr.name == "TELEMETRY":
                    self.telemetry.append(fr)
                    del self.telemetry[:-1000]  # keep memory bounded when nobody drains it
                elif match(fr):
                    return fr

    def request(self, name: str, what: str, answer: str | None = None, match_arg=None,
                **fields) -> P.Frame:
        """Send ``name`` until ACK (or ``answer``) comes; NAK raises :class:`BoardNak`."""
        msg_id = P.message_by_name(name).id
        for _attempt in range(self.retries + 1):
            seq = self.send(name, **fields)

            def match(fr, seq=seq):
                if fr.name in ("ACK", "NAK"):
                    return fr.fields["msg_id"] == msg_id and fr.fields["msg_seq"] == seq
                return fr.name == answer and (match_arg is None or match_arg(fr))

            fr = self._await(match, self.timeout)
            if fr is None:
                continue
            if fr.name == "NAK":
                reason = P.enum_name("NAK_REASON", fr.fields["reason"])
                raise BoardNak(what, reason, _NAK_HINTS.get(reason, ""))
            return fr
        raise BoardError(f"{what}: no answer from the board on {self.link.url} after "
                         f"{self.retries + 1} tries ({self.timeout:g} s each): wrong port, wrong "
                         f"baud, or firmware not flashed?")

    # --- handshake ----------------------------------------------------------------------------
    def handshake(self, wait: float = 4.0) -> BoardInfo:
        """INFO_REQ until INFO, for up to ``wait`` s; see the module docstring on DTR resets."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < wait:
            self.send("INFO_REQ")
            fr = self._await(lambda f: f.name == "INFO", 0.2)
            if fr is not None:
                elapsed = time.monotonic() - t0
                self.info = _info(fr, elapsed, self.link.resets_on_open
                                  and elapsed > RESET_THRESHOLD_S)
                return self.info
        hint = (" (a UNO needs ~2 s after opening the port: DTR reset)"
                if self.link.resets_on_open else "")
        raise BoardError(f"no answer from the board on {self.link.url} within {wait:g} s"
                         f"{hint}: is the mamr firmware flashed, at {P.DEFAULT_BAUD} baud?")

    def check_identity(self, spec_path: str | None = None) -> list[str]:
        """Warnings about a board that differs from this host (protocol, fuzzy spec)."""
        info = self.info or self.handshake()
        warnings = []
        if info.protocol_hash != P.PROTOCOL_HASH:
            raise BoardError(f"protocol mismatch: board speaks 0x{info.protocol_hash:08X} "
                             f"(version {info.protocol_version}), this host 0x{P.PROTOCOL_HASH:08X}"
                             f" (version {P.PROTOCOL_VERSION}): reflash with `pio run -t upload`")
        try:
            local, path = local_spec_hash(spec_path)
        except Exception as exc:  # noqa: BLE001 - a broken local spec must not block streaming
            return [f"cannot hash the local spec ({exc})"]
        if info.lut_spec_hash != local:
            warnings.append(f"fuzzy spec hash differs: board 0x{info.lut_spec_hash:08X}, local "
                            f"{path} 0x{local:08X}: the board runs another controller design "
                            f"(rebuild and reflash, or pass --spec)")
        return warnings

    # --- commands -----------------------------------------------------------------------------
    def get_info(self) -> BoardInfo:
        fr = self.request("INFO_REQ", "INFO_REQ", answer="INFO")
        self.info = _info(fr, 0.0, False)
        return self.info

    def start(self) -> None:
        self.request("START", "START")

    def stop(self) -> None:
        self.request("STOP", "STOP")

    def goal(self, x: float, y: float, beta_deg: float, free_x: bool) -> None:
        """Goal in m, m, deg (the same units as ``mamr-host sim --goal``)."""
        beta = signed_bam(deg_to_bam(beta_deg))
        self.request("GOAL", "GOAL", x_um=_um(x, "goal x"), y_um=_um(y, "goal y"),
                     beta_bam=beta, free_x=int(bool(free_x)))

    def get_param(self, name: str) -> dict:
        """{name, id, unit, value, min, max, default} of one parameter."""
        p = _param(name)
        fr = self.request("GET_PARAM", f"GET_PARAM {p.name}", answer="PARAM",
                          match_arg=lambda f: f.fields["param_id"] == p.id, param_id=p.id)
        f = fr.fields
        return {"name": p.name, "id": p.id, "unit": p.unit, "value": f["value"],
                "min": f["min_value"], "max": f["max_value"], "default": f["default_value"]}

    def set_param(self, name: str, value: int) -> None:
        p = _param(name)
        lo, hi = -2**31, 2**31 - 1
        if not lo <= value <= hi:
            raise UserError(f"{p.name} = {value}: expected an int32")
        try:
            self.request("SET_PARAM", f"SET_PARAM {p.name} = {value}", param_id=p.id, value=value)
        except BoardNak as exc:
            if exc.reason == "OUT_OF_RANGE":
                cur = self.get_param(p.name)
                raise BoardNak(f"SET_PARAM {p.name} = {value}", "OUT_OF_RANGE",
                               f"expected {cur['min']}..{cur['max']} {p.unit}, found {value}") \
                    from None
            raise

    def save_params(self) -> None:
        # answered once every byte is written and read back: ~3.3 ms per changed byte
        saved, self.timeout = self.timeout, max(self.timeout, 1.0)
        try:
            self.request("SAVE_PARAMS", "SAVE_PARAMS")
        finally:
            self.timeout = saved

    def clear_faults(self) -> None:
        self.request("CLEAR_FAULTS", "CLEAR_FAULTS")

    def load_defaults(self) -> None:
        self.request("LOAD_DEFAULTS", "LOAD_DEFAULTS")


def _param(name: str):
    try:
        return P.param_by_name(name)
    except P.ProtocolError as exc:
        raise UserError(str(exc)) from None


def _um(v: float, what: str) -> int:
    um = round(v * 1e6)
    if abs(um) > 100_000_000:
        raise UserError(f"{what} = {v} m: expected |value| <= 100 m")
    return um


def _info(fr: P.Frame, elapsed: float, reset_seen: bool) -> BoardInfo:
    f = fr.fields
    return BoardInfo(fw_version=f"{f['fw_version'] >> 8}.{f['fw_version'] & 0xFF}",
                     protocol_version=f["protocol_version"], protocol_hash=f["protocol_hash"],
                     lut_spec_hash=f["lut_spec_hash"],
                     eeprom_status=P.enum_name("EEPROM_STATUS", f["eeprom_status"]),
                     mode=P.enum_name("MODE", f["mode"]), param_count=f["param_count"],
                     answer_after_s=elapsed, reset_seen=reset_seen,
                     faults=tuple(flag_names("FAULT", f["faults"])),
                     reset_flags=tuple(flag_names("RESET_FLAG", f["reset_flags"])),
                     protection=P.enum_name("PROTECTION", f["protection"]),
                     bus_recoveries=f["bus_recoveries"], uart_overruns=f["uart_overruns"],
                     uart_frame_errors=f["uart_frame_errors"],
                     law=P.enum_name("LAW", f["law_id"]))
