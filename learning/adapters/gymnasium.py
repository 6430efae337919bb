"""The world as Gymnasium environments, single and vector (optional: pip install -e ".[gym]").

    import gymnasium, learning.adapters.gymnasium    # registers hjpursuit/Pursuit-v0
    env = gymnasium.make("hjpursuit/Pursuit-v0", evader="dubins", sensing=True)
    envs = gymnasium.make_vec("hjpursuit/Pursuit-v0", num_envs=4096)   # one batched torch world
    env = gymnasium.make("hjpursuit/Pursuit-v0", sensing=True, variant="blind",
                         world={"capture_radius": 1.0})   # a world variant, overrides on top
    env = gymnasium.make("hjpursuit/Pursuit-v0", render_mode="rgb_array")  # env.render(): a frame

The pursuer learns against any registered evader (or "pkg.module:Class"). Its observation is
one float32 vector: the true relative state's features (px/5, py/5, sin, cos), or with
sensing the Kalman mean's, its log-variance and the detection flag (the partial student's
input); then the time to go (T - t) / T; then, with privileged=True, the evader's next K
states (the lookahead teacher's input). Its action is the command [v, w] within the SPEC
bounds; its reward the world's (-0.2 d^2 per step, +20 on capture). An episode terminates on
capture and is truncated at the time limit. `variant` names a world variant
(learning.variants): its world, its filter (with sensing) and its evader parameters;
`world` (WorldConfig fields) and the evader's keyword arguments go over it. A keyword argument
that neither the env nor its evader takes fails at construction, naming it.

The vector env is one PursuitEvasionEnv of num_envs environments: no Python loop over them.
It resets finished environments in the same step (Gymnasium's SAME_STEP autoreset) and keeps
each episode's last observation in infos["final_obs"] (masked by infos["_final_obs"]).
These are thin views: the numbers are the world's (learning.world), and the true-state
observation of the vector env's fast path is the numba backend of the features' one definition
(learning.world.features.rel_terms).

render_mode "rgb_array": render() returns an H x W x 3 uint8 frame (the vector env: one per
environment); "human" (the single env) draws every step in a matplotlib window. Either draws
what the episode viewer draws (learning.eval.replay, `python -m learning.replay`): each
environment's episode so far, both paths, the pursuer with its camera cone, the evader, the
Kalman estimate with its 2-sigma ellipse and the privileged future.
"""

from __future__ import annotations

import inspect
import re
from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

import evaders
from core.unicycle import UnicycleLimits
from learning.variants import variant
from learning.world.env import PursuitEvasionEnv, WorldConfig
from learning.world.features import future_features, numba_backend, rel_features, student_obs
from learning.world.sensing import SensingConfig, camera

ID = "hjpursuit/Pursuit-v0"
RENDER_MODES = ["human", "rgb_array"]
NO_ROWS = np.empty(0, np.int64)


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


def check_keywords(owner: type, evader, params: dict) -> None:
    """Build the evader once now, so that a keyword argument that neither the env `owner` nor
    its evader takes fails at construction, in one line naming it, not at the first reset
    (where the world builds its evader)."""
    if not isinstance(evader, str):
        return
    try:
        evaders.make(evader, **params)
    except TypeError as e:
        bad = re.search(r"unexpected keyword argument '(\w+)'", str(e))
        if bad is None:
            raise TypeError(f"{owner.__name__}: the {evader!r} evader: {e}") from None
        sig = inspect.signature(owner).parameters.values()
        own = ", ".join(p.name for p in sig if p.kind is not p.VAR_KEYWORD)
        raise TypeError(
            f"{owner.__name__}() got an unexpected keyword argument {bad[1]!r}: neither the env "
            f"({own}) nor the {evader!r} evader takes it ({e})"
        ) from None


