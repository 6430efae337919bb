"""Sizes of the studies' pipelines. `smoke`: the whole pipeline in CI in a couple of minutes;
`default`: this 2-core CPU in well under an hour; `paper`: the paper's sizes (a GPU).

Each names the learning preset of every trained component (learning/presets.py) and its
overrides, the seeds, the evaluation ICs and the game's value-tube solve parameters
(evaders.game.GameSolveConfig; no shape = the default 101 x 101 x 64 tube). The game's
policy backend is named rather than left to its default: the fused and JAX kernels agree only to
round-off, so the stage keys must change with it.
"""

from __future__ import annotations

from evaders.checks import ConfigError

GAME = dict(backend="fused")
SMOKE_GAME = dict(GAME, shape=[31, 31, 16], extent=10.0, accuracy="low", save_every=1.0)

PIPELINE = {
    "smoke": dict(
        seeds=[0],
        ics=40,
        jobs=2,
        game=SMOKE_GAME,
        teacher=("smoke", dict(iterations=4, checkpoint_every=2)),
        marl=("smoke", {}),
        student=("smoke", dict(iterations=4, checkpoint_every=2)),
        finetune=("smoke", {}),
        direct_ppo=("smoke", {}),
    ),
    "default": dict(
        seeds=[0, 1, 2],
        ics=500,
        jobs=2,
        game=GAME,
        teacher=("quick", dict(iterations=150, eval_every=0)),
        marl=("quick", {}),
        student=("quick", dict(iterations=600, eval_every=0)),
        finetune=("quick", {}),
        direct_ppo=("quick", {}),
    ),
    "paper": dict(
        seeds=[0, 1, 2],
        ics=500,
        jobs=1,
        game=GAME,
        teacher=("paper", {}),
        marl=("paper", {}),
        student=("paper", {}),
        finetune=("paper", {}),
        direct_ppo=("paper", {}),
    ),
}


def pipeline_preset(name: str) -> dict:
    if name not in PIPELINE:
        raise ConfigError(f"--preset {name!r} is not one of {', '.join(PIPELINE)}")
    return {k: (v[0], dict(v[1])) if isinstance(v, tuple) else v for k, v in PIPELINE[name].items()}
