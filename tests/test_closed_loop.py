"""The closed-loop runner and its Rerun recording.

References: an independent hand-written loop on the ZOH-discretised eq. 13 (scipy's
cont2discrete, not the plant's own expm); determinism by seed; the recording read back.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from auvsim.sim.closed_loop import run_closed_loop
from auvsim.sim.factories import build_controller, build_plant, paper_plant
from auvsim.results.metrics import Bounds, model_replay_errors, run_metrics
from auvsim.plant.state import MarineState
from auvsim.plant.plants import pitch_quaternion_wxyz
from auvsim.results.recording import write_runs
from auvsim.config.scenario import Scenario
from mpc import MPC, MPCConfig, paper_model

TS = 0.1


def _scenario(duration: float = 30.0, noise: float = 0.0) -> Scenario:
    return Scenario().with_values({
        "plant.kind": "paper",
        "run.duration_s": duration,
        "reference.initial_depth_m": 10.0,
        "reference.steps": [[2.0, 20.0]],
        "sensors.depth.noise_std": noise,
        "sensors.pitch.noise_std": 0.0,
    })


def _controller() -> MPC:
    cfg = MPCConfig(Ts=TS, p=30, m=4, y_weights=(1.0, 0.0), du_weights=2.0, u_min=-0.4, u_max=0.4,
                    rate_min=-0.5, rate_max=0.5, y_min=(-np.inf, -0.35), y_max=(np.inf, 0.35))
    return MPC(paper_model(outputs=("z", "theta")), cfg)


def test_runner_matches_independent_loop_on_eq13() -> None:
    scenario = _scenario()
    result = run_closed_loop(scenario, paper_plant(), _controller(), seed=0)

    # The same loop written out by hand: discrete eq. 13 from scipy, the same controller.
    model = paper_model(outputs=("z", "theta")).discretize(TS)
    ctrl = _controller()
    x = np.array([0.0, 0.0, 0.0, 10.0])
    ctrl.reset(u_prev=np.zeros(1))
    depth = []
    for k in range(result.n_samples):
        depth.append(x[3])
        # MATLAB semantics without look-ahead: the current r(k), held over the horizon
        r = np.array([20.0 if k * TS >= 2.0 - 1e-9 else 10.0, 0.0])
        step = ctrl.step(np.array([x[3], x[0]]), r, None, x_meas=x)
        x = np.asarray(model.Ad) @ x + np.asarray(model.Bd)[:, 0] * step.u[0]
    assert np.allclose(result.signals["depth_m"], depth, atol=1e-9)
    assert result.error is None
    assert result.n_samples == 300


def test_same_seed_same_run_and_other_seed_differs() -> None:
    scenario = _scenario(duration=10.0, noise=0.05)
    a = run_closed_loop(scenario, paper_plant(), _controller(), seed=4)
    b = run_closed_loop(scenario, paper_plant(), _controller(), seed=4)
    c = run_closed_loop(scenario, paper_plant(), _controller(), seed=5)
    assert np.array_equal(a.signals["depth_meas_m"], b.signals["depth_meas_m"])
    assert np.array_equal(a.signals["delta_cmd_rad"], b.signals["delta_cmd_rad"])
    assert not np.array_equal(a.signals["depth_meas_m"], c.signals["depth_meas_m"])


def test_duration_must_be_whole_samples() -> None:
    with pytest.raises(ValueError, match="run.duration_s"):
        run_closed_loop(_scenario(duration=1.05), paper_plant(), _controller(), seed=0)


class _ExplodingPlant:
    """A plant that fails at t = 1.5 s, like a diverged MuJoCo simulation."""

    name = "exploding"

    def __init__(self) -> None:
        self.inner = paper_plant()

    def reset(self, x0: np.ndarray, delta0: float, current_ned_mps: np.ndarray | None = None) -> None:
        self.inner.reset(x0, delta0, current_ned_mps)

    def advance(self, delta_cmd: float, duration_s: float, current_ned_mps: np.ndarray,
                water_accel_ned_mps2: np.ndarray | None = None) -> None:
        if self.inner.state().t >= 1.5 - 1e-9:
            raise RuntimeError("simulation diverged (mjWARN_BADQACC) at t = 1.5 s")
        self.inner.advance(delta_cmd, duration_s, current_ned_mps)

    def state(self) -> MarineState:
        return self.inner.state()


def test_diverged_plant_ends_run_and_keeps_samples(tmp_path: Path) -> None:
    result = run_closed_loop(_scenario(), _ExplodingPlant(), _controller(), seed=0)
    assert result.error is not None and "diverged" in result.error and "1.500" in result.error
    assert result.n_samples == 16  # samples 0..15 recorded, the 16th interval failed
    assert np.all(np.isfinite(result.signals["depth_m"]))
    path = write_runs(tmp_path / "r.rrd", {"": result}, "x = 1\n", {}, {"": Bounds()})
    assert path.stat().st_size > 0


def _read_scalars(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    times, values = [], []
    for chunk in RrdReader(path).stream():
        if str(chunk.entity_path) != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        tcol = batch.column("time")
        vcol = batch.column("Scalars:scalars")
        times.extend(np.asarray(tcol.cast("int64")).tolist())
        values.extend(np.concatenate([np.asarray(v) for v in vcol.to_pylist()]).tolist())
    order = np.argsort(times)
    return np.asarray(times)[order] * 1e-9, np.asarray(values)[order]


def test_recording_reads_back_with_entities_and_values(tmp_path: Path) -> None:
    result = run_closed_loop(_scenario(duration=5.0, noise=0.05), paper_plant(), _controller(), seed=1)
    path = write_runs(tmp_path / "rec.rrd", {"": result}, "name = \"t\"\n", {}, {"": Bounds(0.4, 0.5, 0.35)})


    entities = {str(c.entity_path) for c in RrdReader(path).stream()}
    for e in ("/plots/depth/actual", "/plots/depth/reference", "/plots/delta/command", "/plots/delta/max",
              "/plots/pitch/theta", "/plots/qp_slack/epsilon", "/plots/qp_status/status", "/plots/innovation/depth",
              "/world/vehicle", "/world/prediction", "/world/reference", "/world/track", "/config"):
        assert e in entities, e
    t, z = _read_scalars(path, "/plots/depth/actual")
    assert np.allclose(t, result.signals["t"])
    assert np.allclose(-z, result.signals["depth_m"])  # drawn as -z: a dive goes down
    _, d = _read_scalars(path, "/plots/delta/command")
    assert np.allclose(d, result.signals["delta_cmd_rad"])
    # the p-step prediction is drawn at the time it predicts, clipped to the run
    tp, zp = _read_scalars(path, "/plots/depth/predicted_p_step")
    p = result.y_pred.shape[1]
    keep = result.signals["t"] + p * TS < 5.0 + 1e-9
    assert tp.max() < 5.0 + 1e-9
    assert np.allclose(tp, (result.signals["t"] + p * TS)[keep])
    assert np.allclose(-zp, result.y_pred[keep, -1, 0])

    # the predicted path: one strip of p points per sample, at the predicted depths
    for chunk in RrdReader(path).stream():
        if str(chunk.entity_path) == "/world/prediction" and not chunk.is_static:
            batch = chunk.to_record_batch()
            col = next(n for n in batch.schema.names if n.endswith("strips"))
            rows = batch.column(col).to_pylist()
            k0 = int(np.round(np.asarray(batch.column("time").cast("int64"))[0] * 1e-9 / TS))
            strip = np.array(rows[0][0])
            assert strip.shape == (p, 3)
            assert np.allclose(strip[:, 2], result.y_pred[k0, :, 0])
            break
    else:
        raise AssertionError("no prediction strips")

    rerun_cli = shutil.which("rerun") or str(Path(__import__("sys").executable).parent / "rerun")
    out = subprocess.run([rerun_cli, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr


def test_pose_quaternion_of_linear_plant() -> None:
    result = run_closed_loop(_scenario(duration=5.0), paper_plant(), _controller(), seed=0)
    q = np.array([pitch_quaternion_wxyz(th) for th in result.signals["pitch_rad"]])
    assert np.allclose(result.quat_nb_wxyz, q)


def test_model_replay_is_exact_on_own_plant_with_full_state() -> None:
    """Replaying the controller's model with the applied inputs reproduces its own plant."""
    cfg = MPCConfig(Ts=TS, p=20, m=3, y_weights=(1.0, 5.0), du_weights=20.0, estimator="full_state")
    ctrl = MPC(paper_model(outputs=("z", "theta")), cfg)
    result = run_closed_loop(_scenario(duration=20.0), paper_plant(), ctrl, seed=0)
    errs = model_replay_errors(result)
    assert set(errs) >= {f"model_replay_rms_depth_{j}_step_m" for j in (1, 10, 20)}
    assert max(errs.values()) < 1e-9


