"""The main job: the eq. 13 MPC flies a plant through a depth change, logged to Rerun.

Usage::

    python experiments/depth_change.py --out runs/depth_change [--force]
        [--plant paper|linearized|mujoco] [--controller mpc|mpc_unconstrained|pid]
        [--duration S] [--seed N] [--scenario experiments/configs/depth_change.toml]
        [--no-comparison] [--headless | --connect [--url URL] | --serve | --save FILE | --stdout]
        [--debug]

The chosen plant (default: the full MuJoCo vehicle) is flown by the controller the scenario
names (default: the constrained MPC built on eq. 13). The same scenario (same seed: same
noise and currents) is also flown on the eq. 13 plant itself, so ``metrics.json`` holds the
mismatch: the MPC's own prediction errors at 1, 10 and p steps, and every metric on both
plants over the same window. ``--scenario RUN/config.toml`` re-flies a run bit for bit.

The run folder is atomic: everything is written into a temporary folder beside ``--out``
and renamed to ``--out`` at the end. An existing ``--out`` is refused unless ``--force``.
A run that fails or is interrupted (Ctrl-C, SIGTERM) leaves ``OUT.incomplete/`` with
everything recorded so far, metrics of the part that ran included. Files: ``metrics.json``,
PNG plots (with ``vehicle_start.png`` and ``vehicle_end.png``: the MuJoCo vehicle rendered
off-screen, where an OpenGL backend works), ``recording.rrd`` (always, also when streaming
live), ``arrays.npz``,
``config.toml``, ``provenance.json`` (with the end status and wall time).

Rerun: the standard script options; without any a viewer is spawned (a viewer that cannot
start is a warning), ``--serve`` serves the web viewer on free ports of 127.0.0.1 until Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from pathlib import Path
from typing import Any, NamedTuple

from auvsim.paths import CONFIG_DIR
from auvsim.cli import (
    ArgumentParser, ExitCode, RunFailed, StopRequest, add_common_args, positive_float, reading_inputs, script_main,
)
from auvsim.config.scenario import CONTROLLER_KINDS, PLANT_KINDS
from auvsim.results.metrics import run_metrics
from auvsim.results.plots import overlay_depth, paper_figures, prediction_figure
from auvsim.results.recording import Recorder, add_rerun_args, live_sink_from_args, track_exaggeration_of
from auvsim.results.run_folder import (
    RunFolder, RunStatus, config_record, config_text, run_status, save_arrays, summary_table, truncate_result,
    write_json,
)
from auvsim.sim.factories import (
    apply_options, build_controller, build_plant, check_duration, controller_bounds_of, load_run_scenario,
    vehicle_drawing,
)
from auvsim.sim.pictures import vehicle_picture
from auvsim.sim.streaming import fly

DEFAULT_SCENARIO = CONFIG_DIR / "depth_change.toml"
#: entity root of the comparison run on the eq. 13 plant (sorts after the main run's "plots")
COMPARISON_PREFIX = "vs_eq13/"

#: option -> (scenario key, argparse attribute): the options that override a scenario key.
#: Add an entry (and its add_argument) to expose another key on the command line.
SCENARIO_OPTIONS: dict[str, tuple[str, str]] = {
    "--duration": ("run.duration_s", "duration"),
    "--plant": ("plant.kind", "plant"),
    "--controller": ("controller.kind", "controller"),
    "--vehicle": ("plant.vehicle", "vehicle"),
}


def build_parser() -> argparse.ArgumentParser:
    """The command line (other options are added here, e.g. by other scripts' parsers)."""
    ap = ArgumentParser(description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, type=Path, help="run folder to create")
    ap.add_argument("--force", action="store_true", help="replace an existing --out when this run completes")
    ap.add_argument("--plant", choices=PLANT_KINDS, default=None,
                    help="plant to fly (default: the scenario's plant.kind)")
    ap.add_argument("--controller", choices=CONTROLLER_KINDS, default=None,
                    help="controller to fly (default: the scenario's controller.kind)")
    ap.add_argument("--duration", type=positive_float("--duration"), default=None,
                    help="simulated time, s (default: the scenario's run.duration_s)")
    ap.add_argument("--vehicle", default=None,
                    help="vehicle to fly (a folder of models/; default: the scenario's plant.vehicle)")
    ap.add_argument("--seed", type=int, default=None, help="seed of sensor noise and water motion "
                    "(default: the scenario file's seed if it is a run's config.toml, else 0)")
    ap.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO,
                    help="scenario TOML, or a run folder's config.toml")
    ap.add_argument("--no-comparison", action="store_true", help="skip the eq. 13 plant comparison run")
    add_rerun_args(ap)
    add_common_args(ap)
    return ap


