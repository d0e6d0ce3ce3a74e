"""The fixed-point table: C lookup == Python twin bit for bit, properties, budgets, staleness."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess

import numpy as np
import pytest
from conftest import (
    C_FLAGS,
    CORE,
    INCLUDE,
    build_for_lut,
    build_host_lookup,
    run_c_lookup,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from mamr_codegen import report
from mamr_codegen.cemit import emit_header
from mamr_codegen.cli import header_text
from mamr_codegen.inference import FloatInference
from mamr_codegen.lut import compile_lut
from mamr_codegen.model import LutOptions
from mamr_codegen.paths import DEFAULT_HEADER
from mamr_codegen.spec import DEFAULT_SPEC
from mamr_codegen.units import from_raw


@pytest.fixture(scope="module")
def paper_lut(paper_spec):
    return compile_lut(paper_spec)


@pytest.fixture(scope="module")
def committed_lookup(tmp_path_factory):
    """The C lookup built for the host against the committed header (what the firmware uses)."""
    return build_host_lookup(INCLUDE, tmp_path_factory.mktemp("committed"))


def _raw_inputs(lut, n, seed):
    """Half inside the universes (plus a margin), half anywhere in int16, plus the corners and
    inputs right at the grid nodes."""
    rng = np.random.default_rng(seed)
    inside = np.stack([rng.integers(w.lo * 5 // 4 - 1, w.hi * 5 // 4 + 2, n // 2) for w in lut.warps], axis=1)
    anywhere = rng.integers(-32768, 32768, size=(n - n // 2, 3))
    corners = np.array([[s * 32767 for s in signs] for signs in np.ndindex(3, 3, 3)]) - 32767
    nodes = [np.clip(np.round(a), -32768, 32767).astype(np.int64) for a in lut.axes]
    exact = np.stack([rng.choice(a, 200) for a in nodes], axis=1)
    return np.concatenate([inside, anywhere, np.clip(corners, -32768, 32767), exact])


def test_committed_header_is_not_stale(paper_lut):
    # The committed file was written by an earlier run, so equality also shows that generation
    # is byte-identical from one run to the next.
    assert DEFAULT_HEADER.read_text(encoding="utf-8") == header_text(DEFAULT_SPEC, DEFAULT_HEADER, paper_lut), (
        "firmware/include/mamr_lut_table.h is stale: run `mamr-codegen build`"
    )


def test_generation_is_byte_identical_on_rerun(printed_spec):
    small = dataclasses.replace(printed_spec, lut=LutOptions(points=(5, 6, 7), fit="nodes"))
    first = emit_header(compile_lut(small), "spec", "command")
    assert first == emit_header(compile_lut(small), "spec", "command")
    assert "DO NOT EDIT" in first and f"0x{small.hash:08X}UL" in first


def test_c_lookup_equals_python_twin_bit_for_bit(paper_lut, committed_lookup):
    raw = _raw_inputs(paper_lut, 120_000, seed=1)
    c = run_c_lookup(committed_lookup, raw)
    py = paper_lut.eval_raw(raw[:, 0], raw[:, 1], raw[:, 2])
    assert len(c) == len(raw) >= 100_000
    mismatch = np.flatnonzero(c != py)
    assert mismatch.size == 0, f"first mismatch at {raw[mismatch[0]]}: C {c[mismatch[0]]}, Python {py[mismatch[0]]}"


@pytest.mark.parametrize(
    "options",
    [
        LutOptions(points=(5, 7, 9), entry_bits=8, breakpoints="uniform", fit="nodes"),
        LutOptions(points=(9, 4, 6), entry_bits=16, breakpoints="adaptive", fit="nodes"),
        LutOptions(points=(2, 2, 2), entry_bits=8, breakpoints="uniform", fit="least_squares"),
        LutOptions(points=(40, 3, 60), entry_bits=8, breakpoints="uniform", fit="nodes"),
    ],
    ids=["int8-uniform", "int16-adaptive-nodes", "int8-2x2x2", "int8-fine-bins"],
)
def test_other_layouts_are_bit_identical_too(printed_spec, options, tmp_path):
    lut = compile_lut(dataclasses.replace(printed_spec, lut=options))
    exe = build_for_lut(lut, tmp_path)
    raw = _raw_inputs(lut, 20_000, seed=2)
    np.testing.assert_array_equal(run_c_lookup(exe, raw), lut.eval_raw(raw[:, 0], raw[:, 1], raw[:, 2]))


@pytest.mark.parametrize(
    "options",
    [
        LutOptions(points=(18, 17, 17), entry_bits=16, breakpoints="adaptive", fit="nodes"),
        LutOptions(points=(6, 3, 7), entry_bits=8, breakpoints="uniform", fit="nodes"),
        LutOptions(points=(5, 5, 4), entry_bits=16, breakpoints="uniform", fit="least_squares"),
    ],
    ids=["int16-18x17x17", "int8-6x3x7", "int16-5x5x4-fitted"],
)
def test_half_tables_answer_as_the_whole_one(paper_spec, options, tmp_path):
    # The C keeps only the e_y >= 0 planes and looks e_y < 0 up as minus its mirror; the twin
    # evaluates the whole table, so equality is the proof that nothing was lost.
    lut = compile_lut(dataclasses.replace(paper_spec, lut=options))
    n0, n1, n2 = lut.points
    assert lut.half and lut.stored_table.shape == (n0, n1 // 2 + 1, n2)
    assert f"mamr_lut_entries[{n0 * (n1 // 2 + 1) * n2}]" in emit_header(lut, "s", "c")
    exe = build_for_lut(lut, tmp_path)
    raw = _raw_inputs(lut, 20_000, seed=3)
    np.testing.assert_array_equal(run_c_lookup(exe, raw), lut.eval_raw(raw[:, 0], raw[:, 1], raw[:, 2]))


def test_half_table_with_full_scale_entries(paper_spec, tmp_path):
    # An arbitrary antisymmetric table with entries up to +-126: the rounding and sign-split paths
    # with the largest products, mirrored.
    lut = compile_lut(dataclasses.replace(paper_spec, lut=LutOptions(points=(7, 5, 6), entry_bits=8, fit="nodes")))
    r = np.random.default_rng(11).integers(-63, 64, size=lut.table.shape)
    wild = dataclasses.replace(lut, table=r - r[::-1, ::-1, ::-1])
    assert wild.half and np.abs(wild.table).max() > 100
    exe = build_for_lut(wild, tmp_path)
    raw = _raw_inputs(wild, 20_000, seed=12)
    np.testing.assert_array_equal(run_c_lookup(exe, raw), wild.eval_raw(raw[:, 0], raw[:, 1], raw[:, 2]))


def test_tables_that_are_not_odd_keep_every_plane(printed_spec, paper_spec):
    even_e_y = compile_lut(dataclasses.replace(paper_spec, lut=LutOptions(points=(5, 4, 5), fit="nodes")))
    not_odd = compile_lut(dataclasses.replace(printed_spec, lut=LutOptions(points=(5, 5, 5), fit="nodes")))
    for lut in (even_e_y, not_odd):
        assert not lut.half and lut.stored_table.shape == lut.points
        assert "#define MAMR_LUT_HALF 0" in emit_header(lut, "s", "c")
    assert even_e_y.is_odd  # odd, but e_y has no node at 0 to mirror about


def _asymmetric(spec):
    """The spec with e_y's universe shifted off centre: its warp is not odd (u = W(x - lo))."""
    e_theta, e_y, de_theta = spec.inputs
    return dataclasses.replace(spec, inputs=(e_theta, dataclasses.replace(e_y, lo=-0.4, hi=1.3), de_theta),
                               lut=LutOptions(points=(7, 9, 5), entry_bits=8, fit="nodes"))


