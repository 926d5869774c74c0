"""Behaviour identity: fly the shipped experiments and studies, and compare two checkouts bit for bit.

Usage::

    python benchmarks/metrics_identity.py --out DIR [--quick]     # fly everything into DIR
    python benchmarks/metrics_identity.py --compare DIR_A DIR_B [--rtol R]   # exit 0 only if identical

``--out`` runs, through their command lines (the stable interface that survives a reshaped
package), every experiment script the project ships on its default configuration:

- ``depth_change.py`` on each plant (paper, linearized, mujoco) with each controller (mpc,
  mpc_unconstrained, pid), 60 s each (``--quick``: 20 s), and once at its full default length;
- ``paper_reproduction.py``, both variants;
- ``validate_vehicle.py`` for every vehicle folder of ``models/``;
- ``mismatch_sweep.py`` on the smoke study (its tables and per-run records).

``--compare`` reads every ``.json``, ``.csv`` and ``.npz`` the two folders hold and compares
each number exactly (NaN equals NaN). Values that measure the machine rather than the model
(wall and solve times, timestamps, host, paths, git revision, package versions) are skipped;
the pattern is ``VOLATILE`` below. A reshaped code base is behaviour-identical when this exits 0.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ROOT / "experiments"
#: keys, columns and array names that measure the machine or the checkout, not the model
VOLATILE = re.compile(
    r"(^|_)(wall|cpu|worker|elapsed|timestamp|started|finished|host|pid|path|dir|cwd|git|version|"
    r"versions|python|platform|created|command|argv|url|digest|revision|eta|id|fingerprint|hash)(_|$)"
    r"|solve_time|step_ms|time_ms",
    re.IGNORECASE,
)
#: files that describe the run's provenance rather than its results
SKIP_FILES = {"provenance.json", "version.json"}


def _run(label: str, args: list[str]) -> None:
    env = dict(os.environ, MUJOCO_GL="disable")
    print(f"[{label}] {' '.join(args)}", flush=True)
    proc = subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{label}: exit {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")


def fly(out: Path, quick: bool) -> None:
    """Run every shipped experiment into ``out`` (created; must not exist)."""
    out.mkdir(parents=True, exist_ok=False)
    duration = "20" if quick else "60"
    dc = str(EXPERIMENTS / "depth_change.py")
    for plant in ("paper", "linearized", "mujoco"):
        for controller in ("mpc", "mpc_unconstrained", "pid"):
            _run(f"depth_change {plant}/{controller}",
                 [dc, "--out", str(out / f"depth_change_{plant}_{controller}"), "--plant", plant,
                  "--controller", controller, "--duration", duration, "--headless"])
    _run("depth_change default", [dc, "--out", str(out / "depth_change_default"), "--headless"])
    _run("paper_reproduction", [str(EXPERIMENTS / "paper_reproduction.py"), "--out", str(out / "paper"),
                                "--headless"])
    for vehicle in sorted(p.name for p in (ROOT / "models").iterdir() if (p / "hydro.toml").is_file()):
        _run(f"validate_vehicle {vehicle}", [str(EXPERIMENTS / "validate_vehicle.py"), "--vehicle", vehicle,
                                             "--out", str(out / f"validate_{vehicle}")])
    _run("mismatch_sweep smoke", [str(EXPERIMENTS / "mismatch_sweep.py"), "--config",
                                  str(EXPERIMENTS / "configs" / "studies" / "smoke.toml"),
                                  "--out", str(out / "sweep_smoke"), "--workers", "2", "--no-progress"])


def _flatten(value, prefix: str, into: dict) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            if not VOLATILE.search(str(k)):
                _flatten(v, f"{prefix}.{k}", into)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _flatten(v, f"{prefix}[{i}]", into)
    else:
        into[prefix] = value


def _run_key(record: dict) -> str:
    """A study record's identity by content: plant, controller, overrides and seed."""
    what = {k: record.get(k) for k in ("plant", "controller", "overrides", "seed", "tags")}
    return json.dumps(what, sort_keys=True) if any(v is not None for v in what.values()) else str(record.get("id"))


def collect(folder: Path) -> dict[str, object]:
    """Every result value under ``folder``: ``{relative/file:key -> value or ndarray}``."""
    values: dict[str, object] = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file() and path.name not in SKIP_FILES:
            _collect_file(path, path.relative_to(folder).as_posix(), values)
    return values


