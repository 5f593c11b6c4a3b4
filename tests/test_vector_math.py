"""The vectorisable exp (glibc's libmvec through LLVM's vector-function ABI) and the
shortcuts DOSMC's per-chunk schedule takes, each against the plain formula."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest

from gaintune.sim import vector_math
from gaintune.sim.controllers import dosmc

ULP_TOLERANCE = 4  # glibc's documented bound for libmvec's exp (3 against libm measured)


@nb.njit(error_model="numpy")
def _exp_loop(x: np.ndarray, out: np.ndarray) -> None:
    for i in range(x.size):  # a loop LLVM vectorises: 4 lanes per libmvec call
        out[i] = vector_math.exp(x[i])


@nb.njit(error_model="numpy")
def _exp_scalar(x: float) -> float:
    return vector_math.exp(x)


def _ulps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a - b) / np.spacing(np.abs(b))


def exponents() -> np.ndarray:
    rng = np.random.default_rng(0)
    return np.concatenate(
        [
            rng.uniform(-745.0, 709.0, 40_000),  # the whole range with a normal result
            -(10.0 ** rng.uniform(-12.0, 3.0, 40_000)),  # -(z4/sigma)^2 of eq. (18)
            [0.0, -0.0, 1.0, -1.0, -38.0, 709.7, -744.0],
        ]
    )


def test_exp_agrees_with_libm_within_its_documented_ulps() -> None:
    x = exponents()
    expected = np.array([math.exp(v) for v in x])
    out = np.empty_like(x)
    _exp_loop(x, out)
    assert np.max(_ulps(out, expected)) <= ULP_TOLERANCE
    scalar = np.array([_exp_scalar(v) for v in x[:2000]])
    np.testing.assert_array_equal(scalar, expected[:2000])  # outside a loop: libm itself


def test_exp_of_the_edge_values() -> None:
    x = np.array([-np.inf, np.inf, np.nan, -800.0, 800.0, 0.0, 0.0, 0.0])
    out = np.empty_like(x)
    _exp_loop(x, out)
    assert out[0] == 0.0 and out[1] == np.inf and np.isnan(out[2])
    assert out[3] == 0.0 and out[4] == np.inf and out[5] == 1.0


def test_the_vectorised_loop_calls_libmvec_where_it_is_available() -> None:
    """Where libmvec and AVX2 are there, the compiled loop calls the 4-lane exp: without
    the vector-function attribute it would call libm once per lane."""
    if not vector_math.load():
        pytest.skip("no glibc libmvec or no AVX2 on this machine: exp is libm's")
    x = np.linspace(-5.0, 5.0, 64)
    _exp_loop(x, np.empty_like(x))
    assembly = _exp_loop.inspect_asm(_exp_loop.signatures[0])
    assert vector_math.VECTOR in assembly


@pytest.mark.parametrize("rate", [0.01, 1.0, 100.0, 1e4])
def test_gamma_without_its_exp_past_saturation_is_the_plain_formula_to_the_bit(
    rate: float,
) -> None:
    """eq. (19): once a (t - t_f) > 38 the plain formula rounds to exactly 1.0."""
    t_f = 0.05
    x = np.concatenate([np.linspace(0.0, 60.0, 6001), [37.9, 38.0, 38.1, 1e3]])
    times = np.concatenate([[0.0, 0.049], t_f + x / rate])
    for t in times:
        plain = 0.0 if t < t_f else 1.0 - math.exp(-rate * (t - t_f))
        assert dosmc.weighting(rate, t_f, float(t)) == plain
