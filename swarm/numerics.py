"""Elementary functions and products that give the same bits on every IEEE-754 processor.

A decision of the world or of a robot (a capture, a utility, a gain, a tie-break, a motion
command) must not depend on the processor that computes it (docs/determinism.md). Three
things in a numpy program do:

- numpy's `exp`, `log`, `arctan2`, `tanh`, `power`, ... dispatch to SIMD kernels
  (AVX-512, AVX2, SSE, NEON) that differ in the last bits, and glibc's scalar libm (behind
  `math` and numpy's fallbacks) picks FMA or non-FMA variants when it loads;
- BLAS (`@`, `np.dot`) sums in the order of the kernel that the processor selects;
- (sums and products reduce in numpy's own fixed order, the same on every processor.)

The functions here use only `+ - * /`, `sqrt`, `floor`, comparisons, sign and exact
power-of-two scaling. IEEE-754 rounds each of those correctly, and numpy applies each as a
separate ufunc (CPython as a separate operation), so no compiler contracts them into a
fused multiply-add. Each function comes twice: for arrays (`exp`) and for Python floats
(`exp1`), with the same sequence of operations, so the two give the same bits. They are
accurate to a few units in the last place on the ranges the world uses, not correctly
rounded; what they promise is the same answer everywhere.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

# Cody-Waite splits: the high parts have trailing zero bits, so n * HI is exact for the
# multiples n that occur here.
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e+00
_PIO2_1 = 1.57079632673412561417e+00  # first 33 bits of pi/2
_PIO2_2 = 6.07710050650619224932e-11  # next 33 bits
_PIO2_3 = 2.02226624879595063154e-21  # the rest
_TWO_OVER_PI = 6.36619772367581382433e-01
_PI = 3.14159265358979311600e+00
_PI_2 = 1.57079632679489655800e+00
_SQRT_HALF = 0.70710678118654757
_EXP_MAX = 709.782712893384  # exp overflows above this
_EXP_MIN = -745.1332191019412  # and is 0 below this
_EXPM1_SMALL = 0.34657359027997264  # ln(2) / 2: expm1 by its series below this
_TANH_BIG = 22.0  # tanh(x) rounds to 1 above this

# A search by compiled code whose distances may round differently (scipy's k-d tree: a
# compiler may fuse its multiply-adds) is widened by this factor; `hypot` then decides.
SEARCH_SLACK = 1.0 + 1e-9

# Taylor and series coefficients, each a correctly rounded quotient.
_EXP_C = [1.0 / math.factorial(k) for k in range(14)]  # |r| <= ln2/2: r^14/14! < 1e-17
_EXPM1_C = _EXP_C[1:]
_SIN_C = [(-1.0) ** k / math.factorial(2 * k + 1) for k in range(11)]
_COS_C = [(-1.0) ** k / math.factorial(2 * k) for k in range(11)]
_ATANH_C = [1.0 / (2 * k + 1) for k in range(12)]  # 2 atanh(s), s^2 <= 0.0295
_ATAN_C = [(-1.0) ** k / (2 * k + 1) for k in range(13)]  # atan(w), w^2 <= 0.0396


def _horner(coeffs: list[float], z):  # type: ignore[no-untyped-def]
    """sum_k coeffs[k] z^k, innermost first: the same operations on floats and arrays (on
    arrays in place, which saves an allocation per operation and rounds the same)."""
    if not isinstance(z, np.ndarray):
        acc = coeffs[-1]
        for c in coeffs[-2::-1]:
            acc = acc * z + c
        return acc
    out = z * coeffs[-1]
    out += coeffs[-2]
    for c in coeffs[-3::-1]:
        out *= z
        out += c
    return out


def _f(x: ArrayLike) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


# -- exp, expm1 ---------------------------------------------------------------------------

def exp(x: ArrayLike) -> np.ndarray:
    """e**x elementwise."""
    x = _f(x)
    xc = np.clip(x, _EXP_MIN - 1.0, _EXP_MAX + 1.0)
    n = np.floor(xc * _INV_LN2 + 0.5)
    r = (xc - n * _LN2_HI) - n * _LN2_LO
    p = _horner(_EXP_C, r)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        out = np.ldexp(p, np.where(np.isnan(n), 0.0, n).astype(np.int32))
    out = np.where(x > _EXP_MAX, np.inf, out)
    return np.where(x < _EXP_MIN, 0.0, out)


def exp1(x: float) -> float:
    """e**x for one float, bit for bit as `exp`."""
    if not x <= _EXP_MAX:
        return x if math.isnan(x) else math.inf
    if x < _EXP_MIN:
        return 0.0
    n = math.floor(x * _INV_LN2 + 0.5)
    r = (x - n * _LN2_HI) - n * _LN2_LO
    return math.ldexp(_horner(_EXP_C, r), n)


def expm1(x: ArrayLike) -> np.ndarray:
    """e**x - 1 elementwise, accurate near 0."""
    x = _f(x)
    small = np.abs(x) < _EXPM1_SMALL
    series = x * _horner(_EXPM1_C, np.where(small, x, 0.0))
    return np.where(small, series, exp(x) - 1.0)


def expm1_1(x: float) -> float:
    """e**x - 1 for one float, bit for bit as `expm1`."""
    if abs(x) < _EXPM1_SMALL:
        return x * _horner(_EXPM1_C, x)
    return exp1(x) - 1.0


def tanh(x: ArrayLike) -> np.ndarray:
    """tanh(x) elementwise: expm1(2|x|) / (expm1(2|x|) + 2) with the sign of x."""
    x = _f(x)
    ax = np.minimum(np.abs(x), _TANH_BIG)
    e = expm1(2.0 * ax)
    return np.copysign(e / (e + 2.0), x)


# -- log ----------------------------------------------------------------------------------

def log(x: ArrayLike) -> np.ndarray:
    """Natural logarithm elementwise (0 -> -inf, negative -> nan)."""
    x = _f(x)
    ok = (x > 0.0) & (x < np.inf)
    m, e = np.frexp(np.where(ok, x, 1.0))  # x = m 2^e, m in [0.5, 1)
    low = m < _SQRT_HALF
    m = np.where(low, m * 2.0, m)  # m in [sqrt(1/2), sqrt(2))
    e = (e - low).astype(np.float64)
    f = m - 1.0
    s = f / (2.0 + f)
    logm = 2.0 * s * _horner(_ATANH_C, s * s)
    out = e * _LN2_HI + (logm + e * _LN2_LO)
    out = np.where(x == 0.0, -np.inf, out)
    out = np.where(x == np.inf, np.inf, out)
    return np.where((x < 0.0) | np.isnan(x), np.nan, out)


def log1(x: float) -> float:
    """Natural logarithm of one float, bit for bit as `log`."""
    if not 0.0 < x < math.inf:
        return -math.inf if x == 0.0 else (math.inf if x == math.inf else math.nan)
    m, e = math.frexp(x)
    if m < _SQRT_HALF:
        m, e = m * 2.0, e - 1
    f = m - 1.0
    s = f / (2.0 + f)
    logm = 2.0 * s * _horner(_ATANH_C, s * s)
    return e * _LN2_HI + (logm + e * _LN2_LO)


# -- sin, cos, atan2 ----------------------------------------------------------------------

def _reduce(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(r, q): x = r + q pi/2 with |r| <= pi/4 (to ~1e-16 for |x| < 1e6), q in 0..3."""
    n = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_3
    q = n % 4.0  # nan where x is not finite
    return r, np.where(np.isnan(q), 0.0, q).astype(np.int64)


