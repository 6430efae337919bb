"""studies.lagged_oracle: the lagged game's time to capture falls as its velocity axes are refined
under the global dissipation, and the local-local one, lower, hardly moves: the reason the lagged
world's HJI oracle reads the local-local solve (core.value_tube.GameSolveConfig)."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from studies import lagged_oracle


@pytest.mark.long
def test_refining_the_velocity_axes_moves_the_global_solve_towards_the_local_local_one(
    tmp_path, monkeypatch
):
    monkeypatch.setenv("HJREACH_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "out"
    args = ["--shape", "15,15,12", "--extent", "5", "--horizon", "3", "--velocity-points", "5,7",
            "--accuracy", "medium", "--out", str(out)]  # fmt: skip
    assert lagged_oracle.main(args) == 0
    assert {"README.md", "times.nc", "convergence.png", "command.txt"} <= {
        p.name for p in out.iterdir()
    }
    ds = xr.open_dataset(out / "times.nc")
    assert int(ds.inside.sum()) >= 10

    def median(d, n):
        t = ds.time_to_capture.sel(dissipation=d, velocity_points=n).values[ds.inside.values]
        return float(np.median(np.minimum(t, 3.0)))

    g5, g7, l5, l7 = (median(d, n) for d in ("global", "local_local") for n in (5, 7))
    assert g7 < g5 - 0.5  # the global bound's dissipation shrinks with the velocity spacing
    assert l5 < g5 and l7 < g7
    assert abs(l7 - l5) < 0.1 * (g5 - g7)
