"""The world as Gymnasium and PettingZoo environments (optional: pip install -e ".[gym]").

    import gymnasium, learning.gym
    env = gymnasium.make("hjpursuit/Pursuit-v0", evader="dubins", sensing=True)
    envs = gymnasium.make_vec("hjpursuit/Pursuit-v0", num_envs=4096)   # one batched torch world
    pz = learning.gym.parallel_env(evader_features=("rel_pursuer", "time_to_go"))
    env = gymnasium.make("hjpursuit/Pursuit-v0", sensing=True, variant="blind",
                         world={"capture_radius": 1.0})   # a world variant, overrides on top

The pursuer learns against any registered evader (or "pkg.module:Class"). Its observation is
one float32 vector: the true relative state's features (px/5, py/5, sin, cos), or with
sensing the Kalman mean's, its log-variance and the detection flag (the partial student's
input); then the time to go (T - t) / T; then, with privileged=True, the evader's next K
states (the lookahead teacher's input). Its action is the command [v, w] within the SPEC
bounds; its reward the world's (-0.2 d^2 per step, +20 on capture). An episode terminates on
capture and is truncated at the time limit. `variant` names a world variant
(learning.variants): its world, its filter (with sensing) and its evader parameters;
`world` (WorldConfig fields) and the evader's keyword arguments go over it.

The vector env is one PursuitEvasionEnv of num_envs environments: no Python loop over them.
It resets finished environments in the same step (Gymnasium's SAME_STEP autoreset) and keeps
each episode's last observation in infos["final_obs"] (masked by infos["_final_obs"]).
These are thin views: the numbers are the world's (learning.world).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numba
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from pettingzoo import ParallelEnv

from evaders.base import Evader
from evaders.marl import MarlActorConfig
from learning.training.marl import MarlConfig
from learning.variants import variant
from learning.world.env import PursuitEvasionEnv, WorldConfig
from learning.world.features import POS_SCALE, future_features, rel_features, student_obs
from learning.world.sensing import SensingConfig, camera

ID = "hjpursuit/Pursuit-v0"


def sensing_of(sensing, kalman: dict | None = None) -> SensingConfig | None:
    """None/False: true state; True: the SPEC camera and filter; a number: that field of view
    [rad] (both with the filter overrides `kalman`, a variant's); or a SensingConfig."""
    if sensing is None or sensing is False:
        return None
    if isinstance(sensing, SensingConfig):
        return sensing
    if sensing is True:
        return camera(**(kalman or {}))
    if isinstance(sensing, int | float):
        return camera(float(sensing), **(kalman or {}))
    raise TypeError(f"sensing = {sensing!r}: None, True, a field of view [rad] or SensingConfig")


def in_variant(name: str | None, evader, world: dict | None, evader_params: dict):
    """(world overrides, filter overrides, evader parameters) of a world variant
    (learning.variants) with the caller's own on top. The variant's run overrides
    (networks, the student's memory reset) are the learner's, not the environment's."""
    if name is None:
        return dict(world or {}), {}, dict(evader_params)
    v = variant(name, world)
    own = v.evaders.get(evader, {}) if isinstance(evader, str) else {}
    return dict(v.world), dict(v.kalman), {**own, **evader_params}


class PursuerView:
    """The pursuer's observation vector and spaces for a world config and sensing."""

    def __init__(self, world: WorldConfig, sensing: SensingConfig | None, privileged: bool):
        self.world, self.sensing, self.privileged = world, sensing, privileged
        base = 4 if sensing is None else 8
        self.dim = base + 1 + (4 * world.future_steps if privileged else 0)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.dim,), np.float32)
        lim = world.pursuer
        lo, hi = np.array([lim.v[0], lim.w[0]]), np.array([lim.v[1], lim.w[1]])
        self.action_space = spaces.Box(lo.astype(np.float32), hi.astype(np.float32))

    def features(self, obs) -> torch.Tensor:
        x = rel_features(obs.rel) if self.sensing is None else student_obs("partial", obs)
        parts = [x.float(), (obs.time_to_go / self.world.horizon_s).unsqueeze(-1).float()]
        if self.privileged:
            parts.append(future_features(obs.future).float())
        return torch.cat(parts, -1)


def _world(num_envs: int, seed: int, privileged: bool, world: dict | None,
           auto_reset: bool = False) -> WorldConfig:  # fmt: skip
    kw = {"future_steps": 8 if privileged else 0, **(world or {})}
    if privileged and kw["future_steps"] < 1:
        raise ValueError("privileged=True needs world future_steps >= 1")
    return WorldConfig(num_envs=num_envs, seed=seed, auto_reset=auto_reset, **kw)