def main(argv: list[str] | None = None) -> int:
    return script_main(build_parser, run, argv)


def run(args: argparse.Namespace, cmd: list[str]) -> int:
    text_out = sys.stderr if args.stdout else sys.stdout  # --stdout: stdout carries the Rerun stream
    stop = StopRequest()
    with stop.installed():
        # ---- inputs: every error here is one line naming the file or option and key (exit 2)
        RunFolder.check(args.out, args.force)
        inp = _read_inputs(args)
        stop.check()
        kind = inp.scenario.controller.kind
        config = config_record(inp.scenario, {kind: inp.cfg}, {"experiment": "depth_change", "seed": inp.seed})
        folder = RunFolder(args.out, args.force)
        results: dict[str, Any] = {}
        status, error = RunStatus.FAILED, None
        recorder = None
        summary = ""
        try:
            folder.start(config, inp.seed, cmd)
            recorder = _recorder(args, folder.path, inp, kind)
            _log_start(recorder, config, inp, kind)
            status, error = _fly_main(inp, recorder, folder.path, stop, results)
            if inp.reference is not None and status is not RunStatus.FAILED:
                _fly_comparison(inp, recorder, stop, results)
        except KeyboardInterrupt as exc:
            status, error = RunStatus.INTERRUPTED, f"interrupted ({getattr(exc, 'signal_name', 'SIGINT')})"
            _keep_partial(results, exc, COMPARISON_PREFIX)
        except RunFailed as exc:
            status, error = RunStatus.FAILED, str(exc)
            _keep_partial(results, exc, COMPARISON_PREFIX)
        except Exception as exc:  # a bug: the folder still ends as OUT.incomplete, with the traceback
            status, error = RunStatus.FAILED, f"{type(exc).__name__}: {exc}"
            _keep_partial(results, exc, COMPARISON_PREFIX)
            (folder.path / "traceback.txt").write_text(traceback.format_exc())
        finally:
            status, error = _close_recording(recorder, status, error)
            summary, status, error = _outputs_of(results, folder.path, inp, kind, status, error)
            final = folder.finish(status, error=error)
        _report(text_out, summary, status, final, error)
        if recorder is not None:  # None: the recording could not be started (named above)
            _serve_then_shut_down(recorder, status, stop)
    return {RunStatus.COMPLETED: ExitCode.OK, RunStatus.DIVERGED: ExitCode.DIVERGED,
            RunStatus.INTERRUPTED: ExitCode.INTERRUPTED}.get(status, ExitCode.FAILED)


class _Inputs(NamedTuple):
    """What a run needs, read and checked before anything is written (a named tuple, not a
    dataclass: the script also runs when loaded without a ``sys.modules`` entry).

    ``reference``: (scenario, plant, controller) of the comparison run on the eq. 13 plant,
    None when it is not flown (``--no-comparison``, or the plant is eq. 13 itself).
    """

    scenario: Any
    seed: int
    controller: Any
    cfg: Any
    bounds: Any
    plant: Any
    drawing: Any
    reference: tuple[Any, Any, Any] | None


def _read_inputs(args: argparse.Namespace) -> _Inputs:
    """The scenario with the options applied, the seed, controller, plant and comparison run;
    every error is one line naming the file or option and key."""
    with reading_inputs():
        scenario, file_seed = load_run_scenario(args.scenario)
        seed = args.seed if args.seed is not None else (file_seed if file_seed is not None else 0)
        scenario = apply_options(scenario, {o: getattr(args, a) for o, (_, a) in SCENARIO_OPTIONS.items()},
                                 {o: k for o, (k, _) in SCENARIO_OPTIONS.items()})
        controller = build_controller(scenario)
        check_duration(scenario, controller.Ts, "--duration" if args.duration is not None else None)
        cfg, bounds = controller_bounds_of(scenario, controller)
        plant = build_plant(scenario)
        reference = None
        if not args.no_comparison and plant.name != "paper":
            ref_scenario = scenario.with_values({"plant.kind": "paper"})
            reference = (ref_scenario, build_plant(ref_scenario), build_controller(scenario))
        drawing = vehicle_drawing(getattr(scenario.plant, "vehicle", None))
    return _Inputs(scenario, seed, controller, cfg, bounds, plant, drawing, reference)


