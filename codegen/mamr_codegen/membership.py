"""Membership functions with MATLAB's exact definitions (Fuzzy Logic Toolbox).

Each function takes a numpy array ``x`` and the parameter vector in MATLAB's order, and returns
an array of degrees in [0, 1]. ``check_params`` validates a parameter vector and returns a
reason string when it is unusable, so the spec loader can report it against the right key.

Parameter orders (as in MATLAB, which ``.fis`` files use):

========  ==============  =====================================================
name      params          shape
========  ==============  =====================================================
trimf     [a b c]         triangle, feet a and c, peak b
trapmf    [a b c d]       trapezoid, feet a and d, shoulders b and c
gaussmf   [sigma c]       exp(-(x - c)^2 / (2 sigma^2))
sigmf     [a c]           1 / (1 + exp(-a (x - c))); a < 0 falls, a > 0 rises
smf       [a b]           S-curve: 0 up to a, quadratic spline, 1 from b on
zmf       [a b]           Z-curve: 1 up to a, quadratic spline, 0 from b on
gbellmf   [a b c]         generalised bell 1 / (1 + |(x - c) / a|^(2 b))
pimf      [a b c d]       smf [a b] times zmf [c d]: feet a and d, shoulders b and c
dsigmf    [a1 c1 a2 c2]   |sigmf [a1 c1] - sigmf [a2 c2]|
psigmf    [a1 c1 a2 c2]   sigmf [a1 c1] * sigmf [a2 c2]
gauss2mf  [s1 c1 s2 c2]   gaussmf [s1 c1] left of c1, gaussmf [s2 c2] right of c2, 1 between
                          (with c1 > c2 the product of the two one-sided curves, as MATLAB)
========  ==============  =====================================================
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

MembershipFn = Callable[[np.ndarray, tuple[float, ...]], np.ndarray]


def _edge(y: np.ndarray, inside: np.ndarray, num: Callable[[np.ndarray], np.ndarray],
          den: float) -> None:
    """y = num(x) / den where ``inside`` (in place). Only there: np.where would divide at every
    point and warn of overflow at points far outside a narrow edge, then discard the result."""
    y[inside] = num(inside) / den


def trimf(x: np.ndarray, p: tuple[float, ...]) -> np.ndarray:
    """Triangle; a == b or b == c give a vertical edge exactly as MATLAB does."""
    a, b, c = p
    x = np.asarray(x, dtype=float)
    y = np.zeros_like(x)
    if a != b:
        _edge(y, (a < x) & (x < b), lambda m: x[m] - a, b - a)
    if b != c:
        _edge(y, (b < x) & (x < c), lambda m: c - x[m], c - b)
    y[x == b] = 1.0
    return y


def trapmf(x: np.ndarray, p: tuple[float, ...]) -> np.ndarray:
    """Trapezoid as the minimum of a rising and a falling edge (MATLAB's construction)."""
    a, b, c, d = p
    x = np.asarray(x, dtype=float)
    rise = np.where(x >= b, 1.0, 0.0)
    if a != b:
        _edge(rise, (a <= x) & (x < b), lambda m: x[m] - a, b - a)
    fall = np.where(x <= c, 1.0, 0.0)
    if c != d:
        _edge(fall, (c < x) & (x <= d), lambda m: d - x[m], d - c)
    return np.minimum(rise, fall)


def gaussmf(x: np.ndarray, p: tuple[float, ...]) -> np.ndarray:
    """Gaussian bell of width sigma centred on c."""
    sigma, c = p
    return np.exp(-((x - c) ** 2) / (2.0 * sigma * sigma))


def sigmf(x: np.ndarray, p: tuple[float, ...]) -> np.ndarray:
    """Logistic sigmoid; evaluated on the side that cannot overflow exp()."""
    a, c = p
    z = a * (np.asarray(x, dtype=float) - c)
    ez = np.exp(-np.abs(z))
    return np.where(z >= 0, 1.0 / (1.0 + ez), ez / (1.0 + ez))


def smf(x: np.ndarray, p: tuple[float, ...]) -> np.ndarray:
    """S-shaped spline; with a >= b MATLAB degenerates it to a step at (a + b) / 2."""
    a, b = p
    x = np.asarray(x, dtype=float)
    if a >= b:
        return np.where(x >= (a + b) / 2.0, 1.0, 0.0)
    mid = (a + b) / 2.0
    lower = 2.0 * ((x - a) / (b - a)) ** 2
    upper = 1.0 - 2.0 * ((b - x) / (b - a)) ** 2
    y = np.where(x <= a, 0.0, np.where(x <= mid, lower, upper))
    return np.where(x >= b, 1.0, y)


def zmf(x: np.ndarray, p: tuple[float, ...]) -> np.ndarray:
    """Z-shaped spline, the mirror of smf; with a >= b a step at (a + b) / 2."""
    a, b = p
    x = np.asarray(x, dtype=float)
    if a >= b:
        return np.where(x <= (a + b) / 2.0, 1.0, 0.0)
    mid = (a + b) / 2.0
    upper = 1.0 - 2.0 * ((x - a) / (b - a)) ** 2
    lower = 2.0 * ((x - b) / (b - a)) ** 2
    y = np.where(x <= a, 1.0, np.where(x <= mid, upper, lower))
    return np.where(x >= b, 0.0, y)


def gbellmf(x: np.ndarray, p: tuple[float, ...]) -> np.ndarray:
    """Generalised bell; b <= 0 gives MATLAB's 0.5 (b = 0) or 0 (b < 0) exactly at x = c."""
    a, b, c = p
    with np.errstate(divide="ignore"):  # 0 ** negative b is inf: the degree 0 MATLAB gives there
        return 1.0 / (1.0 + (((x - c) / a) ** 2) ** b)


def pimf(x: np.ndarray, p: tuple[float, ...]) -> np.ndarray:
    """Pi shape: MATLAB's definition is literally smf(x, [a b]) .* zmf(x, [c d])."""
    a, b, c, d = p
    return smf(x, (a, b)) * zmf(x, (c, d))


def dsigmf(x: np.ndarray, p: tuple[float, ...]) -> np.ndarray:
    """Absolute difference of two sigmoids (MATLAB and fuzzylite take |.|, scikit-fuzzy does not)."""
    return np.abs(sigmf(x, p[0:2]) - sigmf(x, p[2:4]))


def psigmf(x: np.ndarray, p: tuple[float, ...]) -> np.ndarray:
    """Product of two sigmoids (a bump when the slopes have opposite signs)."""
    return sigmf(x, p[0:2]) * sigmf(x, p[2:4])


def gauss2mf(x: np.ndarray, p: tuple[float, ...]) -> np.ndarray:
    """Two-sided Gaussian: each side's curve only acts beyond its own centre."""
    s1, c1, s2, c2 = p
    x = np.asarray(x, dtype=float)
    left = np.where(x <= c1, gaussmf(x, (s1, c1)), 1.0)
    right = np.where(x >= c2, gaussmf(x, (s2, c2)), 1.0)
    return left * right


FUNCTIONS: dict[str, MembershipFn] = {
    "trimf": trimf,
    "trapmf": trapmf,
    "gaussmf": gaussmf,
    "sigmf": sigmf,
    "smf": smf,
    "zmf": zmf,
    "gbellmf": gbellmf,
    "pimf": pimf,
    "dsigmf": dsigmf,
    "psigmf": psigmf,
    "gauss2mf": gauss2mf,
}

PARAM_NAMES: dict[str, tuple[str, ...]] = {
    "trimf": ("a", "b", "c"),
    "trapmf": ("a", "b", "c", "d"),
    "gaussmf": ("sigma", "c"),
    "sigmf": ("a", "c"),
    "smf": ("a", "b"),
    "zmf": ("a", "b"),
    "gbellmf": ("a", "b", "c"),
    "pimf": ("a", "b", "c", "d"),
    "dsigmf": ("a1", "c1", "a2", "c2"),
    "psigmf": ("a1", "c1", "a2", "c2"),
    "gauss2mf": ("sigma1", "c1", "sigma2", "c2"),
}


# Which parameters are places on the x axis (the others are widths, slopes, exponents): moving a
# function by d adds d to exactly these, which is how a .fis output range gets re-centred.
LOCATION_PARAMS: dict[str, tuple[int, ...]] = {
    "trimf": (0, 1, 2),
    "trapmf": (0, 1, 2, 3),
    "gaussmf": (1,),
    "sigmf": (1,),
    "smf": (0, 1),
    "zmf": (0, 1),
    "gbellmf": (2,),
    "pimf": (0, 1, 2, 3),
    "dsigmf": (1, 3),
    "psigmf": (1, 3),
    "gauss2mf": (1, 3),
}


def shifted(kind: str, params: tuple[float, ...], d: float) -> tuple[float, ...]:
    """Parameters of the ``kind`` function moved by ``d`` along x: mu'(x + d) = mu(x)."""
    places = LOCATION_PARAMS[kind]
    return tuple(p + d if i in places else p for i, p in enumerate(params))


def check_params(kind: str, params: tuple[float, ...]) -> str | None:
    """Why ``params`` cannot shape a ``kind`` membership function, or None when they can."""
    names = PARAM_NAMES[kind]
    if len(params) != len(names):
        return f"{len(names)} numbers [{' '.join(names)}]"
    if not all(np.isfinite(params)):
        return "finite numbers"
    if kind == "trimf" and not params[0] <= params[1] <= params[2]:
        return "a <= b <= c"
    if kind == "trapmf" and not params[0] <= params[1] <= params[2] <= params[3]:
        return "a <= b <= c <= d"
    if kind == "gaussmf" and params[0] == 0:
        return "sigma != 0"
    if kind == "sigmf" and params[0] == 0:
        return "a != 0 (a zero slope is a constant 0.5)"
    if kind in ("dsigmf", "psigmf") and 0 in (params[0], params[2]):
        return "a1 != 0 and a2 != 0 (a zero slope is a constant 0.5)"
    if kind == "gbellmf" and params[0] == 0:
        return "a != 0 (the bell's half-width)"
    if kind == "gauss2mf" and 0 in (params[0], params[2]):
        return "sigma1 != 0 and sigma2 != 0"
    return None


def evaluate(kind: str, params: tuple[float, ...], x: np.ndarray) -> np.ndarray:
    """Degree of membership of ``x`` in the ``kind`` function shaped by ``params``."""
    return FUNCTIONS[kind](np.asarray(x, dtype=float), tuple(float(v) for v in params))