def _collect_file(path: Path, rel: str, values: dict[str, object]) -> None:
    """The values of one ``.json``, ``.jsonl``, ``.csv`` or ``.npz`` file (others hold none)."""
    if path.suffix == ".json":
        _flatten(json.loads(path.read_text()), rel, values)
    elif path.suffix == ".jsonl":
        _collect_records(path, rel, values)
    elif path.suffix == ".csv":
        _collect_csv(path, rel, values)
    elif path.suffix == ".npz":
        _collect_npz(path, rel, values)


def _collect_records(path: Path, rel: str, values: dict[str, object]) -> None:
    """A study's records arrive in completion order: key each by what the run is (plant,
    controller, overrides, seed), not by its id, which hashes the code's own files."""
    for i, line in enumerate(path.read_text().splitlines()):
        if line.strip():
            record = json.loads(line)
            key = _run_key(record) if isinstance(record, dict) else str(i)
            _flatten(record, f"{rel}[{key}]", values)


def _collect_csv(path: Path, rel: str, values: dict[str, object]) -> None:
    with path.open(newline="") as f:
        for i, row in enumerate(csv.DictReader(f)):
            for k, v in row.items():
                if k is not None and not VOLATILE.search(k):
                    values[f"{rel}[{i}].{k}"] = v


def _collect_npz(path: Path, rel: str, values: dict[str, object]) -> None:
    with np.load(path, allow_pickle=False) as arrays:
        for name in arrays.files:
            if not VOLATILE.search(name):
                values[f"{rel}:{name}"] = arrays[name]


def _same(a, b, rtol: float = 0.0) -> bool:
    """Equal (NaN equals NaN); with ``rtol`` > 0, floats within ``rtol`` of the larger magnitude
    (for arrays: of the larger array's largest magnitude)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
            return False
        if a.dtype.kind == "f":
            if rtol > 0.0:  # relative to the array's own scale (entries near zero included)
                if not np.array_equal(np.isnan(a), np.isnan(b)):
                    return False
                ok = ~np.isnan(a)
                scale = max(float(np.max(np.abs(a[ok]), initial=0.0)), float(np.max(np.abs(b[ok]), initial=0.0)))
                return bool(np.all(np.abs(a[ok] - b[ok]) <= rtol * scale))
            return bool(np.array_equal(a, b, equal_nan=True))
        return bool(np.array_equal(a, b))
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) and math.isnan(b):
            return True
        return a == b or (rtol > 0.0 and abs(a - b) <= rtol * max(abs(a), abs(b)))
    return a == b


def compare(a_dir: Path, b_dir: Path, rtol: float = 0.0) -> int:
    a, b = collect(a_dir), collect(b_dir)
    only_a, only_b = sorted(set(a) - set(b)), sorted(set(b) - set(a))
    differ = [k for k in sorted(set(a) & set(b)) if not _same(a[k], b[k], rtol)]
    for k in only_a[:20]:
        print(f"only in {a_dir}: {k}")
    for k in only_b[:20]:
        print(f"only in {b_dir}: {k}")
    for k in differ[:40]:
        va, vb = a[k], b[k]
        if isinstance(va, np.ndarray) and isinstance(vb, np.ndarray) and va.shape == vb.shape \
                and va.dtype.kind == vb.dtype.kind == "f":
            print(f"differs: {k}: max |a - b| = {np.nanmax(np.abs(va - vb)):.3g}")
        else:
            print(f"differs: {k}: {str(va)[:60]} != {str(vb)[:60]}")
    n_arrays = sum(isinstance(v, np.ndarray) for v in a.values())
    print(f"{len(a)} values ({n_arrays} arrays) in {a_dir}, {len(b)} in {b_dir}: "
          f"{len(differ)} differ{f' by more than rtol {rtol:g}' if rtol else ''}, "
          f"{len(only_a)} only in the first, {len(only_b)} only in the second")
    return 0 if not (differ or only_a or only_b) else 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--out", type=Path, help="fly every shipped experiment into this new folder")
    g.add_argument("--compare", type=Path, nargs=2, metavar=("DIR_A", "DIR_B"), help="compare two such folders")
    ap.add_argument("--quick", action="store_true", help="20 s depth-change runs instead of 60 s")
    ap.add_argument("--rtol", type=float, default=0.0,
                    help="with --compare: floats within this relative tolerance count as equal "
                         "(default 0: bit for bit)")
    args = ap.parse_args(argv)
    if args.compare:
        return compare(*args.compare, rtol=args.rtol)
    fly(args.out, args.quick)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
