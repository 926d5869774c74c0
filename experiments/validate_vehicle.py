"""Validate a shipped vehicle against closed forms and its published references.

    python experiments/validate_vehicle.py --vehicle NAME --out DIR

Writes into ``--out``: ``validation.json`` (keys ``derivatives`` [{name, value, reference,
source}], ``step_response`` {depth_change_m, pitch_max_rad, speed_min_mps,
reference_depth_change_m, ...}, ``surface`` {draft_m, draft_expected_m,
pitch_stiffness_Nm_per_rad, pitch_stiffness_expected_Nm_per_rad, ...},
``wave_following_ratio``, ``propulsion`` {...}), ``report.md``, the figures
``surface.png``, ``wave_following.png``, ``propulsion.png``, ``derivatives.png``,
``step_response.png``, ``config.toml`` and ``provenance.json``.  What each check measures and against what:
``auvsim.plant.checks.validation`` and ``auvsim.plant.checks.physics_checks``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from auvsim.plant.checks.validation_report import validate_vehicle, write_validation
from auvsim.plant.vehicles import vehicle_names
from auvsim.results.provenance import write_provenance


def _parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--vehicle", required=True, help=f"vehicle name ({', '.join(vehicle_names())})")
    p.add_argument("--out", required=True, help="output folder")
    a = p.parse_args(argv)
    if a.vehicle not in vehicle_names():
        p.error(f"--vehicle {a.vehicle!r}: unknown (shipped: {', '.join(vehicle_names())})")
    return a


def main(argv: list[str] | None = None) -> int:
    a = _parse(argv)

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    result = validate_vehicle(a.vehicle)
    paths = write_validation(result, out)
    write_provenance(out, {"vehicle": a.vehicle, "checks": result.settings}, seed=None,
                     argv=None if argv is None else ["experiments/validate_vehicle.py", *argv])
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
