"""Pursuers behind one registry that mirrors the evaders' one.

    from learning import agents
    p = agents.make("pure-pursuit")                       # perfect state
    p = agents.make("pure-pursuit", source="estimate")    # = "pure-pursuit-kf"
    p = agents.make("student", checkpoint="runs/student/checkpoint.pt")
    agents.names()   # direct-ppo, game, game-kf, pure-pursuit, ..., student, teacher

The interface is learning.agents.base.Pursuer; "pkg.module:Class" names a user's pursuer.
"""

from __future__ import annotations

from typing import Any

from core.registry import Registry
from learning.agents.base import Pursuer
from learning.agents.game import GamePursuer
from learning.agents.learned import DirectPPOPursuer, StudentPursuer, TeacherPursuer
from learning.agents.scripted import PurePursuit, RandomAction

PURSUERS = Registry("pursuer")


def register(name: str, factory, *, overwrite: bool = False) -> None:
    PURSUERS.register(name, factory, overwrite=overwrite)


def make(name: str, **params: Any) -> Pursuer:
    return PURSUERS.make(name, **params)


def names() -> list[str]:
    return PURSUERS.names()


register("pure-pursuit", PurePursuit)
register("pure-pursuit-kf", lambda **kw: PurePursuit(source="estimate", **kw))
register("game", GamePursuer)
register("game-kf", lambda **kw: GamePursuer(source="estimate", **kw))
# the 3-D game even where the world's pursuer lags: the game pursuer that ignores its lag
register("game-ideal", lambda **kw: GamePursuer(model="ideal", **kw))
register("random-action", RandomAction)
# learned pursuers: params checkpoint=PATH (and field, the name errors give it)
register("teacher", TeacherPursuer.load)
register("student", StudentPursuer.load)
register("direct-ppo", DirectPPOPursuer.load)

__all__ = [
    "PURSUERS",
    "DirectPPOPursuer",
    "GamePursuer",
    "PurePursuit",
    "Pursuer",
    "RandomAction",
    "StudentPursuer",
    "TeacherPursuer",
    "make",
    "names",
    "register",
]