def test_three_plants_on_one_scenario() -> None:
    """One scenario, three plants; for a small step the linearised vehicle tracks the full one."""
    scenario = Scenario().with_values({
        "run.duration_s": 30.0,
        "reference.initial_depth_m": 20.0,
        "reference.steps": [[2.0, 20.5]],  # a 0.5 m step: small amplitude
        "sensors.depth.noise_std": 0.0,
    })
    runs = {}
    for kind in ("paper", "linearized", "mujoco"):
        runs[kind] = run_closed_loop(scenario, build_plant(scenario, kind), build_controller(scenario), seed=0)
        assert runs[kind].error is None and runs[kind].n_samples == runs["paper"].n_samples
        assert runs[kind].plant_name == kind
    z = {k: r.signals["depth_m"] - 20.0 for k, r in runs.items()}
    # every plant follows the step
    for k in z:
        assert abs(z[k][-1] - 0.5) < 0.1, k
    # small amplitude: the linearisation stays close to the vehicle it came from (within
    # 20 % of the step; the rest is nonlinearity: the surge speed drops in the dive) ...
    lin_err = np.max(np.abs(z["linearized"] - z["mujoco"]))
    assert lin_err < 0.2 * 0.5
    # ... and the closed loops are not all the same trajectory (the plants do differ)
    assert np.max(np.abs(z["paper"] - z["mujoco"])) > 1e-3