def test_asymmetric_universe_is_bit_identical_and_not_odd(paper_spec, tmp_path):
    lut = compile_lut(_asymmetric(paper_spec))
    assert [w.odd for w in lut.warps] == [True, False, True] and not lut.is_odd
    exe = build_for_lut(lut, tmp_path)
    raw = _raw_inputs(lut, 20_000, seed=5)
    np.testing.assert_array_equal(run_c_lookup(exe, raw), lut.eval_raw(raw[:, 0], raw[:, 1], raw[:, 2]))
    assert "#define MAMR_LUT_E_Y_ODD 0" in emit_header(lut, "s", "c")


def test_full_scale_int8_entries_are_bit_identical(printed_spec, tmp_path):
    # Entries up to +-127 (differences of interpolated values beyond int16) exercise the
    # interpolation's sign-split path with the largest products, in both implementations.
    lut = compile_lut(dataclasses.replace(printed_spec, lut=LutOptions(points=(6, 5, 7), entry_bits=8, fit="nodes")))
    rng = np.random.default_rng(7)
    wild = dataclasses.replace(lut, table=rng.integers(-127, 128, size=lut.table.shape))
    exe = build_for_lut(wild, tmp_path)
    raw = _raw_inputs(wild, 20_000, seed=6)
    np.testing.assert_array_equal(run_c_lookup(exe, raw), wild.eval_raw(raw[:, 0], raw[:, 1], raw[:, 2]))