def _sin_cos_r(x: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sin r, cos r, q) of the reduction x = r + q pi/2."""
    r, q = _reduce(_f(x))
    z = r * r
    return r * _horner(_SIN_C, z), _horner(_COS_C, z), q


def sin(x: ArrayLike) -> np.ndarray:
    """sin(x) elementwise."""
    s, c, q = _sin_cos_r(x)
    return np.choose(q, [s, c, -s, -c])


def cos(x: ArrayLike) -> np.ndarray:
    """cos(x) elementwise."""
    s, c, q = _sin_cos_r(x)
    return np.choose(q, [c, -s, -c, s])


def sincos(x: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """(sin(x), cos(x)) elementwise from one reduction: the bits of `sin` and `cos`."""
    s, c, q = _sin_cos_r(x)
    return np.choose(q, [s, c, -s, -c]), np.choose(q, [c, -s, -c, s])


def _atan01(t):  # type: ignore[no-untyped-def]
    """atan(t) for 0 <= t <= 1: two half-angle steps to t <= tan(pi/16), then the series."""
    for _ in range(2):
        t = t / (1.0 + _sqrt(1.0 + t * t))
    return 4.0 * (t * _horner(_ATAN_C, t * t))


def _sqrt(x):  # type: ignore[no-untyped-def]
    return np.sqrt(x) if isinstance(x, np.ndarray) else math.sqrt(x)


def atan2(y: ArrayLike, x: ArrayLike) -> np.ndarray:
    """The angle of (x, y) in [-pi, pi] elementwise; atan2(0, 0) = 0."""
    y, x = np.broadcast_arrays(_f(y), _f(x))
    ax, ay = np.abs(x), np.abs(y)
    big, small = np.maximum(ax, ay), np.minimum(ax, ay)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(big > 0.0, small / np.where(big > 0.0, big, 1.0), 0.0)
    a = _atan01(t)
    a = np.where(ay > ax, _PI_2 - a, a)
    a = np.where(np.signbit(x), _PI - a, a)
    return np.copysign(a, y)


def atan2_1(y: float, x: float) -> float:
    """The angle of (x, y) for one pair, bit for bit as `atan2`."""
    ax, ay = abs(x), abs(y)
    big, small = max(ax, ay), min(ax, ay)
    a = _atan01(small / big if big > 0.0 else 0.0)
    if ay > ax:
        a = _PI_2 - a
    if math.copysign(1.0, x) < 0.0:
        a = _PI - a
    return math.copysign(a, y)


# -- norms and products -------------------------------------------------------------------

def hypot(x: ArrayLike, y: ArrayLike) -> np.ndarray:
    """sqrt(x^2 + y^2) elementwise (no scaling: for the magnitudes of a workspace)."""
    x, y = _f(x), _f(y)
    return np.sqrt(x * x + y * y)


def hypot1(x: float, y: float) -> float:
    """sqrt(x^2 + y^2) for one pair, bit for bit as `hypot`."""
    return math.sqrt(x * x + y * y)


def norm2(v: ArrayLike) -> np.ndarray:
    """The length of each row of an (..., 2) array of vectors."""
    sq = _f(v) * _f(v)  # the bits of `hypot`: each square rounded, then one sum
    return np.sqrt(sq[..., 0] + sq[..., 1])


def matvec(a: ArrayLike, x: ArrayLike) -> np.ndarray:
    """a @ x for a matrix (a boolean mask too) and a vector, summed in numpy's fixed
    pairwise order along each row instead of a BLAS kernel's."""
    a, x = np.asarray(a), _f(x)
    prod = np.where(a, x, 0.0) if a.dtype == bool else a * x
    return np.add.reduce(np.ascontiguousarray(prod), axis=-1)