def command_box(limits: UnicycleLimits) -> spaces.Box:
    """The commands [v, w] within a unicycle's bounds."""
    lo, hi = np.array([limits.v[0], limits.w[0]]), np.array([limits.v[1], limits.w[1]])
    return spaces.Box(lo.astype(np.float32), hi.astype(np.float32))


class PursuerView:
    """The pursuer's observation vector and spaces for a world config and sensing."""

    def __init__(self, world: WorldConfig, sensing: SensingConfig | None, privileged: bool):
        self.world, self.sensing, self.privileged = world, sensing, privileged
        base = 4 if sensing is None else 8
        self.dim = base + 1 + (4 * world.future_steps if privileged else 0)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.dim,), np.float32)
        self.action_space = command_box(world.pursuer)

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


class _TrueStateWriter:
    """PursuerView.features without sensing or privileged future, computed by the numba
    backend of the features (learning.world.features.numba_backend: rel_terms, the definition
    rel_features runs in torch) from views of the world's poses and steps, with the final
    observation of the environments the world resets itself, from their poses saved just
    before the reset (tests/test_adapter_gymnasium.py checks both against the world). It
    exists because every numpy or torch call after a world step costs microseconds, and at
    4096 environments the ~40 calls of the plain path made the adapter half as fast as the
    world (results/benchmarks/gym.md); so the world does not compute its relative state
    either (advance(relative=False))."""

    def __init__(self, env: PursuitEvasionEnv):
        self.env = env
        self.pose, self.steps = env.pose.numpy(), env.step_count.numpy()  # views
        self.flags = tuple(t.numpy() for t in (env.reward, env.captured, env.truncated, env.done))
        self.rate = env.config.dt / env.config.horizon_s
        self.observe = numba_backend().pose_rows
        self.guard = torch.inference_mode()  # made once: making one costs microseconds a step
        self.final = None
        env.before_reset = self.keep_final

    def keep_final(self, ids: torch.Tensor) -> None:
        rows = ids.numpy()
        self.final = (rows, self.pose[:, :, rows], self.steps[rows])

    def step(self, action) -> tuple:
        """(obs, reward, terminated, truncated, (rows, final obs, done mask) or None)."""
        self.final = None
        with self.guard:
            self.env.advance(torch.from_numpy(action), relative=False)
        reward, captured, truncated, done = self.flags
        obs = self.observe(self.pose, self.steps, self.rate)
        final = None
        if self.final is not None:
            rows, pose, steps = self.final
            final = (rows, self.observe(pose, steps, self.rate), done.copy())
        return obs, reward.copy(), captured.copy(), truncated & ~captured, final


class _Track:
    """What render() draws: every environment's episode so far, one snapshot of the world a
    step (poses, and the filter's and the privileged future's where the world has them)."""

    def __init__(self, n: int):
        self.snaps: list[dict] = []
        self.start = np.zeros(n, np.int64)  # the snapshot each environment's episode starts at

    def record(self, env: PursuitEvasionEnv, fresh: np.ndarray | None = None) -> None:
        """Snapshot the world after a step; `fresh`: the rows that start a new episode there
        (None: all, the world was just built)."""
        obs = env.observation()
        snap = {
            "p": env.pursuer_state,
            "e": env.evader_state,
            "future": obs.future,
            "estimate": obs.estimate,
            "estimate_var": obs.var,
            "detected": obs.detected,
        }
        self.snaps.append({k: v.numpy().copy() for k, v in snap.items() if v is not None})
        if fresh is None:
            self.snaps, self.start[:] = self.snaps[-1:], 0
        else:
            self.start[fresh] = len(self.snaps) - 1
            if (drop := int(self.start.min())) > 0:
                del self.snaps[:drop]
                self.start -= drop

    def episode(self, i: int, **labels) -> dict:
        """Environment i's episode so far, in the episode viewer's form (replay.episode)."""
        snaps = self.snaps[self.start[i] :]
        ep = {k: np.stack([s[k][i] for s in snaps]) for k in snaps[0]}
        return {**ep, **labels, "last": len(snaps) - 1}


