"""Run provenance: what is needed to re-run any result.

Every run folder gets ``config.toml`` (the resolved configuration) and ``provenance.json``
(seed, command line, package versions, git revision and whether the tree was dirty).
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import sys
from collections.abc import Mapping
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any

from auvsim.paths import REPO_ROOT

#: Distributions whose versions decide a result.
TRACKED_PACKAGES: tuple[str, ...] = (
    "mujoco",
    "dm-control",
    "numpy",
    "scipy",
    "osqp",
    "rerun-sdk",
    "matplotlib",
    "dask",
    "distributed",
)


def git_revision(repo: Path = REPO_ROOT) -> dict[str, Any]:
    """Git commit of ``repo`` and whether its tracked files differ from it.

    Returns ``{"commit": None, ...}`` outside a checkout rather than failing: a result
    computed from an exported tree is still a result, only less traceable.
    """
    def _git(*args: str) -> str | None:
        try:
            out = subprocess.run(
                ["git", "-C", str(repo), *args], capture_output=True, text=True, timeout=10, check=True
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout.strip()

    commit = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no")
    return {"commit": commit, "dirty": bool(status) if status is not None else None}


def package_versions(names: tuple[str, ...] = TRACKED_PACKAGES) -> dict[str, str | None]:
    """Installed version of each distribution (``None`` when it is not installed)."""
    versions: dict[str, str | None] = {}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def provenance_record(seed: int | None, argv: list[str] | None = None) -> dict[str, Any]:
    """The provenance of a run started now with ``seed`` by command line ``argv``."""
    return {
        "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "seed": seed,
        "argv": list(sys.argv if argv is None else argv),
        "cwd": os.getcwd(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "packages": package_versions(),
        "git": git_revision(),
    }


def _toml_value(value: Any, key: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v, key) for v in value) + "]"
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return _toml_value(value.tolist(), key)
    if value is None:
        raise TypeError(f"config key {key!r}: None cannot be written to TOML; omit the key instead")
    raise TypeError(f"config key {key!r}: cannot write {type(value).__name__} to TOML")


def dumps_toml(config: Mapping[str, Any]) -> str:
    """Serialise a nested mapping of scalars, lists and tables to TOML text.

    Keys whose value is ``None`` are left out (TOML has no null). The output reads back
    with :mod:`tomllib` to an equal mapping (tested as a round trip).
    """
    lines: list[str] = []

    def emit(table: Mapping[str, Any], prefix: str) -> None:
        scalars = [(k, v) for k, v in table.items() if not isinstance(v, Mapping) and v is not None]
        tables = [(k, v) for k, v in table.items() if isinstance(v, Mapping)]
        if prefix and (scalars or not tables):
            lines.append(f"\n[{prefix}]")
        for k, v in scalars:
            lines.append(f"{_quote_key(k)} = {_toml_value(v, f'{prefix}.{k}' if prefix else k)}")
        for k, v in tables:
            emit(v, f"{prefix}.{_quote_key(k)}" if prefix else _quote_key(k))

    emit(config, "")
    return "\n".join(lines).lstrip("\n") + "\n"


def _quote_key(key: str) -> str:
    if key and all(c.isalnum() or c in "-_" for c in key):
        return key
    return json.dumps(key)


def write_provenance(
    out_dir: Path | str, config: Mapping[str, Any], seed: int | None, argv: list[str] | None = None
) -> dict[str, Any]:
    """Write ``config.toml`` and ``provenance.json`` into ``out_dir`` (created if needed).

    Args:
        out_dir: the run folder.
        config: the resolved configuration of the run (nested mapping, TOML-serialisable).
        seed: the run's random seed (``None`` when the run draws no random numbers).
        argv: the command line; defaults to ``sys.argv``.

    Returns:
        The provenance record that was written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(dumps_toml(config))
    record = provenance_record(seed, argv)
    (out / "provenance.json").write_text(json.dumps(record, indent=2) + "\n")
    return record


def update_provenance(out_dir: Path | str, **fields: Any) -> dict[str, Any]:
    """Add or replace top-level ``fields`` of ``out_dir/provenance.json`` (e.g. the end status
    ``status``, ``ended_utc`` and ``wall_time_s``); returns the record written."""
    path = Path(out_dir) / "provenance.json"
    record = json.loads(path.read_text()) if path.exists() else {}
    record.update(fields)
    tmp = path.with_suffix(".json.tmp")
    try:
        tmp.write_text(json.dumps(record, indent=2) + "\n")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return record
