"""Robustness studies: validation, deterministic expansion, resume, failures, Dask, outputs.

All sweeps here fly eq. 13 (the ``paper`` plant) for a few seconds of simulated time, so
the whole file stays well under a minute on two cores.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from auvsim.study import (ResultStore, RunRecord, RunStatus, StudyError, SweepError, load_study,
                          monte_carlo_samples, run_id, run_sweep, study_from_mapping, write_outputs)
from auvsim.study.tables import scalar_metrics

from auvsim.paths import EXPERIMENTS_DIR, REPO_ROOT, STUDY_CONFIG_DIR
from auvsim.study.execute import PoolExecutor, RunContext
from auvsim.study.sweep import lock_folder as _lock_folder
from study_files import STUDY, write_study

STUDIES = STUDY_CONFIG_DIR


def _write(tmp: Path, study: str = STUDY, duration: float = 8.0, name: str = "study.toml") -> Path:
    return write_study(tmp, study, duration=duration, name=name)


def _lines(out: Path) -> list[dict]:
    """Every stored line of the current generation, as JSON (duplicates kept)."""
    gen = ResultStore(out).current()
    lines = []
    for part in sorted((out / "results" / gen).glob("part-*.jsonl")):
        lines += [json.loads(x) for x in part.read_text().splitlines() if x.strip()]
    return lines


def _comparable(rec: dict) -> dict:
    """A record without what legitimately differs between two executions (timings, host)."""
    m = {k: v for k, v in (rec["metrics"] or {}).items()
         if not k.startswith(("solve_time", "controller_step", "wall_time"))}
    return {"id": rec["id"], "status": rec["status"], "error": rec["error"], "metrics": m, "trace": rec["trace"]}


# --------------------------------------------------------------------------- validation
@pytest.mark.parametrize("text, key", [
    ('name = "x"\nbase_scenario = "scenario_tiny.toml"\nplant = ["paper"]\n', "plant"),
    ('name = "x"\nbase_scenario = "scenario_tiny.toml"\nplants = ["paper", "gazebo"]\n', "plants[1]"),
    ('name = "x"\nbase_scenario = "scenario_tiny.toml"\nseeds = "zero"\n', "seeds"),
    ('name = "x"\nbase_scenario = "scenario_tiny.toml"\nseeds = [0, -1]\n', "seeds[1]"),
    ('name = "x"\nbase_scenario = "scenario_tiny.toml"\n[grid]\n"plant.speed_mpz" = [1.0]\n', "plant.speed_mpz"),
    ('name = "x"\nbase_scenario = "scenario_tiny.toml"\n[grid]\n"plant.speed_mps" = [5.0, 99.0]\n',
     "grid.plant.speed_mps[1]"),
    ('name = "x"\nbase_scenario = "scenario_tiny.toml"\n[grid]\n"plant.speed_mps" = ["fast"]\n', "plant.speed_mps"),
    ('name = "x"\nbase_scenario = "missing.toml"\n', "base_scenario"),
    ('name = "x"\nbase_scenario = "scenario_tiny.toml"\n[monte_carlo]\nsamples = 3\n'
     '[monte_carlo.parameters."plant.drag_scale"]\ndistribution = "normal"\nmean = 1.0\nstd = 0.5\n',
     "monte_carlo.parameters.plant.drag_scale"),
    ('name = "x"\nbase_scenario = "scenario_tiny.toml"\n[monte_carlo]\nsamples = 3\n'
     '[monte_carlo.parameters."plant.drag_scale"]\ndistribution = "beta"\n',
     "monte_carlo.parameters.plant.drag_scale.distribution"),
    ('name = "x"\nbase_scenario = "scenario_tiny.toml"\n[attribution]\nmetric = "iae"\n'
     '[attribution.sources.a]\n"plant.drag_scale" = 2.0\n', "attribution.metric"),
    ('name = "x"\nbase_scenario = "scenario_tiny.toml"\n[attribution.sources.a]\n"plant.drag_scale" = 2.0\n'
     '[attribution.sources.b]\n"plant.drag_scale" = 3.0\n', "attribution.sources.b.plant.drag_scale"),
    ('name = "x"\nbase_scenario = "scenario_tiny.toml"\n[output]\nrecord_runs = 1000\n', "output.record_runs"),
    ('name = "x"\nbase_scenario = "scenario_tiny.toml"\n[output]\ncolour = "red"\n', "colour"),
])
def test_study_errors_name_file_and_key(tmp_path: Path, text: str, key: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(StudyError) as info:
        load_study(path)
    msg = str(info.value)
    assert str(path) in msg and key in msg, msg


def test_every_shipped_study_file_loads_and_expands() -> None:
    studies = sorted(p for p in STUDIES.glob("*.toml") if not p.name.startswith("scenario_"))
    assert {p.stem for p in studies} >= {"smoke", "speed_buoyancy", "attribution", "ladder"}
    for p in studies:
        specs = load_study(p).expand()
        assert specs and len({s.id for s in specs}) == len(specs), p


# --------------------------------------------------------------------------- expansion
def test_expansion_is_deterministic_and_ids_are_stable(tmp_path: Path) -> None:
    a = load_study(_write(tmp_path)).expand()
    other = tmp_path / "elsewhere"
    other.mkdir()
    b = load_study(_write(other)).expand()  # same content in another folder
    assert [s.id for s in a] == [s.id for s in b]
    assert len(a) == 2 * 2 * 2 * 2 and len({s.id for s in a}) == len(a)
    # The id is SHA-256 over the canonical JSON of base digest, plant, controller, overrides, seed.
    s = a[5]
    doc = {"base": load_study(_write(tmp_path)).base_digest, "plant": s.plant, "controller": s.controller,
           "overrides": [[k, v] for k, v in sorted(s.overrides)], "seed": s.seed}
    expected = hashlib.sha256(json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]
    assert s.id == expected
    # Grid is row-major over the keys as written, then controllers, then seeds.
    assert [(dict(x.overrides)["sensors.depth.bias"], x.controller, x.seed) for x in a[:4]] == [
        (0.0, "mpc", 0), (0.0, "mpc", 1), (0.0, "pid", 0), (0.0, "pid", 1)]


def test_ids_change_with_the_base_and_ignore_int_float_spelling(tmp_path: Path) -> None:
    base = load_study(_write(tmp_path)).expand()
    longer = tmp_path / "longer"
    longer.mkdir()
    changed = load_study(_write(longer, duration=9.0)).expand()
    assert not {s.id for s in base} & {s.id for s in changed}
    ints = _write(tmp_path, STUDY.replace("[0.0, 0.2]", "[0, 0.2]"), name="ints.toml")
    assert [s.id for s in load_study(ints).expand()] == [s.id for s in base]
    d = load_study(_write(tmp_path)).base_digest
    assert run_id(d, "paper", "mpc", (), 0) != run_id(d, "paper", "mpc", (), 1)
    assert run_id(d, "paper", "mpc", (("a", 1.0),), 0) != run_id(d, "paper", "pid", (("a", 1.0),), 0)


def test_monte_carlo_draws_are_seeded_in_range_and_independent_per_parameter(tmp_path: Path) -> None:
    mc = """
