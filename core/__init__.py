"""The neutral core beneath evaders and learning: what evaders and pursuers both stand on.

- `core.checks`: ConfigError and the field checks of every config dataclass
- `core.unicycle`: the unicycle kinematics (limits, exact arcs, relative state)
- `core.atomic`: the one atomic writer (text, bytes, a file a library writes, a figure)
- `core.checkpoints`: the one checkpoint format of every learned agent (weights + config,
  read without executing pickled code)
- `core.registry`: name -> factory registries with "pkg.module:Class" plug-ins
- `core.value_tube`: the value tube the game evader, the game pursuer and the HJI oracle read

It imports hjreach and torch, never evaders, learning, studies or benchmarks.
"""
