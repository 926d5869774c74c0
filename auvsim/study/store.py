"""The results store: typed run records in JSON-lines shards, one folder per results generation.

Layout of ``OUT/results/``::

    CURRENT                      name of the generation new runs go to, e.g. ``gen-001``
    gen-001/version.json         the ResultsVersion every record of the generation carries
    gen-001/part-00000.jsonl     one RunRecord per line (at most SHARD_RUNS lines)
    gen-001/part-00000.ids       "<id> <status>" per line, written when the part is sealed
    gen-001/part-00000.seal      JSON {size, mtime_ns, n}: the part as it was sealed
    gen-001/part-00001.jsonl     the active part (no .seal yet): appended, flushed per record
    gen-001/quarantine.jsonl     damaged lines moved out of their part, with where they were

Resume (:meth:`ResultStore.done`) reads only the ``.ids`` files of sealed parts whose size
and mtime still match their seal, plus the unsealed part(s) (at most SHARD_RUNS lines, the
runs written since the last seal): for a million runs about 20 MB instead of the gigabytes
of full records. A part that changed after its seal, and every unsealed part, is read
whole: a line that is not a valid record (cut by a kill, edited, corrupted) is moved to
``quarantine.jsonl`` with a warning, the part rewritten without it and re-sealed, and its
run is therefore missing and flown again. Reading the records for tables
(:meth:`ResultStore.records`) checks every line the same way.

A later record for the same id (``--retry-failed``) supersedes an earlier one.
"""

from __future__ import annotations

import enum
import json
import os
import re
import time
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from auvsim.study.version import ResultsVersion, VersionMismatch

#: Records per part: bounds what a resume reads whole (the active part).
SHARD_RUNS = 10_000
_ID_RE = re.compile(r"^[0-9a-f]{16}$")
_PART_RE = re.compile(r"^part-(\d{5})\.jsonl$")


class RunStatus(str, enum.Enum):
    """How a run ended. ``ok``: flown to the end; ``diverged``: the plant's physics diverged
    (the metrics cover the samples before); ``failed``: the run could not be built or flown
    (a trim that does not exist, an exception, a worker process that died): ``error`` says why."""

    OK = "ok"
    DIVERGED = "diverged"
    FAILED = "failed"


class StoreError(RuntimeError):
    """The results folder cannot be used as it is (named reason)."""


class RecordError(ValueError):
    """A line of a results part is not a valid :class:`RunRecord`."""


@dataclass(frozen=True)
class RunRecord:
    """One finished run: the single schema of every results line.

    ``overrides``: dotted scenario key -> value; ``metrics``: :func:`auvsim.results.metrics.run_metrics`
    as JSON (None when the run failed before any sample); ``wall_time_s`` / ``cpu_time_s``:
    the run's wall and CPU time in its worker, s; ``trace``: decimated true depth and
    reference, ``{"dt_s", "depth_m", "reference_depth_m"}`` (None: not kept); ``version``:
    :meth:`ResultsVersion.to_dict` of the generation; ``attempts``: how many times the run
    was started (a worker that died mid-run counts).
    """

    id: str
    plant: str
    controller: str
    overrides: Mapping[str, Any]
    seed: int
    tags: tuple[str, ...]
    status: RunStatus
    error: str | None = None
    traceback: str | None = None
    metrics: Mapping[str, Any] | None = None
    trace: Mapping[str, Any] | None = None
    wall_time_s: float = 0.0
    cpu_time_s: float = 0.0
    worker: str | None = None
    finished_utc: str = ""
    attempts: int = 1
    version: Mapping[str, Any] = field(default_factory=dict)

    def to_json(self) -> str:
        d = {f: getattr(self, f) for f in _FIELDS}  # no deep copy (asdict costs ~2 ms a record)
        d["status"] = self.status.value
        d["tags"] = list(self.tags)
        return json.dumps(d, allow_nan=False, separators=(",", ":"))

    @classmethod
    def from_json(cls, line: str) -> "RunRecord":
        """Parse and check one line; raises :class:`RecordError` saying what is wrong."""
        try:
            d = json.loads(line)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise RecordError(f"not JSON ({exc})") from None
        if not isinstance(d, dict):
            raise RecordError("not a JSON object")
        return cls.from_dict(d)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "RunRecord":
        def need(key: str, types: type | tuple[type, ...], optional: bool = False) -> Any:
            if key not in d:
                if optional:
                    return None
                raise RecordError(f"missing field {key!r}")
            v = d[key]
            if v is None and optional:
                return None
            if not isinstance(v, types) or isinstance(v, bool) and bool not in (types if isinstance(types, tuple)
                                                                                  else (types,)):
                raise RecordError(f"field {key!r} has type {type(v).__name__}")
            return v

        rid = need("id", str)
        if not _ID_RE.match(rid):
            raise RecordError(f"field 'id' = {rid!r} is not 16 hex digits")
        try:
            status = RunStatus(need("status", str))
        except ValueError:
            raise RecordError(f"field 'status' = {d.get('status')!r} is not one of ok, diverged, failed") from None
        tags = need("tags", list)
        if not all(isinstance(t, str) for t in tags):
            raise RecordError("field 'tags' must be strings")
        return cls(id=rid, plant=need("plant", str), controller=need("controller", str),
                   overrides=need("overrides", dict), seed=need("seed", int), tags=tuple(tags), status=status,
                   error=need("error", str, True), traceback=need("traceback", str, True),
                   metrics=need("metrics", dict, True), trace=need("trace", dict, True),
                   wall_time_s=float(need("wall_time_s", (int, float), True) or 0.0),
                   cpu_time_s=float(need("cpu_time_s", (int, float), True) or 0.0),
                   worker=need("worker", str, True), finished_utc=need("finished_utc", str, True) or "",
                   attempts=int(need("attempts", int, True) or 1), version=need("version", dict, True) or {})


