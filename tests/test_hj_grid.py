"""Grid interpolation with periodic wrap and its rule outside the bounds."""

import math

import numpy as np

import hjreach


def test_multilinear_interpolation_is_exact_for_multilinear_data():
    grid = hjreach.Grid((-1.0, 0.0), (1.0, 2.0), (11, 21), (False, False))
    x, y = np.meshgrid(*grid.axes, indexing="ij")
    values = 2 * x - 3 * y + x * y
    rng = np.random.default_rng(0)
    q = rng.uniform([-1, 0], [1, 2], (100, 2)).astype(np.float32)
    out = np.asarray(grid.interpolate(values, q))
    np.testing.assert_allclose(out, 2 * q[:, 0] - 3 * q[:, 1] + q[:, 0] * q[:, 1], atol=1e-5)


def test_periodic_wrap_and_projection_outside():
    grid = hjreach.Grid((0.0, -math.pi), (1.0, math.pi), (5, 64), (False, True))
    _, th = np.meshgrid(*grid.axes, indexing="ij")
    values = np.cos(th)
    q = np.array([[0.5, 3.0], [0.5, 3.0 - 2 * math.pi], [0.5, 3.0 + 4 * math.pi]], np.float32)
    out = np.asarray(grid.interpolate(values, q))
    np.testing.assert_allclose(out, math.cos(3.0), atol=2e-3)
    # Past the last node (pi - h) the periodic axis interpolates toward the first (-pi).
    edge = np.asarray(grid.interpolate(values, np.array([[0.5, math.pi - 1e-3]], np.float32)))
    np.testing.assert_allclose(edge, -1.0, atol=2e-3)
    # Outside a non-periodic bound: the value at the nearest boundary point.
    lin = np.meshgrid(*grid.axes, indexing="ij")[0]
    out = np.asarray(grid.interpolate(lin, np.array([[7.0, 0.0], [-3.0, 0.0]], np.float32)))
    np.testing.assert_allclose(out, [1.0, 0.0])
    assert list(np.asarray(grid.contains(np.array([[7.0, 0.0], [0.5, 9.0]])))) == [False, True]


def test_gradient_interpolation_with_wrap():
    grid = hjreach.Grid((0.0, -math.pi), (1.0, math.pi), (11, 72), (False, True))
    x, th = np.meshgrid(*grid.axes, indexing="ij")
    grads = grid.central_gradient(np.asarray(3 * x + np.sin(th), np.float32))
    q = np.array([[0.3, math.pi - 0.01], [0.7, -2.0]], np.float32)
    g = np.asarray(grid.interpolate(grads, q))
    np.testing.assert_allclose(g[:, 0], 3.0, atol=1e-4)
    np.testing.assert_allclose(g[:, 1], np.cos(q[:, 1]), atol=5e-3)


def test_padded_differences_are_those_of_the_padded_array():
    """Differences formed without building the padded array equal, bit for bit on the periodic
    axis and to round-off on the extrapolated one, the differences of `Grid.pad`."""
    grid = hjreach.Grid((0.0, -math.pi), (1.0, math.pi), (9, 12), (False, True))
    rng = np.random.default_rng(1)
    values = rng.normal(size=grid.shape).astype(np.float32)
    for axis in (0, 1):
        for width in (1, 2, 3):
            got = np.asarray(grid.padded_differences(values, axis, width))
            padded = np.asarray(grid.pad(values, axis, width))
            want = np.diff(padded, axis=axis) * np.float32(1.0 / grid.spacings[axis])
            assert got.shape == want.shape
            if grid.periodic[axis]:
                np.testing.assert_array_equal(got, want)
            else:
                np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
