"""swarm.numerics: accurate, the scalar and array forms agree bit for bit, and the digests of
their results are the same under every numpy dispatch level and OpenBLAS core type this
machine can emulate (set in a child's environment only)."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm import numerics as nm
from swarm.bench.processors import EMULATED

RNG = np.random.default_rng(7)
ANGLES = np.concatenate([RNG.uniform(-40.0, 40.0, 4000), [0.0, -0.0, math.pi, -math.pi,
                                                          math.pi / 2, 1e-300, 1e6]])


def _ulps(got: np.ndarray, want: np.ndarray) -> float:
    want = np.asarray(want, dtype=float)
    return float(np.max(np.abs(got - want) / np.spacing(np.maximum(np.abs(want), 1e-300))))


def test_exp_log_expm1_are_within_a_few_ulps_of_libm():
    x = np.concatenate([RNG.uniform(-740.0, 709.0, 4000), RNG.uniform(-2.0, 2.0, 4000),
                        RNG.normal(size=500) * 1e-6])
    assert _ulps(nm.exp(x), [math.exp(v) for v in x]) <= 2
    small = x[4000:]
    assert _ulps(nm.expm1(small), [math.expm1(v) for v in small]) <= 8
    pos = np.abs(x) * 10.0 ** RNG.uniform(-300, 300, len(x))
    assert _ulps(nm.log(pos), [math.log(v) for v in pos]) <= 2


def test_trigonometry_is_accurate_on_the_worlds_angles():
    a = ANGLES[:-1]  # |x| < 1e6 is where the reduction is exact enough
    assert np.max(np.abs(nm.sin(a) - np.sin(a))) < 4e-16
    assert np.max(np.abs(nm.cos(a) - np.cos(a))) < 4e-16
    y, x = RNG.normal(size=4000), RNG.normal(size=4000) * 10.0 ** RNG.uniform(-3, 3, 4000)
    assert _ulps(nm.atan2(y, x), np.arctan2(y, x)) <= 8
    assert np.max(np.abs(nm.tanh(a / 4) - np.tanh(a / 4))) < 4e-16


def test_special_values_follow_ieee():
    assert nm.exp([np.inf, -np.inf, 0.0, 710.0, -746.0]).tolist() == [np.inf, 0.0, 1.0, np.inf,
                                                                       0.0]
    assert np.isnan(nm.exp(np.nan)) and math.isnan(nm.exp1(math.nan))
    assert nm.log([0.0, 1.0, np.inf]).tolist() == [-np.inf, 0.0, np.inf]
    assert np.isnan(nm.log([-1.0, np.nan])).all()
    pairs = [(0.0, 0.0), (0.0, -1.0), (-0.0, -1.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0)]
    assert [nm.atan2_1(y, x) for y, x in pairs] == [math.atan2(y, x) for y, x in pairs]
    assert nm.tanh([50.0, -50.0, 0.0]).tolist() == [1.0, -1.0, 0.0]


@settings(max_examples=300, deadline=None)
@given(st.floats(-700.0, 700.0), st.floats(1e-300, 1e300), st.floats(-50.0, 50.0),
       st.floats(-1e3, 1e3), st.floats(-1e3, 1e3))
def test_the_scalar_forms_give_the_array_forms_bits(x, p, a, y, z):
    assert nm.exp1(x) == nm.exp(x)
    assert nm.expm1_1(x / 1000) == nm.expm1(x / 1000)
    assert nm.log1(p) == nm.log(p)
    assert nm.atan2_1(y, z) == nm.atan2(y, z)
    assert nm.hypot1(y, z) == nm.hypot(y, z)
    assert nm.sin(a) == nm.sin(np.array([a, 0.5]))[0]  # an element's bits do not depend on
    assert nm.cos(a) == nm.cos(np.array([0.5, a]))[1]  # its neighbours or the array's length


def test_fixed_order_products_equal_blas_up_to_rounding():
    masks = RNG.random((50, 90)) < 0.3
    w = RNG.random(90)
    assert np.allclose(nm.matvec(masks, w), masks @ w, rtol=1e-14, atol=0)
    a, b = RNG.normal(size=(40, 17)), RNG.normal(size=(17, 9))
    assert np.allclose(nm.matmul(a, b), a @ b, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="align"):
        nm.matmul(a, a)


def test_matmul_sums_in_index_order_and_goes_on_from_a_start():
    """Each entry is ((0 + a0 b0) + a1 b1) + ... in Python floats, bit for bit (a single
    column too, which takes numpy's accumulate); starting from the sums of the first
    columns gives the product over all of them."""
    a, b = RNG.normal(size=(30, 23)), RNG.normal(size=(23, 5))
    a[0, 0], b[0, 0] = -0.0, 0.0  # 0 + (-0) is +0: the first step is a sum too
    for cols in (b, b[:, :1]):
        got = nm.matmul(a, cols)
        for i in range(len(a)):
            for j in range(cols.shape[1]):
                acc = 0.0
                for k in range(a.shape[1]):
                    acc = acc + float(a[i, k]) * float(cols[k, j])
                assert got[i, j].tobytes() == np.float64(acc).tobytes()
    whole = nm.matmul(a, b)
    assert nm.matmul(a[:, 9:], b[9:], nm.matmul(a[:, :9], b[:9])).tobytes() == whole.tobytes()
    with pytest.raises(ValueError, match="start"):
        nm.matmul(a, b, np.zeros((30, 4)))


DIGEST = r'''
import hashlib, json, numpy as np
from swarm import numerics as nm
rng = np.random.default_rng(3)
x = rng.uniform(-30, 30, 20000)
m = rng.random((64, 300)) < 0.4
out = [nm.exp(-np.abs(x)), nm.log(np.abs(x) + 1e-3), nm.expm1(x / 40), nm.tanh(x / 9),
       nm.sin(x), nm.cos(x), nm.atan2(x[::-1], x), nm.hypot(x, x[::-1]),
       nm.matvec(m, x[:300]), nm.matmul(x[:64 * 50].reshape(64, 50), x[:50 * 20].reshape(50, 20)),
       nm.matmul(x[:64 * 50].reshape(64, 50), x[:50].reshape(50, 1))]
print(json.dumps([hashlib.sha256(a.tobytes()).hexdigest() for a in out]))
'''


def test_the_results_are_the_same_under_every_emulated_processor():
    digests = {}
    for name, env in EMULATED.items():
        out = subprocess.run([sys.executable, "-c", DIGEST], env={**os.environ, **env},
                             capture_output=True, text=True, timeout=120, check=True)
        digests[name] = json.loads(out.stdout)
    assert all(d == digests["native"] for d in digests.values()), digests


NUMPY_OWN = r'''
import hashlib, json, numpy as np
rng = np.random.default_rng(3)
x, a = rng.uniform(-30, 30, 20000), rng.normal(size=(200, 300))
print(json.dumps([hashlib.sha256(v.tobytes()).hexdigest() for v in (np.tanh(x / 9), a @ x[:300])]))
'''


def test_the_emulation_changes_numpys_own_kernels():
    """The check above has teeth: numpy's own tanh (on a processor with AVX2) and BLAS's
    matrix-vector product give other bits under the emulated settings; `swarm.numerics`
    does not."""
    from numpy._core._multiarray_umath import __cpu_features__ as features

    digests = {name: json.loads(subprocess.run([sys.executable, "-c", NUMPY_OWN],
                                               env={**os.environ, **env}, capture_output=True,
                                               text=True, timeout=120, check=True).stdout)
               for name, env in EMULATED.items()}
    assert len({d[1] for d in digests.values()}) > 1  # OpenBLAS's core types sum differently
    if features.get("AVX2") or features.get("AVX512F"):
        assert len({d[0] for d in digests.values()}) > 1  # SIMD tanh differs from SSE's
