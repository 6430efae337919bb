"""The world's kinematics against closed forms, and its step/reset/capture logic."""

import math

import numpy as np
import pytest
import torch

from core.unicycle import arc_step, relative_state, rollout, to_global, wrap_angle
from learning.world.env import PursuitEvasionEnv, WorldConfig


def analytic_arc(x, y, th, v, w, dt):
    """Closed-form unicycle under constant (v, w), written the textbook way (numpy float64)."""
    straight = np.abs(w) < 1e-12
    ws = np.where(straight, 1.0, w)
    th1 = th + w * dt
    xa = x + v / ws * (np.sin(th1) - np.sin(th))
    ya = y - v / ws * (np.cos(th1) - np.cos(th))
    xs = x + v * dt * np.cos(th)
    ys = y + v * dt * np.sin(th)
    return np.where(straight, xs, xa), np.where(straight, ys, ya), th1


def test_arc_step_matches_closed_form_and_fine_euler():
    rng = np.random.default_rng(0)
    n = 2000
    s = rng.uniform(-5, 5, (n, 3))
    s[:, 2] = rng.uniform(-math.pi, math.pi, n)
    u = np.stack((rng.uniform(0, 3, n), rng.uniform(-2, 2, n)), -1)
    u[:50, 1] = 0.0  # exactly straight
    u[50:100, 1] = rng.uniform(-1e-7, 1e-7, 50)  # nearly straight
    out = arc_step(torch.tensor(s), torch.tensor(u), 0.2).numpy()
    xa, ya, tha = analytic_arc(s[:, 0], s[:, 1], s[:, 2], u[:, 0], u[:, 1], 0.2)
    np.testing.assert_allclose(out[100:, 0], xa[100:], atol=1e-12)
    np.testing.assert_allclose(out[100:, 1], ya[100:], atol=1e-12)
    np.testing.assert_allclose(out[:50, 0], xa[:50], atol=1e-12)
    np.testing.assert_allclose(np.cos(out[:, 2]), np.cos(tha), atol=1e-12)
    # an independent check for the near-straight ones: 20000 tiny Euler steps
    e = s[50:100].copy()
    h = 0.2 / 20000
    for _ in range(20000):
        e[:, 0] += h * u[50:100, 0] * np.cos(e[:, 2])
        e[:, 1] += h * u[50:100, 0] * np.sin(e[:, 2])
        e[:, 2] += h * u[50:100, 1]
    np.testing.assert_allclose(out[50:100, :2], e[:, :2], atol=1e-4)
    assert np.isfinite(out).all()


def test_wrap_angle_range_and_identity():
    a = torch.cat(
        (
            torch.linspace(-50, 50, 100001, dtype=torch.float64),
            torch.tensor([math.pi, -math.pi, 3 * math.pi, 1e-30, -1e-30], dtype=torch.float64),
        )
    )
    for dt in (torch.float64, torch.float32):
        w = wrap_angle(a.to(dt))
        assert (w >= -math.pi).all() and (w < math.pi).all()
        np.testing.assert_allclose(torch.cos(w).double(), torch.cos(a), atol=1e-5)
        np.testing.assert_allclose(torch.sin(w).double(), torch.sin(a), atol=1e-5)
    assert wrap_angle(torch.tensor([math.pi], dtype=torch.float64)).item() == pytest.approx(
        -math.pi
    )


def test_relative_state_convention_and_inverse():
    g = torch.Generator().manual_seed(1)
    p = torch.rand(500, 3, generator=g, dtype=torch.float64) * 10 - 5
    e = torch.rand(500, 3, generator=g, dtype=torch.float64) * 10 - 5
    rel = relative_state(p, e)
    # SPEC: theta_rel = theta_e - theta_p; [px, py] = Rot(-theta_p)(p_e - p_p)
    c, s = torch.cos(p[:, 2]), torch.sin(p[:, 2])
    d = e[:, :2] - p[:, :2]
    np.testing.assert_allclose(rel[:, 0], c * d[:, 0] + s * d[:, 1], atol=1e-12)
    np.testing.assert_allclose(rel[:, 1], -s * d[:, 0] + c * d[:, 1], atol=1e-12)
    np.testing.assert_allclose(torch.cos(rel[:, 2]), torch.cos(e[:, 2] - p[:, 2]), atol=1e-12)
    back = to_global(p, rel)
    np.testing.assert_allclose(back[:, :2], e[:, :2], atol=1e-12)
    np.testing.assert_allclose(torch.cos(back[:, 2]), torch.cos(e[:, 2]), atol=1e-12)


