"""What produced a result: code, packages, vehicle model and controller tuning, as one version.

Every run record carries the :class:`ResultsVersion` of the generation it belongs to; a
results folder holds one or more generations (:mod:`auvsim.study.store`), each flown by
one version. Resuming a sweep whose version differs from the folder's current generation
raises :class:`VersionMismatch` naming every difference, unless a new generation is asked
for; a Dask worker compares its own version (its code, packages and files on its own
disk) with the driver's before it flies anything (:func:`check_worker_version`).

Compared: the digest of the Python sources that fly a run (``auvsim/`` and ``mpc/``, every
``.py`` file by path and content), the versions of the packages that decide a result, the
digest of the vehicle model files (``models/``), the digest of each controller tuning file
the plan reads and the Python version. Recorded but not compared: the git commit and
whether the tree was dirty (the source digest already covers uncommitted edits exactly,
and a commit that changes no source changes no result).
"""

from __future__ import annotations

import hashlib
import json
import platform
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any

from auvsim.paths import REPO_ROOT
from auvsim.results.provenance import git_revision, package_versions
import socket

#: Packages whose code runs inside a run (their versions decide its numbers).
RESULT_PACKAGES: tuple[str, ...] = ("mujoco", "numpy", "scipy", "osqp", "daqp")
#: Source trees whose code runs inside a run.
SOURCE_DIRS: tuple[str, ...] = ("auvsim", "mpc")


class VersionMismatch(RuntimeError):
    """Results of another code, package, model or controller version are in the folder (or
    a Dask worker runs another version than the driver)."""


def _tree_digest(root: Path, dirs: Sequence[str], pattern: str) -> str:
    h = hashlib.sha256()
    for d in dirs:
        for p in sorted((root / d).rglob(pattern)):
            if p.is_file() and "__pycache__" not in p.parts:
                h.update(str(p.relative_to(root)).encode() + b"\0")
                h.update(hashlib.sha256(p.read_bytes()).digest())
    return h.hexdigest()[:16]


@lru_cache(maxsize=1)
def source_digest() -> str:
    """Digest of every ``.py`` file of ``auvsim/`` and ``mpc/`` (path and content), 16 hex."""
    return _tree_digest(REPO_ROOT, SOURCE_DIRS, "*.py")


@lru_cache(maxsize=1)
def models_digest() -> str:
    """Digest of every file under ``models/`` (the MJCF the vehicle is compiled from), 16 hex."""
    return _tree_digest(REPO_ROOT, ("models",), "*")


def file_digest(path: Path | str) -> str:
    """16 hex digits of SHA-256 of a file's bytes, or ``"missing"``."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
    except OSError:
        return "missing"


@dataclass(frozen=True)
class ResultsVersion:
    """The version a result was produced by (see module docstring).

    ``controllers``: (absolute path, digest) of each controller tuning file the plan reads;
    ``packages``: (distribution, version) pairs.
    """

    source: str
    packages: tuple[tuple[str, str | None], ...]
    models: str
    controllers: tuple[tuple[str, str], ...]
    python: str
    git_commit: str | None = None
    git_dirty: bool | None = None

    def compared(self) -> dict[str, Any]:
        """The fields that must agree for results to be mixed."""
        d = asdict(self)
        d.pop("git_commit")
        d.pop("git_dirty")
        return d

    @cached_property
    def fingerprint(self) -> str:
        """16 hex digits over :meth:`compared`."""
        return hashlib.sha256(json.dumps(self.compared(), sort_keys=True).encode()).hexdigest()[:16]

    @cached_property
    def _as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["packages"] = dict(self.packages)
        d["controllers"] = dict(self.controllers)
        d["fingerprint"] = self.fingerprint
        return d

    def to_dict(self) -> dict[str, Any]:
        """JSON form (what every record carries); computed once per instance."""
        return dict(self._as_dict)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ResultsVersion":
        return cls(source=d["source"], packages=tuple(sorted(d["packages"].items())), models=d["models"],
                   controllers=tuple(sorted(d["controllers"].items())), python=d["python"],
                   git_commit=d.get("git_commit"), git_dirty=d.get("git_dirty"))

    def differences(self, other: "ResultsVersion") -> list[str]:
        """Human-readable list of what differs in the compared fields (empty: the same)."""
        out = []
        a, b = self.compared(), other.compared()
        for k in a:
            if a[k] == b[k]:
                continue
            if k in ("packages", "controllers"):
                da, db = dict(a[k]), dict(b[k])
                for name in sorted(set(da) | set(db)):
                    if da.get(name) != db.get(name):
                        out.append(f"{k}.{name}: {da.get(name)} -> {db.get(name)}")
            else:
                out.append(f"{k}: {a[k]} -> {b[k]}")
        return out


def current_version(controller_files: Sequence[Path | str] = (), with_git: bool = True) -> ResultsVersion:
    """The version of this process's code and packages and of the given files on this disk."""
    git = git_revision() if with_git else {"commit": None, "dirty": None}
    return ResultsVersion(
        source=source_digest(), packages=tuple(sorted(package_versions(RESULT_PACKAGES).items())),
        models=models_digest(), controllers=tuple(sorted((str(p), file_digest(p)) for p in controller_files)),
        python=platform.python_version(), git_commit=git["commit"], git_dirty=git["dirty"])


_checked: dict[str, list[str]] = {}


def check_worker_version(expected: ResultsVersion) -> None:
    """Raise :class:`VersionMismatch` when this (worker) process runs another version.

    Computed once per process and expected fingerprint (a few ms: the sources are hashed).
    """
    fp = expected.fingerprint
    diff = _checked.get(fp)
    if diff is None:
        mine = current_version([p for p, _ in expected.controllers], with_git=False)
        diff = _checked[fp] = expected.differences(mine)
    if diff:

        raise VersionMismatch(f"worker {socket.gethostname()} runs another version than the driver "
                              f"(driver -> worker): {'; '.join(diff)}")
