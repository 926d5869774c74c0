"""Calibrate the vehicle's physical parameters so its linearisation at U = 5 m/s comes as
close to the paper's eq. 13 as plausible physics allows, and measure what is left.

    python experiments/calibrate_vehicle.py --out runs/calibration [--config FILE.toml]
        [--starts 8] [--seed 0] [--pole-weight 1] [--io-weight 4] [--skip-offnominal]

Settings: ``experiments/configs/calibrate_vehicle.toml`` (the options override its keys).
The study (``auvsim.plant.calibration.study``): 1. the bounded fit over the physical
parameters of ``CALIBRATION_PARAMETERS``, with alternatives and the best fit at fixed
lengths; 2. the best design written into a copy of ``models/auv_ellipsoid/auv.xml`` by
MjSpec (``model/``), compiled, trimmed and linearised in MuJoCo; 3. the force derivatives
eq. 13 demands of the vehicle's mass matrix; 4. the off-nominal mismatch (speed 3-7 m/s,
pitch offset, buoyancy offset).

Outputs: ``report.md``, ``calibration.json``, ``offnominal.json``, ``fit.png``,
``offnominal.png``, ``model/``, ``config.toml``, ``provenance.json``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from auvsim.paths import CONFIG_DIR
from auvsim.cli import ArgumentParser
from auvsim.config.script_config import load_script_config
from auvsim.plant.calibration.study import CalibrationStudyConfig, run_calibration_study
from auvsim.results.model_reports import write_calibration_study
from auvsim.results.provenance import write_provenance

DEFAULT_CONFIG = CONFIG_DIR / "calibrate_vehicle.toml"

#: option -> key of the configuration file
OPTION_KEYS = {"--starts": "starts", "--seed": "seed", "--pole-weight": "pole_weight",
               "--io-weight": "io_weight", "--skip-offnominal": "offnominal"}


def _parse(argv: list[str] | None):
    p = ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="settings TOML (default: %(default)s)")
    p.add_argument("--starts", type=int, default=None, help="multi-start count of the fit")
    p.add_argument("--seed", type=int, default=None, help="seed of the multi-start draws")
    p.add_argument("--pole-weight", type=float, default=None,
                   help="weight of the characteristic-polynomial residuals")
    p.add_argument("--io-weight", type=float, default=None, help="weight of the frequency-response residuals")
    p.add_argument("--skip-offnominal", action="store_const", const=False, default=None,
                   help="fit and confirmation only")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)

    options = {"--starts": args.starts, "--seed": args.seed, "--pole-weight": args.pole_weight,
               "--io-weight": args.io_weight, "--skip-offnominal": args.skip_offnominal}
    cfg = load_script_config(CalibrationStudyConfig, args.config, options, OPTION_KEYS)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    study = run_calibration_study(cfg, out / "model")
    write_calibration_study(study, out)
    write_provenance(out, cfg.provenance_record(study.baseline_scene), seed=cfg.seed, argv=sys.argv)
    print(f"wrote {out / 'report.md'}")
    return 0


if __name__ == "__main__":
    from auvsim.cli import guarded  # one-line errors naming the option or file, exit codes, --debug

    raise SystemExit(guarded(main))