def test_rollout_equals_repeated_arc_steps():
    g = torch.Generator().manual_seed(2)
    s0 = torch.rand(64, 3, generator=g, dtype=torch.float64)
    u = torch.rand(64, 9, 2, generator=g, dtype=torch.float64) * torch.tensor([3.0, 4.0])
    u[..., 1] -= 2.0
    u[:, 3, 1] = 0.0
    states = rollout(s0, u, 0.2)
    s = s0
    for k in range(9):
        s = arc_step(s, u[:, k], 0.2)
        np.testing.assert_allclose(states[:, k, :2], s[:, :2], atol=1e-12)
        np.testing.assert_allclose(torch.cos(states[:, k, 2]), torch.cos(s[:, 2]), atol=1e-12)


def _env(n=256, evader="random", evader_params=None, **kw):
    kw.setdefault("dtype", "float64")
    return PursuitEvasionEnv(WorldConfig(num_envs=n, **kw), evader, **(evader_params or {}))


def _still_evader_env(n, **kw):
    return _env(n, "straight", {"speed": 0.0}, **kw)


def test_env_step_integrates_both_agents_exactly():
    env = _env(300)
    env.reset()
    g = torch.Generator().manual_seed(3)
    with torch.inference_mode():
        for _ in range(5):
            p0, e0 = env.pursuer_state.clone().numpy(), env.evader_state.clone().numpy()
            action = torch.rand(300, 2, generator=g, dtype=torch.float64) * torch.tensor([4.0, 6.0])
            action -= torch.tensor([0.5, 3.0])  # partly outside the bounds: must be clamped
            ue = env.evader.plan(env.evader_obs(), 1)[:, 0].clone().numpy()
            env.step(action)
            a = action.numpy().copy()
            a[:, 0] = a[:, 0].clip(0, 3)
            a[:, 1] = a[:, 1].clip(-2, 2)
            live = ~env.done.numpy()
            for st, u, now in ((p0, a, env.pursuer_state), (e0, ue, env.evader_state)):
                xa, ya, tha = analytic_arc(st[:, 0], st[:, 1], st[:, 2], u[:, 0], u[:, 1], 0.2)
                np.testing.assert_allclose(now[live, 0], xa[live], atol=1e-10)
                np.testing.assert_allclose(now[live, 1], ya[live], atol=1e-10)
                np.testing.assert_allclose(
                    np.cos(now[live, 2].numpy()), np.cos(tha[live]), atol=1e-10
                )
            rel = relative_state(env.pursuer_state, env.evader_state)
            np.testing.assert_allclose(env.rel[live], rel[live], atol=1e-10)


def test_spawn_follows_spec():
    env = _env(20000)
    obs = env.reset()
    r = obs.rel[:, :2].norm(dim=1)
    bearing = torch.atan2(obs.rel[:, 1], obs.rel[:, 0])
    assert r.min() >= 2.0 and r.max() <= 6.0
    assert abs(r.mean().item() - 4.0) < 0.05  # U[2, 6]
    assert abs(bearing.mean().item()) < 0.05 and bearing.std().item() == pytest.approx(
        math.pi / math.sqrt(3), rel=0.02
    )
    # facing away: the evader's heading (pursuer at origin facing +x) equals its bearing
    np.testing.assert_allclose(torch.cos(obs.rel[:, 2] - bearing), 1.0, atol=1e-9)
    np.testing.assert_allclose(env.pursuer_state, 0.0)


def test_capture_reward_and_auto_reset():
    env = _still_evader_env(4, seed=5)
    # evader 1 m ahead and standing still; pursuer 0 drives at it
    init = torch.tensor([[1.0, 0, 0], [5.0, 0, 0], [0, 3.0, 0], [-4.0, 0, math.pi]])
    env.reset(initial=init)
    obs, reward, done, info = env.step(torch.tensor([[3.0, 0], [0, 0], [0, 0], [0, 0]]))
    # env 0: pursuer moved 0.6 m, distance 0.4 < 0.8: captured
    assert info["captured"].tolist() == [True, False, False, False]
    d2 = torch.tensor([0.4**2, 25.0, 9.0, 16.0], dtype=torch.float64)
    np.testing.assert_allclose(reward, -0.2 * d2 + 20.0 * info["captured"], atol=1e-9)
    assert done.tolist() == [True, False, False, False]
    # env 0 was reset automatically: a fresh spawn, clock at 0
    assert obs.step.tolist() == [0, 1, 1, 1]
    r0 = obs.rel[0, :2].norm().item()
    assert 2.0 <= r0 <= 6.0


def test_truncation_at_episode_end():
    env = _env(8, episode_steps=5)
    env.reset()
    for _k in range(5):
        _, _, done, info = env.step(torch.zeros(8, 2, dtype=torch.float64))
    assert info["truncated"].all() and done.all()
    assert (env.step_count == 0).all()


