"""FOV detector and Kalman filter, against a plain numpy Kalman filter and geometry."""

import math

import numpy as np
import pytest
import torch

from learning.world.env import PursuitEvasionEnv, WorldConfig
from learning.world.sensing import (
    Detector,
    DetectorConfig,
    KalmanConfig,
    KalmanFilter,
    SensingConfig,
)


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def numpy_kf(x0, u, y, seen, dt, q, r, p0, gain):
    """Textbook KF with full matrices, one env at a time (reference, deliberately naive)."""
    A, H = np.eye(3), np.eye(3)
    B = dt * np.diag(gain)
    Q, R = np.diag(q), np.diag(r)
    means, covs = [], []
    for i in range(x0.shape[0]):
        x, P = x0[i].copy(), np.diag(p0).astype(float)
        mi, ci = [], []
        for t in range(u.shape[0]):
            x = A @ x + B @ u[t, i]
            x[2] = wrap(x[2])
            P = A @ P @ A.T + Q
            if seen[t, i]:
                S = H @ P @ H.T + R
                K = P @ H.T @ np.linalg.inv(S)
                innov = y[t, i] - H @ x
                innov[2] = wrap(innov[2])
                x = x + K @ innov
                x[2] = wrap(x[2])
                P = (np.eye(3) - K @ H) @ P
            mi.append(x.copy())
            ci.append(P.copy())
        means.append(mi)
        covs.append(ci)
    return np.array(means), np.array(covs)


@pytest.mark.parametrize("p0", [(1.0, 1.0, 1.0), (1.0, 1.0, 0.1)])
def test_kalman_filter_matches_numpy_reference(p0):
    rng = np.random.default_rng(0)
    n, steps, dt = 40, 60, 0.2
    x0 = rng.normal(size=(n, 3))
    u = np.stack(
        (rng.uniform(0, 3, (steps, n)), np.zeros((steps, n)), rng.uniform(-2, 2, (steps, n))), -1
    )
    y = rng.normal(size=(steps, n, 3)) * 2
    y[..., 2] = wrap(y[..., 2] * 2)
    seen = rng.random((steps, n)) < 0.4
    cfg = KalmanConfig(initial_var=p0)
    kf = KalmanFilter(cfg, n, dt, dtype=torch.float64)
    kf.reset(torch.arange(n), torch.tensor(x0))
    means, covs = [], []
    for t in range(steps):
        kf.step(torch.tensor(u[t]).T, torch.tensor(y[t]).T, torch.tensor(seen[t]))
        means.append(kf.mean.clone().numpy())
        covs.append(kf.cov.clone().numpy())
    ref_m, ref_c = numpy_kf(
        x0, u, y, seen, dt, cfg.process_var, cfg.measurement_var, p0, cfg.control_gain
    )
    np.testing.assert_allclose(np.array(means).transpose(1, 0, 2), ref_m, atol=1e-10)
    np.testing.assert_allclose(np.array(covs).transpose(1, 0, 2, 3), ref_c, atol=1e-12)


def test_kalman_predicts_by_spec_b_and_grows_uncertainty_without_detections():
    kf = KalmanFilter(KalmanConfig(), 2, 0.2, dtype=torch.float64)
    kf.reset(torch.arange(2), torch.zeros(2, 3, dtype=torch.float64))
    u = torch.tensor([[3.0, 0.0], [0.0, 0.0], [1.0, -1.0]], dtype=torch.float64)  # (3, N)
    for _ in range(5):
        kf.step(u, torch.zeros(3, 2, dtype=torch.float64), torch.zeros(2, dtype=torch.bool))
    # B = diag(-dt, -dt, dt) on [vx, vy, w]
    np.testing.assert_allclose(kf.mean[0], [-3.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(kf.mean[1], [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(kf.var[0], 1.0 + 5 * 0.01, atol=1e-12)


def test_detector_geometry_range_and_noise():
    n = 100_000
    g = torch.Generator().manual_seed(0)
    ang = torch.rand(n, generator=g, dtype=torch.float64) * 2 * math.pi - math.pi
    dist = torch.rand(n, generator=g, dtype=torch.float64) * 10 + 0.1
    rel = torch.stack((dist * torch.cos(ang), dist * torch.sin(ang), ang), 0)
    det = Detector(DetectorConfig(fov=1.0, max_range=6.0), n, generator=g, dtype=torch.float64)
    y, seen = det(rel)
    expected = (ang.abs() <= 0.5) & (dist <= 6.0)
    assert torch.equal(seen, expected)
    noise = (y - rel).numpy()
    noise[2] = wrap(noise[2])
    np.testing.assert_allclose(noise.var(1), [0.2, 0.2, 0.1], rtol=0.03)
    assert abs(np.corrcoef(noise)[0, 1]) < 0.02
    # dropout removes the given fraction of in-view detections
    det = Detector(DetectorConfig(fov=2 * math.pi, dropout=0.3), n, generator=g)
    _, seen = det(rel.float())
    assert abs(seen.float().mean().item() - 0.7) < 0.01


def test_world_with_sensing_uses_applied_commands_and_detections():
    env = PursuitEvasionEnv(
        WorldConfig(num_envs=3, auto_reset=False, dtype="float64"),
        "straight",
        sensing=SensingConfig(),
    )
    # ahead (seen), behind (never seen), to the side just outside the 88 deg cone
    init = torch.tensor([[4.0, 0.0, 0.0], [-4.0, 0.0, math.pi], [0.0, 4.0, math.pi / 2]])
    obs = env.reset(initial=init)
    torch.testing.assert_close(obs.estimate, init.double())  # init_mean = "truth"
    for _ in range(5):
        obs, *_ = env.step(torch.tensor([[1.0, 0.0]], dtype=torch.float64).expand(3, 2))
    assert obs.detected.tolist() == [True, False, False]
    # unseen: pure prediction by B = diag(-dt, -dt, dt) with the applied [v, 0, w]
    np.testing.assert_allclose(obs.estimate[1], [-4.0 - 5 * 0.2, 0.0, -math.pi], atol=1e-9)
    np.testing.assert_allclose(obs.var[1], 1.05, atol=1e-12)
    assert obs.var[0, 0] < 0.2  # seen every step: confident
    assert obs.cov.shape == (3, 3, 3)


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: DetectorConfig(fov=0.0), r"DetectorConfig.fov = 0 is outside the allowed range"),
        (lambda: DetectorConfig(fov=-1.0), r"fov = -1 is outside"),
        (
            lambda: DetectorConfig(dropout=1.5),
            r"dropout = 1.5 is outside the allowed range \[0, 1\]",
        ),
        (lambda: DetectorConfig(noise_var=(0.2, -0.1, 0.1)), r"noise_var\[1\] = -0.1 is outside"),
        (lambda: DetectorConfig(max_range=0.0), r"max_range = 0 is outside"),
        (lambda: KalmanConfig(measurement_var=(0.2, 0.0, 0.1)), r"measurement_var\[1\] = 0"),
        (lambda: KalmanConfig(process_var=(0.01, 0.01)), r"must be three numbers"),
        (lambda: KalmanConfig(init_mean="guess"), r"init_mean = 'guess' is not one of"),
    ],
)
def test_bad_sensing_config_is_rejected(build, match):
    with pytest.raises(ValueError, match=match):
        build()
