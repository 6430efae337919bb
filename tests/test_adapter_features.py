"""The features' one definition (learning.world.features.rel_terms) and its two backends: torch
(rel_features) and numba (numba_backend(), the Gymnasium adapter's fast path) agree to float32
round-off, on random relative states and poses, the angle's wrap at +-pi included."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
import torch

from core.unicycle import relative_state
from learning.world import features
from learning.world.features import numba_backend, rel_features

EPS = float(np.finfo(np.float32).eps)
EDGES = np.array(
    [0.0, math.pi, -math.pi, math.pi / 2, -math.pi / 2, math.pi / 4, 3 * math.pi, -5 * math.pi / 2,
     np.nextafter(np.float32(math.pi), np.float32(0)), -np.nextafter(np.float32(math.pi), 0),
     1e-30, 12.0, -40.0]
)  # fmt: skip


def _rel_states(n: int, seed: int) -> np.ndarray:
    g = np.random.default_rng(seed)
    rel = np.stack(
        (g.uniform(-20, 20, n), g.uniform(-20, 20, n), g.uniform(-4 * math.pi, 4 * math.pi, n)), 1
    )
    rel[: len(EDGES), 2] = EDGES  # every angle edge, and the origin (bearing's r = 0 guard)
    rel[: len(EDGES), 1] = 0.0
    rel[:3, :2] = 0.0
    return rel.astype(np.float32)


@pytest.mark.parametrize("angle", ["heading", "bearing"])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_numba_backend_is_rel_features(angle, seed):
    rel = _rel_states(4000, seed)
    torch_f = rel_features(torch.from_numpy(rel), angle).numpy()
    numba_f = numba_backend().rel_features(rel, angle)
    assert numba_f.dtype == np.float32 and numba_f.shape == (4000, 4)
    np.testing.assert_allclose(numba_f, torch_f, rtol=2 * EPS, atol=EPS)
    # and in (..., 3) shapes, as rel_features takes them
    both = numba_backend().rel_features(rel.reshape(40, 100, 3), angle)
    np.testing.assert_array_equal(both.reshape(4000, 4), numba_f)


def test_the_pose_kernel_is_rel_features_of_the_worlds_relative_state():
    """pose_rows (the vector env's observation) against torch: rel_features of
    core.unicycle.relative_state, with headings on both sides of +-pi so the relative angle
    wraps, and the time to go."""
    n = 5000
    g = np.random.default_rng(2)
    pose = np.empty((3, 2, n), np.float32)
    pose[:2] = g.uniform(-30, 30, (2, 2, n))
    pose[2] = g.uniform(-math.pi, math.pi, (2, n))
    pose[2, 0, :100], pose[2, 1, :100] = math.pi - 1e-3, -math.pi + 1e-3  # wraps
    pose[2, 0, 100:200], pose[2, 1, 100:200] = -math.pi, np.float32(math.pi)
    pose[2, :, 200:300] = np.float32(math.pi)
    steps = g.integers(0, 101, n)
    obs = numba_backend().pose_rows(pose, steps, 0.2 / 20.0)
    p, e = torch.from_numpy(pose[:, 0].T.copy()), torch.from_numpy(pose[:, 1].T.copy())
    rel = relative_state(p, e)
    assert (rel[:100, 2].abs() < 0.01).all()  # the wrapped angle of the first rows
    np.testing.assert_allclose(obs[:, :4], rel_features(rel).numpy(), rtol=4 * EPS, atol=8 * EPS)
    np.testing.assert_allclose(obs[:, 4], 1.0 - steps * 0.01, atol=EPS)


def test_the_backends_sincos_is_libms_over_several_turns():
    """The numba backend's polynomial trig, on every quadrant boundary and across +-3 turns."""
    numba_backend()  # registers the numba implementations
    x = np.concatenate([np.linspace(-6 * np.pi, 6 * np.pi, 20001), np.pi / 4 * np.arange(-9, 10)])
    both = numba.njit(lambda a: [features._sincos(v) for v in a])(x)
    np.testing.assert_allclose(np.array(both), np.stack([np.sin(x), np.cos(x)], 1), atol=1e-13)


def test_rel_features_is_the_definition_on_tensors():
    rel = torch.from_numpy(_rel_states(100, 3))
    for bearing, angle in ((False, "heading"), (True, "bearing")):
        terms = features.rel_terms(rel[:, 0], rel[:, 1], rel[:, 2], bearing)
        torch.testing.assert_close(rel_features(rel, angle), torch.stack(terms, -1), rtol=0, atol=0)