def test_lookup_at_the_grid_nodes_returns_the_entries(paper_spec):
    # Inputs whose warped coordinate is a whole multiple of 256 sit on a grid node: the lookup
    # returns that entry exactly (fraction 0 at every stage).
    lut = compile_lut(dataclasses.replace(paper_spec, lut=LutOptions(points=(6, 5, 7), fit="nodes")))
    at_node = []
    for w in lut.warps:
        x = np.arange(w.lo, w.hi + 1)
        u = w.u(x)
        hits = {int(ui) >> 8: int(xi) for xi, ui in zip(x, u) if ui % 256 == 0}
        # every inner node is hit (u stays strictly inside [0, 256 (n - 1)] on an odd axis)
        assert set(range(1, w.points - 1)) <= set(hits)
        at_node.append(hits)
    idx = [sorted(h) for h in at_node]
    grid = np.meshgrid(*[[at_node[a][i] for i in idx[a]] for a in range(3)], indexing="ij")
    np.testing.assert_array_equal(lut.eval_raw(*grid), lut.table[np.ix_(*idx)] << lut.pre_shift)


def test_warps_keep_every_knot_step_in_a_byte_and_u_below_the_last_node(paper_lut):
    for w in paper_lut.warps:
        steps = np.diff(w.knots)
        assert steps.min() >= 0 and steps.max() <= 255
        u = w.u(np.arange(-32768, 32768))
        assert u.min() >= 0 and u.max() <= 256 * (w.points - 1) - 1
        assert np.all(np.diff(u) >= 0)  # monotonic


int16 = st.integers(-32768, 32767)


@settings(max_examples=300, deadline=None)
@given(int16, int16, int16)
def test_output_stays_in_output_universe(paper_lut, a, b, c):
    raw = int(paper_lut.eval_raw(a, b, c))
    out = paper_lut.spec.output
    assert out.lo * paper_lut.out_scale <= raw <= out.hi * paper_lut.out_scale


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2), int16, int16, int16)
def test_inputs_beyond_the_universe_give_the_value_at_the_bound(paper_lut, axis, a, b, c):
    x = [a, b, c]
    at = list(x)
    w = paper_lut.warps[axis]
    at[axis] = int(np.clip(x[axis], w.lo, w.hi))
    assert paper_lut.eval_raw(*x) == paper_lut.eval_raw(*at)


# The table of an antisymmetric spec is exactly odd (checked at compile time), every warp is odd
# about its axis' centre (u(-x) = 256 (n - 1) - u(x)), and each interpolation rounds
# (256 a + (b - a) f) / 256 half away from zero, which is odd under (a, b, f) -> (-b, -a, 256 - f):
# so the lookup mirrors exactly, on every int16 input whose negation is one.
def test_antisymmetric_spec_is_exactly_odd(paper_lut):
    assert paper_lut.is_odd
    rng = np.random.default_rng(3)
    raw = rng.integers(-32767, 32768, size=(400_000, 3))
    raw[:200_000] //= 8  # plenty inside the universes too
    f = paper_lut.eval_raw(raw[:, 0], raw[:, 1], raw[:, 2])
    g = paper_lut.eval_raw(-raw[:, 0], -raw[:, 1], -raw[:, 2])
    np.testing.assert_array_equal(f, -g)
    assert int(paper_lut.eval_raw(0, 0, 0)) == 0


@settings(max_examples=200, deadline=None)
@given(st.integers(-32767, 32767), st.integers(-32767, 32767), st.integers(-32767, 32767))
def test_antisymmetry_property(paper_lut, a, b, c):
    assert int(paper_lut.eval_raw(a, b, c)) == -int(paper_lut.eval_raw(-a, -b, -c))


def test_printed_spec_is_not_claimed_odd(printed_spec):
    lut = compile_lut(dataclasses.replace(printed_spec, lut=LutOptions(points=(5, 5, 5), fit="nodes")))
    assert not lut.is_odd and "#define MAMR_LUT_ODD 0" in emit_header(lut, "s", "c")


