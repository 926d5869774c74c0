"""Derive the default vehicle's eq.-13 numbers (models/auv/) and print them.

    python experiments/derive_default_vehicle.py [--config FILE.toml] [--speed 5.0]

Settings: ``experiments/configs/derive_default_vehicle.toml`` (``--speed`` overrides its key).
Compiles models/auv (MjSpec), iterates the plane position and CG height (which change the
rigid-body mass matrix) with ``auvsim.plant.eq13_design.derive_default_vehicle`` until they settle,
and prints the values that models/auv/auv.xml and hydro.toml must hold, with the implied
physical quantities.  It does not edit the files (one source of truth: the model files;
tests/test_maneuvering.py checks them against eq. 13, tests/test_calibration.py that they
are this derivation's fixed point).
"""

from __future__ import annotations

from pathlib import Path

from auvsim.paths import CONFIG_DIR
from auvsim.cli import ArgumentParser
from auvsim.config.script_config import load_script_config
from auvsim.plant.eq13_design import DerivationConfig, derivation_report, derive_default_vehicle

DEFAULT_CONFIG = CONFIG_DIR / "derive_default_vehicle.toml"


def main(argv: list[str] | None = None) -> int:
    ap = ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="settings TOML (default: %(default)s)")
    ap.add_argument("--speed", type=float, default=None, help="U, m/s")
    args = ap.parse_args(argv)
    cfg = load_script_config(DerivationConfig, args.config, {"--speed": args.speed}, {"--speed": "speed_mps"})
    print(derivation_report(derive_default_vehicle(cfg.speed_mps, cfg.vehicle)))
    return 0


if __name__ == "__main__":
    from auvsim.cli import guarded  # one-line errors naming the option or file, exit codes, --debug

    raise SystemExit(guarded(main))
