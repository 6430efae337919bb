"""studies.claims on its smoke preset: every claim in the five world variants, on caches that
the variants share where they may."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from learning.variants import OPEN_FIELD
from studies import claim_data, claims, pipeline
from studies.cli import preset_of


def stage_folders(cache: Path, kind: str) -> set[str]:
    return {p.parent.name for p in cache.glob(f"{kind}/*/stage.json")}


def run_claims(tmp_path, monkeypatch, capsys, variants: list[str], jobs: Sequence[str] = ()):
    """jobs: ["--jobs", "1"] runs the stages in this process (the other half of the variants
    runs them in the preset's two processes)."""
    monkeypatch.setenv("HJREACH_CACHE", str(tmp_path / "hjreach"))
    cache, out = tmp_path / "cache", tmp_path / "claims"
    args = ["--preset", "smoke", "--cache", str(cache), "--out", str(out), *jobs]
    assert claims.main([*args, "--variants", ",".join(variants)]) == 0
    return cache, out, capsys.readouterr().out


def check_the_claims_table(out: Path, text: str, variants: list[str]):
    ds = xr.load_dataset(out / "claims.nc", engine="h5netcdf")
    variants = [v for v in OPEN_FIELD if v in variants]  # the tables list them in this order
    assert list(ds.variant.values) == variants
    for cid in ("C1 speed", "C1 reward", "C2", "C3 random = marl", "C3 game longest", "C4",
                "C5 pi_rand", "C5 pi_rand, 5 robot-min", "C6 slower, full", "C7, vs random",
                "C7, vs dubins", "C7, vs marl"):  # fmt: skip
        assert cid in ds.claim.values
    assert set(ds.verdict.values.ravel()) <= {"yes", "partly", "no", "-"}
    # direct PPO on the filter: its own run in every sensing world
    c7 = ds.sel(claim="C7, vs random")
    assert (c7.low <= c7.estimate).all() and (c7.estimate <= c7.high).all()
    # the ceilings are bounds: no pursuer beats the clairvoyant intercept of a path it cannot
    # change, so neither the C2 ratio nor direct PPO's gain over random actions passes them
    for cid, worse in (("C2", 1), ("C7, vs random", -1), ("C7, vs dubins", -1)):
        row = ds.sel(claim=cid)
        assert np.isfinite(row.ceiling).all()
        assert (worse * (row.estimate - row.ceiling) >= -1e-6).all(), cid
    md = (out / "claims.md").read_text()
    assert f"| claim | headline measure | ceiling: what bounds it | {' | '.join(variants)} |" in md
    assert "| variant | lookahead teacher (vs random) | partial student of it (vs random) |" in md
    assert "## The verdict rules (studies.verdicts)" in md
    assert md.strip() == text.strip()
    assert (out / "claims.png").stat().st_size > 10_000
    for v in variants:  # each variant's data, and the command that made it alone
        assert (out / v / "data.nc").exists()
        command = (out / v / "command.txt").read_text()
        assert command.startswith(f"python -m studies.claims --variants {v} --preset smoke")
    # every cell again from the committed data alone
    again = claims.to_dataset(
        {
            v: claim_data.claims_of(xr.load_dataset(out / v / "data.nc", engine="h5netcdf"))
            for v in variants
        }
    )
    for var in ("estimate", "low", "high"):
        np.testing.assert_array_equal(again[var].values, ds[var].values)
    return ds


def smoke_teacher_keys(name: str) -> set[str]:
    stages, _ = claims.plan_variant(dict(preset_of("smoke"), size="smoke"), name)
    keys = pipeline.keys(stages)
    return {keys[s.name] for s in stages if s.run.endswith(":teacher")}


# The five variants in two tests, so that the two test workers run them side by side; what
# they could share across the halves is checked on the plan's keys (nothing: their worlds
# differ), what they share within a half on the cache.


@pytest.mark.long
def test_claims_smoke_in_ideal_blind_and_legged(tmp_path, monkeypatch, capsys):
    inline = ["--jobs", "1"]
    cache, out, _ = run_claims(tmp_path, monkeypatch, capsys, ["ideal"], inline)
    teachers_ideal = stage_folders(cache, "teacher")
    tubes_ideal = stage_folders(cache, "tube")
    every = ["ideal", "blind", "legged"]
    cache, out, text = run_claims(tmp_path, monkeypatch, capsys, every, inline)

    # blind differs from ideal only in sensing: it trained no teacher and solved no tube
    # (legged, whose world differs, did both), and what no sensing stage feeds is the same
    stages, _ = claims.plan_variant(dict(preset_of("smoke"), size="smoke"), "blind")
    n_teachers = sum(s.run.endswith(":teacher") for s in stages)
    teachers = stage_folders(cache, "teacher")
    assert len(teachers_ideal) == n_teachers
    assert len(teachers) == 2 * n_teachers and teachers_ideal < teachers
    assert len(stage_folders(cache, "tube")) == 2 * len(tubes_ideal) == 2
    assert smoke_teacher_keys("blind") == teachers_ideal

    ds = check_the_claims_table(out, text, every)
    c3 = ds.sel(claim="C3 random = marl")  # full observation: the same stages in ideal, blind
    assert float(c3.estimate.sel(variant="ideal")) == float(c3.estimate.sel(variant="blind"))
    assert float(c3.estimate.sel(variant="ideal")) != float(c3.estimate.sel(variant="legged"))


@pytest.mark.long
def test_claims_smoke_in_release_and_paper(tmp_path, monkeypatch, capsys):
    every = ["release", "paper"]
    cache, out, text = run_claims(tmp_path, monkeypatch, capsys, every)
    teachers = stage_folders(cache, "teacher")
    release, paper = smoke_teacher_keys("release"), smoke_teacher_keys("paper")
    assert teachers == release | paper and len(teachers) == 2 * len(release)
    assert len(stage_folders(cache, "tube")) == 2
    # neither shares a teacher with the ideal, blind or legged worlds of the other half
    others = smoke_teacher_keys("ideal") | smoke_teacher_keys("legged")
    assert not teachers & others
    ds = check_the_claims_table(out, text, every)
    c3 = ds.sel(claim="C3 random = marl")
    assert float(c3.estimate.sel(variant="release")) != float(c3.estimate.sel(variant="paper"))


def test_claims_rejects_unknown_or_repeated_variants(tmp_path, capsys):
    args = ["--preset", "smoke", "--cache", str(tmp_path / "c"), "--out", str(tmp_path / "o")]
    assert claims.main([*args, "--variants", "ideal,moon"]) == 2
    assert "--variant 'moon' is not one of" in capsys.readouterr().err
    assert claims.main([*args, "--variants", "ideal,ideal"]) == 2
    assert "distinct" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()  # nothing ran