def test_eval_mode_freezes_finished_envs():
    env = _still_evader_env(2, auto_reset=False)
    env.reset(initial=torch.tensor([[1.0, 0, 0], [5.0, 0, 0]]))
    env.step(torch.tensor([[3.0, 0.0], [0.0, 0.0]]))
    assert env.done.tolist() == [True, False]
    frozen = env.pose[:, :, 0].clone()
    for _ in range(3):
        _, reward, done, info = env.step(torch.tensor([[3.0, 1.0], [0.0, 0.0]]))
        assert not info["captured"][0] and reward[0] == 0.0
    torch.testing.assert_close(env.pose[:, :, 0], frozen)
    assert env.step_count.tolist() == [1, 4]


def test_legged_lag_is_first_order():
    tau = 0.5
    env = _env(1, lag_tau=tau)
    env.reset(initial=torch.tensor([[5.0, 0.0, 0.0]]))
    alpha = 1 - math.exp(-0.2 / tau)
    for k in range(1, 6):
        env.step(torch.tensor([[3.0, 2.0]], dtype=torch.float64))
        expected = 1 - (1 - alpha) ** k  # the velocity at the end of step k
        np.testing.assert_allclose(env.pursuer_velocity[0].numpy(), [3.0 * expected,
                                   2.0 * expected], rtol=1e-12)  # fmt: skip
        # applied (what the filter sees): its mean over the step
        mean = 1 - (1 - alpha) ** (k - 1) * tau * alpha / 0.2
        np.testing.assert_allclose(env.u[0, 0, 0].item(), 3.0 * mean, rtol=1e-12)
        np.testing.assert_allclose(env.u[1, 0, 0].item(), 2.0 * mean, rtol=1e-12)


@pytest.mark.parametrize("evader", ["random", "dubins", "straight", "fov-evader"])
def test_privileged_future_is_the_realised_future_with_pursuer_still(evader):
    env = PursuitEvasionEnv(WorldConfig(num_envs=64, dtype="float64", auto_reset=False), evader)
    env.reset()
    turn = torch.tensor([[1.0, 1.5]], dtype=torch.float64).expand(64, 2)
    with torch.inference_mode():
        for _ in range(7):  # move and turn the pursuer first so its frame is not the world's
            env.step(turn)
        env.step(torch.zeros(64, 2, dtype=torch.float64))
        fut = env.future.clone()  # (N, 8, 3) in the pursuer's current frame
        pursuer = env.pursuer_state.clone()
        realised = []
        for _ in range(8):
            env.step(torch.zeros(64, 2, dtype=torch.float64))
            realised.append(relative_state(pursuer, env.evader_state))
    live = ~env.done
    realised = torch.stack(realised, 1)
    np.testing.assert_allclose(fut[live, :, :2], realised[live, :, :2], atol=1e-9)
    np.testing.assert_allclose(torch.cos(fut[live, :, 2] - realised[live, :, 2]), 1.0, atol=1e-9)
    assert live.sum() > 32


def test_future_stride_subsamples():
    env = PursuitEvasionEnv(
        WorldConfig(num_envs=16, dtype="float64", future_steps=4, future_stride=2), "dubins"
    )
    env.reset()
    for _ in range(3):
        env.step(torch.tensor([[2.0, -1.0]], dtype=torch.float64).expand(16, 2))
    assert env.pursuer_state[:, 2].abs().min() > 0.5
    plan = env.evader.plan(env.evader_obs(), 8)
    states = rollout(env.evader_state, plan, 0.2)[:, 1::2]
    np.testing.assert_allclose(
        env.future, relative_state(env.pursuer_state.unsqueeze(1), states), atol=1e-9
    )


