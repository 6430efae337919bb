"""Thread settings for the suite, before torch or numba loads its OpenMP runtime.

The suite runs as `pytest -n 2`: two workers on a 2-core machine. Numba's OpenMP workers (the
fused HJI policy every game agent calls) spin between parallel calls, and with two threads
per worker they took the cores from the other worker's torch: two evaluations against the game
evader ran 7x slower side by side than one alone (8.1-8.6 s against 1.2 s each on the Zen 2
EPYC). One thread each is the share the pipeline's process jobs give their stages too
(studies.pipeline.execute); a variable already set (a run on more cores) is kept.
"""

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
