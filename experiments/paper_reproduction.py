"""The paper's simulation: the eq. 13 MPC on the eq. 13 plant, unconstrained and constrained.

Usage::

    python experiments/paper_reproduction.py --out runs/paper [--force] [--duration S] [--seed N]
        [--scenario experiments/configs/paper_reproduction.toml] [--controller-config FILE]
        [--headless | --serve | ...] [--debug]

Writes to ``--out``: figures 5-10 as PNGs (bounds labelled hard or soft), the plane rate
with its bounds and the slack epsilon, ``metrics.json`` (per controller variant),
``recording.rrd`` (both variants on one timeline), ``arrays_<variant>.npz``, ``config.toml``
and ``provenance.json``. Both variants see the same noise realisation (same seed). The run
folder is atomic and refused if it exists (``--force`` replaces it), as in depth_change.py.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from auvsim.paths import CONFIG_DIR
from auvsim.cli import (
    ArgumentParser, ExitCode, RunFailed, StopRequest, add_common_args, positive_float, reading_inputs, script_main,
)
from auvsim.config.scenario import load_scenario
from auvsim.results.metrics import bound_chatter, run_metrics
from auvsim.results.plots import paper_figures, prediction_figure
from auvsim.results.recording import Recorder, add_rerun_args, live_sink_from_args, track_exaggeration_of
from auvsim.results.run_folder import (
    RunFolder, RunStatus, config_record, config_text, run_status, save_arrays, summary_table, write_json,
)
from auvsim.sim.factories import (
    apply_options, build_controller, check_duration, controller_bounds, controller_config, paper_plant,
    vehicle_drawing,
)
from auvsim.sim.streaming import fly

DEFAULT_SCENARIO = CONFIG_DIR / "paper_reproduction.toml"

#: variant name -> (controller kind, controller.toml table)
VARIANTS: dict[str, tuple[str, str]] = {
    "unconstrained": ("mpc_unconstrained", "unconstrained"),
    "constrained": ("mpc", "constrained"),
}


def bound_kinds(cfg) -> dict[str, str]:
    """"hard" or "soft" for the plane, plane-rate and pitch bounds of an MPCConfig (an ECR
    of 0 on both sides = hard; pitch is output 1 of (z, theta))."""
    def kind(lo: str, hi: str, j: int | None = None) -> str:
        e = np.concatenate([np.ravel(np.atleast_2d(getattr(cfg, n))[..., j] if j is not None
                                     else getattr(cfg, n)) for n in (lo, hi)])
        return "hard" if np.all(e == 0) else "soft"

    return {"delta": kind("u_min_ecr", "u_max_ecr"), "delta_rate": kind("rate_min_ecr", "rate_max_ecr"),
            "theta": kind("y_min_ecr", "y_max_ecr", 1 if np.ndim(cfg.y_min_ecr) else None)}


def build_parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, type=Path, help="run folder to create")
    ap.add_argument("--force", action="store_true", help="replace an existing --out when this run completes")
    ap.add_argument("--duration", type=positive_float("--duration"), default=None,
                    help="simulated time, s (default: scenario's)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the noise n(t)")
    ap.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO, help="scenario TOML")
    ap.add_argument("--controller-config", default=None, metavar="FILE",
                    help="controller file for both variants (scenario key controller.config, e.g. "
                         "controller_no_bound_chatter.toml: no plane chatter on the soft pitch bound)")
    add_rerun_args(ap)
    add_common_args(ap)
    return ap


def main(argv: list[str] | None = None) -> int:
    return script_main(build_parser, run, argv)


def run(args: argparse.Namespace, cmd: list[str]) -> int:
    text_out = sys.stderr if args.stdout else sys.stdout  # --stdout: stdout carries the Rerun stream
    RunFolder.check(args.out, args.force)
    scenario, configs, controllers, drawing = _inputs(args)
    config = config_record(scenario, configs, {"experiment": "paper_reproduction", "seed": args.seed})
    folder = RunFolder(args.out, args.force)
    folder.start(config, args.seed, cmd)

    # the constrained MPC (the paper's point) is the main run: first in every legend
    order = ["constrained", "unconstrained"]
    prefixes = {name: f"{name}/" for name in order}
    recorder = _recorder(args, folder.path, scenario, order, prefixes, config)
    results: dict[str, Any] = {}
    bounds: dict[str, Any] = {}
    stop = StopRequest()
    with stop.installed():
        status, error = _fly_variants(scenario, controllers, configs, drawing, recorder, order, prefixes, args.seed,
                                      stop, results, bounds)
        try:
            recorder.close()
        except RunFailed as exc:
            status, error = RunStatus.FAILED, str(exc)
        metrics, chatter = _metrics(results, bounds, scenario.reference.steps)
        status, error = _write_outputs(folder.path, results, metrics, bounds, configs, status, error)
        final = folder.finish(status, error=error)
    if metrics:
        _print_summary(text_out, scenario, args.seed, metrics, bounds, chatter, order)
    print(f"{status.value}: wrote {final}" + (f" ({error})" if error else ""), file=text_out)
    if status is RunStatus.COMPLETED and recorder.web_url:
        print("serving the web viewer until Ctrl-C", file=sys.stderr, flush=True)
        with stop.installed():
            recorder.wait_serving(stop)
    recorder.shutdown(keep_viewer=status is RunStatus.COMPLETED)
    return {RunStatus.COMPLETED: ExitCode.OK, RunStatus.DIVERGED: ExitCode.DIVERGED,
            RunStatus.INTERRUPTED: ExitCode.INTERRUPTED}.get(status, ExitCode.FAILED)


def _inputs(args: argparse.Namespace) -> tuple[Any, dict[str, Any], dict[str, Any], Any]:
    """(scenario with the options applied, MPC config and controller of each variant, the
    vehicle drawing); every error is one line naming the file or option and key."""
    with reading_inputs():
        scenario = load_scenario(args.scenario)
        scenario = apply_options(scenario, {"--duration": args.duration, "--controller-config": args.controller_config},
                                 {"--duration": "run.duration_s", "--controller-config": "controller.config"})
        configs = {name: controller_config(scenario, table) for name, (_, table) in VARIANTS.items()}
        controllers = {name: build_controller(scenario, kind=kind, variant=table)
                       for name, (kind, table) in VARIANTS.items()}
        for c in controllers.values():
            check_duration(scenario, c.Ts, "--duration" if args.duration is not None else None)
        drawing = vehicle_drawing()  # the default vehicle's shape, posed by the linear plant's state
    return scenario, configs, controllers, drawing


def _recorder(args: argparse.Namespace, out: Path, scenario: Any, order: list[str], prefixes: dict[str, str],
              config: dict[str, Any]) -> Recorder:
    """The recording of both variants on one timeline, its configuration logged."""
    recorder = Recorder(
        out / "recording.rrd", prefixes=list(prefixes.values()),
        labels={f"{n}/": f"{n} MPC" for n in order}, live=live_sink_from_args(args), save=args.save,
        recording_name=f"paper_reproduction: eq. 13 MPC on eq. 13, {scenario.name}, seed {args.seed}",
        properties={"plant": "paper", "controller": "mpc (constrained, unconstrained)", "scenario": scenario.name,
                    "scenario_file": scenario.source, "seed": args.seed, "out": str(args.out)},
        duration_s=scenario.run.duration_s, first_manoeuvre_s=scenario.reference.first_manoeuvre_s,
        track_exaggeration=track_exaggeration_of(scenario))
    if recorder.web_url:
        print(f"web viewer: {recorder.web_url}", file=sys.stderr, flush=True)
    recorder.log_config(config_text(config), about="# paper_reproduction: eq. 13 MPC on the eq. 13 plant\n\n"
                        "The constrained and the unconstrained MPC on the same noise realisation.")
    return recorder


def _fly_variants(scenario: Any, controllers: dict[str, Any], configs: dict[str, Any], drawing: Any,
                  recorder: Recorder, order: list[str], prefixes: dict[str, str], seed: int, stop: StopRequest,
                  results: dict[str, Any], bounds: dict[str, Any]) -> tuple[RunStatus, str | None]:
    """Fly each variant in ``order`` on the eq. 13 plant into ``results`` (its bounds into
    ``bounds``); (status, error). An interrupted run keeps the samples it flew."""
    try:
        for name in order:
            bounds[name] = controller_bounds(configs[name], tuple(controllers[name].model.output_names))
            recorder.log_static(drawing, bounds[name], prefix=prefixes[name])
        for name in order:
            results[name] = fly(scenario, paper_plant(), controllers[name], seed, recorder,
                                prefix=prefixes[name], stop=stop)
            stop.check()
        bad = [r for r in results.values() if r.error]
        return (run_status(bad[0]) if bad else RunStatus.COMPLETED), (bad[0].error if bad else None)
    except KeyboardInterrupt as exc:
        if getattr(exc, "result", None) is not None:
            results[next(n for n in order if n not in results)] = exc.result
        return RunStatus.INTERRUPTED, f"interrupted ({getattr(exc, 'signal_name', 'SIGINT')})"
    except RunFailed as exc:
        return RunStatus.FAILED, str(exc)


def _metrics(results: dict[str, Any], bounds: dict[str, Any],
             steps: Any) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """(metrics.json's content: each variant's metrics and, when both flew with a pitch
    bound, the plane chatter on it; that chatter or None)."""
    metrics: dict[str, Any] = {name: run_metrics(results[name], bounds[name]) for name in VARIANTS if name in results}
    chatter = None
    if bounds.get("constrained") is not None and bounds["constrained"].theta_rad is not None \
            and all(n in results for n in VARIANTS):
        # the dive that drives pitch onto its bound: the last reference step
        t_dive = steps[-1][0] if steps else 0.0
        chatter = bound_chatter(results["constrained"], results["unconstrained"],
                                bounds["constrained"].theta_rad, t_from=t_dive)
        metrics["bound_chatter"] = chatter
    return metrics, chatter


def _write_outputs(out: Path, results: dict[str, Any], metrics: dict[str, Any], bounds: dict[str, Any],
                   configs: dict[str, Any], status: RunStatus, error: str | None) -> tuple[RunStatus, str | None]:
    """arrays_<variant>.npz, metrics.json and the figures of whatever flew; (status, error)
    with a write failure reported unless the run had already failed with its own error."""
    try:
        for name, result in results.items():
            save_arrays(out / f"arrays_{name}.npz", result)
        write_json(out / "metrics.json", metrics)
        if results:
            paper_figures({n: results[n] for n in VARIANTS if n in results}, out, bounds["constrained"],
                          bound_kinds(configs["constrained"]))
        if "constrained" in results:
            prediction_figure(results["constrained"], out)
    except OSError as exc:  # the first failure (e.g. the recording's full disk) is the one reported
        if status is not RunStatus.FAILED or error is None:
            return RunStatus.FAILED, f"{exc.filename or out}: {exc.strerror}"
    return status, error


def _print_summary(text_out: Any, scenario: Any, seed: int, metrics: dict[str, Any], bounds: dict[str, Any],
                   chatter: dict[str, Any] | None, order: list[str]) -> None:
    """The metrics of both variants side by side, and the plane chatter on the pitch bound."""
    print(f"paper_reproduction: eq. 13 MPC on the eq. 13 plant, scenario {scenario.name} ({scenario.source}), "
          f"seed {seed}", file=text_out)
    print(summary_table({n: metrics[n] for n in order if n in metrics}, bounds["constrained"]), file=text_out)
    if chatter is not None and chatter["n_samples"]:
        print(f"pitch bound {chatter['window_s']} s: plane-rate sign changes "
              f"{chatter['constrained']['rate_sign_changes']} vs {chatter['unconstrained']['rate_sign_changes']} "
              f"(ratio {chatter['sign_change_ratio']:.2f}), total variation "
              f"{chatter['constrained']['total_variation_rad']:.3f} vs "
              f"{chatter['unconstrained']['total_variation_rad']:.3f} rad "
              f"(ratio {chatter['total_variation_ratio']:.2f}); target <= 1.5 in both", file=text_out)


if __name__ == "__main__":
    raise SystemExit(main())
