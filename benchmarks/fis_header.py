"""Emit ``mamr_fis_spec.h``: the controller spec as C data for the float baseline.

firmware/baseline/mamr_fis_float.c evaluates whatever design this header describes, so the
baseline and the table always come from the same TOML spec (no hand-copied parameters):

    python3 benchmarks/fis_header.py [spec.toml] -o build/bench/avr/mamr_fis_spec.h
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from mamr_codegen import membership
from mamr_codegen.inference import output_samples
from mamr_codegen.model import Spec
from mamr_codegen.paths import display
from mamr_codegen.spec import load_spec

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SPEC = ROOT / "codegen" / "mamr_codegen" / "specs" / "paper.toml"
MF_KINDS = {"trimf": "FIS_TRIMF", "trapmf": "FIS_TRAPMF", "gaussmf": "FIS_GAUSSMF",
            "sigmf": "FIS_SIGMF", "smf": "FIS_SMF", "zmf": "FIS_ZMF"}


def c_float(x: float) -> str:
    """A float literal that rounds to the nearest single (9 significant digits suffice)."""
    text = f"{float(x):.9g}"
    if "e" not in text and "." not in text and "inf" not in text:
        text += ".0"
    return text + "f"


def _mf(term) -> str:
    params = list(term.params) + [0.0] * (4 - len(term.params))
    return f"{{{MF_KINDS[term.mf]}, {{{', '.join(c_float(p) for p in params)}}}}}"


def emit(spec: Spec) -> str:
    """The header text for ``spec``."""
    if len(spec.inputs) != 3 or any(len(v.terms) > 3 for v in spec.inputs):
        raise ValueError("the baseline handles 3 inputs of at most 3 terms each")
    ops, out = spec.operators, spec.output
    n = spec.defuzz.samples
    y = output_samples(out, n)
    table = np.stack([membership.evaluate(t.mf, t.params, y) for t in out.terms])
    lines = [
        f"/* DO NOT EDIT: emitted by benchmarks/fis_header.py from {display(Path(spec.source))}",
        f" * (spec \"{spec.name}\", hash 0x{spec.hash:08X}). Data for the float baseline",
        " * firmware/baseline/mamr_fis_float.c, which defines the types used below. */",
        "#ifndef MAMR_FIS_SPEC_H",
        "#define MAMR_FIS_SPEC_H",
        "",
        "#define MAMR_FIS_SPEC_ABI 1",
        f"#define MAMR_FIS_SPEC_HASH 0x{spec.hash:08X}UL",
        f"#define MAMR_FIS_N_RULES {len(spec.rules)}",
        f"#define MAMR_FIS_N_OUT_TERMS {len(out.terms)}",
        f"#define MAMR_FIS_SAMPLES {n}",
        f"#define MAMR_FIS_AND_PROD {int(ops.and_ == 'prod')}",
        f"#define MAMR_FIS_OR_MAX {int(ops.or_ == 'max')}",
        f"#define MAMR_FIS_IMP_PROD {int(ops.implication == 'prod')}",
        f"#define MAMR_FIS_AGG_SUM {int(ops.aggregation == 'sum')}",
        f"#define MAMR_FIS_OUT_LO {c_float(out.lo)}",
        f"#define MAMR_FIS_OUT_STEP {c_float((out.hi - out.lo) / (n - 1))}",
        f"#define MAMR_FIS_NO_RULE_FIRED {c_float(spec.defuzz.no_rule_fired)}",
        "",
        "#ifdef MAMR_FIS_DEFINE_TABLES",
        "/* Inputs: universe, then each term's membership function (MATLAB parameter order). */",
        "static const fis_var_t mamr_fis_inputs[3] = {",
    ]
    for v in spec.inputs:
        terms = ", ".join(_mf(t) for t in v.terms)
        lines.append(f"    {{{c_float(v.lo)}, {c_float(v.hi)}, {len(v.terms)}, {{{terms}}}}},"
                     f" /* {v.name} [{v.unit}]: {' '.join(t.name for t in v.terms)} */")
    lines += ["};", "", f"/* Output {out.name}: {' '.join(t.name for t in out.terms)} */",
              f"static const fis_mf_t mamr_fis_out_terms[{len(out.terms)}] = {{"]
    lines += [f"    {_mf(t)}," for t in out.terms]
    lines += ["};", "", ("/* Rules: term per input (-1: not used), NOT mask, OR, consequent, "
              "weight */"), f"static const fis_rule_t mamr_fis_rules[{len(spec.rules)}] = {{"]
    for rule in spec.rules:
        terms = [-1, -1, -1]
        negated = 0
        for a in rule.antecedents:
            terms[a.input] = a.term
            negated |= int(a.negated) << a.input
        lines.append(f"    {{{{{', '.join(map(str, terms))}}}, {negated}, "
                     f"{int(rule.connective == 'or')}, {rule.consequent}, {c_float(rule.weight)}}},")
    lines += ["};", "", "/* Output sets' degrees at the centroid's sample points (flash), for",
              " * mamr_fis_eval_tabled, and the sample points themselves. */",
              f"static const float mamr_fis_out_table[{len(out.terms)}][{n}] FIS_PGM = {{"]
    for row in table:
        lines.append("    {" + ", ".join(c_float(v) for v in row) + "},")
    lines += ["};", f"static const float mamr_fis_out_y[{n}] FIS_PGM = {{",
              "    " + ", ".join(c_float(v) for v in y) + ",", "};",
              "#endif /* MAMR_FIS_DEFINE_TABLES */", "", "#endif /* MAMR_FIS_SPEC_H */", ""]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec", nargs="?", type=Path, default=DEFAULT_SPEC)
    ap.add_argument("-o", "--output", type=Path, help="write here (default: stdout)")
    args = ap.parse_args()
    text = emit(load_spec(args.spec))
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
