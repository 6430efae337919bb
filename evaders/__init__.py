"""Evader policies for the pursuit-evasion world, behind one registry.

    import evaders
    ev = evaders.make("dubins")              # or "package.module:ClassName"
    evaders.names()                          # ['dubins', 'fov-evader', 'marl', 'random', ...]

The interface (bind / reset / act / plan) is documented in evaders.base.
"""

from core.registry import Registry, UnknownNameError
from evaders.base import Evader, EvaderObs, PlannedEvader, ReactiveEvader, WorldSpec
from evaders.dubins import DubinsEvader
from evaders.fov import FovEvader
from evaders.game import GameEvader
from evaders.hiding import HidingEvader
from evaders.marl import MarlEvader
from evaders.random import RandomEvader
from evaders.registry import EVADERS, make, names, register
from evaders.straight import StraightEvader

register("random", RandomEvader)
register("dubins", DubinsEvader)
register("straight", StraightEvader)
register("fov-evader", FovEvader)
register("marl", MarlEvader)
register("game", GameEvader)
register("hiding", HidingEvader)

__all__ = [
    "EVADERS",
    "DubinsEvader",
    "Evader",
    "EvaderObs",
    "FovEvader",
    "GameEvader",
    "HidingEvader",
    "MarlEvader",
    "PlannedEvader",
    "RandomEvader",
    "ReactiveEvader",
    "Registry",
    "StraightEvader",
    "UnknownNameError",
    "WorldSpec",
    "make",
    "names",
    "register",
]
