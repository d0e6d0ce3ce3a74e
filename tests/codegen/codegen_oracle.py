"""An independent, deliberately plain Mamdani evaluator (MATLAB evalfis semantics) for tests.

Point by point, rule by rule, sample by sample, in pure Python; membership degrees come from
scikit-fuzzy, not from mamr_codegen. Slow, obvious, and sharing no code with the engine.
"""

from __future__ import annotations

import numpy as np
import skfuzzy


def degree(term, x: float) -> float:
    p = term.params
    arr = np.array([x], dtype=float)
    if term.mf == "trimf":
        return float(skfuzzy.trimf(arr, list(p))[0])
    if term.mf == "trapmf":
        return float(skfuzzy.trapmf(arr, list(p))[0])
    if term.mf == "gaussmf":
        return float(skfuzzy.gaussmf(arr, p[1], p[0])[0])
    if term.mf == "sigmf":
        return float(skfuzzy.sigmf(arr, p[1], p[0])[0])
    if term.mf == "smf":
        return float(skfuzzy.smf(arr, p[0], p[1])[0])
    return float(skfuzzy.zmf(arr, p[0], p[1])[0])


def evalfis(spec, point) -> float:
    """Crisp output for one (e_theta, e_y, de_theta)."""
    x = [min(max(v, var.lo), var.hi) for v, var in zip(point, spec.inputs)]
    ops = spec.operators
    strengths = []
    for rule in spec.rules:
        parts = []
        for a in rule.antecedents:
            mu = degree(spec.inputs[a.input].terms[a.term], x[a.input])
            parts.append(1 - mu if a.negated else mu)
        w = parts[0]
        for mu in parts[1:]:
            if rule.connective == "and":
                w = min(w, mu) if ops.and_ == "min" else w * mu
            else:
                w = max(w, mu) if ops.or_ == "max" else w + mu - w * mu
        strengths.append(w * rule.weight)
    n = spec.defuzz.samples
    lo, hi = spec.output.lo, spec.output.hi
    num = den = 0.0
    for k in range(n):
        y = lo + (hi - lo) * k / (n - 1)
        total = 0.0
        for rule, w in zip(spec.rules, strengths):
            mu = degree(spec.output.terms[rule.consequent], y)
            implied = min(w, mu) if ops.implication == "min" else w * mu
            total = max(total, implied) if ops.aggregation == "max" else total + implied
        num += y * total
        den += total
    return num / den if den > 0 else spec.defuzz.no_rule_fired
