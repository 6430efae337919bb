"""The clairvoyant bound: the earliest time any pursuer could intercept a known evader path.

Given the evader's realised trajectory (for a non-reactive evader it does not depend on the
pursuer), solve for the pursuer unicycle controls, with the world's bounds and start, that reach
within capture_radius of the evader in minimum time:

    min T  s.t.  x_{k+1} = arc(x_k, u_k, T / K),  u_k in U_p,  |p(x_K) - p_e(T)| <= r - margin

by multiple shooting with free final time (CasADi + IPOPT). The shooting grid is K = n * substeps
intervals of T / K, where n is the warm start's capture step, so the warm start (a causal
pursuer's own run, exactly representable on that grid) is feasible. No causal pursuer can do
better than the global minimum; IPOPT returns a local one, so several warm starts are tried
(pure pursuit and a clairvoyant lead pursuit) and the best verified solution is kept. Every
answer is checked by re-simulating its controls with the world's exact arc integrator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from core.checks import check_int, check_number
from core.unicycle import PURSUER_LIMITS, UnicycleLimits


@dataclass(frozen=True)
class ClairvoyantConfig:
    substeps: int = 1  # shooting intervals per world step (at the warm start's T)
    sample_dt: float = 0.02  # [s] resolution of the evader path the intercept is checked on
    margin: float = 1e-3  # [m] kept inside capture_radius, as the world's test is strict
    max_iter: int = 400

    def __post_init__(self) -> None:
        c = "ClairvoyantConfig"
        check_int(c, "substeps", self.substeps, 1, 50)
        check_number(c, "sample_dt", self.sample_dt, 0.0, 1.0, lo_open=True)
        check_number(c, "margin", self.margin, 0.0, 0.5)
        check_int(c, "max_iter", self.max_iter, 1)


@dataclass
class Intercept:
    time: float  # [s], nan when no intercept within the horizon was found
    controls: np.ndarray  # (K, 2)
    states: np.ndarray  # (K + 1, 3)
    start: str  # which warm start the answer came from


def arc(state: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
    """Exact unicycle arc step (numpy, batched over leading dims)."""
    if state.ndim == 1 and np.ndim(u) == 1:
        return _arc1(state, u, h)
    a = 0.5 * h * u[..., 1]
    s = np.where(np.abs(a) < 1e-12, 1.0, np.sin(a) / np.where(a == 0, 1.0, a))
    chord = u[..., 0] * h * s
    mid = state[..., 2] + a
    return np.stack(
        (
            state[..., 0] + chord * np.cos(mid),
            state[..., 1] + chord * np.sin(mid),
            state[..., 2] + 2 * a,
        ),
        -1,
    )


def _arc1(state: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
    """arc of one state, on floats: the same IEEE operations and numpy's own sin and cos, so
    the same bits, without the array machinery (the clairvoyant search takes ~1e5 steps)."""
    x, y, th = state.tolist()
    v, w = u.tolist() if isinstance(u, np.ndarray) else (float(u[0]), float(u[1]))
    a = 0.5 * h * w
    s = 1.0 if abs(a) < 1e-12 else float(np.sin(a)) / a
    chord = v * h * s
    mid = th + a
    return np.array((x + chord * float(np.cos(mid)), y + chord * float(np.sin(mid)), th + 2 * a))


def simulate(start: np.ndarray, controls: np.ndarray, h: float) -> np.ndarray:
    out = [np.asarray(start, float)]
    for u in controls:
        out.append(arc(out[-1], u, h))
    return np.stack(out)


def evader_path(states: np.ndarray, commands: np.ndarray, dt: float, sample_dt: float):
    """Times and (x, y) of the evader's realised path, sampled along its exact arcs."""
    sub = max(1, round(dt / sample_dt))
    h = dt / sub
    pts = [states[:1, :2]]
    for k in range(commands.shape[0]):
        s = states[k]
        for _ in range(sub):
            s = arc(s, commands[k], h)
            pts.append(s[None, :2])
    xy = np.concatenate(pts)
    return np.arange(xy.shape[0]) * h, xy


class _Path:
    def __init__(self, times, xy):
        self.times, self.xy = times, xy

    def at(self, t):
        return np.stack([np.interp(t, self.times, self.xy[:, i]) for i in range(2)], -1)


def _steer_sim(start, path, limits, capture_radius, dt, steps, lead):
    """A causal-looking pursuer (pure pursuit if lead = 0) that aims at the evader's position
    `lead * distance / v_max` seconds ahead on its known path. Returns (controls, capture step)."""
    x = np.asarray(start, float)
    controls = []
    for k in range(steps):
        t = k * dt
        d = np.linalg.norm(path.at(t) - x[:2])
        target = path.at(min(t + lead * d / limits.v_max, path.times[-1]))
        bearing = math.atan2(target[1] - x[1], target[0] - x[0]) - x[2]
        bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
        u = np.array([limits.v_max, np.clip(bearing / dt, *limits.w)])
        controls.append(u)
        x = arc(x, u, dt)
        if np.linalg.norm(path.at((k + 1) * dt) - x[:2]) < capture_radius:
            return np.array(controls), k + 1
    return np.array(controls), None