name = "mc"
base_scenario = "scenario_tiny.toml"
[monte_carlo]
samples = 200
seed = 11
[monte_carlo.parameters."plant.drag_scale"]
distribution = "uniform"
low = 0.8
high = 1.2
[monte_carlo.parameters."sensors.depth.bias"]
distribution = "normal"
mean = 0.0
std = 0.1
low = -0.15
high = 0.15
[monte_carlo.parameters."plant.servo_time_constant_s"]
distribution = "choice"
values = [0.05, 0.1, 0.3]
"""
    study = load_study(_write(tmp_path, mc))
    draws = monte_carlo_samples(study.monte_carlo)
    assert draws == monte_carlo_samples(study.monte_carlo)
    drag = np.array([d["plant.drag_scale"] for d in draws])
    bias = np.array([d["sensors.depth.bias"] for d in draws])
    assert drag.min() >= 0.8 and drag.max() < 1.2 and abs(drag.mean() - 1.0) < 0.03
    assert bias.min() >= -0.15 and bias.max() <= 0.15  # truncated normal: inside, no atoms at the bounds
    assert not np.any(np.abs(bias) == 0.15) and abs(np.std(bias) - 0.078) < 0.012  # sd of N(0, 0.1) cut at 1.5 sd
    assert {d["plant.servo_time_constant_s"] for d in draws} == {0.05, 0.1, 0.3}
    # Dropping a parameter leaves the others' draws unchanged (one stream per parameter).
    fewer = study_from_mapping({**study.raw, "monte_carlo": {**study.raw["monte_carlo"], "parameters": {
        "plant.drag_scale": study.raw["monte_carlo"]["parameters"]["plant.drag_scale"]}}},
        source="fewer", base_dir=tmp_path)
    assert [d["plant.drag_scale"] for d in monte_carlo_samples(fewer.monte_carlo)] == list(drag)
    assert len(study.expand()) == 200


def test_sections_union_and_shared_runs_are_flown_once(tmp_path: Path) -> None:
    text = STUDY + """