def _recorder(args: argparse.Namespace, out: Path, inp: _Inputs, kind: str) -> Recorder:
    """The run's recording (the main run and, when flown, the comparison run)."""
    labels = {"": inp.plant.name}
    if inp.reference is not None:
        labels[COMPARISON_PREFIX] = "eq. 13"
    scenario = inp.scenario
    return Recorder(
        out / "recording.rrd", prefixes=list(labels), labels=labels,
        live=live_sink_from_args(args), save=args.save,
        recording_name=f"depth_change: {kind} on {inp.plant.name}, {scenario.name}, seed {inp.seed}",
        properties={"plant": inp.plant.name, "controller": kind, "scenario": scenario.name,
                    "scenario_file": scenario.source, "seed": inp.seed, "out": str(args.out)},
        duration_s=scenario.run.duration_s, first_manoeuvre_s=scenario.reference.first_manoeuvre_s,
        track_exaggeration=track_exaggeration_of(scenario))


def _log_start(recorder: Recorder, config: dict[str, Any], inp: _Inputs, kind: str) -> None:
    """The web viewer's address, the configuration and the vehicle's static drawing."""
    if recorder.web_url:
        print(f"web viewer: {recorder.web_url}", file=sys.stderr, flush=True)
    recorder.log_config(config_text(config), about=_about(inp.scenario, inp.plant.name, kind, inp.seed))
    recorder.log_static(inp.drawing, inp.bounds)


def _fly_main(inp: _Inputs, recorder: Recorder, out: Path, stop: StopRequest,
              results: dict[str, Any]) -> tuple[RunStatus, str | None]:
    """Fly the main run into ``results[""]`` between the vehicle's start and end pictures;
    (its status, its error)."""
    vehicle_picture(inp.plant, out / "vehicle_start.png", start_of=(inp.scenario, inp.controller.Ts))
    results[""] = fly(inp.scenario, inp.plant, inp.controller, inp.seed, recorder, stop=stop)
    vehicle_picture(inp.plant, out / "vehicle_end.png")
    return run_status(results[""]), results[""].error


def _fly_comparison(inp: _Inputs, recorder: Recorder, stop: StopRequest, results: dict[str, Any]) -> None:
    """Fly the same scenario and seed on the eq. 13 plant into ``results[COMPARISON_PREFIX]``."""
    assert inp.reference is not None
    stop.check()
    ref_scenario, ref_plant, ref_controller = inp.reference
    recorder.log_static(inp.drawing, inp.bounds, prefix=COMPARISON_PREFIX)
    results[COMPARISON_PREFIX] = fly(ref_scenario, ref_plant, ref_controller, inp.seed, recorder,
                                     prefix=COMPARISON_PREFIX, stop=stop)


def _close_recording(recorder: Recorder | None, status: RunStatus,
                     error: str | None) -> tuple[RunStatus, str | None]:
    """Close the recording (when started); a failure to finish it fails the run."""
    try:
        if recorder is not None:
            recorder.close()
    except RunFailed as exc:
        return RunStatus.FAILED, str(exc)
    return status, error


def _outputs_of(results: dict[str, Any], out: Path, inp: _Inputs, kind: str, status: RunStatus,
                error: str | None) -> tuple[str, RunStatus, str | None]:
    """(printed summary, status, error) after writing the outputs of whatever ran; a write
    failure is reported unless the run had already failed with its own error."""
    try:
        summary = _write_outputs(results, out, inp.plant.name, kind, status, inp.bounds, inp.scenario, inp.seed,
                                 inp.controller)
    except OSError as exc:  # the first failure (e.g. the recording's full disk) is the one reported
        if status is not RunStatus.FAILED or error is None:
            status, error = RunStatus.FAILED, f"{exc.filename or out}: {exc.strerror}"
        return "", status, error
    return summary, status, error


def _report(text_out: Any, summary: str, status: RunStatus, final: Path, error: str | None) -> None:
    if summary:
        print(summary, file=text_out)
    print(f"{status.value}: wrote {final}" + (f" ({error})" if error else ""), file=text_out)


def _serve_then_shut_down(recorder: Recorder, status: RunStatus, stop: StopRequest) -> None:
    """Serve the web viewer until Ctrl-C after a completed run (when serving), then stop the
    recording's viewer or server (a completed run keeps a spawned viewer)."""
    if status is RunStatus.COMPLETED and recorder.web_url:
        print("serving the web viewer until Ctrl-C", file=sys.stderr, flush=True)
        recorder.wait_serving(stop)
    recorder.shutdown(keep_viewer=status is RunStatus.COMPLETED)


