"""One-sided derivatives against hj_reachability's and against an analytic derivative."""

import jax.numpy as jnp
import numpy as np
import pytest
from hj_reachability import boundary_conditions as hj_bc
from hj_reachability.finite_differences import upwind_first as hj_fd

import hjreach
from hjreach.schemes import Differences, get_scheme

TWINS = {
    "first_order": hj_fd.first_order,
    "eno2": hj_fd.ENO2,
    "weno3": hj_fd.WENO3,
    "weno5": hj_fd.WENO5,
}


def ours_1d(name, values, h):
    grid = hjreach.Grid((0.0,), (h * len(values),), (len(values),), (True,))
    scheme = get_scheme(name)
    k = scheme.width
    return scheme.derivatives(Differences(grid.pad(jnp.asarray(values), 0, k), 0, k, h))


@pytest.mark.parametrize("name", list(TWINS))
def test_matches_hj_reachability(name):
    rng = np.random.default_rng(0)
    values = np.cumsum(rng.normal(size=64)).astype(np.float32)
    values -= np.linspace(0, values[-1] - values[0], 64, dtype=np.float32)  # periodic-ish
    h = 0.1
    left, right = ours_1d(name, values, h)
    ref_left, ref_right = TWINS[name](jnp.asarray(values), h, hj_bc.periodic)
    scale = np.abs(np.asarray(ref_left)).max()
    assert np.abs(np.asarray(left) - np.asarray(ref_left)).max() <= 1e-5 * scale
    assert np.abs(np.asarray(right) - np.asarray(ref_right)).max() <= 1e-5 * scale


@pytest.mark.parametrize("name,order", [("first_order", 1), ("weno3", 2), ("weno5", 4)])
def test_order_of_accuracy_on_smooth_data(name, order):
    errors = []
    for n in (32, 64):
        x = np.arange(n) * 2 * np.pi / n
        left, right = ours_1d(name, np.sin(x).astype(np.float32), 2 * np.pi / n)
        errors.append(
            max(
                np.abs(np.asarray(left) - np.cos(x)).max(),
                np.abs(np.asarray(right) - np.cos(x)).max(),
            )
        )
    rate = np.log2(errors[0] / errors[1])
    assert rate >= order - 0.3, (errors, rate)


def test_extrapolate_away_from_zero_padding():
    grid = hjreach.Grid((0.0,), (1.0,), (5,), (False,))
    v = jnp.array([1.0, 0.5, -0.5, 0.5, 2.0])
    padded = np.asarray(grid.pad(v, 0, 2))
    # Left end positive and falling: ghosts rise away from zero by |0.5| per cell.
    np.testing.assert_allclose(padded[:2], [2.0, 1.5])
    np.testing.assert_allclose(padded[-2:], [3.5, 5.0])
