"""Spec loading: the shipped specs, the printed rule table, and errors a user can act on."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from mamr_codegen.errors import SpecError
from mamr_codegen.spec import DEFAULT_SPEC, SPEC_DIR, load_spec, parse_spec_text

PAPER_TEXT = DEFAULT_SPEC.read_text(encoding="utf-8")


def rule_map(spec):
    """{(e_theta term, e_y term, de_theta term): output term} for full-antecedent rules."""
    out = {}
    for rule in spec.rules:
        names = tuple(spec.inputs[a.input].terms[a.term].name for a in rule.antecedents)
        out[names] = spec.output.terms[rule.consequent].name
    return out


def test_printed_table_is_read_exactly_as_printed(printed_spec):
    # The paper's table, transcribed cell by cell: rows e_theta, blocks e_y, columns de_theta.
    printed = {
        "N": ["P N N", "P N N", "P N N"],
        "Z": ["N N P", "N - P", "N P P"],
        "P": ["N P P", "N P P", "N P P"],
    }
    expected = {}
    for row, blocks in printed.items():
        for ey, block in zip("NZP", blocks):
            for de, cell in zip("NZP", block.split()):
                if cell != "-":
                    expected[(row, ey, de)] = cell
    assert rule_map(printed_spec) == expected
    assert len(printed_spec.rules) == 26  # the "-" cell is no rule


def test_default_table_is_antisymmetric(paper_spec):
    rules = rule_map(paper_spec)
    flip = {"N": "P", "Z": "Z", "P": "N"}
    for (et, ey, de), out in rules.items():
        assert rules[(flip[et], flip[ey], flip[de])] == flip[out]


def test_specs_differ_only_in_row_n(paper_spec, printed_spec):
    a, b = rule_map(paper_spec), rule_map(printed_spec)
    assert {k for k in a if a[k] != b[k]} == {(("N", ey, de)) for ey in "NZP" for de in "NP"}
    assert paper_spec.inputs == printed_spec.inputs and paper_spec.operators == printed_spec.operators


def test_hash_ignores_comments_and_layout_but_not_content():
    base = parse_spec_text(PAPER_TEXT)
    reformatted = parse_spec_text("# another comment\n" + PAPER_TEXT.replace(" = ", "="))
    line = f"threshold = {base.brake.threshold:g}\n"
    assert line in PAPER_TEXT
    changed = parse_spec_text(PAPER_TEXT.replace(line, "threshold = 0.25\n"))
    assert base.hash == reformatted.hash
    assert base.hash != changed.hash
    assert 0 <= base.hash < 2**32


def test_rule_list_form_equals_table_form():
    rows = PAPER_TEXT.split("[rules.table]")[1].split("[brake]")[0]
    entries = []
    blocks = {}
    for line in rows.splitlines():
        if "=" in line and not line.lstrip().startswith("#"):
            key, cells = line.split("=", 1)
            blocks[key.strip()] = cells.split("#")[0].strip().strip('"').replace("|", " ").split()
    for et, cells in blocks.items():
        for index, cell in enumerate(cells):
            ey, de = "NZP"[index // 3], "NZP"[index % 3]
            if cell != "-":
                entries.append(f'[[rules.list]]\nif = {{ e_theta = "{et}", e_y = "{ey}", de_theta = "{de}" }}\nthen = "{cell}"\n')
    listed = PAPER_TEXT.split("[rules.table]")[0] + "\n".join(entries) + "\n[brake]" + PAPER_TEXT.split("[brake]")[1]
    assert parse_spec_text(listed).rules == parse_spec_text(PAPER_TEXT).rules


def _broken(old: str, new: str) -> str:
    """PAPER_TEXT with the first line matching regex ``old`` replaced (tuning-proof)."""
    text, count = re.subn(old, lambda _: new, PAPER_TEXT, count=1, flags=re.MULTILINE)
    assert count == 1, old
    return text


GAUSS_Z = r'^terms\.Z = \{ mf = "gaussmf", params = \[[^\]]*\] \}'


@pytest.mark.parametrize(
    "old, new, key, words",
    [
        (r"^\[operators\]$", "[operators]\nandd = \"min\"", "operators.andd", "one of the keys"),
        (r'^and = ".*"', 'and = "mean"', "operators.and", '"min" or "prod"'),
        (r"^Z = .*$", 'Z = "N N P | N - Q | N P P"', "rules.table.Z (cell 6)", "output term"),
        (r"^Z = .*$", 'Z = "N N P | N - P P | N P"', "rules.table.Z", "3 blocks"),
        (GAUSS_Z, 'terms.Z = { mf = "gaussmf", params = [0.0, 0.0] }', "inputs.e_theta.terms.Z.params", "sigma != 0"),
        (GAUSS_Z, 'terms.Z = { mf = "gauss", params = [12.0, 0.0] }', "inputs.e_theta.terms.Z.mf", "one of trimf"),
        (r"^universe = \[-90\.0, 90\.0\]", "universe = [-190.0, 190.0]", "inputs.e_theta.universe", "int16"),
        (r"^universe = \[-1\.0, 1\.0\]\n(?=terms\.N = \{ mf = \"sigmf\", params = \[-[0-9.]+, -0)",
         "universe = [1.0, -1.0]\n", "inputs.e_y.universe", "lo < hi"),
        (r"^threshold = .*$", "threshold = 1.5", "brake.threshold", "inside the output universe"),
        (r"^hysteresis = .*$", "hysteresis = 0.3", "brake.hysteresis", "< threshold"),
        (r"^points = .*$", "points = [16, 16]", "lut.points", "3 integers"),
        (r"^entry_bits = .*$", "entry_bits = 12", "lut.entry_bits", "8 or 16"),
        (r"^\[inputs\.de_theta\]$", "[inputs.d_theta]", "inputs", "exactly the inputs"),
        (r'^unit = "m"$', 'unit = "mm"', "inputs.e_y.unit", '"m"'),
    ],
)
def test_errors_name_key_expected_and_found(old, new, key, words):
    with pytest.raises(SpecError) as info:
        parse_spec_text(_broken(old, new), "my.toml")
    message = str(info.value)
    assert message.startswith(f"my.toml: {key}: expected "), message
    assert words in message and ", found " in message


def test_unused_term_is_an_error():
    text = _broken(r"^terms\.P = \{ mf = \"sigmf\", params = \[10\.0, 0\.5\] \}.*$",
                   "terms.P = { mf = \"sigmf\", params = [10.0, 0.5] }\nterms.Q = { mf = \"trimf\", params = [0, 0.5, 1] }")
    with pytest.raises(SpecError, match=r"output.terms.Q: expected a term used by some rule"):
        parse_spec_text(text, "my.toml")


def test_duplicate_rule_is_an_error():
    text = _broken(r"^\[brake\]", '[[rules.list]]\nif = { e_theta = "P", e_y = "P", de_theta = "P" }\nthen = "N"\n\n[brake]')
    with pytest.raises(SpecError, match=r"same IF part"):
        parse_spec_text(text, "my.toml")


def test_unknown_term_in_rule_list():
    text = _broken(r"^\[brake\]", '[[rules.list]]\nif = { e_theta = "PP" }\nthen = "N"\n\n[brake]')
    with pytest.raises(SpecError, match=r"rules.list\[0\].if.e_theta: expected a term of e_theta"):
        parse_spec_text(text, "my.toml")


def test_syntax_error_keeps_the_location():
    with pytest.raises(SpecError, match=r"my.toml: \(syntax\): expected valid TOML, found .*line 1"):
        parse_spec_text("[meta\n", "my.toml")


def test_missing_file(tmp_path: Path):
    with pytest.raises(SpecError, match=r"nope.toml: \(file\): expected a readable TOML file"):
        load_spec(tmp_path / "nope.toml")


def test_shipped_specs_all_load():
    for path in sorted(SPEC_DIR.glob("*.toml")):
        assert load_spec(path).rules