_FIELDS = tuple(f.name for f in fields(RunRecord))


class ResultStore:
    """The results of a sweep folder (see module docstring).

    Args:
        out_dir: the sweep folder (``OUT``); results live in ``OUT/results``.
        writable: this process holds the folder lock (may append, seal and quarantine);
            a read-only store skips damaged lines with a warning and changes nothing.
    """

    def __init__(self, out_dir: Path | str, writable: bool = False) -> None:
        self.root = Path(out_dir) / "results"
        self.writable = writable
        self._fh: Any = None
        self._part: Path | None = None
        self._n_in_part = 0
        self._last_sync = 0.0
        self.n_quarantined = 0
        legacy = Path(out_dir) / "results.jsonl"
        if legacy.exists() and not self.root.exists():
            raise StoreError(f"{legacy}: a results file of the first sweep version (one file, no versions); "
                             f"this version cannot resume it: use a new --out folder")

    # ------------------------------------------------------------------ generations
    def generations(self) -> list[str]:
        if not self.root.is_dir():
            return []
        return sorted(p.name for p in self.root.iterdir() if p.is_dir() and p.name.startswith("gen-"))

    def current(self) -> str | None:
        f = self.root / "CURRENT"
        if f.exists():
            name = f.read_text().strip()
            if (self.root / name).is_dir():
                return name
        gens = self.generations()
        return gens[-1] if gens else None

    def version_of(self, generation: str) -> ResultsVersion | None:
        f = self.root / generation / "version.json"
        if not f.exists():
            return None
        return ResultsVersion.from_dict(json.loads(f.read_text()))

    def open_generation(self, version: ResultsVersion, new_generation: bool = False) -> str:
        """Select the generation the runs of ``version`` go to; refuse to mix versions.

        The current generation when its version matches (or the folder is new); a new one
        with ``new_generation``; else :class:`VersionMismatch` naming the differences.
        """
        assert self.writable
        cur = self.current()
        if cur is not None and not new_generation:
            old = self.version_of(cur)
            diff = old.differences(version) if old is not None else ["version.json missing"]
            if diff:
                raise VersionMismatch(
                    f"{self.root / cur}: the results were produced by another version "
                    f"(folder -> now): {'; '.join(diff)}. Mixing them would be silent; pass "
                    f"--new-generation to fly the study again into a new results generation "
                    f"(the old one is kept), or use another --out folder")
            self.generation = cur
            return cur
        n = len(self.generations()) + 1
        name = f"gen-{n:03d}"
        (self.root / name).mkdir(parents=True, exist_ok=False)
        (self.root / name / "version.json").write_text(json.dumps(version.to_dict(), indent=2) + "\n")
        (self.root / "CURRENT").write_text(name + "\n")
        self.generation = name
        return name

    def _gen_dir(self, generation: str | None) -> Path | None:
        g = generation or getattr(self, "generation", None) or self.current()
        return None if g is None else self.root / g

    # ------------------------------------------------------------------ reading
    def _parts(self, gdir: Path) -> list[Path]:
        return sorted(p for p in gdir.iterdir() if _PART_RE.match(p.name))

    @staticmethod
    def _seal_ok(part: Path) -> bool:
        seal, ids = part.with_suffix(".seal"), part.with_suffix(".ids")
        if not (seal.exists() and ids.exists()):
            return False
        try:
            s = json.loads(seal.read_text())
            st = part.stat()
        except (OSError, json.JSONDecodeError):
            return False
        return s.get("size") == st.st_size and s.get("mtime_ns") == st.st_mtime_ns

    def _read_part(self, part: Path) -> list[RunRecord]:
        """Every valid record of ``part``; damaged lines quarantined (writable) or skipped."""
        raw = part.read_bytes()
        good: list[RunRecord] = []
        keep: list[bytes] = []
        bad: list[tuple[int, bytes, str]] = []
        lines = raw.split(b"\n")
        if lines and lines[-1] == b"":
            lines.pop()
        for n, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            try:
                rec = RunRecord.from_json(line.decode("utf-8"))
            except (RecordError, UnicodeDecodeError) as exc:
                bad.append((n, line, str(exc)))
                continue
            good.append(rec)
            keep.append(line)
        if bad:
            where = ", ".join(str(n) for n, _, _ in bad[:10]) + (" ..." if len(bad) > 10 else "")
            action = ("moved to quarantine.jsonl; their runs will be flown again" if self.writable
                      else "skipped (read-only: the next resume quarantines them)")
            warnings.warn(f"{part}: {len(bad)} damaged line(s) ({where}) {action}", RuntimeWarning, stacklevel=3)
            self.n_quarantined += len(bad)
            if self.writable:
                with open(part.parent / "quarantine.jsonl", "a", encoding="utf-8") as q:
                    for n, line, why in bad:
                        q.write(json.dumps({"part": part.name, "line": n, "reason": why,
                                            "text": line.decode("utf-8", "replace")[:100_000]}) + "\n")
                tmp = part.with_suffix(".tmp")
                tmp.write_bytes(b"".join(x + b"\n" for x in keep))
                os.replace(tmp, part)
                for side in (part.with_suffix(".seal"), part.with_suffix(".ids")):
                    side.unlink(missing_ok=True)
        return good

    def _seal(self, part: Path, records: list[tuple[str, RunStatus]]) -> None:
        """Write the part's ids (id, status pairs in file order) and its seal."""
        ids = part.with_suffix(".ids")
        ids.write_text("".join(f"{rid} {st.value}\n" for rid, st in records))
        st = part.stat()
        part.with_suffix(".seal").write_text(json.dumps({"size": st.st_size, "mtime_ns": st.st_mtime_ns,
                                                         "n": len(records)}))

    def done(self, generation: str | None = None) -> dict[str, RunStatus]:
        """id -> status of every run of the generation, reading only run ids where the
        parts are sealed and unchanged (see module docstring). A writable store also
        repairs and seals every part, so appends start in a fresh one."""
        gdir = self._gen_dir(generation)
        out: dict[str, RunStatus] = {}
        if gdir is None or not gdir.is_dir():
            return out
        for part in self._parts(gdir):
            if self._seal_ok(part):
                for line in part.with_suffix(".ids").read_text().splitlines():
                    rid, _, st = line.partition(" ")
                    out[rid] = RunStatus(st)
                continue
            recs = self._read_part(part)
            for r in recs:
                out[r.id] = r.status
            if self.writable:
                self._seal(part, [(r.id, r.status) for r in recs])
        return out

    def records(self, generation: str | None = None) -> Iterator[RunRecord]:
        """Every valid record of the generation in file order (later ones supersede)."""
        gdir = self._gen_dir(generation)
        if gdir is None or not gdir.is_dir():
            return
        for part in self._parts(gdir):
            yield from self._read_part(part)

    def latest(self, generation: str | None = None) -> dict[str, RunRecord]:
        """id -> the last record for it."""
        return {r.id: r for r in self.records(generation)}

    # ------------------------------------------------------------------ writing
    def append(self, record: RunRecord) -> None:
        """Write one record as a line and flush it (fsync at most once a second)."""
        assert self.writable, "read-only store"
        if self._fh is None or self._n_in_part >= SHARD_RUNS:
            self._rotate()
        self._fh.write(record.to_json() + "\n")
        self._fh.flush()
        self._n_in_part += 1
        self._ids.append((record.id, record.status))
        now = time.monotonic()
        if now - self._last_sync > 1.0:
            os.fsync(self._fh.fileno())
            self._last_sync = now

    def _rotate(self) -> None:
        self._close_part()
        gdir = self._gen_dir(None)
        assert gdir is not None, "open_generation first"
        parts = self._parts(gdir)
        m = _PART_RE.match(parts[-1].name) if parts else None
        n = int(m.group(1)) + 1 if m else 0
        self._part = gdir / f"part-{n:05d}.jsonl"
        self._fh = open(self._part, "a", encoding="utf-8")
        self._n_in_part = 0
        self._ids: list[tuple[str, RunStatus]] = []

    def _close_part(self) -> None:
        if self._fh is not None:
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()
            self._fh = None
            assert self._part is not None
            self._seal(self._part, self._ids)

    def close(self) -> None:
        """Flush, fsync and seal the active part."""
        self._close_part()
