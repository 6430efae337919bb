"""The studies' bootstrap intervals: computed for all draws at once, they are the numbers of
the draw-by-draw loop (studies.tables.resample), to the last bit."""

import math

import numpy as np
import pytest

from studies import tables


@pytest.mark.parametrize("seeds,ics,miss", [(3, 500, 0.3), (1, 40, 0.0), (2, 7, 1.0), (3, 60, 0.9)])
def test_the_batched_bootstrap_is_the_loops_bootstrap(seeds, ics, miss):
    rng = np.random.default_rng(seeds * 1000 + ics)
    t = np.round(rng.uniform(0.1, 20.0, (seeds, ics)), 1)  # times on the 0.1 s step grid
    t[rng.random((seeds, ics)) < miss] = math.nan  # uncaptured
    cap = np.isfinite(t)
    got = tables.bootstraps(cap, t, tables.STATS, n=300, seed=5)
    for st in tables.STATS:
        loop = tables.resample(tables._stat(st), cap, t, n=300, seed=5)
        assert got[st] == tables.bootstrap(cap, t, st, n=300, seed=5)
        for a, b in zip(got[st], loop, strict=True):
            assert a == b or (math.isnan(a) and math.isnan(b)), (st, got[st], loop)
    if miss < 1.0:
        est, lo, hi = got["mean_ttc"]
        assert lo <= est <= hi and lo < hi
    else:  # nothing captured: no time, no interval
        assert all(math.isnan(v) for v in got["mean_ttc"])
        assert got["capture_rate"] == (0.0, 0.0, 0.0)
