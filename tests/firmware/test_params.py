"""Parameter store: defaults, range checks, SET/GET over the link, EEPROM image and recovery."""

from __future__ import annotations

import functools
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mamr_codegen import protocol as P
from mamr_host import protocol as proto
from mamr_host.firmware_build import ROOT
from mamr_host.sil.hostcore import HostCore

from core_host import CoreHost

STATUS = {name: value for name, value, _doc in proto.enum("EEPROM_STATUS").values}


def lut_macro(name: str) -> int:
    text = (ROOT / "firmware/include/mamr_lut_table.h").read_text()
    return int(re.search(rf"#define {name} \(?(-?\d+)", text).group(1))


@functools.lru_cache(maxsize=1)
def default_spec_params() -> dict[str, int]:
    from mamr_codegen.spec import DEFAULT_SPEC, load_spec

    return dict(load_spec(DEFAULT_SPEC).params)


def default(p: P.Param) -> int:
    """The protocol's default, the LUT header's for symbolic ones, the default spec's [params]
    where it sets one."""
    if p.name in default_spec_params():
        return default_spec_params()[p.name]
    return p.default if isinstance(p.default, int) else lut_macro(p.default)


def get(link: CoreHost, p: P.Param) -> dict:
    (reply,) = link.send("GET_PARAM", param_id=p.id)
    assert reply.name == "PARAM"
    return reply.fields


def test_every_parameter_reports_the_definition(link):
    for p in P.PARAMS:
        assert get(link, p) == {"param_id": p.id, "value": default(p), "min_value": p.min,
                                "max_value": p.max, "default_value": default(p)}


@given(st.sampled_from(P.PARAMS), st.integers(-2**31, 2**31 - 1))
@settings(max_examples=200)
def test_set_param_is_range_checked(core_lib, p, value):
    link = CoreHost(HostCore(core_lib))
    reply = link.set_param(p.name, value)
    if p.min <= value <= p.max:
        assert reply.name == "ACK"
        assert get(link, p)["value"] == value
    else:
        assert reply.fields["reason"] == proto.enum_value("NAK_REASON", "OUT_OF_RANGE")
        assert get(link, p)["value"] == default(p)


def test_bounds_are_inclusive(link):
    p = proto.param_by_name("timeout_ms")
    assert link.set_param(p.name, p.min).name == "ACK"
    assert link.set_param(p.name, p.max).name == "ACK"
    assert link.set_param(p.name, p.max + 1).name == "NAK"


def test_unknown_parameter_id(link):
    (nak,) = link.send("SET_PARAM", param_id=len(P.PARAMS), value=0)
    assert nak.fields["reason"] == proto.enum_value("NAK_REASON", "BAD_PARAM_ID")


def test_goal_is_all_or_nothing(link):
    goal_x = proto.param_by_name("goal_x_um")
    (nak,) = link.send("GOAL", x_um=5, y_um=200_000_000, beta_bam=0, free_x=0)
    assert nak.name == "NAK"
    assert link.core.param(goal_x.id) == goal_x.default
    (ack,) = link.send("GOAL", x_um=5, y_um=6, beta_bam=-7, free_x=1)
    assert ack.name == "ACK"
    assert [link.core.param(i) for i in (12, 13, 14, 15)] == [5, 6, -7, 1]


def test_load_defaults(link):
    kp = proto.param_by_name("kp_x_mN_per_m")
    link.set_param(kp.name, 77)
    link.send("LOAD_DEFAULTS")
    assert link.core.param(kp.id) == kp.default


def _saved_image(link: CoreHost) -> bytes:
    link.set_param("kp_x_mN_per_m", 1234)
    link.set_param("goal_beta_bam", -9000)
    (ack,) = link.send("SAVE_PARAMS")
    assert ack.name == "ACK" and link.core.eeprom_dirty
    image = link.core.eeprom_image()
    assert not link.core.eeprom_dirty
    return image


def test_save_and_reload_round_trip(link, core_lib):
    image = _saved_image(link)
    assert len(image) == P.eeprom_image_len()
    values = proto.unpack_eeprom(image)  # the host reads what the firmware wrote
    assert values[1] == 1234 and values[14] == -9000
    assert proto.pack_eeprom(values) == image
    again = HostCore(core_lib, image)
    assert again.eeprom_status == STATUS["OK"]
    assert [again.param(i) for i in range(len(P.PARAMS))] == values
    (info,) = CoreHost(again).send("INFO_REQ")
    assert info.fields["eeprom_status"] == STATUS["OK"]


@pytest.mark.parametrize("image,status", [
    (b"", "BLANK"), (b"\xff" * P.eeprom_image_len(), "BLANK"), (b"\x4d\x52\x00", "SHORT"),
    (b"\x00" * P.eeprom_image_len(), "BAD_MAGIC")])
def test_unusable_images_fall_back_to_defaults(core_lib, image, status):
    core = HostCore(core_lib, image)
    assert core.eeprom_status == STATUS[status]
    assert [core.param(p.id) for p in P.PARAMS] == [default(p) for p in P.PARAMS]
    (info,) = CoreHost(core).send("INFO_REQ")
    assert info.fields["eeprom_status"] == STATUS[status]
    assert info.fields["protocol_hash"] == proto.PROTOCOL_HASH


@given(st.data())
@settings(max_examples=150)
def test_any_corrupted_byte_gives_defaults(core_lib, data):
    image = bytearray(_saved_image(CoreHost(HostCore(core_lib))))
    i = data.draw(st.integers(0, len(image) - 1))
    image[i] ^= data.draw(st.integers(1, 255))
    core = HostCore(core_lib, bytes(image))
    assert core.eeprom_status in (STATUS["BAD_MAGIC"], STATUS["BAD_LAYOUT"], STATUS["BAD_CRC"])
    assert [core.param(j) for j in range(len(P.PARAMS))] == [default(p) for p in P.PARAMS]


def test_other_layout_and_out_of_range_values_are_refused(core_lib):
    values = [default(p) for p in P.PARAMS]
    good = proto.pack_eeprom(values)
    other = bytearray(good)
    other[2] ^= 0xFF  # written by firmware with another parameter table
    body = bytes(other[:-2])
    other[-2:] = proto.crc16(body).to_bytes(2, "little")
    assert HostCore(core_lib, bytes(other)).eeprom_status == STATUS["BAD_LAYOUT"]
    values[10] = 1  # timeout_ms below its minimum, with a valid CRC
    core = HostCore(core_lib, proto.pack_eeprom(values))
    assert core.eeprom_status == STATUS["BAD_RANGE"]
    assert core.param(10) == proto.param_by_name("timeout_ms").default


@given(st.binary(max_size=100))
def test_random_images_never_crash(core_lib, image):
    core = HostCore(core_lib, image)
    assert core.eeprom_status in STATUS.values()
    assert core.outputs().drive_mN == 0