[attribution]
[attribution.sources.bias]
"sensors.depth.bias" = 0.2
[ladder]
plants = ["paper"]
"""
    specs = load_study(_write(tmp_path, text)).expand()
    ids = [s.id for s in specs]
    assert len(ids) == len(set(ids))
    # The attribution nominal (no overrides) is the ladder's nominal case: one run, two tags.
    nominal = [s for s in specs if "attribution/paper/nominal" in s.tags]
    assert nominal and all("ladder/nominal" in s.tags for s in nominal)


# --------------------------------------------------------------------------- execution
@pytest.fixture(scope="module")
def reference_sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, dict]]:
    """The tiny study run uninterrupted in this process (the reference for the other tests)."""
    tmp = tmp_path_factory.mktemp("ref")
    study_path = _write(tmp)
    out = tmp / "out"
    report = run_sweep(load_study(study_path), out, workers=1, progress=False)
    assert report.complete and report.n_run == 16 and report.n_failed == 0
    return study_path, out, {r["id"]: r for r in _lines(out)}


def test_interrupted_sweep_resumes_to_the_same_results(tmp_path: Path, reference_sweep) -> None:
    study_path, _, ref = reference_sweep
    study = load_study(study_path)
    out = tmp_path / "out"

    class Stop(Exception):
        pass

    def stop_after_5(rec: dict, n: int) -> None:
        if n == 5:
            raise Stop

    with pytest.raises(Stop):
        run_sweep(study, out, workers=1, on_result=stop_after_5, progress=False)
    first = _lines(out)
    assert len(first) == 5 and not (out / "summary.csv").exists()
    # A partial sweep by count, then the rest on a process pool (another order, other workers).
    rep = run_sweep(study, out, workers=1, max_runs=3, progress=False)
    assert rep.n_run == 3 and not rep.complete
    rep = run_sweep(study, out, workers=2, progress=False)
    assert rep.complete and rep.n_already_done == 8 and rep.n_run == 8
    lines = _lines(out)
    ids = [r["id"] for r in lines]
    assert sorted(ids) == sorted(ref) and len(ids) == len(set(ids))
    for r in lines:
        assert _comparable(r) == _comparable(ref[r["id"]])
    assert (out / "summary.csv").exists() and (out / "resumes").is_dir()
    # Nothing left to do: a further call runs nothing.
    again = run_sweep(study, out, workers=1, progress=False, outputs=False)
    assert again.n_run == 0 and again.complete


def test_a_line_cut_by_a_kill_is_dropped_and_rerun(tmp_path: Path, reference_sweep) -> None:
    study_path, _, ref = reference_sweep
    study = load_study(study_path)
    out = tmp_path / "out"
    run_sweep(study, out, workers=1, max_runs=4, progress=False)
    part = next((out / "results" / "gen-001").glob("part-*.jsonl"))
    with open(part, "a") as fh:
        fh.write('{"id": "abc", "plant": "pap')  # the process died mid-write
    with pytest.warns(RuntimeWarning, match="damaged"):
        assert len(ResultStore(out).done()) == 4  # read-only: skipped
    with pytest.warns(RuntimeWarning, match="quarantine"):
        run_sweep(study, out, workers=1, progress=False, outputs=False)
    lines = _lines(out)
    assert sorted(r["id"] for r in lines) == sorted(ref)
    assert "pap" in (out / "results" / "gen-001" / "quarantine.jsonl").read_text()


# Slow (70 s on two busy cores): resuming is covered in the default run by
# test_interrupted_sweep_resumes_to_the_same_results, a killed driver by test_study_faults.
# Run it with ``pytest -m slow tests/test_sweep.py``.
@pytest.mark.slow
def test_killed_command_line_sweep_resumes(tmp_path: Path) -> None:
    """SIGKILL the real script mid-sweep, run the same command again: every run once."""
    study_path = _write(tmp_path, duration=120.0)  # ~0.1 s a run: time to kill it mid-sweep
    out = tmp_path / "out"
    cmd = [sys.executable, str(EXPERIMENTS_DIR / "mismatch_sweep.py"), "--config", str(study_path),
           "--out", str(out), "--workers", "1", "--no-progress"]
    env = {**os.environ, "MUJOCO_GL": "disable"}
    proc = subprocess.Popen(cmd, cwd=REPO_ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        lines = [x for p in out.glob("results/gen-*/part-*.jsonl") for x in p.read_text().splitlines()]
        if out.exists() and len(lines) >= 3:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    n_before = len(ResultStore(out).done())
    assert 3 <= n_before < 16
    done = subprocess.run(cmd, cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    ids = [r["id"] for r in _lines(out)]
    assert len(ids) == 16 == len(set(ids))
    assert f"{n_before} already done" in done.stdout


def test_a_controller_that_cannot_be_built_is_a_load_error(tmp_path: Path) -> None:
    text = """
