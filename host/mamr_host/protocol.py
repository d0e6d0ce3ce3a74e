"""Host side of the mamr wire protocol: COBS framing, CRC-16, pack/unpack of every message.

Nothing here restates the protocol: ids, layouts, CRC parameters and enums are read from
:mod:`mamr_codegen.protocol`, the same definition that generates the firmware's
``mamr_protocol.h``. See ``docs/protocol.md`` for the byte layouts.

Typical use::

    raw = encode_frame("POSE", seq, t_us=..., x_um=..., y_um=..., yaw_bam=..., valid=1)
    reader = FrameReader()
    for frame in reader.feed(serial_bytes):
        if frame.name == "TELEMETRY":  # a TELEMETRY_COMPACT arrives completed, compact=True
            frame.fields["drive_mN"]
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

from mamr_codegen import protocol as definition
from mamr_codegen.protocol import Enum, Message, Param

PROTOCOL_VERSION = definition.PROTOCOL_VERSION
PROTOCOL_HASH = definition.protocol_hash()
DEFAULT_BAUD = definition.DEFAULT_BAUD
MAX_PAYLOAD = definition.FRAME_HEADER_LEN + definition.FRAME_MAX_BODY + definition.FRAME_CRC_LEN

_BY_NAME = {m.name: m for m in definition.MESSAGES}
_BY_ID = {m.id: m for m in definition.MESSAGES}
_ENUMS = {e.name: e for e in definition.ENUMS}
_PARAMS = {p.name: p for p in definition.PARAMS}
_TELEMETRY, _TELEMETRY_COMPACT = _BY_NAME["TELEMETRY"], _BY_NAME["TELEMETRY_COMPACT"]
#: TELEMETRY's fields that TELEMETRY_COMPACT leaves out (counters, faults, halt reason, attempts)
_TELEMETRY_TAIL = tuple(f.name for f in _TELEMETRY.fields[len(_TELEMETRY_COMPACT.fields):])


class ProtocolError(ValueError):
    """A frame or field that does not fit the protocol; the message names the culprit."""


class FramingError(ProtocolError):
    """Bad COBS, or a payload too short or too long (the firmware's framing_errors)."""


class CrcError(ProtocolError):
    """The CRC-16 of a frame does not match its bytes (the firmware's crc_errors)."""


@dataclass(frozen=True)
class Frame:
    """One decoded frame: its message, the sender's seq and the body fields by name."""

    message: Message
    seq: int
    fields: dict = field(default_factory=dict)
    #: 1 = a TELEMETRY_COMPACT that :class:`FrameReader` completed into a TELEMETRY: the fields
    #: it left out are those of the last full TELEMETRY (carried forward).
    compact: bool = False

    @property
    def name(self) -> str:
        return self.message.name


# --- lookup ---------------------------------------------------------------------------------

def message_by_name(name: str) -> Message:
    """The message called ``name`` (e.g. ``"POSE"``)."""
    try:
        return _BY_NAME[name.upper()]
    except KeyError:
        raise ProtocolError(f"unknown message {name!r}; known: {', '.join(_BY_NAME)}") from None


def message_by_id(msg_id: int) -> Message:
    """The message with id ``msg_id``."""
    try:
        return _BY_ID[msg_id]
    except KeyError:
        raise ProtocolError(f"unknown message id 0x{msg_id:02X}") from None


def enum(name: str) -> Enum:
    """An enumeration of the protocol (``MODE``, ``NAK_REASON``, ``EEPROM_STATUS``, ...)."""
    try:
        return _ENUMS[name]
    except KeyError:
        raise ProtocolError(f"unknown enum {name!r}; known: {', '.join(_ENUMS)}") from None


def enum_value(enum_name: str, value_name: str) -> int:
    """Numeric value of ``enum_name.value_name`` (e.g. ``enum_value("MODE", "ALIGN")``)."""
    for name, value, _doc in enum(enum_name).values:
        if name == value_name.upper():
            return value
    names = ", ".join(n for n, _v, _d in enum(enum_name).values)
    raise ProtocolError(f"{enum_name} has no value {value_name!r}; known: {names}")


def enum_name(enum_name_: str, value: int) -> str:
    """Name of a numeric enum value, or ``"?<value>"`` for one this host does not know."""
    return enum(enum_name_).by_value(value) or f"?{value}"


def param_by_name(name: str) -> Param:
    """The parameter called ``name`` (e.g. ``"kp_x_mN_per_m"``)."""
    try:
        return _PARAMS[name]
    except KeyError:
        raise ProtocolError(f"unknown parameter {name!r}; known: {', '.join(_PARAMS)}") from None


def param_by_id(param_id: int) -> Param:
    """The parameter with id ``param_id``."""
    if not 0 <= param_id < len(definition.PARAMS):
        raise ProtocolError(f"unknown parameter id {param_id} (0..{len(definition.PARAMS) - 1})")
    return definition.PARAMS[param_id]


# --- CRC and COBS ---------------------------------------------------------------------------

def crc16(data: bytes, crc: int = definition.CRC16_INIT) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (``crc16(b"123456789") == 0x29B1``)."""
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ definition.CRC16_POLY) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc ^ definition.CRC16_XOROUT


def cobs_encode(data: bytes) -> bytes:
    """COBS-encode ``data``: the result has no zero byte (the delimiter is not appended)."""
    out = bytearray()
    block = bytearray()
    for byte in data:
        if byte == 0:
            out += bytes([len(block) + 1]) + block
            block.clear()
            continue
        block.append(byte)
        if len(block) == 254:
            out += b"\xff" + block
            block.clear()
    out += bytes([len(block) + 1]) + block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Invert :func:`cobs_encode`; raises :class:`ProtocolError` on malformed input."""
    out = bytearray()
    i = 0
    while i < len(data):
        code = data[i]
        if code == 0:
            raise FramingError(f"COBS: zero byte at offset {i}")
        end = i + code
        if end > len(data):
            raise FramingError(f"COBS: block at offset {i} wants {code - 1} bytes, "
                                f"{len(data) - i - 1} left")
        chunk = data[i + 1:end]
        if 0 in chunk:
            raise FramingError(f"COBS: zero byte inside block at offset {i}")
        out += chunk
        i = end
        if code != 0xFF and i < len(data):
            out.append(0)
    return bytes(out)


# --- bodies ---------------------------------------------------------------------------------

def _fmt(msg: Message) -> str:
    return "<" + "".join(definition.TYPES[f.type][0] for f in msg.fields)


def _limits(type_name: str) -> tuple[int, int]:
    size = definition.TYPES[type_name][1] * 8
    if type_name.startswith("u"):
        return 0, 2**size - 1
    return -(2 ** (size - 1)), 2 ** (size - 1) - 1


def pack_body(message: Message | str, fields: dict) -> bytes:
    """Body bytes of ``message`` from a dict holding exactly its fields (ints, range-checked)."""
    msg = message_by_name(message) if isinstance(message, str) else message
    names = [f.name for f in msg.fields]
    missing = [n for n in names if n not in fields]
    extra = [n for n in fields if n not in names]
    if missing or extra:
        raise ProtocolError(f"{msg.name}: missing fields {missing}, unexpected {extra}; "
                            f"expected exactly {names}")
    values = []
    for f in msg.fields:
        v = fields[f.name]
        lo, hi = _limits(f.type)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise ProtocolError(f"{msg.name}.{f.name}: expected an integer in [{lo}, {hi}] "
                                f"({f.type}), found {v!r}")
        values.append(v)
    return struct.pack(_fmt(msg), *values)


def unpack_body(message: Message | str, body: bytes) -> dict:
    """Fields of ``message`` from its body bytes (length must match the layout)."""
    msg = message_by_name(message) if isinstance(message, str) else message
    if len(body) != msg.body_len:
        raise ProtocolError(f"{msg.name}: body is {len(body)} bytes, layout says {msg.body_len}")
    return dict(zip((f.name for f in msg.fields), struct.unpack(_fmt(msg), body)))


# --- frames ---------------------------------------------------------------------------------

def encode_payload(message: Message | str, seq: int, **fields) -> bytes:
    """Decoded payload (id, seq, body, CRC) of one frame, before COBS."""
    msg = message_by_name(message) if isinstance(message, str) else message
    if not 0 <= seq <= 0xFFFF:
        raise ProtocolError(f"{msg.name}: seq must be in [0, 65535], found {seq}")
    head = struct.pack("<BH", msg.id, seq) + pack_body(msg, fields)
    return head + struct.pack("<H", crc16(head))


def encode_frame(message: Message | str, seq: int, **fields) -> bytes:
    """Wire bytes of one frame: COBS(payload) followed by the 0x00 delimiter."""
    return cobs_encode(encode_payload(message, seq, **fields)) + bytes([definition.FRAME_DELIMITER])


def decode_payload(payload: bytes) -> Frame:
    """Check the CRC and unpack a decoded payload; raises :class:`ProtocolError`."""
    minimum = definition.FRAME_HEADER_LEN + definition.FRAME_CRC_LEN
    if len(payload) < minimum:
        raise FramingError(f"frame of {len(payload)} bytes is shorter than header + CRC "
                            f"({minimum})")
    if len(payload) > MAX_PAYLOAD:
        raise FramingError(f"frame of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    head, (want,) = payload[:-2], struct.unpack("<H", payload[-2:])
    got = crc16(head)
    if got != want:
        raise CrcError(f"CRC mismatch: frame says 0x{want:04X}, bytes give 0x{got:04X}")
    msg_id, seq = struct.unpack("<BH", head[:3])
    msg = message_by_id(msg_id)
    return Frame(msg, seq, unpack_body(msg, head[3:]))


def decode_frame(raw: bytes) -> Frame:
    """Decode one frame given its COBS bytes (a trailing 0x00 delimiter is allowed)."""
    if raw.endswith(bytes([definition.FRAME_DELIMITER])):
        raw = raw[:-1]
    return decode_payload(cobs_decode(raw))


@dataclass
class FrameReader:
    """Reassembles frames from a byte stream, dropping and counting bad ones like the firmware.

    ``feed`` returns the good frames; ``crc_errors``, ``framing_errors`` and ``unknown_msgs``
    count the rest, and ``last_error`` says what went wrong most recently.
    """

    crc_errors: int = 0
    framing_errors: int = 0
    unknown_msgs: int = 0
    last_error: str = ""
    _buf: bytearray = field(default_factory=bytearray)
    #: the fields of the last full TELEMETRY that TELEMETRY_COMPACT leaves out (None: none yet)
    telemetry_tail: dict | None = None

    def feed(self, data: bytes) -> list[Frame]:
        frames = []
        for byte in data:
            if byte != definition.FRAME_DELIMITER:
                if len(self._buf) <= 2 * MAX_PAYLOAD:  # bound memory on a stream of garbage
                    self._buf.append(byte)
                continue
            raw, self._buf = bytes(self._buf), bytearray()
            if raw:
                frame = self._decode(raw)
                if frame is not None:
                    frames.append(self._complete(frame))
        return frames

    def _complete(self, frame: Frame) -> Frame:
        """A TELEMETRY_COMPACT becomes the TELEMETRY it stands for (the left-out fields carried
        forward from the last full one; 0 before any full one came); a full TELEMETRY is
        remembered for that."""
        if frame.message is _TELEMETRY:
            self.telemetry_tail = {k: frame.fields[k] for k in _TELEMETRY_TAIL}
            return frame
        if frame.message is not _TELEMETRY_COMPACT:
            return frame
        tail = self.telemetry_tail or dict.fromkeys(_TELEMETRY_TAIL, 0)
        return Frame(_TELEMETRY, frame.seq, {**frame.fields, **tail}, compact=True)

    def _decode(self, raw: bytes) -> Frame | None:
        try:
            return decode_payload(cobs_decode(raw))
        except FramingError as exc:
            self.framing_errors += 1
            self.last_error = str(exc)
        except CrcError as exc:
            self.crc_errors += 1
            self.last_error = str(exc)
        except ProtocolError as exc:
            self.unknown_msgs += 1
            self.last_error = str(exc)
        return None


# --- EEPROM image (parameters persisted by SAVE_PARAMS) -------------------------------------

def pack_eeprom(values: list[int]) -> bytes:
    """The firmware's EEPROM image of one value per parameter (id order)."""
    if len(values) != len(definition.PARAMS):
        raise ProtocolError(f"EEPROM image: expected {len(definition.PARAMS)} values, "
                            f"found {len(values)}")
    head = struct.pack("<HH", definition.EEPROM_MAGIC, definition.eeprom_layout_hash())
    body = head + struct.pack(f"<{len(values)}i", *values)
    return body + struct.pack("<H", crc16(body))


def unpack_eeprom(image: bytes) -> list[int]:
    """Parameter values of an EEPROM image; raises :class:`ProtocolError` naming the defect."""
    n = definition.eeprom_image_len()
    if len(image) < n:
        raise ProtocolError(f"EEPROM image: {len(image)} bytes, layout needs {n}")
    magic, layout = struct.unpack("<HH", image[:4])
    if magic != definition.EEPROM_MAGIC:
        raise ProtocolError(f"EEPROM image: magic 0x{magic:04X}, "
                            f"expected 0x{definition.EEPROM_MAGIC:04X}")
    if layout != definition.eeprom_layout_hash():
        raise ProtocolError(f"EEPROM image: layout 0x{layout:04X}, this parameter table is "
                            f"0x{definition.eeprom_layout_hash():04X}")
    (want,) = struct.unpack("<H", image[n - 2:n])
    if crc16(image[:n - 2]) != want:
        raise CrcError("EEPROM image: CRC mismatch")
    return list(struct.unpack(f"<{len(definition.PARAMS)}i", image[4:n - 2]))
