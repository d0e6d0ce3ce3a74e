"""A spec's [params] table: firmware parameter defaults by protocol name, checked against the
protocol's parameter table, carried by every writer (TOML, .fis) and emitted into the header."""

from __future__ import annotations

import re

import pytest
from mamr_codegen import fis
from mamr_codegen.cemit import emit_header
from mamr_codegen.errors import SpecError
from mamr_codegen.fis import spec_to_toml
from mamr_codegen.protocol import PARAMS
from mamr_codegen.spec import DEFAULT_SPEC, parse_spec_text

PAPER_TEXT = DEFAULT_SPEC.read_text(encoding="utf-8")


def with_params(body: str, source: str = "tuned.toml"):
    return parse_spec_text(PAPER_TEXT + "\n[params]\n" + body + "\n", source)


def test_params_are_kept_in_protocol_order_and_change_the_hash():
    spec = with_params("drive_max_mN = 9000\nalign_drive_mN = -4000")
    assert spec.params == (("align_drive_mN", -4000), ("drive_max_mN", 9000))
    plain = parse_spec_text(PAPER_TEXT)
    assert plain.params == () and spec.hash != plain.hash
    # An empty [params] is the same design as none at all (and the shipped hash is unchanged).
    assert with_params("").hash == plain.hash


@pytest.mark.parametrize("body, key, expected", [
    ("align_drive = 4000", "params.align_drive", "a firmware parameter name of the protocol"),
    ("drive_max_mN = 20001", "params.drive_max_mN", "an integer in 0..20000 [mN]"),
    ("drive_max_mN = -1", "params.drive_max_mN", "an integer in 0..20000 [mN]"),
    ("drive_max_mN = 9000.5", "params.drive_max_mN", "an integer in 0..20000 [mN]"),
    ("free_x = true", "params.free_x", "an integer in 0..1 [bool]"),
    ("brake_on_raw = 4000", "params.brake_on_raw", "set [brake] threshold / hysteresis"),
    ("excite_max_mN = 5000", "params.excite_max_mN", "arm EXCITE on the robot"),
])
def test_bad_params_name_file_key_and_what_was_expected(body, key, expected):
    with pytest.raises(SpecError) as err:
        with_params(body)
    assert err.value.source == "tuned.toml" and err.value.key == key
    assert expected in err.value.expected
    assert str(err.value).startswith(f"tuned.toml: {key}: expected ")


def test_params_must_be_a_table():
    with pytest.raises(SpecError, match=r"x.toml: params: expected a table"):
        parse_spec_text("params = 3\n" + PAPER_TEXT, "x.toml")


def test_toml_and_fis_writers_carry_params():
    spec = with_params("est_beta_q16 = 333\nsteer_max_bam = 5000")
    again = parse_spec_text(spec_to_toml(spec, note="round trip"))
    assert again.params == spec.params and again.hash == spec.hash
    text = fis.write_fis(spec)
    assert "% mamr: params = { est_beta_q16 = 333, steer_max_bam = 5000 }" in text
    back = fis.import_fis(text, "tuned.fis")
    assert back.spec.params == spec.params and back.spec.hash == spec.hash


def test_header_macro_gives_each_set_parameter_its_value_and_the_rest_def(tmp_path):
    from mamr_codegen.lut import compile_lut

    spec = with_params("align_drive_mN = -4000\nsteer_max_bam = 5000")
    text = emit_header(compile_lut(spec), "tuned.toml", "test")
    body = re.search(r"#define MAMR_LUT_PARAM_DEFAULT\(id, def\) \((.*?)\(def\)\)", text, re.S)
    arms = re.findall(r"\(id\) == MAMR_PARAM_(\w+) \? (-?\d+)L", body.group(1))
    assert arms == [("ALIGN_DRIVE_MN", "-4000"), ("STEER_MAX_BAM", "5000")]
    assert {p.name.upper() for p in PARAMS} >= {a for a, _v in arms}
    plain = emit_header(compile_lut(parse_spec_text(PAPER_TEXT)), "paper.toml", "test")
    assert "#define MAMR_LUT_PARAM_DEFAULT(id, def) (def)\n" in plain