# Taylor coefficients of sin(r)/r and cos(r) in r^2 on |r| <= pi/4, highest first, in
# float64: truncation below 3e-14, far under float32's round-off, so the kernel's trig equals
# np.sin / np.cos to float32
_SIN = tuple(float((-1) ** i / math.factorial(2 * i + 1)) for i in range(6, -1, -1))
_COS = tuple(float((-1) ** i / math.factorial(2 * i)) for i in range(7, -1, -1))


@numba.njit(cache=True, fastmath=True, inline="always")
def _poly(coefs, x):  # pragma: no cover
    p = 0.0
    for a in coefs:
        p = p * x + a
    return p


@numba.njit(cache=True, fastmath=True, inline="always")
def _sincos(x):  # pragma: no cover
    """sin(x), cos(x) of an angle, by quadrant reduction and polynomials in float64:
    straight-line code the compiler vectorizes, where a call to libm would not."""
    k = np.floor(x * (2.0 / np.pi) + 0.5)
    r = x - k * (np.pi / 2.0)
    r2 = r * r
    s, c = r * _poly(_SIN, r2), _poly(_COS, r2)
    q = np.int64(k) & 3
    sn, cs = (c, s) if q & 1 else (s, c)
    return (-sn if q & 2 else sn), (-cs if (q + 1) & 2 else cs)


@numba.njit(cache=True, fastmath=True, inline="always")
def _features(out, k, dx, dy, s, c, se, ce, step, inv_scale, dt_t):  # pragma: no cover
    """out[k] = the true-state features ((px, py)/5, sin, cos of the relative heading, time to
    go / T) from the offset (dx, dy) and the sin, cos of the pursuer's and evader's headings."""
    out[k, 0] = (c * dx + s * dy) * inv_scale
    out[k, 1] = (c * dy - s * dx) * inv_scale
    out[k, 2] = se * c - ce * s  # sin, cos of theta_e - theta_p need no wrap of the angle
    out[k, 3] = ce * c + se * s
    out[k, 4] = 1.0 - step * dt_t


@numba.njit(cache=True, fastmath=True)
def _observe(pose, steps, flags, rows, pre_pose, pre_steps, inv_scale, dt_t):
    """One step's outputs from the world's buffers: every environment's observation (from its
    poses (3, 2, n)), reward and flags, and the final observation of the rows that finished,
    from their poses and steps saved just before the world reset them. The trig runs in its own
    loops over contiguous angles, which vectorize; fused into the features' loop it did not."""
    reward, captured, truncated, done = flags
    n = steps.size
    trig = np.empty((4, n), np.float32)
    for a in range(2):
        for j in range(n):
            trig[2 * a, j], trig[2 * a + 1, j] = _sincos(np.float64(pose[2, a, j]))
    obs = np.empty((n, 5), np.float32)
    for j in range(n):
        dx, dy = pose[0, 1, j] - pose[0, 0, j], pose[1, 1, j] - pose[1, 0, j]
        s, c, se, ce = trig[0, j], trig[1, j], trig[2, j], trig[3, j]
        _features(obs, j, dx, dy, s, c, se, ce, steps[j], inv_scale, dt_t)
    final = np.empty((rows.size, 5), np.float32)
    for k in range(rows.size):
        dx, dy = pre_pose[0, 1, k] - pre_pose[0, 0, k], pre_pose[1, 1, k] - pre_pose[1, 0, k]
        s, c = _sincos(np.float64(pre_pose[2, 0, k]))
        se, ce = _sincos(np.float64(pre_pose[2, 1, k]))
        _features(final, k, dx, dy, s, c, se, ce, pre_steps[k], inv_scale, dt_t)
    return obs, reward.copy(), captured.copy(), truncated & ~captured, final, done.copy()


class _TrueStateWriter:
    """PursuerView.features without sensing or privileged future, computed by one compiled
    loop from views of the world's poses, steps and flags, with the final observation of the
    environments the world resets itself, from their poses saved just before the reset
    (tests/test_gym.py checks both against the world). It exists because every numpy or torch
    call after a world step costs microseconds, and at 4096 environments the ~40 calls of the
    plain path made the adapter half as fast as the world (results/benchmarks/gym.md); so the
    world does not compute its relative state either (advance(relative=False))."""

    def __init__(self, env: PursuitEvasionEnv):
        self.env = env
        self.pose, self.steps = env.pose.numpy(), env.step_count.numpy()  # views
        self.flags = tuple(t.numpy() for t in (env.reward, env.captured, env.truncated, env.done))
        self.consts = (1.0 / POS_SCALE, env.config.dt / env.config.horizon_s)
        self.none = (np.empty(0, np.int64), self.pose[:, :, :0], self.steps[:0])
        self.final = self.none
        env.before_reset = self.keep_final

    def keep_final(self, ids: torch.Tensor) -> None:
        rows = ids.numpy()
        self.final = (rows, self.pose[:, :, rows], self.steps[rows])

    def step(self, action) -> tuple:
        """(obs, reward, terminated, truncated, (rows, final obs, done mask) or None)."""
        self.final = self.none
        # torch.inference_mode()'s own guard, without its Python wrapper (~5 us a step here)
        with torch._C._InferenceMode(True):
            self.env.advance(torch.from_numpy(action), relative=False)
        obs, r, term, trunc, final, mask = _observe(
            self.pose, self.steps, self.flags, *self.final, *self.consts
        )
        rows = self.final[0]
        return obs, r, term, trunc, ((rows, final, mask) if rows.size else None)


