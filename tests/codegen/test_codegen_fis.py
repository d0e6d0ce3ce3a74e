"""MATLAB .fis import/export: files written here in MATLAB's format, and round trips."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from mamr_codegen import fis
from mamr_codegen.errors import SpecError
from mamr_codegen.inference import FloatEngine
from mamr_codegen.spec import parse_spec_text

# As MATLAB's Fuzzy Logic Designer saves it (version 2.0 syntax), with names of the lab's choosing.
LAB_FIS = """[System]
Name='lab_parking'
Type='mamdani'
Version=2.0
NumInputs=3
NumOutputs=1
NumRules=4
AndMethod='min'
OrMethod='max'
ImpMethod='min'
AggMethod='max'
DefuzzMethod='centroid'

[Input1]
Name='heading'
Range=[-90 90]
NumMFs=2
MF1='neg':'zmf',[-30 0]
MF2='pos':'smf',[0 30]

[Input2]
Name='lateral'
Range=[-1 1]
NumMFs=2
MF1='left':'trapmf',[-1 -1 -0.2 0.1]
MF2='right':'trimf',[-0.1 1 1]

[Input3]
Name='rate'
Range=[-60 60]
NumMFs=1
MF1='any':'gaussmf',[30 0]

[Output1]
Name='F'
Range=[-1 1]
NumMFs=2
MF1='b2':'sigmf',[-10 -0.5]
MF2='b1':'sigmf',[10 0.5]

[Rules]
1 0 0, 1 (1) : 1
2 -1 0, 2 (0.8) : 1
0 1 1, 1 (1) : 2
0 2 0, 2 (0.5) : 1
"""

SAME_AS_TOML = """
[meta]
name = "lab_parking"
[inputs.e_theta]
universe = [-90.0, 90.0]
terms.neg = { mf = "zmf", params = [-30.0, 0.0] }
terms.pos = { mf = "smf", params = [0.0, 30.0] }
[inputs.e_y]
universe = [-1.0, 1.0]
terms.left = { mf = "trapmf", params = [-1.0, -1.0, -0.2, 0.1] }
terms.right = { mf = "trimf", params = [-0.1, 1.0, 1.0] }
[inputs.de_theta]
universe = [-60.0, 60.0]
terms.any = { mf = "gaussmf", params = [30.0, 0.0] }
[output]
universe = [-1.0, 1.0]
terms.b2 = { mf = "sigmf", params = [-10.0, -0.5] }
terms.b1 = { mf = "sigmf", params = [10.0, 0.5] }
[operators]
and = "min"
or = "max"
implication = "min"
aggregation = "max"
[[rules.list]]
if = { e_theta = "neg" }
then = "b2"
[[rules.list]]
if = { e_theta = "pos", e_y = "not left" }
then = "b1"
weight = 0.8
[[rules.list]]
if = { e_y = "left", de_theta = "any" }
then = "b2"
connective = "or"
[[rules.list]]
if = { e_y = "right" }
then = "b1"
weight = 0.5
[brake]
threshold = 0.2
"""


def _design(spec):
    """Everything that shapes F (not names, descriptions or file paths)."""
    return (spec.inputs, spec.output.terms, spec.output.lo, spec.output.hi, spec.rules, spec.operators, spec.defuzz)


def test_import_matches_the_hand_written_spec(tmp_path):
    path = tmp_path / "lab.fis"
    path.write_text(LAB_FIS)
    imported = fis.read_fis(path)
    expected = parse_spec_text(SAME_AS_TOML)
    assert _design(imported) == _design(expected)
    assert "heading -> e_theta" in imported.description
    rng = np.random.default_rng(0)
    x = [rng.uniform(-100, 100, 2000), rng.uniform(-1.2, 1.2, 2000), rng.uniform(-70, 70, 2000)]
    np.testing.assert_array_equal(FloatEngine(imported)(*x), FloatEngine(expected)(*x))


def test_fis_round_trip_of_the_shipped_specs(paper_spec, printed_spec):
    for spec in (paper_spec, printed_spec):
        again = fis.parse_fis(fis.write_fis(spec), threshold=spec.brake.threshold)
        assert _design(again) == _design(spec)


def test_imported_lab_file_round_trips_through_fis_and_toml(tmp_path):
    imported = fis.parse_fis(LAB_FIS)
    assert _design(fis.parse_fis(fis.write_fis(imported))) == _design(imported)
    toml_again = parse_spec_text(fis.spec_to_toml(imported, note="round trip"))
    assert dataclasses.replace(toml_again, source="x") == dataclasses.replace(imported, source="x")


@pytest.mark.parametrize(
    "old, new, key",
    [
        ("Type='mamdani'", "Type='sugeno'", "[System] Type"),
        ("NumInputs=3", "NumInputs=2", "[System] NumInputs"),
        ("DefuzzMethod='centroid'", "DefuzzMethod='bisector'", "[System] DefuzzMethod"),
        ("AggMethod='max'", "AggMethod='probor'", "[System] AggMethod"),
        ("MF2='pos':'smf',[0 30]", "MF2='pos' 'smf' [0 30]", "[Input1] MF2"),
        ("0 2 0, 2 (0.5) : 1", "0 2 0, 3 (0.5) : 1", "[Rules] line 45"),
        ("0 2 0, 2 (0.5) : 1", "0 2, 2 (0.5) : 1", "[Rules] line 45"),
    ],
)
def test_unsupported_or_broken_fis_is_refused_by_name(old, new, key):
    assert old in LAB_FIS
    with pytest.raises(SpecError) as info:
        fis.parse_fis(LAB_FIS.replace(old, new), "lab.fis")
    assert str(info.value).startswith(f"lab.fis: {key}: expected ")


def test_unknown_mf_kind_is_reported_against_the_spec_key():
    with pytest.raises(SpecError, match=r"inputs.e_theta.terms.pos.mf: expected one of"):
        fis.parse_fis(LAB_FIS.replace("'smf',[0 30]", "'dsigmf',[0 30]"), "lab.fis")