@lru_cache(maxsize=32)
def _problem(k: int, n_samples: int, limits: UnicycleLimits, max_iter: int):
    """The NLP for K shooting intervals, with the evader path samples as a parameter."""
    T = ca.SX.sym("T")
    U = ca.SX.sym("U", 2, k)
    X = ca.SX.sym("X", 3, k + 1)
    P = ca.SX.sym("P", 3 + 2 * n_samples + 2)  # start, path samples, (r - margin)^2, t_end
    start, samples = P[:3], P[3 : 3 + 2 * n_samples]
    r2, t_end = P[3 + 2 * n_samples], P[4 + 2 * n_samples]
    path = ca.interpolant("path", "linear", [np.linspace(0.0, 1.0, n_samples)], 2)
    h = T / k
    g = [X[:, 0] - start]
    for i in range(k):
        a = 0.5 * h * U[1, i]
        s = ca.if_else(ca.fabs(a) < 1e-6, 1 - a**2 / 6, ca.sin(a) / a)
        chord = U[0, i] * h * s
        mid = X[2, i] + a
        nxt = ca.vertcat(
            X[0, i] + chord * ca.cos(mid), X[1, i] + chord * ca.sin(mid), X[2, i] + 2 * a
        )
        g.append(X[:, i + 1] - nxt)
    e = path(T / t_end, samples)
    g.append(ca.sumsqr(X[:2, k] - e) - r2)
    w = ca.vertcat(T, ca.vec(U), ca.vec(X))
    nlp = {"x": w, "f": T, "g": ca.vertcat(*g), "p": P}
    opts = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.sb": "yes",
        "ipopt.max_iter": max_iter,
        "ipopt.tol": 1e-8,
    }
    solver = ca.nlpsol("intercept", "ipopt", nlp, opts)
    lbg = np.r_[np.zeros(3 * (k + 1)), -np.inf]
    ubg = np.zeros(3 * (k + 1) + 1)
    lo_u = np.tile([limits.v[0], limits.w[0]], k)
    hi_u = np.tile([limits.v[1], limits.w[1]], k)
    return solver, lbg, ubg, lo_u, hi_u


class ClairvoyantSolver:
    def __init__(
        self,
        limits: UnicycleLimits = PURSUER_LIMITS,
        capture_radius: float = 0.8,
        dt: float = 0.2,
        episode_steps: int = 100,
        config: ClairvoyantConfig | None = None,
    ):
        self.limits = limits
        self.r = capture_radius
        self.dt = dt
        self.steps = episode_steps
        self.config = config or ClairvoyantConfig()

    def verify(self, path: _Path, start, controls, T) -> float:
        """Distance at T of the re-simulated controls to the evader (exact arcs, numpy)."""
        end = simulate(start, controls, T / len(controls))[-1]
        return float(np.linalg.norm(end[:2] - path.at(T)))

    def _solve_from(self, path, start, controls, n_steps, name) -> Intercept | None:
        cfg = self.config
        k = n_steps * cfg.substeps
        guess_u = np.repeat(controls[:n_steps], cfg.substeps, axis=0)
        T0 = n_steps * self.dt
        guess_x = simulate(start, guess_u, T0 / k)
        solver, lbg, ubg, lo_u, hi_u = _problem(k, len(path.times), self.limits, cfg.max_iter)
        horizon = path.times[-1]
        p = np.r_[start, path.xy.ravel(), (self.r - cfg.margin) ** 2, horizon]
        x0 = np.r_[T0, guess_u.ravel(), guess_x.ravel()]
        lbx = np.r_[0.0, lo_u, np.full(3 * (k + 1), -np.inf)]
        ubx = np.r_[horizon, hi_u, np.full(3 * (k + 1), np.inf)]
        sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        w = np.asarray(sol["x"]).ravel()
        T = float(w[0])
        u = w[1 : 1 + 2 * k].reshape(k, 2)
        u = np.clip(u, [self.limits.v[0], self.limits.w[0]], [self.limits.v[1], self.limits.w[1]])
        if not np.isfinite(T) or T <= 0 or self.verify(path, start, u, T) >= self.r:
            return None
        return Intercept(T, u, simulate(start, u, T / k), name)

    def solve(
        self,
        evader_states: np.ndarray,
        evader_commands: np.ndarray,
        start=(0.0, 0.0, 0.0),
        warm_starts: dict | None = None,
    ) -> Intercept:
        """evader_states (steps + 1, 3) and commands (steps, 2) of one realised episode.

        warm_starts: optional {name: (controls (n, 2), capture step n)} from causal pursuers,
        e.g. the pure-pursuit run of the same episode; lead and pure pursuit are always tried.
        """
        start = np.asarray(start, float)
        path = _Path(
            *evader_path(
                np.asarray(evader_states, float),
                np.asarray(evader_commands, float),
                self.dt,
                self.config.sample_dt,
            )
        )
        starts = dict(warm_starts or {})
        for name, lead in (("pure-pursuit", 0.0), ("lead-pursuit", 1.0)):
            starts.setdefault(
                name, _steer_sim(start, path, self.limits, self.r, self.dt, self.steps, lead)
            )
        best: Intercept | None = None
        for name, (controls, n) in starts.items():
            feasible = n is not None
            n = n if feasible else self.steps
            got = self._solve_from(path, start, controls, n, name)
            if got is None and feasible:
                # the warm start itself is a verified intercept: never report worse than it
                u = np.repeat(controls[:n], self.config.substeps, axis=0)
                if self.verify(path, start, u, n * self.dt) < self.r:
                    got = Intercept(
                        n * self.dt,
                        u,
                        simulate(start, u, self.dt / self.config.substeps),
                        name + " (unimproved)",
                    )
            if got is not None and (best is None or got.time < best.time):
                best = got
        if best is None:
            return Intercept(math.nan, np.zeros((0, 2)), start[None], "none")
        return best