def matmul(a: ArrayLike, b: ArrayLike, start: np.ndarray | None = None) -> np.ndarray:
    """a @ b for (n, k) @ (k, m), accumulated over k in increasing order (one product and
    one sum per step, each correctly rounded). `start`: (n, m) sums to go on from (what
    earlier columns gave: ``matmul(a2, b2, matmul(a1, b1))`` is ``matmul([a1 a2], [b1;
    b2])`` bit for bit), zeros if None."""
    a, b = _f(a), _f(b)
    if a.shape[-1] != b.shape[0]:
        raise ValueError(f"matmul: shapes {a.shape} and {b.shape} do not align")
    shape = a.shape[:-1] + b.shape[1:]
    if start is None and a.ndim == 2 and b.shape[1:] == (1,) and b.shape[0] > 0:
        # one column: every product at once, then numpy's accumulate, which sums in index
        # order by definition (0.0 + the first product, as the loop's first step)
        prod = a * b[:, 0]
        prod[:, 0] += 0.0
        return np.add.accumulate(prod, axis=1)[:, -1:]
    out = np.zeros(shape) if start is None else np.array(start, dtype=np.float64)
    if out.shape != shape:
        raise ValueError(f"matmul: start of shape {out.shape}, the product is {shape}")
    for k in range(b.shape[0]):
        out += a[..., k, None] * b[k]
    return out


__all__ = ["SEARCH_SLACK", "atan2", "atan2_1", "cos", "exp", "exp1", "expm1", "expm1_1", "hypot", "hypot1",
           "log", "log1", "matmul", "matvec", "norm2", "sin", "sincos", "tanh"]
