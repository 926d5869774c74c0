"""The results store: shards, resume from ids alone, quarantine of damaged lines anywhere,
versioned generations; and the complete plant cache key."""

from __future__ import annotations

import json
import random
import warnings
from pathlib import Path

import pytest

import auvsim.study.store as store_mod
from auvsim.study import ResultStore, RunRecord, RunStatus, VersionMismatch, load_study, run_sweep, write_outputs
from auvsim.study.execute import RunContext, execute_run
from auvsim.study.store import RecordError

from study_files import write_study


@pytest.fixture()
def study(tmp_path: Path):
    return load_study(write_study(tmp_path))


def _all_lines(out: Path) -> list[dict]:
    return [json.loads(x) for p in sorted(out.glob("results/gen-*/part-*.jsonl")) for x in p.read_text().splitlines()]


def test_shards_rotate_and_resume_reads_only_ids(tmp_path: Path, study, monkeypatch) -> None:
    monkeypatch.setattr(store_mod, "SHARD_RUNS", 5)
    out = tmp_path / "out"
    run_sweep(study, out, workers=1, progress=False, outputs=False)
    parts = sorted((out / "results" / "gen-001").glob("part-*.jsonl"))
    assert len(parts) == 4 and all(p.with_suffix(".seal").exists() for p in parts)

    def no_full_read(self, part):  # every part is sealed: resume must not parse records
        raise AssertionError(f"read {part} whole")

    monkeypatch.setattr(ResultStore, "_read_part", no_full_read)
    done = ResultStore(out, writable=True).done()
    assert len(done) == 16 and set(done.values()) == {RunStatus.OK}


def test_a_damaged_line_in_the_middle_is_quarantined_and_its_run_flown_again(tmp_path: Path, study) -> None:
    out = tmp_path / "out"
    run_sweep(study, out, workers=1, progress=False, outputs=False)
    part = next((out / "results" / "gen-001").glob("part-*.jsonl"))
    lines = part.read_text().splitlines()
    victim = json.loads(lines[6])["id"]
    lines[6] = lines[6][:40] + "#garbage#" + lines[6][60:]
    lines[9] = json.dumps({**json.loads(lines[9]), "status": "great"})  # valid JSON, invalid record
    victim2 = json.loads(lines[9])["id"]
    part.write_text("\n".join(lines) + "\n")
    # --summarize-only still works (read-only: skipped with a warning)
    with pytest.warns(RuntimeWarning, match="2 damaged line"):
        write_outputs(study, out, recording=False)
    assert len((out / "runs.csv").read_text().splitlines()) == 1 + 14
    with pytest.warns(RuntimeWarning, match="quarantine"):
        rep = run_sweep(study, out, workers=1, progress=False, outputs=False)
    assert rep.n_run == 2 and rep.n_quarantined == 2 and rep.complete
    ids = [r["id"] for r in _all_lines(out)]
    assert sorted(ids) == sorted(s.id for s in study.expand()) and {victim, victim2} <= set(ids)
    q = [json.loads(x) for x in (out / "results" / "gen-001" / "quarantine.jsonl").read_text().splitlines()]
    assert [x["line"] for x in q] == [7, 10] and "garbage" in q[0]["text"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # repaired: a further resume warns about nothing
        assert run_sweep(study, out, workers=1, progress=False, outputs=False).n_run == 0


def test_resume_with_another_version_refuses_unless_a_new_generation(tmp_path: Path, study) -> None:
    out = tmp_path / "out"
    run_sweep(study, out, workers=1, max_runs=5, progress=False, outputs=False)
    vfile = out / "results" / "gen-001" / "version.json"
    v = json.loads(vfile.read_text())
    assert {"source", "packages", "models", "controllers", "git_commit", "git_dirty"} <= set(v)
    rec = _all_lines(out)[0]
    assert rec["version"]["fingerprint"] == v["fingerprint"] and rec["version"]["git_commit"] == v["git_commit"]
    v["packages"]["numpy"] = "1.0.0"  # the folder was flown with another numpy
    v["source"] = "0123456789abcdef"  # and other code
    vfile.write_text(json.dumps(v))
    with pytest.raises(VersionMismatch, match=r"source: 0123456789abcdef -> .*packages.numpy: 1.0.0 ->"):
        run_sweep(study, out, workers=1, progress=False, outputs=False)
    assert len(_all_lines(out)) == 5  # nothing added
    rep = run_sweep(study, out, workers=1, progress=False, outputs=False, new_generation=True)
    assert rep.generation == "gen-002" and rep.n_run == 16 and rep.n_already_done == 0
    assert len(list((out / "results" / "gen-001").glob("part-*.jsonl"))) == 1  # the old generation is kept
    assert (out / "results" / "CURRENT").read_text().strip() == "gen-002"


@pytest.mark.parametrize("mutate, why", [
    (lambda d: d.pop("id"), "missing field 'id'"),
    (lambda d: d.update(id="xyz"), "16 hex"),
    (lambda d: d.update(status="great"), "status"),
    (lambda d: d.update(seed="0"), "'seed'"),
    (lambda d: d.update(tags=[1]), "tags"),
])
def test_record_schema_is_checked(mutate, why) -> None:
    good = RunRecord(id="0123456789abcdef", plant="paper", controller="mpc", overrides={"a": 1.0}, seed=3,
                     tags=("grid",), status=RunStatus.OK, metrics={"iae_depth": 1.0})
    assert RunRecord.from_json(good.to_json()) == good
    d = json.loads(good.to_json())
    mutate(d)
    with pytest.raises(RecordError, match=why):
        RunRecord.from_json(json.dumps(d))


def test_plant_cache_on_and_off_agree_over_a_reference_grid(tmp_path: Path) -> None:
    """The linearised plant is linearised at the reference's initial depth: a cache key
    without the reference gave results that depended on the order of the runs."""
    write_study(tmp_path, """
name = "refgrid"
base_scenario = "scenario_tiny.toml"
plants = ["linearized"]
controllers = ["mpc"]
[grid]
"reference.initial_depth_m" = [5.0, 40.0, 120.0]
"reference.steps" = [[[1.0, 8.0]], [[1.0, 45.0]]]
""")
    study = load_study(tmp_path / "study.toml")
    specs = study.expand()
    fresh = {s.id: execute_run(s, RunContext(base=study.base, trace_dt_s=0.0, cache=False)) for s in specs}
    for order in (specs, list(reversed(specs)), random.Random(3).sample(specs, len(specs))):
        cached = RunContext(base=study.base, trace_dt_s=0.0, cache=True)
        for s in order:
            r = execute_run(s, cached)
            assert r.status is RunStatus.OK
            assert r.metrics["iae_depth"] == fresh[s.id].metrics["iae_depth"]
            assert r.metrics["max_abs_depth_error_m"] == fresh[s.id].metrics["max_abs_depth_error_m"]
    # the linearisation depth matters: the three depths give three different results
    assert len({round(fresh[s.id].metrics["iae_depth"], 9) for s in specs}) == len(specs)
