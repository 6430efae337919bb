"""Thread settings for the suite, before torch or numba loads its OpenMP runtime.

The suite runs as `pytest -n 2`: two workers on a 2-core machine. Numba's OpenMP workers (the
fused HJI policy every game agent calls) spin between parallel calls, and with two threads
per worker they took the cores from the other worker's torch: two evaluations against the game
evader ran 7x slower side by side than one alone (8.1-8.6 s against 1.2 s each on the Zen 2
EPYC). One thread each is the share the pipeline's process jobs give their stages too
(studies.pipeline.execute); a variable already set (a run on more cores) is kept.

JAX compiles the same smoke-sized solves and policies in many processes (both workers, and
every stage process of the pipelines the tests run): its persistent compilation cache, in one
folder per user under the system's temporary directory, lets each compile once (a smoke tube
solve: 6.2 s cold, 2.5 s from the cache). The cache returns the executable it compiled, so no
number changes.

The tests marked `long` are collected first: pytest-xdist hands tests out in collection order,
so a long test collected last kept one worker busy after the other had run out of tests.
"""

import getpass
import os
import tempfile
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("HJPURSUIT_THREADS", "1")  # a pipeline's stages in a worker: 1 thread
_JAX_CACHE = Path(tempfile.gettempdir()) / f"hjpursuit-tests-jax-cache-{getpass.getuser()}"
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(_JAX_CACHE))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda item: item.get_closest_marker("long") is None)  # stable: files kept