def test_default_spec_meets_the_certification_bar(paper_spec, paper_lut):
    """The issue's bar: >= 99.9 % brake agreement on 1e6 random inputs, every disagreement within
    0.02 of a threshold, table <= 8 KB of flash (entries plus axes)."""
    engine = FloatInference(paper_spec)
    sets = report.input_sets(paper_spec, random_points=1_000_000, grid_per_axis=61)
    truth = {name: engine(*inputs) for name, inputs in sets.items()}
    result = report.measure_lut(paper_lut, sets, truth)
    assert result.flash_bytes <= 8192
    for acc in (result.random, result.grid):
        assert acc.agreement_percent >= 99.9
        assert acc.max_disagreement_distance <= 0.02


def test_lut_tracks_float_design(paper_spec, paper_lut):
    rng = np.random.default_rng(4)
    x = [rng.uniform(v.lo, v.hi, 50_000) for v in paper_spec.inputs]
    err = paper_lut.eval(*x) - FloatInference(paper_spec)(*x)
    assert np.sqrt(np.mean(err**2)) < 0.01


def test_grid_nodes_are_mirrored_and_span_the_universe(paper_lut, paper_spec):
    for nodes, warp, var in zip(paper_lut.axes, paper_lut.warps, paper_spec.inputs):
        assert warp.odd
        np.testing.assert_allclose(nodes, -nodes[::-1])
        assert np.all(np.diff(nodes) > 0)
        assert from_raw(var.name, nodes[-1]) == pytest.approx(var.hi, rel=0.01)


@pytest.mark.skipif(shutil.which("avr-gcc") is None, reason="avr-gcc not installed")
def test_avr_build_is_clean_small_and_divide_free(tmp_path):
    from mamr_host import avr_toolchain

    obj = tmp_path / "mamr_lut.o"
    flags = [f for f in C_FLAGS if f != "-pedantic"]
    subprocess.run(
        ["avr-gcc", *avr_toolchain.mcu_flags(), *avr_toolchain.OPTIMISE, *flags, f"-I{INCLUDE}",
         f"-I{CORE}", "-c", str(CORE / "mamr_lut.c"), "-o", str(obj)],
        check=True, capture_output=True, text=True,
    )
    symbols = subprocess.run(["avr-nm", "-u", str(obj)], check=True, capture_output=True, text=True).stdout
    banned = [s for s in symbols.split() if "div" in s or s.endswith("sf3") or "float" in s or "fix" in s]
    assert banned == [], f"division or soft-float on the lookup path: {banned}"
    size = subprocess.run(["avr-size", "-A", str(obj)], check=True, capture_output=True, text=True).stdout
    text_bytes = int(next(line.split()[1] for line in size.splitlines() if line.startswith(".text")))
    progmem = int(next((line.split()[1] for line in size.splitlines() if line.startswith(".progmem")), "0"))
    assert progmem + text_bytes <= 8192 + 1024, size  # table <= 8 KB, code well under 1 KB


def test_explicit_and_uniform_breakpoints(paper_spec):
    # The nodes land on the requested breakpoints to within a warp bin (the warp is sampled at
    # uniform bin edges, then rounded to Q8).
    explicit = ((-90.0, -10.0, 0.0, 10.0, 90.0), (-1.0, 0.0, 1.0), (-60.0, -5.0, 5.0, 60.0))
    lut = compile_lut(dataclasses.replace(paper_spec, lut=LutOptions(points=(5, 3, 4), breakpoints=explicit, fit="nodes")))
    wanted = [[-16384, -1820, 0, 1820, 16384], [-1000, 0, 1000], [-10923, -910, 910, 10923]]
    for nodes, warp, want in zip(lut.axes, lut.warps, wanted):
        assert np.max(np.abs(nodes - np.array(want))) <= (1 << warp.shift)
    uniform = compile_lut(dataclasses.replace(paper_spec, lut=LutOptions(points=(5, 3, 4), breakpoints="uniform", fit="nodes")))
    np.testing.assert_allclose(uniform.axes[0], [-16384, -8192, 0, 8192, 16384], atol=1 << uniform.warps[0].shift)
    # Odd: only the e_y >= 0 planes (2 of 3) are stored.
    assert uniform.half and uniform.stored_table.shape == (5, 2, 4)
    assert uniform.flash_bytes == 5 * 2 * 4 * 2 + sum(2 * len(w.knots) for w in uniform.warps)