name = "bad"
base_scenario = "scenario_tiny.toml"
plants = ["paper"]
controllers = ["pid"]
[grid]
"controller.pid" = [{}, {kp_depth = -1.0}, {kp_depth = 0.05}]
"""
    with pytest.raises(StudyError, match="kp_depth") as info:
        load_study(_write(tmp_path, text))
    assert "grid combination" in str(info.value) and "controller 'pid'" in str(info.value)


def test_failed_run_is_recorded_with_its_reason_and_the_sweep_goes_on(tmp_path: Path) -> None:
    """A trim that does not exist is found by flying (trimming) the run: a failed run."""
    text = """
name = "bad"
base_scenario = "scenario_tiny.toml"
plants = ["linearized"]
controllers = ["pid"]
[grid]
"plant.speed_mps" = [5.0, 12.0]
[output]
record_runs = 0
"""
    study = load_study(_write(tmp_path, text))
    out = tmp_path / "out"
    report = run_sweep(study, out, workers=1, progress=False)
    assert report.complete and report.n_failed == 1 and report.n_run == 2
    lines = _lines(out)
    bad = [r for r in lines if r["status"] == "failed"]
    assert len(bad) == 1 and "thrust" in bad[0]["error"] and bad[0]["error"].startswith("plant:")
    assert bad[0]["overrides"] == {"plant.speed_mps": 12.0}
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert sorted(int(r["n_failed"]) for r in rows) == [0, 1]
    failed_row = next(r for r in rows if r["n_failed"] == "1")
    assert failed_row["iae_depth_mean"] == "" and "thrust" in failed_row["errors"]


def test_cached_and_fresh_builds_give_identical_runs(tmp_path: Path, reference_sweep) -> None:
    study_path, _, ref = reference_sweep
    out = tmp_path / "nocache"
    run_sweep(load_study(study_path), out, workers=1, progress=False, cache=False, outputs=False)
    for r in _lines(out):
        assert _comparable(r) == _comparable(ref[r["id"]])


def test_dask_local_cluster_gives_identical_metrics(tmp_path: Path, reference_sweep) -> None:
    distributed = pytest.importorskip("distributed")
    study_path, _, ref = reference_sweep
    out = tmp_path / "dask"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) \
            as cluster, distributed.Client(cluster) as client:
        report = run_sweep(load_study(study_path), out, scheduler=client, progress=False, outputs=False)
    assert report.complete and report.n_run == 16
    for r in _lines(out):
        assert _comparable(r) == _comparable(ref[r["id"]])


# --------------------------------------------------------------------------- outputs
def test_summary_csv_heatmap_and_comparison(reference_sweep) -> None:
    _, out, ref = reference_sweep
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert len(rows) == 8  # 2 x 2 grid x 2 controllers, seeds aggregated
    for row in rows:
        runs = [r for r in ref.values() if r["controller"] == row["controller"]
                and r["overrides"]["sensors.depth.bias"] == float(row["sensors.depth.bias"])
                and json.dumps(r["overrides"]["disturbance.current_ned_mps"]) ==
                json.dumps(json.loads(row["disturbance.current_ned_mps"]))]
        assert len(runs) == int(row["n_runs"]) == int(row["n_ok"]) == 2
        iae = [r["metrics"]["iae_depth"] for r in runs]
        lo, hi = float(row["iae_depth_mean_lo"]), float(row["iae_depth_mean_hi"])
        assert min(iae) * (1 - 1e-8) <= lo <= np.mean(iae) <= hi <= max(iae) * (1 + 1e-8)  # bootstrap of 2 values
        assert float(row["iae_depth_mean"]) == pytest.approx(np.mean(iae), rel=1e-5)
        assert float(row["iae_depth_worst"]) == pytest.approx(max(iae), rel=1e-5)
        assert float(row["max_abs_depth_error_m_worst"]) == pytest.approx(
            max(r["metrics"]["max_abs_depth_error_m"] for r in runs), rel=1e-5)
        assert float(row["qp_not_solved_mean"]) == 0.0  # eq. 13 plant: every QP solved
    cmp_rows = list(csv.DictReader(open(out / "comparison.csv")))
    assert len(cmp_rows) == 4 and all(r["iae_depth[mpc]"] and r["iae_depth[pid]"] for r in cmp_rows)
    for metric in ("iae_depth", "max_abs_depth_error_m"):
        png = out / f"heatmap_{metric}_paper.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    runs = list(csv.DictReader(open(out / "runs.csv")))
    assert len(runs) == 16 and {r["status"] for r in runs} == {"ok"}
    prov = json.loads((out / "provenance.json").read_text())
    assert "git" in prov and "packages" in prov and (out / "config.toml").exists()
    assert len(list(csv.DictReader(open(out / "plan.csv")))) == 16


def test_attribution_table_adds_up(tmp_path: Path) -> None:
    """Deltas are differences of the runs' metrics; shares add to 1; interaction closes the sum."""
    text = """
name = "attr"
base_scenario = "scenario_tiny.toml"
plants = ["paper"]
controllers = ["pid"]
seeds = [0]
[attribution]
metric = "iae_depth"
[attribution.nominal]
"sensors.depth.noise_std" = 0.0
[attribution.sources.depth_bias]
"sensors.depth.bias" = 0.3
[attribution.sources.downwelling]
"disturbance.current_ned_mps" = [0.0, 0.0, 0.1]
[output]
record_runs = 2
"""
    study = load_study(_write(tmp_path, text))
    out = tmp_path / "out"
    run_sweep(study, out, workers=1, progress=False)
    recs = {tuple(r["tags"]): r for r in _lines(out)}
    iae = {t[0].split("/", 2)[2]: r["metrics"]["iae_depth"] for t, r in recs.items()}
    rows = list(csv.DictReader(open(out / "attribution.csv")))
    by = {r["source"]: r for r in rows}
    for src in ("depth_bias", "downwelling"):
        assert float(by[src]["delta"]) == pytest.approx(iae[f"source/{src}"] - iae["nominal"], rel=1e-5)
    assert not any("share" in k for k in rows[0])  # no shares of a signed sum
    for src in ("depth_bias", "downwelling"):  # deterministic runs (no noise): exact, lo = hi = delta
        assert float(by[src]["delta_lo"]) == float(by[src]["delta"]) == float(by[src]["delta_hi"])
    ranks = sorted((int(by[s]["rank_abs_delta"]), abs(float(by[s]["delta"]))) for s in ("depth_bias", "downwelling"))
    assert ranks[0][1] >= ranks[1][1]
    total = sum(float(by[s]["delta"]) for s in ("depth_bias", "downwelling"))
    assert float(by["interaction"]["delta"]) == pytest.approx(float(by["all"]["delta"]) - total, abs=1e-4)
    # A depth-sensor bias of 0.3 m moves the vehicle by about 0.3 m once settled: the trace
    # deviation from the nominal (same seed, no noise) must reflect it.
    assert 0.15 < float(by["depth_bias"]["deviation_rms_m"]) < 0.35
    md = (out / "attribution.md").read_text()
    assert "depth_bias" in md and "| source |" in md
    assert (out / "recording.rrd").stat().st_size > 10000
    idx = list(csv.DictReader(open(out / "recording_index.csv")))
    assert len(idx) == 2 and all(r["reproduced"] == "True" for r in idx)
    # nominal flown once (deterministic), one run per role otherwise
    assert len(lines := _lines(out)) == 4 and len({r["id"] for r in lines}) == 4


