"""Compare the MuJoCo vehicle's linearisation at trim with the paper's eq. 13.

    python experiments/compare_linearization.py --out runs/compare [--config FILE.toml]
        [--speed 5.0] [--depth 20.0] [--vehicle NAME | --scene SCENE.xml]
        [--step-rad 0.005] [--step-duration 20]

Settings: ``experiments/configs/compare_linearization.toml`` (the options override its keys).
Writes into ``--out``: ``report.md`` (tables: A and B entry by entry with relative
differences, poles, zeros, steady-state gains, the linearisation cross-checks),
``matrices.json``, ``bode_z.png``, ``bode_theta.png``, ``step.png``, ``config.toml`` and
``provenance.json``.

Models compared (``auvsim.plant.linearization_study``): eq. 13 as printed (U = 5 m/s; at
another ``--speed`` also eq. 13 carried to that speed through eq. 5's structure), the
vehicle's linearisation (continuous Jacobian of MuJoCo's dynamics, plane angle as input, see
``auvsim.plant.linearize``), and the closed-form model of ``auvsim.plant.calibration`` for the same
compiled vehicle (a consistency check; ellipsoid fluid model only).
"""

from __future__ import annotations

import sys
from pathlib import Path

from auvsim.paths import CONFIG_DIR
from auvsim.cli import ArgumentParser
from auvsim.config.script_config import load_script_config
from auvsim.plant.linearization_study import ComparisonConfig, compare_with_eq13, load_vehicle, provenance_record
from auvsim.results.model_reports import write_comparison
from auvsim.results.provenance import write_provenance

DEFAULT_CONFIG = CONFIG_DIR / "compare_linearization.toml"

#: option -> key of the configuration file
OPTION_KEYS = {"--speed": "speed_mps", "--depth": "depth_m", "--vehicle": "vehicle", "--scene": "scene",
               "--step-rad": "step_rad", "--step-duration": "step_duration_s"}


def _parse(argv: list[str] | None):
    p = ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="settings TOML (default: %(default)s)")
    p.add_argument("--speed", type=float, default=None, help="trim speed U, m/s")
    p.add_argument("--depth", type=float, default=None, help="trim depth, m (> 1: the hull submerged)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--vehicle", default=None, help="vehicle name (a folder of models/; default: the default vehicle)")
    g.add_argument("--scene", default=None, help="scene MJCF of a vehicle outside models/")
    p.add_argument("--step-rad", type=float, default=None, help="plane step for the step-response figure, rad")
    p.add_argument("--step-duration", type=float, default=None, help="step response length, s")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)

    options = {"--speed": args.speed, "--depth": args.depth, "--vehicle": args.vehicle, "--scene": args.scene,
               "--step-rad": args.step_rad, "--step-duration": args.step_duration}
    cfg = load_script_config(ComparisonConfig, args.config, options, OPTION_KEYS)
    vehicle = load_vehicle(cfg)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    comparison = compare_with_eq13(vehicle, cfg)
    write_comparison(comparison, out)
    write_provenance(out, provenance_record(comparison), seed=None, argv=sys.argv)
    print(f"wrote {out / 'report.md'}")
    return 0


if __name__ == "__main__":
    from auvsim.cli import guarded  # one-line errors naming the option or file, exit codes, --debug

    raise SystemExit(guarded(main))
