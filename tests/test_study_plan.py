"""The whole plan is validated at load: every bad input is one named error (exit 2), before
any folder exists; sampling methods, noise seeds, deterministic runs, kinds as grid axes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from auvsim.study import PlanTooLarge, StudyError, load_study
from auvsim.paths import CONTROLLER_TOML, EXPERIMENTS_DIR
from auvsim.study.plan import monte_carlo_draws, plan_size, unit_points
from study_files import STUDY, write_study

CLI = EXPERIMENTS_DIR / "mismatch_sweep.py"
GOOD = STUDY.replace('"disturbance.current_ned_mps" = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.05]]\n', "")  # 8 runs


def _setup(tmp: Path, study: str = GOOD, duration: float = 8.0, controller: str = "controller.toml",
           run_extra: str = "") -> Path:
    return write_study(tmp, study, duration=duration, controller=controller, run_extra=run_extra)


def _bad_inputs(tmp: Path) -> list[tuple[str, list[str], str]]:
    """(what, argv, text the error must contain), each set up in its own folder under ``tmp``."""
    cases: list[tuple[str, list[str], str]] = []

    def case(name: str, expect: str, study: str | bytes = GOOD, extra: list[str] | None = None, **kw) -> None:
        d = tmp / name
        d.mkdir()
        p = _setup(d, study, **kw) if not isinstance(study, bytes) else _setup(d, **kw)
        if isinstance(study, bytes):
            p.write_bytes(study)
        cases.append((name, ["--config", str(p), "--out", str(d / "out"), *(extra or [])], expect))

    case("missing_controller_file", "nope.toml", controller="nope.toml")
    d = tmp / "bad_controller_values"
    d.mkdir()
    (d / "ctrl.toml").write_text((CONTROLLER_TOML).read_text().replace("Ts = 0.2",
                                                                                                    "Ts = -0.2"))
    p = _setup(d, controller="ctrl.toml")
    cases.append(("invalid_controller_file", ["--config", str(p), "--out", str(d / "out")], "Ts"))
    d = tmp / "controller_not_utf8"
    d.mkdir()
    (d / "ctrl.toml").write_bytes(b"[mpc]\nTs = 0.2 # \xff\xfe\n")
    p = _setup(d, controller="ctrl.toml")
    cases.append(("controller_file_not_utf8", ["--config", str(p), "--out", str(d / "out")], "UTF-8"))
    case("duration_not_whole_samples", "run.duration_s: expected a whole number", duration=8.1)
    case("physics_step_does_not_divide_Ts", "physics_dt_s",
         study=GOOD.replace('plants = ["paper"]', 'plants = ["mujoco"]'), run_extra="physics_dt_s = 0.003")
    case("grid_invalid_only_jointly", "above the surface", study=GOOD.replace(
        '"sensors.depth.bias" = [0.0, 0.2]',
        '"reference.initial_depth_m" = [2.0, 10.0]\n"plant.initial_depth_offset_m" = [-5.0, 0.0]'))
    case("kind_as_fixed_override", "plants = [...]", study=GOOD + '[overrides]\n"plant.kind" = "mujoco"\n')
    case("kind_as_monte_carlo_parameter", "cannot be drawn", study=GOOD + (
        '[monte_carlo]\nsamples = 2\n[monte_carlo.parameters."controller.kind"]\ndistribution = "choice"\n'
        'values = ["mpc"]\n'))
    case("study_not_utf8", "not UTF-8", study=b'name = "x\xff"\n')
    case("study_bad_toml", "not valid TOML", study="name = \n")
    case("base_scenario_missing", "base_scenario", study=GOOD.replace("scenario_tiny.toml", "missing.toml"))
    d = tmp / "base_not_utf8"
    d.mkdir()
    p = _setup(d)
    (d / "scenario_tiny.toml").write_bytes(b'name = "\xe9"\n')
    cases.append(("base_scenario_not_utf8", ["--config", str(p), "--out", str(d / "out")], "not UTF-8"))
    d = tmp / "study_is_directory"
    d.mkdir()
    cases.append(("study_is_a_directory", ["--config", str(d), "--out", str(d / "out")], "is a directory"))
    cases.append(("study_missing", ["--config", str(tmp / "nothing.toml"), "--out", str(tmp / "o1")], "not found"))
    d = tmp / "out_is_file"
    d.mkdir()
    p = _setup(d)
    (d / "out").write_text("a file\n")
    cases.append(("out_is_an_existing_file", ["--config", str(p), "--out", str(d / "out")], "not a folder"))
    case("size_guard", "size guard", study=GOOD.replace('"sensors.depth.bias" = [0.0, 0.2]',
                                                        '"sensors.depth.bias" = [' + ", ".join(
                                                            f"{0.001 * i:.3f}" for i in range(400)) + "]\n"
                                                        '"plant.speed_mps" = [' + ", ".join(
                                                            f"{1 + 0.01 * i:.2f}" for i in range(200)) + "]"))
    case("sobol_not_power_of_2", "power of 2", study=GOOD + (
        '[monte_carlo]\nsamples = 10\nmethod = "sobol"\n[monte_carlo.parameters."sensors.depth.bias"]\n'
        'distribution = "uniform"\nlow = 0.0\nhigh = 0.1\n'))
    for opt, val in (("--batch", "0"), ("--batch", "-1"), ("--max-runs", "-1"), ("--workers", "0"),
                     ("--connect-timeout", "0")):
        case(f"option_{opt[2:]}_{val}", opt, extra=[opt, val])
    return cases


def test_every_bad_input_is_one_named_error_exit_2_and_no_folder(tmp_path: Path, capsys, experiment_script) -> None:
    cli = experiment_script("mismatch_sweep", "mismatch_sweep_cli")
    table = []
    for name, argv, expect in _bad_inputs(tmp_path):
        try:
            rc = cli.main(argv)
        except SystemExit as exc:  # argparse's own usage error
            rc = exc.code
        err = capsys.readouterr().err
        out = Path(argv[argv.index("--out") + 1])
        table.append((name, rc, err.strip().splitlines()[-1] if err.strip() else ""))
        assert rc == 2, (name, err)
        assert expect in err and "Traceback" not in err, (name, err)
        assert sum(line.startswith(("error:", "mismatch_sweep.py: error:", "usage:")) for line in err.splitlines()) >= 1
        if name != "out_is_an_existing_file":
            assert not out.exists(), name
        else:
            assert out.read_text() == "a file\n"
    assert len(table) >= 22


def test_the_real_command_line_exits_2_without_a_traceback(tmp_path: Path) -> None:
    p = _setup(tmp_path, duration=8.1)
    r = subprocess.run([sys.executable, str(CLI), "--config", str(p), "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "run.duration_s" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def test_dry_run_prints_size_and_estimate_and_creates_nothing(tmp_path: Path, capsys, experiment_script) -> None:
    p = _setup(tmp_path)
    cli = experiment_script("mismatch_sweep", "mismatch_sweep_cli")
    assert cli.main(["--config", str(p), "--out", str(tmp_path / "out"), "--dry-run", "--workers", "2"]) == 0
    text = capsys.readouterr().out
    assert "tiny: 8 runs" in text and "estimated wall time on 2 core(s)" in text and "paper/mpc 4" in text
    assert not (tmp_path / "out").exists()


def test_size_guard_counts_without_expanding_and_can_be_raised(tmp_path: Path) -> None:
    study = load_study(_setup(tmp_path, GOOD.replace('"sensors.depth.bias" = [0.0, 0.2]', '"sensors.depth.bias" = ['
                                                     + ", ".join(f"{0.001 * i:.3f}" for i in range(300)) + "]")))
    assert plan_size(study) == 300 * 2 * 2
    with pytest.raises(PlanTooLarge, match="1,200 runs"):
        study.expand(max_runs=1000)
    assert len(study.expand(max_runs=1200)) == 1200


def test_kinds_as_grid_keys_label_the_runs(tmp_path: Path) -> None:
    text = GOOD.replace('"sensors.depth.bias" = [0.0, 0.2]', '"controller.kind" = ["mpc", "pid"]\n'
                        '"sensors.depth.bias" = [0.0, 0.2]').replace('controllers = ["mpc", "pid"]',
                                                                      'controllers = ["mpc"]')
    specs = load_study(_setup(tmp_path, text)).expand()
    assert len(specs) == 2 * 2 * 2
    assert {s.controller for s in specs} == {"mpc", "pid"}
    assert all(dict(s.overrides)["controller.kind"] == s.controller for s in specs)


def test_deterministic_configurations_are_flown_once(tmp_path: Path) -> None:
    text = GOOD.replace('"sensors.depth.bias" = [0.0, 0.2]', '"sensors.depth.noise_std" = [0.0, 0.05]')
    specs = load_study(_setup(tmp_path, text)).expand()
    quiet = [s for s in specs if dict(s.overrides)["sensors.depth.noise_std"] == 0.0]
    noisy = [s for s in specs if dict(s.overrides)["sensors.depth.noise_std"] == 0.05]
    assert len(quiet) == 2 and {s.seed for s in quiet} == {0}  # one per controller
    assert len(noisy) == 4 and {s.seed for s in noisy} == {0, 1}


MC = GOOD.replace("[grid]\n\"sensors.depth.bias\" = [0.0, 0.2]\n", "") + """
[monte_carlo]
samples = {n}
seed = 5
method = "{method}"
repeats = {repeats}
[monte_carlo.parameters."sensors.depth.bias"]
distribution = "uniform"
low = -0.1
high = 0.1
[monte_carlo.parameters."plant.drag_scale"]
distribution = "normal"
mean = 1.0
std = 0.1
low = 0.8
high = 1.2
[monte_carlo.parameters."plant.servo_time_constant_s"]
distribution = "choice"
values = [0.05, 0.1, 0.3]
"""


def test_noise_seeds_per_draw_and_repeat_shared_by_the_controllers(tmp_path: Path) -> None:
    study = load_study(_setup(tmp_path, MC.format(n=6, method="random", repeats=3)))
    specs = study.expand()
    assert len(specs) == 6 * 3 * 2
    by_ctrl = {c: sorted((json_key(s), s.seed) for s in specs if s.controller == c) for c in ("mpc", "pid")}
    assert by_ctrl["mpc"] == by_ctrl["pid"]  # common random numbers for the paired comparison
    assert len({s.seed for s in specs}) == 18  # every draw and repeat its own noise


def json_key(s) -> str:
    return repr(sorted(s.overrides))


@pytest.mark.parametrize("method", ["lhs", "sobol"])
def test_space_filling_sampling_has_balanced_marginals(tmp_path: Path, method: str) -> None:
    study = load_study(_setup(tmp_path, MC.format(n=64, method=method, repeats=1)))
    u = unit_points(study.monte_carlo)
    assert u.shape == (64, 3)
    for j in range(3):  # every 1/64 stratum (LHS) / every 1/8 stratum (Sobol, 2^6 points) hit equally
        k = 64 if method == "lhs" else 8
        assert np.all(np.bincount((u[:, j] * k).astype(int), minlength=k) == 64 // k)
    corr = np.corrcoef(u.T)[np.triu_indices(3, 1)]
    assert np.max(np.abs(corr)) < 0.2
    draws = monte_carlo_draws(study.monte_carlo)
    assert all(0.8 <= d["plant.drag_scale"] <= 1.2 for d in draws)


def test_saltelli_blocks(tmp_path: Path) -> None:
    study = load_study(_setup(tmp_path, MC.format(n=8, method="saltelli", repeats=1)))
    u = unit_points(study.monte_carlo)
    A, B = u[:8], u[8:16]
    for i in range(3):
        ab = u[16 + 8 * i: 24 + 8 * i]
        assert np.array_equal(np.delete(ab, i, axis=1), np.delete(A, i, axis=1)) and np.array_equal(ab[:, i], B[:, i])
    specs = study.expand()
    # every role of N (d + 2) = 40 per controller; an AB_i row equal to its A row (the
    # choice parameter drew the same value) is the same run, flown once with both tags
    roles = [t for s in specs if s.controller == "mpc" for t in s.tags if t.startswith("saltelli/")]
    assert len(roles) == len(set(roles)) == 8 * 5 and len(specs) <= 80
    a_seed = {t: s.seed for s in specs for t in s.tags if t.startswith("saltelli/A/")}
    for s in specs:
        for t in s.tags:
            if t.startswith("saltelli/AB"):
                assert s.seed == a_seed[f"saltelli/A/{t.split('/')[2]}"]  # AB_i rows keep their A row's noise


def test_plant_kind_grid_checks_the_physics_step_per_kind(tmp_path: Path) -> None:
    text = GOOD.replace('"sensors.depth.bias" = [0.0, 0.2]', '"plant.kind" = ["paper", "mujoco"]')
    with pytest.raises(StudyError, match="physics_dt_s"):
        load_study(_setup(tmp_path, text, run_extra="physics_dt_s = 0.003"))