class Rendering:
    """render_mode, render() and close() of an env over a Batch (self._b): the episode
    viewer's drawing (learning.eval.replay.draw_state) of each environment's episode so far."""

    FIGSIZE, DPI = (5.0, 5.0), 96  # a 480 x 480 frame

    def _init_render(self, render_mode: str | None, modes: list[str], labels: dict) -> None:
        if render_mode is not None and render_mode not in modes:
            raise ValueError(f"render_mode = {render_mode!r} is not one of None, {modes}")
        self.render_mode, self._labels, self._figure = render_mode, labels, None
        world = self._b.view.world
        self.metadata = {**self.metadata, "render_fps": 1.0 / world.dt}
        self._b.track = _Track(self._b.n) if render_mode else None

    def _shown(self) -> None:
        """After a reset or step: "human" draws it."""
        if self.render_mode == "human":
            self._draw(0)

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() without a render_mode does nothing")
            return None
        if self.render_mode == "human":
            return self._draw(0)
        n = self._b.n if isinstance(self, VectorEnv) else 1
        frames = tuple(self._draw(i) for i in range(n))
        return frames if isinstance(self, VectorEnv) else frames[0]

    def _draw(self, i: int) -> np.ndarray | None:
        from learning.eval.replay import draw_state  # matplotlib only once drawn

        fig = self._canvas()
        ax = fig.axes[0] if fig.axes else fig.add_subplot()
        ax.clear()
        b = self._b
        if b.env is not None:
            fov = None if b.sensing is None else b.sensing.detector.fov
            dt = b.env.config.dt
            ep = b.track.episode(i, dt=dt, fov=fov, **self._labels)
            title = f"{self._labels['pursuer']} vs {self._labels['evader']}, t = "
            draw_state(ax, ep, ep["last"], f"{title}{ep['last'] * dt:.1f} s", legend=True)
        fig.canvas.draw()
        if self.render_mode == "rgb_array":
            return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        if type(fig.canvas).required_interactive_framework:  # a window: show it, take events
            import matplotlib.pyplot as plt

            plt.figure(fig.number)
            plt.pause(0.001)
        return None

    def _canvas(self):
        """The figure drawn into: off screen for "rgb_array"; for "human" a pyplot window on
        the machine's interactive backend where it has one (this package's modules select Agg
        for the files they write), else Agg (a headless machine draws, and shows nothing)."""
        import matplotlib
        import matplotlib.pyplot as plt

        fig = self._figure
        if fig is not None and (self.render_mode == "rgb_array" or plt.fignum_exists(fig.number)):
            return fig
        size = dict(figsize=self.FIGSIZE, dpi=self.DPI, layout="constrained")
        if self.render_mode == "rgb_array":
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            fig = Figure(**size)
            FigureCanvasAgg(fig)
        else:
            if plt.get_backend().lower() == "agg":
                try:
                    plt.switch_backend(matplotlib.rcParamsOrig["backend"])
                except (ImportError, RuntimeError):
                    pass  # Agg it stays
            fig = plt.figure(**size)
        self._figure = fig
        return fig

    def close(self, **kwargs) -> None:
        if self._figure is not None and self.render_mode == "human":
            import matplotlib.pyplot as plt

            plt.close(self._figure)
        self._figure = None
        super().close(**kwargs)