def test_scalar_metrics_of_failed_and_unsettled_records() -> None:
    def record(status: str, metrics: dict | None) -> RunRecord:
        return RunRecord(id="0" * 16, plant="paper", controller="mpc", overrides={}, seed=0, tags=(),
                         status=RunStatus(status), metrics=metrics)

    failed = scalar_metrics(record("failed", None))
    assert all(math.isnan(v) for v in failed.values())
    rec = {"status": "ok", "metrics": {"iae_depth": 1.0, "settling_time_s": [3.0, None], "steady_state_offset_m": -0.2,
                                       "constraint_violations": {"delta": 2, "theta": 1},
                                       "qp_status_counts": {"SOLVED": 5, "MAX_ITER": 2, "FALLBACK_HOLD": 1,
                                                            "SOLVED_INACCURATE": 3}}}
    s = scalar_metrics(record(rec["status"], rec["metrics"]))
    assert s["unsettled"] == 1.0 and math.isnan(s["settling_time_s"])
    assert s["abs_steady_state_offset_m"] == 0.2 and s["constraint_violations"] == 3.0
    assert s["qp_not_solved"] == 6.0 and s["qp_failures"] == 2.0 and s["qp_fallbacks"] == 1.0
    assert s["qp_inaccurate"] == 3.0


