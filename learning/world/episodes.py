"""Episodes from fixed initial conditions: the SPEC evaluation protocol's runner (500 ICs from
seed 0, one episode each), used by evaluation and by training's greedy evaluations alike."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

from learning.world.env import PursuitEvasionEnv, WorldConfig, spawn
from learning.world.obstacles import Obstacles
from learning.world.sensing import SensingConfig


def initial_conditions(n: int = 500, seed: int = 0, world: WorldConfig | None = None):
    """(n, 3) float64 relative initial states (px, py, theta_rel) drawn by the SPEC spawn; in a
    world with a named obstacle layout, those inside or near an obstacle are drawn again (a
    random layout is drawn around each episode's spawns instead)."""
    world = world or WorldConfig()
    g = torch.Generator().manual_seed(seed)
    layout = world.obstacles
    if layout is None or layout.layout == "random":
        return spawn(world, n, g)
    fixed = Obstacles(layout, 1, device="cpu", dtype=torch.float64, generator=torch.Generator())
    return fixed.resample_spawns(lambda k: spawn(world, k, g).T, n).T


def run_episodes(
    pursuer,
    evader,
    ics: torch.Tensor,
    world: WorldConfig,
    sensing: SensingConfig | None,
    record: bool = False,
) -> dict:
    """One episode per initial condition; returns numpy arrays (and trajectories if record).

    A pursuer that names its own `sensing` (the camera and filter it was trained with) gets it
    in place of `sensing`."""
    n = ics.shape[0]
    world = dataclasses.replace(world, num_envs=n, auto_reset=False, stagger_start=False)
    env = PursuitEvasionEnv(world, evader, sensing=sensing_for(pursuer, sensing))
    pursuer.bind(world)
    pursuer.reset(None)
    obs = env.reset(initial=ics)
    T, dt = world.episode_steps, world.dt
    ttc = torch.full((n,), math.nan, dtype=torch.float64, device=env.device)
    min_d = env.rel[:, :2].norm(dim=1).double()
    rec: dict[str, list] = {}

    def snapshot(u_p=None, u_e=None):
        rec.setdefault("pursuer_state", []).append(env.pursuer_state.clone())
        rec.setdefault("evader_state", []).append(env.evader_state.clone())
        if obs.estimate is not None:
            rec.setdefault("estimate", []).append(obs.estimate.clone())
            rec.setdefault("estimate_var", []).append(obs.var.clone())
            rec.setdefault("detected", []).append(obs.detected.clone())
        if obs.future is not None:
            rec.setdefault("future", []).append(obs.future.clone())

    if record:
        snapshot()
    with torch.inference_mode():
        for t in range(T):
            action = pursuer.act(obs)
            obs, _, done, info = env.step(action)
            if record:
                rec.setdefault("pursuer_control", []).append(env.u[:, 0].T.clone())
                rec.setdefault("evader_control", []).append(env.u[:, 1].T.clone())
                snapshot()
            ttc[info["captured"]] = (t + 1) * dt
            min_d = torch.minimum(min_d, info["distance2"].double().sqrt())
            if bool(done.all()) and not record:
                break
    out = {
        "captured": (~ttc.isnan()).cpu().numpy(),
        "time_to_capture": ttc.cpu().numpy(),
        "min_distance": min_d.cpu().numpy(),
    }
    if record:
        if env.obstacles is not None:  # fixed through an episode: (ic, slot, field)
            out["obstacle_circles"] = env.obstacles.circles.permute(2, 1, 0).float().cpu().numpy()
            out["obstacle_boxes"] = env.obstacles.boxes.permute(2, 1, 0).float().cpu().numpy()
        nan = torch.full((n, 2), math.nan, device=env.device)
        for key in ("pursuer_control", "evader_control"):
            rec[key].append(nan)
        for key, seq in rec.items():
            out[key] = (
                torch.stack([s.to(torch.float32) if s.is_floating_point() else s for s in seq], 1)
                .cpu()
                .numpy()
            )
    return out


def sensing_for(pursuer, sensing: SensingConfig | None) -> SensingConfig | None:
    """The sensing an episode of `pursuer` runs with: its own, if it names one."""
    own = getattr(pursuer, "sensing", None)
    return sensing if own is None else own


def capture_stats(out: dict) -> tuple[float, float]:
    """(capture rate, mean time-to-capture over the captured; nan if none) of run_episodes."""
    cap = out["captured"]
    return float(cap.mean()), float(np.nanmean(out["time_to_capture"])) if cap.any() else math.nan
