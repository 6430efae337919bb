"""studies.keys: every study's stage keys, planned by its own CLI and never run."""

import json

from studies import keys, train_vs_test_matrix
from studies.cli import preset_of
from studies.pipeline import keys as stage_keys
from studies.plan import Plan


def test_the_keys_of_every_study_and_variant_are_planned_not_run(tmp_path):
    got = keys.all_keys(["smoke"], tmp_path)
    assert set(got) == {
        f"{s}/smoke/{v}"
        for s in (*keys.STUDIES, "claims")
        for v in ("ideal", "legged", "blind", "release", "paper")
    }
    assert not (tmp_path / "cache").exists() and not (tmp_path / "out").exists()  # nothing ran
    # the main job's keys are those its own plan gives
    plan = Plan(dict(preset_of("smoke"), size="smoke", variant={}))
    train_vs_test_matrix.build(plan)
    direct = stage_keys(plan.all())
    ideal = got["train_vs_test_matrix/smoke/ideal"]
    assert {n: k.split(":")[0] for n, k in ideal.items()} == direct
    # a variant that changes only the filter shares the tube; one that changes the world does not
    assert got["train_vs_test_matrix/smoke/blind"]["tube"] == ideal["tube"]
    assert got["train_vs_test_matrix/smoke/legged"]["tube"] != ideal["tube"]
    assert got["claims/smoke/ideal"]["tube"] == ideal["tube"]


def test_the_cli_writes_them(tmp_path):
    out = tmp_path / "keys.json"
    assert keys.main(["--out", str(out), "--presets", "smoke", "--scratch", str(tmp_path)]) == 0
    assert json.loads(out.read_text()) == keys.all_keys(["smoke"], tmp_path)