def test_measured_vertical_current_fed_forward_reduces_the_depth_error() -> None:
    """A 0.1 m/s downwelling: measured and fed forward (v(t) into eq. 13's dz/dt), the MPC
    counters it before the depth error builds up."""
    base = Scenario().with_values({
        "plant.kind": "paper", "run.duration_s": 60.0, "reference.initial_depth_m": 20.0, "reference.steps": [],
        "sensors.depth.noise_std": 0.0, "disturbance.current_ned_mps": [0.0, 0.0, 0.1],
    })
    iae = {}
    for measured in (False, True):
        scenario = base.with_values({"disturbance.measured": measured})
        ctrl = build_controller(scenario)
        assert (ctrl.model.nv == 1) is measured
        result = run_closed_loop(scenario, paper_plant(), ctrl, seed=0)
        iae[measured] = run_metrics(result)["iae_depth"]
    # 0.64 with the toolbox's default unit-noise filter (its fast input-noise model already
    # counters much of an unmeasured current); below 0.5 with the earlier sensor-matched one
    assert iae[True] < 0.75 * iae[False]


class _FailingController:
    """Wraps an MPC and raises at its 11th step, like a controller bug mid-run."""

    def __init__(self, inner: MPC) -> None:
        self.inner, self.Ts, self.model, self.config, self.n = inner, inner.Ts, inner.model, inner.config, 0

    def reset(self, u_prev=None, x0=None) -> None:
        self.inner.reset(u_prev=u_prev, x0=x0)

    def step(self, *args, **kwargs):
        self.n += 1
        if self.n == 11:
            raise RuntimeError("boom")
        return self.inner.step(*args, **kwargs)


def test_a_failure_outside_the_plant_also_keeps_the_samples() -> None:
    result = run_closed_loop(_scenario(), paper_plant(), _FailingController(_controller()), seed=0)
    assert result.error is not None and result.error.startswith("controller failed at t = 1.000 s")
    assert result.n_samples == 10 and np.all(np.isfinite(result.signals["delta_cmd_rad"]))


def test_vehicle_starts_moving_with_the_water_it_is_in() -> None:
    """With a Gauss-Markov current and waves the vehicle starts at its trim speed relative to
    the water at t = 0: no jolt from a current switched on at the first sample."""
    scenario = Scenario().with_values({
        "run.duration_s": 1.0, "disturbance.gauss_markov_sigma_mps": 0.3,
        "disturbance.wave_height_m": 1.0, "reference.initial_depth_m": 5.0, "reference.steps": [],
    })
    result = run_closed_loop(scenario, build_plant(scenario, "mujoco"), build_controller(scenario), seed=3)
    # sample 1 is after the first physics interval: a vehicle started in still water while the
    # water moves would have lost ~2 cm/s of surge and gained ~5 cm/s of heave by then
    assert result.signals["surge_mps"][1] == pytest.approx(5.0, abs=1e-3)
    assert abs(result.signals["heave_mps"][1]) < 1e-3


def test_cached_vehicle_leaks_nothing_between_runs() -> None:
    """The MuJoCo plant reuses one compiled vehicle per variant and process: a run flown
    after a different one (current, pitch offset, linearisation on the same vehicle) is
    bit-identical to the same run flown first."""
    a = Scenario().with_values({"run.duration_s": 6.0, "reference.steps": [[1.0, 21.0]]})
    b = a.with_values({"disturbance.current_ned_mps": [0.3, -0.2, 0.05], "plant.initial_pitch_rad": 0.1})
    first = run_closed_loop(a, build_plant(a, "mujoco"), build_controller(a), seed=2)
    run_closed_loop(b, build_plant(b, "mujoco"), build_controller(b), seed=5)
    build_plant(b, "linearized")
    again = run_closed_loop(a, build_plant(a, "mujoco"), build_controller(a), seed=2)
    for name in ("depth_m", "pitch_rad", "delta_cmd_rad", "surge_mps"):
        assert np.array_equal(first.signals[name], again.signals[name]), name