def test_same_seed_same_numbers_and_different_seed_differs():
    def run(seed):
        env = PursuitEvasionEnv(WorldConfig(num_envs=128, seed=seed, stagger_start=True), "random")
        obs = env.reset()
        total = torch.zeros(128)
        g = torch.Generator().manual_seed(0)
        for _ in range(150):
            obs, r, _, _ = env.step(
                torch.rand(128, 2, generator=g) * torch.tensor([3.0, 4.0])
                - torch.tensor([0.0, 2.0])
            )
            total += r
        return total, obs.rel.clone(), env.future.clone()

    a, b, c = run(7), run(7), run(8)
    for x, y in zip(a, b, strict=True):
        assert torch.equal(x, y)
    assert not torch.equal(a[1], c[1])


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(pursuer=dict(v=(3.0, 0.0))), r"UnicycleLimits.v = \(3, 0\) is reversed"),
        (dict(evader=dict(w=(2.0, -2.0))), r"UnicycleLimits.w = \(2, -2\) is reversed"),
        (dict(dt=0.0), r"WorldConfig.dt = 0 is outside the allowed range \(0, 10\]"),
        (dict(capture_radius=-1.0), r"capture_radius = -1 is outside"),
        (dict(spawn_radius=(6.0, 2.0)), r"spawn_radius = \(6, 2\) is reversed"),
        (dict(spawn_radius=(0.5, 2.0)), r"inside capture_radius"),
        (dict(num_envs=0), r"num_envs = 0 is outside the allowed range \[1, inf\]"),
        (dict(lag_tau=-0.1), r"lag_tau = -0.1 is outside"),
        (dict(future_steps=-1), r"future_steps = -1"),
        (dict(dtype="float16"), r"dtype = 'float16' is not one of"),
        (dict(device="gpu0"), r"device = 'gpu0' is not a torch device"),
    ],
)
def test_bad_world_config_is_rejected_with_a_clear_message(kw, match):
    with pytest.raises(ValueError, match=match):
        WorldConfig(**kw)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
def test_cuda_runs_and_matches_cpu_for_deterministic_evaders():
    from learning.eval.evaluate import evaluate
    from learning.world.sensing import SensingConfig

    out = {}
    for device in ("cpu", "cuda"):
        env = PursuitEvasionEnv(
            WorldConfig(num_envs=256, device=device, dtype="float64"), "fov-evader"
        )
        env.reset(initial=torch.tensor([[4.0, 1.0, 0.2]]).expand(256, 3))
        for _ in range(30):
            obs, *_ = env.step(torch.tensor([[3.0, 0.5]], device=device).expand(256, 2))
        out[device] = (obs.rel.cpu(), obs.future.cpu())
    torch.testing.assert_close(out["cuda"], out["cpu"], atol=1e-9, rtol=0)
    # random streams differ between devices; the rest must simply run there
    for evader in ("random", "dubins", "straight"):
        env = PursuitEvasionEnv(
            WorldConfig(num_envs=512, device="cuda", stagger_start=True),
            evader,
            sensing=SensingConfig(),
        )
        obs = env.reset()
        for _ in range(120):
            obs, reward, done, _ = env.step(torch.rand(512, 2, device="cuda"))
        assert obs.estimate.device.type == "cuda" and torch.isfinite(reward).all()
    ds = evaluate(["pure-pursuit-kf"], ["dubins"], n_ic=20, world=WorldConfig(device="cuda"))
    assert ds.sizes["ic"] == 20


def _lagged_ode(commands, tau: float, dt: float = 0.2, fine: int = 2000) -> np.ndarray:
    """The lagged unicycle x' = v cos th, y' = v sin th, th' = w, (v, w)' = (u - (v, w)) / tau
    from rest, by RK4 with dt / fine steps: (steps, [x, y, th, v, w])."""

    def f(s, u):
        return np.array([s[3] * np.cos(s[2]), s[3] * np.sin(s[2]), s[4],
                         (u[0] - s[3]) / tau, (u[1] - s[4]) / tau])  # fmt: skip

    s, h, out = np.zeros(5), dt / fine, []
    for u in commands:
        for _ in range(fine):
            k1 = f(s, u)
            k2 = f(s + h / 2 * k1, u)
            k3 = f(s + h / 2 * k2, u)
            k4 = f(s + h * k3, u)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(s.copy())
    return np.array(out)


def test_the_lagged_pursuer_follows_the_lagged_games_ode():
    """The world integrates the lag as hjreach.LaggedUnicycleGame models it: its velocity
    exactly, its pose to second order in the substep (error / 4 per doubling)."""
    rng = np.random.default_rng(0)
    commands = np.stack([rng.uniform(0, 3, 10), rng.uniform(-2, 2, 10)], 1)
    ref = _lagged_ode(commands, 0.3)
    errors = []
    for k in (2, 4):
        cfg = WorldConfig(num_envs=1, lag_tau=0.3, lag_substeps=k, future_steps=0,
                          dtype="float64", auto_reset=False, capture_radius=0.01,
                          spawn_radius=(5.0, 6.0))  # fmt: skip
        env = PursuitEvasionEnv(cfg, "straight")
        env.reset()
        rows = []
        for u in commands:
            env.step(torch.tensor(u[None]))
            rows.append([*env.pursuer_state[0].tolist(), *env.pursuer_velocity[0].tolist()])
        rows = np.array(rows)
        np.testing.assert_allclose(rows[:, 3:], ref[:, 3:], atol=1e-9)
        errors.append(np.abs(rows[:, :2] - ref[:, :2]).max())
    assert errors[1] < 5e-4 and 3.0 < errors[0] / errors[1] < 5.0, errors