class _Batch:
    """What the single and the vector env share: the world, its view and the reset of the
    environments that finished."""

    def __init__(self, n, evader, sensing, privileged, world, evader_params, variant=None):
        self.n, self.evader, self.privileged = n, evader, privileged
        world, kalman, evader_params = in_variant(variant, evader, world, evader_params)
        self.sensing = sensing_of(sensing, kalman)
        self.world_overrides, self.evader_params = world, evader_params
        self.view = PursuerView(_world(n, 0, privileged, world), self.sensing, privileged)
        self.env = None
        self.writer: _TrueStateWriter | None = None

    def start(self, seed: int, autoreset: bool = False) -> np.ndarray:
        """A new world; with autoreset and the true state, one that resets finished
        environments itself, stepped by self.writer (the vector env's fast path)."""
        fast = autoreset and self.sensing is None and not self.privileged
        cfg = _world(self.n, seed, self.privileged, self.world_overrides, auto_reset=fast)
        ev = self.evader if isinstance(self.evader, str) else self.evader()
        self.env = PursuitEvasionEnv(cfg, ev, sensing=self.sensing, **self.evader_params)
        obs = self.env.reset()
        self.writer = _TrueStateWriter(self.env) if fast else None
        return self.view.features(obs).numpy()

    def step(self, action, autoreset: bool = True):
        """One world step on the general path (the vector env's fast one is self.writer) ->
        (obs, reward, terminated, truncated, final); with autoreset the
        finished environments are reset (their obs the new episode's first) and final is
        (their rows, their last observations, the done mask) or None; else they stand still
        at their last observation."""
        a = torch.from_numpy(_commands(action, self.n)).to(self.env.dtype)
        with torch.inference_mode():
            obs, reward, done, info = self.env.step(a)
            captured = info["captured"].numpy().copy()
            truncated = info["truncated"].numpy() & ~captured
            reward = reward.numpy().copy()
            final = None
            if autoreset and bool(done.any()):
                ids = done.nonzero().squeeze(1)
                final = (
                    ids.numpy(),
                    self.view.features(_rows(obs, ids)).numpy(),
                    done.numpy().copy(),
                )
                obs = self.env.reset(ids)
            out = self.view.features(obs).numpy()
        return out, reward, captured, truncated, final


def _commands(action, n: int) -> np.ndarray:
    """(n, 2) float32 commands, without a copy when they already are."""
    a = action
    if type(a) is not np.ndarray or a.dtype != np.float32 or a.shape != (n, 2):
        a = np.asarray(action, dtype=np.float32).reshape(n, 2)
    if not a.flags.c_contiguous:  # torch.from_numpy refuses negative strides
        a = np.ascontiguousarray(a)
    return a


def _rows(obs, idx):
    """The observation of some environments only."""
    pick = lambda x: None if x is None else x[idx]  # noqa: E731
    return type(obs)(*(pick(getattr(obs, k)) for k in type(obs).__slots__))


class PursuitEnv(gymnasium.Env):
    """One pursuer against one evader (see the module docstring)."""

    metadata = {"render_modes": []}

    def __init__(self, evader: str = "random", sensing=None, privileged: bool = False,
                 world: dict | None = None, variant: str | None = None,
                 **evader_params):  # fmt: skip
        self._b = _Batch(1, evader, sensing, privileged, world, evader_params, variant)
        self.observation_space = self._b.view.observation_space
        self.action_space = self._b.view.action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs = self._b.start(int(self.np_random.integers(2**31)))
        return obs[0], {}

    def step(self, action):
        if self._b.env is None or bool(self._b.env.done.all()):
            raise RuntimeError("call reset() first: the episode has ended")
        obs, r, term, trunc, *_ = self._b.step(action, autoreset=False)
        return obs[0], float(r[0]), bool(term[0]), bool(trunc[0]), {}


