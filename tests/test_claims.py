"""studies.claims on its smoke preset: every claim in the five world variants, on one cache
that the variants share where they may."""

from __future__ import annotations

from pathlib import Path

import xarray as xr

from studies import claims
from studies.cli import preset_of


def stage_folders(cache: Path, kind: str) -> set[str]:
    return {p.parent.name for p in cache.glob(f"{kind}/*/stage.json")}


def test_claims_smoke_in_every_variant(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("HJREACH_CACHE", str(tmp_path / "hjreach"))
    cache, out = tmp_path / "cache", tmp_path / "claims"
    args = ["--preset", "smoke", "--cache", str(cache), "--out", str(out)]
    assert claims.main([*args, "--variants", "ideal"]) == 0
    capsys.readouterr()
    teachers_ideal = stage_folders(cache, "teacher")
    tubes_ideal = stage_folders(cache, "tube")
    every = ["ideal", "blind", "legged", "release", "paper"]
    assert claims.main([*args, "--variants", ",".join(every)]) == 0
    text = capsys.readouterr().out

    # blind differs from ideal only in sensing: it trained no teacher and solved no tube
    # (legged, release and paper, whose worlds differ, did both), and what no sensing stage
    # feeds is the same
    stages, _ = claims.plan_variant(dict(preset_of("smoke"), size="smoke"), "blind")
    n_teachers = sum(s.run.endswith(":teacher") for s in stages)
    teachers = stage_folders(cache, "teacher")
    assert len(teachers_ideal) == n_teachers
    assert len(teachers) == 4 * n_teachers and teachers_ideal < teachers
    assert len(stage_folders(cache, "tube")) == 4 * len(tubes_ideal) == 4

    ds = xr.load_dataset(out / "claims.nc", engine="h5netcdf")
    assert list(ds.variant.values) == every
    for cid in ("C1 speed", "C1 reward", "C2", "C3", "C4", "C5 pi_rand", "C6 full", "C7"):
        assert cid in ds.claim.values
    assert set(ds.verdict.values.ravel()) <= {"yes", "partly", "no", "-"}
    c3 = ds.sel(claim="C3")  # full observation: the same stages in ideal and blind
    assert float(c3.estimate.sel(variant="ideal")) == float(c3.estimate.sel(variant="blind"))
    assert float(c3.estimate.sel(variant="ideal")) != float(c3.estimate.sel(variant="legged"))
    c7 = ds.sel(claim="C7")  # direct PPO on the filter: its own run in blind
    assert (c7.low <= c7.estimate).all() and (c7.estimate <= c7.high).all()

    md = (out / "claims.md").read_text()
    assert "| claim | headline measure | ideal | blind | legged | release | paper |" in md
    assert "| variant | lookahead teacher (vs random) | partial student of it (vs random) |" in md
    assert md.strip() == text.strip()
    assert (out / "claims.png").stat().st_size > 10_000
    assert (out / "command.txt").read_text().startswith("python -m studies.claims --preset smoke")


def test_claims_rejects_unknown_or_repeated_variants(tmp_path, capsys):
    args = ["--preset", "smoke", "--cache", str(tmp_path / "c"), "--out", str(tmp_path / "o")]
    assert claims.main([*args, "--variants", "ideal,moon"]) == 2
    assert "--variant 'moon' is not one of" in capsys.readouterr().err
    assert claims.main([*args, "--variants", "ideal,ideal"]) == 2
    assert "distinct" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()  # nothing ran