def test_write_outputs_on_a_partial_sweep(tmp_path: Path, reference_sweep) -> None:
    study_path, _, _ = reference_sweep
    study = load_study(study_path)
    out = tmp_path / "partial"
    run_sweep(study, out, workers=1, max_runs=6, progress=False)
    assert not (out / "summary.csv").exists()
    write_outputs(study, out, recording=False)
    assert len(list(csv.DictReader(open(out / "runs.csv")))) == 6


def test_two_sweeps_cannot_write_one_folder(tmp_path: Path) -> None:
    study = load_study(_write(tmp_path))
    out = tmp_path / "out"
    out.mkdir()
    held = _lock_folder(out)
    try:
        with pytest.raises(SweepError, match="another sweep"):
            run_sweep(study, out, workers=1, progress=False)
    finally:
        held.close()
    assert run_sweep(study, out, workers=1, max_runs=1, progress=False).n_run == 1


def test_shipped_smoke_study_runs_complete(tmp_path: Path) -> None:
    """The CI study as shipped: eq. 13 grid, MPC and PID, and its one MuJoCo run."""
    study = load_study(STUDIES / "smoke.toml")
    report = run_sweep(study, tmp_path / "smoke", workers=2, progress=False)
    assert report.complete and report.n_run == len(study.expand())
    lines = _lines(tmp_path / "smoke")
    bad = [(r["plant"], r["error"]) for r in lines if r["status"] != "ok"]
    assert not bad, bad
    assert {r["plant"] for r in lines} == {"paper", "mujoco"}
    assert (tmp_path / "smoke" / "recording.rrd").stat().st_size > 10000


def test_a_dead_worker_process_is_recorded_and_the_pool_restarted(tmp_path: Path) -> None:
    study = load_study(_write(tmp_path))
    specs = study.expand()
    poisoned = {s.id for s in specs if dict(s.overrides)["sensors.depth.bias"] == 0.2 and s.seed == 0}
    ctx = RunContext(base=study.base, trace_dt_s=0.0, crash_ids=frozenset(poisoned))
    records = list(PoolExecutor(workers=2, batch=3).run(specs, ctx))
    assert sorted(r.id for r in records) == sorted(s.id for s in specs)
    dead = {r.id for r in records if r.status is RunStatus.FAILED}
    # Exactly the runs that kill their worker (SIGSEGV) are blamed; the runs that shared a
    # batch or the broken pool with them are flown again and succeed.
    assert dead == poisoned and len(poisoned) == 4
    assert all("worker process died" in r.error for r in records if r.status is RunStatus.FAILED)
    assert sum(r.status is RunStatus.OK for r in records) == 12


def test_monte_carlo_sweep_writes_the_distribution_table(tmp_path: Path) -> None:
    text = """
name = "mc"
base_scenario = "scenario_tiny.toml"
plants = ["paper"]
controllers = ["pid"]
[monte_carlo]
samples = 5
seed = 3
[monte_carlo.parameters."sensors.depth.bias"]
distribution = "uniform"
low = -0.3
high = 0.3
[output]
record_runs = 0
"""
    out = tmp_path / "out"
    run_sweep(load_study(_write(tmp_path, text)), out, workers=1, progress=False)
    lines = _lines(out)
    iae = sorted(r["metrics"]["iae_depth"] for r in lines)
    assert len({r["seed"] for r in lines}) == 5  # a noise seed per draw, not seed 0 for all
    row = next(csv.DictReader(open(out / "monte_carlo.csv")))
    assert int(row["n_runs"]) == 5 and int(row["n_failed"]) == 0 and int(row["n_noise_seeds"]) == 5
    assert float(row["iae_depth_p50_lo"]) <= float(row["iae_depth_p50"]) <= float(row["iae_depth_p50_hi"])
    assert float(row["iae_depth_p50"]) == pytest.approx(iae[2], rel=1e-8)
    assert float(row["iae_depth_max"]) == pytest.approx(iae[-1], rel=1e-8)
    assert float(row["iae_depth_mean"]) == pytest.approx(np.mean(iae), rel=1e-8)