class PursuitVectorEnv(VectorEnv):
    """num_envs pursuers in one batched world, reset in the same step (SAME_STEP)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 4096, evader: str = "random", sensing=None,
                 privileged: bool = False, world: dict | None = None,
                 variant: str | None = None, **evader_params):  # fmt: skip
        self.num_envs = num_envs
        self._b = _Batch(num_envs, evader, sensing, privileged, world, evader_params, variant)
        self.single_observation_space = self._b.view.observation_space
        self.single_action_space = self._b.view.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        return self._b.start(int(self.np_random.integers(2**31)), autoreset=True), {}

    def step(self, actions):
        w = self._b.writer
        if w is not None:
            obs, r, term, trunc, final = w.step(_commands(actions, self.num_envs))
        else:
            obs, r, term, trunc, final = self._b.step(actions)
        infos: dict[str, Any] = {}
        if final is not None:
            rows, last, mask = final
            infos["final_obs"] = fo = np.empty(self.num_envs, object)  # None-filled
            for i, x in zip(rows.tolist(), last, strict=True):  # faster than fo[rows] = list(..)
                fo[i] = x
            infos["_final_obs"] = mask
        return obs, r, term, trunc, infos


gymnasium.register(ID, entry_point=PursuitEnv, vector_entry_point=PursuitVectorEnv)


# ---------------------------------------------------------------- PettingZoo
class _Puppet(Evader):
    """An evader whose command is set from outside every step (PettingZoo's "evader")."""

    reactive = True

    def bind(self, spec) -> None:
        super().bind(spec)
        self.command = torch.zeros(spec.num_envs, 2, device=spec.device, dtype=spec.dtype)

    def reset(self, ids=None) -> None:
        pass

    def act(self, obs):
        return self.command

    def plan(self, obs, n: int):
        return self.command.unsqueeze(1).expand(-1, n, -1)


def parallel_env(**kwargs):
    """PettingZoo's naming: the two-agent ParallelEnv (PursuitParallelEnv)."""
    return PursuitParallelEnv(**kwargs)


class PursuitParallelEnv(ParallelEnv):
    """Agents "pursuer" and "evader", both acting from outside, in one world (num_envs = 1).
    The pursuer's observation, action and reward are the Gymnasium env's; the evader sees
    the MARL evader's features (evaders.marl) and is rewarded as the MARL evader is
    (+0.4 d^2 per step, -16 on capture)."""

    metadata = {"name": "hjpursuit_pursuit_v0", "render_modes": []}
    possible_agents = ["pursuer", "evader"]

    def __init__(self, sensing=None, world: dict | None = None,
                 evader_features=("rel_pursuer", "time_to_go"),
                 variant: str | None = None):  # fmt: skip
        self._features = MarlActorConfig(features=tuple(evader_features))
        self._reward = (MarlConfig.distance_reward, MarlConfig.capture_penalty)
        self._b = _Batch(1, _Puppet, sensing, False, world, {}, variant)
        lim = self._b.view.world.evader
        self._spaces = {
            "pursuer": (self._b.view.observation_space, self._b.view.action_space),
            "evader": (
                spaces.Box(-np.inf, np.inf, (self._features.obs_dim,), np.float32),
                spaces.Box(
                    np.array([lim.v[0], lim.w[0]], np.float32),
                    np.array([lim.v[1], lim.w[1]], np.float32),
                ),  # fmt: skip
            ),
        }
        self.agents = []
        self._rng = np.random.default_rng()

    def observation_space(self, agent):
        return self._spaces[agent][0]

    def action_space(self, agent):
        return self._spaces[agent][1]

    def _evader_obs(self) -> np.ndarray:
        return self._features.features_of(self._b.env.evader_obs()).float().numpy()[0]

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        p = self._b.start(int(self._rng.integers(2**31)))
        self.agents = list(self.possible_agents)
        obs = {"pursuer": p[0], "evader": self._evader_obs()}
        return obs, {a: {} for a in self.agents}

    def step(self, actions: dict):
        env = self._b.env
        env.evader.command.copy_(torch.as_tensor(np.asarray(actions["evader"])).reshape(1, 2))
        p, r, term, trunc, *_ = self._b.step(actions["pursuer"], autoreset=False)
        d2 = float(env.distance2[0])
        k, penalty = self._reward
        rewards = {"pursuer": float(r[0]), "evader": k * d2 - penalty * float(term[0])}
        obs = {"pursuer": p[0], "evader": self._evader_obs()}
        terms = {a: bool(term[0]) for a in self.agents}
        truncs = {a: bool(trunc[0]) for a in self.agents}
        infos = {a: {} for a in self.agents}
        if term[0] or trunc[0]:
            self.agents = []
        return obs, rewards, terms, truncs, infos


__all__ = ["ID", "PursuitEnv", "PursuitParallelEnv", "PursuitVectorEnv", "parallel_env"]