class Batch:
    """What the envs share: the world, its view, the reset of the environments that finished,
    and the track render() draws."""

    def __init__(self, owner: type, n, evader, sensing, privileged, world, evader_params,
                 variant=None):  # fmt: skip
        self.n, self.evader, self.privileged = n, evader, privileged
        world, kalman, evader_params = in_variant(variant, evader, world, evader_params)
        self.sensing = sensing_of(sensing, kalman)
        self.world_overrides, self.evader_params = world, evader_params
        self.view = PursuerView(_world(n, 0, privileged, world), self.sensing, privileged)
        check_keywords(owner, evader, evader_params)
        self.env = None
        self.writer: _TrueStateWriter | None = None
        self.track: _Track | None = None

    def start(self, seed: int, autoreset: bool = False) -> np.ndarray:
        """A new world; with autoreset and the true state, one that resets finished
        environments itself, stepped by self.writer (the vector env's fast path)."""
        fast = autoreset and self.sensing is None and not self.privileged
        cfg = _world(self.n, seed, self.privileged, self.world_overrides, auto_reset=fast)
        ev = self.evader if isinstance(self.evader, str) else self.evader()
        self.env = PursuitEvasionEnv(cfg, ev, sensing=self.sensing, **self.evader_params)
        obs = self.env.reset()
        self.writer = _TrueStateWriter(self.env) if fast else None
        self.recorded(None)
        return self.view.features(obs).numpy()

    def recorded(self, final) -> None:
        """The track's snapshot after a step whose `final` is step()'s (its rows, reset, start
        a new episode), or after the world was built (final None, all rows start)."""
        if self.track is not None:
            self.track.record(self.env, None if final is None else final[0])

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
        self.recorded(final or (NO_ROWS,))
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
    """The observation of some environments only; without its world, whose readings on
    access (obstacles, depth) are of every environment."""
    pick = lambda x: None if x is None else x[idx]  # noqa: E731
    return type(obs)(*(pick(getattr(obs, k)) for k in type(obs).__slots__ if k != "world"))


def _labels(evader) -> dict:
    return {"pursuer": "agent", "evader": evader if isinstance(evader, str) else evader.__name__}


class PursuitEnv(Rendering, gymnasium.Env):
    """One pursuer against one evader (see the module docstring)."""

    metadata = {"render_modes": RENDER_MODES, "render_fps": 5.0}

    def __init__(self, evader: str = "random", sensing=None, privileged: bool = False,
                 world: dict | None = None, variant: str | None = None,
                 render_mode: str | None = None, **evader_params):  # fmt: skip
        self._b = Batch(type(self), 1, evader, sensing, privileged, world, evader_params, variant)
        self.observation_space = self._b.view.observation_space
        self.action_space = self._b.view.action_space
        self._init_render(render_mode, RENDER_MODES, _labels(evader))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs = self._b.start(int(self.np_random.integers(2**31)))
        self._shown()
        return obs[0], {}

    def step(self, action):
        if self._b.env is None or bool(self._b.env.done.all()):
            raise RuntimeError("call reset() first: the episode has ended")
        obs, r, term, trunc, _ = self._b.step(action, autoreset=False)
        self._shown()
        return obs[0], float(r[0]), bool(term[0]), bool(trunc[0]), {}


class PursuitVectorEnv(Rendering, VectorEnv):
    """num_envs pursuers in one batched world, reset in the same step (SAME_STEP)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"],
                "render_fps": 5.0}  # fmt: skip

    def __init__(self, num_envs: int = 4096, evader: str = "random", sensing=None,
                 privileged: bool = False, world: dict | None = None,
                 variant: str | None = None, render_mode: str | None = None,
                 **evader_params):  # fmt: skip
        self.num_envs = num_envs
        self._b = Batch(
            type(self), num_envs, evader, sensing, privileged, world, evader_params, variant
        )
        self.single_observation_space = self._b.view.observation_space
        self.single_action_space = self._b.view.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._init_render(render_mode, ["rgb_array"], _labels(evader))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        return self._b.start(int(self.np_random.integers(2**31)), autoreset=True), {}

    def step(self, actions):
        w = self._b.writer
        if w is not None:
            obs, r, term, trunc, final = w.step(_commands(actions, self.num_envs))
            self._b.recorded(final or (NO_ROWS,))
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

__all__ = ["ID", "PursuitEnv", "PursuitVectorEnv"]