def _write_outputs(results: dict[str, Any], out: Path, plant: str, kind: str, status: Any, bounds: Any,
                   scenario: Any, seed: int, controller: Any) -> str:
    """metrics.json, arrays.npz and the PNGs of whatever ran; returns the printed summary."""
    main = results.get("")
    if main is None:
        return ""
    metrics: dict[str, Any] = {"plant": plant, "controller": kind, "status": status.value,
                               "metrics": run_metrics(main, bounds)}
    ref = results.get(COMPARISON_PREFIX)
    if ref is not None:
        ref_w = truncate_result(ref, main.n_samples)  # the same window as the main run
        metrics["comparison_window_s"] = main.n_samples * main.Ts
        metrics["paper_plant_metrics"] = run_metrics(ref_w, bounds)
        metrics["mismatch"] = _mismatch(metrics["metrics"], metrics["paper_plant_metrics"])
    write_json(out / "metrics.json", metrics)
    save_arrays(out / "arrays.npz", main)
    _figures(main, ref, plant, out, bounds)
    return _summary(metrics, kind, plant, scenario, seed, bounds, controller)


def _keep_partial(results: dict[str, Any], exc: BaseException, comparison: str) -> None:
    """Keep the samples an exception carries (the run it interrupted)."""
    partial = getattr(exc, "result", None)
    if partial is None:
        return
    key = "" if "" not in results else comparison
    results.setdefault(key, partial)


def _figures(main: Any, ref: Any, plant_name: str, out: Path, bounds: Any) -> None:
    runs = {f"{plant_name} plant": main}
    if ref is not None:
        runs["eq. 13 plant"] = truncate_result(ref, main.n_samples) if main.error else ref
    paper_figures(runs, out, bounds)
    if main.n_samples:
        prediction_figure(main, out)
    overlay_depth(runs, out / "depth_overlay.png")


def _about(scenario: Any, plant: str, kind: str, seed: int) -> str:
    controller = {"mpc": "the constrained MPC on eq. 13", "mpc_unconstrained": "the unconstrained MPC on eq. 13",
                  "pid": "the cascaded PID baseline"}.get(kind, kind)
    steps = ", ".join(f"{d:g} m at {t:g} s" for t, d in scenario.reference.steps)
    return (f"# depth_change: {controller} flies the {plant} plant\n\n"
            f"Scenario `{scenario.name}` ({scenario.source}), seed {seed}, {scenario.run.duration_s:g} s; "
            f"start level at {scenario.reference.initial_depth_m:g} m, reference steps: {steps or 'none'}.")


def _summary(metrics: dict, kind: str, plant: str, scenario: Any, seed: int, bounds: Any, controller: Any) -> str:
    m = metrics["metrics"]
    cols = {f"{plant} plant": m}
    if "paper_plant_metrics" in metrics:
        cols["eq. 13 plant"] = metrics["paper_plant_metrics"]
    model_error = None
    if kind != "pid":
        p = int(controller.config.p)
        model_error = {f"depth {j}-step [m]": m.get(f"model_replay_rms_depth_{j}_step_m")
                       for j in sorted({1, min(10, p), p}) if m.get(f"model_replay_rms_depth_{j}_step_m") is not None}
    head = (f"depth_change: controller {kind}, plant {plant}, scenario {scenario.name} ({scenario.source}), "
            f"seed {seed}, {m['duration_s']:.1f} of {scenario.run.duration_s:g} s flown")
    return head + "\n" + summary_table(cols, bounds, metrics.get("comparison_window_s"), model_error)


def _mismatch(m_plant: dict, m_paper: dict) -> dict:
    """Mismatch figures: the MPC's prediction errors on the plant, and metric differences."""
    prefixes = ("prediction_rms_", "model_replay_rms_")
    out = {k: v for k, v in m_plant.items() if k.startswith(prefixes)}
    for k, v in m_paper.items():
        if k.startswith(prefixes):
            out[f"paper_{k}"] = v
    for k in ("iae_depth", "max_abs_depth_error_m", "overshoot_m", "max_abs_theta_rad", "max_abs_delta_rad"):
        a, b = m_plant.get(k), m_paper.get(k)
        if isinstance(a, float) and isinstance(b, float):
            out[f"{k}_plant_minus_paper"] = a - b
    return out


if __name__ == "__main__":
    raise SystemExit(main())
