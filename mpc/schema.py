"""The one validation engine of the project: field rules, one coercion, one error format.

Every configuration (a scenario, a study, ``MPCConfig``, ``PIDConfig``, ``VehicleVariant``)
is a frozen dataclass whose fields say what they accept: the type annotation gives the kind
(``float``, ``int``, ``bool``, ``str``, a ``Literal``, ``X | None``, ``tuple[...]``, a
``Mapping``, a nested dataclass) and :func:`rule` in the field's metadata gives the range,
the allowed values or the array shape. One function per class, compiled once, turns a value
into the stored one or raises; so a key means the same thing whether it comes from a TOML
file or from code.

    ``build(cls, table, source)``   a TOML table -> a validated instance (unknown keys are errors)
    ``validate(obj, source)``       the same checks in ``__post_init__`` for values given in code
    ``check_keys / check_table / check_number / check_integer / check_choice``  the same
                                    rules for hand-walked tables (a study's sections)
    ``whole_multiple(value, step)`` the one "whole number of samples/steps" test

Error format, everywhere::

    SOURCE: dotted.key[i]: expected WHAT, got VALUE

SOURCE is the file (with its table, e.g. ``controller.toml [mpc]``), or the class name for a
value given in code. A check that reads several keys names the key it blames. Errors are
:class:`ConfigError` (a ``ValueError``) or the subclass the caller passes (``ScenarioError``,
``StudyError``, ...).

This module is the lowest layer: ``mpc`` (which imports neither mujoco nor auvsim) and
``auvsim`` both import it; it needs only the standard library and numpy.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal, TypeVar, get_args, get_origin

import numpy as np

__all__ = ["ConfigError", "Rule", "rule", "build", "validate", "fail", "label", "check_keys", "check_table",
           "check_number", "check_integer", "check_choice", "whole_multiple", "describe", "INTERNAL"]

#: Field metadata of an attribute that is not a setting (e.g. ``source``): not a key.
INTERNAL: dict[str, Any] = {"internal": True}

_REAL = (int, float, np.integer, np.floating)
_INT = (int, np.integer)
_BOOL = (bool, np.bool_)
_SEQ = (list, tuple, np.ndarray)


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range.

    The message is ``SOURCE: key: expected ..., got ...`` (see the module docstring).
    """


@dataclass(frozen=True)
class Rule:
    """What a field accepts beyond its type (see :func:`rule`)."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    finite: bool = True
    choices: tuple[Any, ...] | None = None
    shape: str | None = None
    internal: bool = False

    def bounds(self) -> str:
        """The range as words, e.g. ``"> 0"``, ``"in [0, 1]"`` (empty when unbounded)."""
        lo, hi = self.lo, self.hi
        if lo is not None and hi is not None:
            return f"in {'(' if self.lo_open else '['}{lo:g}, {hi:g}{')' if self.hi_open else ']'}"
        if lo is not None:
            return f"{'>' if self.lo_open else '>='} {lo:g}"
        if hi is not None:
            return f"{'<' if self.hi_open else '<='} {hi:g}"
        return ""

    def in_range(self, v: float) -> bool:
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            return False
        return not (self.hi is not None and (v > self.hi or (self.hi_open and v == self.hi)))


_NO_RULE = Rule()


def rule(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False, hi_open: bool = False,
         finite: bool = True, choices: Sequence[Any] | None = None, shape: str | None = None) -> dict[str, Any]:
    """Field metadata: ``field(default=..., metadata=rule(0.0, 1.0))``.

    lo/hi: closed bounds (``lo_open``/``hi_open`` make them strict); finite: reject +-inf
    (NaN is always rejected); choices: the allowed values; shape: ``"profile"`` (a number, a
    per-channel list, or a per-step list of lists, stored as float / tuple / tuple of tuples)
    or ``"vector"`` (a number or a per-channel list).
    """
    return {"rule": Rule(lo, hi, lo_open, hi_open, finite, None if choices is None else tuple(choices), shape)}


def label(source: str, cls: type) -> str:
    """The SOURCE of a message: the file, or the class name for values given in code."""
    return cls.__name__ if source in ("<code>", "") else source


_E = TypeVar("_E", bound=Exception)


def fail(error: type[_E], source: str, key: str, message: str) -> _E:
    """The error ``SOURCE: key: message`` (``SOURCE: message`` without a key), to raise."""
    return error(f"{source}: {key}: {message}" if key else f"{source}: {message}")


def describe(value: Any) -> str:
    """A value as a message shows it: repr, with the type for anything but a number."""
    if isinstance(value, _REAL) and not isinstance(value, _BOOL):
        return repr(value.item() if isinstance(value, np.generic) else value)
    return f"{value!r} ({type(value).__name__})"


def _expected(error: type[Exception], source: str, key: str, what: str, value: Any) -> Exception:
    return fail(error, source, key, f"expected {what}, got {describe(value)}")


# --------------------------------------------------------------------------- scalar checks
def check_number(value: Any, key: str, source: str, r: Rule = _NO_RULE, error: type[Exception] = ConfigError,
                 integer: bool = False) -> Any:
    """``value`` as a float (or int with ``integer``), checked against ``r``; else ``error``."""
    if integer:
        if not isinstance(value, _INT) or isinstance(value, _BOOL):
            raise _expected(error, source, key, "an integer", value)
        value = int(value)
    else:
        if not isinstance(value, _REAL) or isinstance(value, _BOOL):
            raise _expected(error, source, key, "a number", value)
        value = float(value)
        if math.isnan(value) or (r.finite and math.isinf(value)):
            raise _expected(error, source, key, "a finite number", value)
    if not r.in_range(value):
        raise _expected(error, source, key, f"{'an integer' if integer else 'a number'} {r.bounds()}", value)
    if r.choices is not None and value not in r.choices:
        raise _expected(error, source, key, "one of " + ", ".join(repr(c) for c in r.choices), value)
    return value


def check_integer(value: Any, key: str, source: str, lo: int | None = None, hi: int | None = None,
                  error: type[Exception] = ConfigError) -> int:
    """``value`` as an int in [lo, hi]."""
    return check_number(value, key, source, Rule(lo, hi), error, integer=True)


def check_choice(value: Any, choices: Sequence[Any], key: str, source: str,
                 error: type[Exception] = ConfigError) -> Any:
    """``value`` if it is one of ``choices``."""
    if isinstance(value, _BOOL) or value not in choices:  # True == 1: a bool is no choice of numbers
        raise _expected(error, source, key, "one of " + ", ".join(repr(c) for c in choices), value)
    return value


def check_table(value: Any, key: str, source: str, error: type[Exception] = ConfigError) -> Mapping[str, Any]:
    """``value`` if it is a table (a mapping)."""
    if not isinstance(value, Mapping):
        raise _expected(error, source, key, "a table", value)
    return value


def check_keys(table: Mapping[str, Any], allowed: Sequence[str], source: str, prefix: str = "",
               error: type[Exception] = ConfigError, what: str = "key") -> None:
    """Every key of ``table`` is one of ``allowed``; the first unknown one is named."""
    unknown = sorted(k for k in table if k not in allowed)
    if unknown:
        key = f"{prefix}.{unknown[0]}" if prefix else unknown[0]
        raise fail(error, source, key, f"unknown {what}; allowed: {', '.join(sorted(allowed))}")


def whole_multiple(value: float, step: float) -> int | None:
    """``n`` when ``value`` is ``n >= 0`` whole ``step`` s (to 1e-9 of a step, relative for
    large n), else None: the one test for "a whole number of samples / physics steps"."""
    ratio = value / step
    if not math.isfinite(ratio):
        return None
    n = round(ratio)
    return n if abs(ratio - n) <= 1e-9 * max(1.0, n) else None


# --------------------------------------------------------------------------- converters
Converter = Callable[[Any, str, str, type], Any]


class _Conv:
    """A compiled check of one type: ``accepts`` (the type test) and ``__call__``."""

    __slots__ = ("fn", "accepts", "expects")

    def __init__(self, fn: Converter, accepts: Callable[[Any], bool], expects: str) -> None:
        self.fn, self.accepts, self.expects = fn, accepts, expects

    def __call__(self, value: Any, key: str, source: str, error: type) -> Any:
        return self.fn(value, key, source, error)


def _is_real(v: Any) -> bool:
    return isinstance(v, _REAL) and not isinstance(v, _BOOL)


def _is_int(v: Any) -> bool:
    return isinstance(v, _INT) and not isinstance(v, _BOOL)


def _profile(r: Rule, optional: bool) -> _Conv:
    """Number, (n,) list or (rows, n) list of lists -> float / tuple / tuple of tuples."""
    max_ndim = 2 if r.shape == "profile" else 1
    what = "a number, a list of numbers or a list of lists (p, n)" if max_ndim == 2 else \
        "a number or a per-channel list of numbers"

    def fn(v: Any, key: str, source: str, error: type) -> Any:
        if v is None and optional:
            return None
        if _is_real(v):
            out: Any = float(v)
            arr = np.asarray(out)
        else:
            if isinstance(v, (str, bytes, Mapping)) or isinstance(v, _BOOL):
                raise _expected(error, source, key, what, v)
            try:
                arr = np.asarray(v, dtype=float)
            except (TypeError, ValueError):
                raise _expected(error, source, key, f"{what} (rectangular, numbers only)", v) from None
            if arr.ndim > max_ndim:
                raise _expected(error, source, key, f"at most {max_ndim} dimensions", v)
            if arr.size == 0:
                raise _expected(error, source, key, "a non-empty list", v)
            out = float(arr) if arr.ndim == 0 else tuple(arr.tolist()) if arr.ndim == 1 else \
                tuple(tuple(row) for row in arr.tolist())
        bad = np.isnan(arr) | (np.isinf(arr) if r.finite else False) | ~_vector_in_range(arr, r)
        if np.any(bad):
            words = ("finite " if r.finite else "") + (f"values {r.bounds()}" if r.bounds() else "values")
            raise _expected(error, source, key, words + " (no NaN)", v)
        return out

    return _Conv(fn, lambda v: True, what)


def _vector_in_range(arr: np.ndarray, r: Rule) -> np.ndarray:
    ok = np.ones(arr.shape, dtype=bool)
    if r.lo is not None:
        ok &= (arr > r.lo) if r.lo_open else (arr >= r.lo)
    if r.hi is not None:
        ok &= (arr < r.hi) if r.hi_open else (arr <= r.hi)
    return ok


def _compile(tp: Any, r: Rule) -> _Conv:
    """The converter of annotation ``tp`` under rule ``r``."""
    origin = get_origin(tp)
    if r.shape is not None:
        return _profile(r, origin in _UNIONS and type(None) in get_args(tp))
    conv = _compile_composite(tp, origin, r)
    return conv if conv is not None else _compile_scalar(tp, r)


def _compile_composite(tp: Any, origin: Any, r: Rule) -> _Conv | None:
    """Unions, Literals, nested dataclasses, tuples and tables; None for anything else."""
    if origin in _UNIONS:
        return _union(tp, r)
    if origin is Literal:
        allowed = get_args(tp)
        return _Conv(lambda v, k, s, e: check_choice(v, allowed, k, s, e), lambda v: v in allowed,
                     "one of " + ", ".join(repr(a) for a in allowed))
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return _Conv(lambda v, k, s, e: build(tp, check_table(v, k, s, e), s, k, e),
                     lambda v: isinstance(v, Mapping), "a table")
    if origin is tuple:
        return _tuple(tp, r)
    if Mapping in (origin, tp) or dict in (origin, tp):
        return _Conv(lambda v, k, s, e: dict(check_table(v, k, s, e)), lambda v: isinstance(v, Mapping), "a table")
    return None


def _compile_scalar(tp: Any, r: Rule) -> _Conv:
    """Numbers, booleans, strings and Any."""
    if tp in (float, int):
        return _number(tp is int, r)
    if tp is bool:
        return _Conv(_bool, lambda v: isinstance(v, _BOOL), "true or false")
    if tp is str:
        return _Conv(lambda v, k, s, e: _string(v, k, s, e, r), lambda v: isinstance(v, str), "a string")
    if tp is Any:
        return _Conv(lambda v, k, s, e: v, lambda v: True, "a value")
    raise TypeError(f"schema: unsupported field type {tp!r}")  # a bug in a config class, not in a file


_UNIONS = (typing.Union, types.UnionType)


def _union(tp: Any, r: Rule) -> _Conv:
    """``X | None`` (None passes) or ``X | Y``: the first alternative whose type the value has."""
    args = get_args(tp)
    optional = type(None) in args
    alts = [_compile(a, r) for a in args if a is not type(None)]
    if optional and len(alts) == 1:
        inner, accepts = alts[0].fn, alts[0].accepts

        def fn_optional(v: Any, key: str, source: str, error: type) -> Any:
            return None if v is None else inner(v, key, source, error)

        return _Conv(fn_optional, lambda v: v is None or accepts(v), alts[0].expects + " (or none)")
    expects = " or ".join(a.expects for a in alts) + (" (or none)" if optional else "")

    def fn_union(v: Any, key: str, source: str, error: type) -> Any:
        if v is None and optional:
            return None
        for alt in alts:
            if alt.accepts(v):
                return alt(v, key, source, error)
        raise _expected(error, source, key, expects, v)

    return _Conv(fn_union, lambda v: (v is None and optional) or any(a.accepts(v) for a in alts), expects)


def _tuple(tp: Any, r: Rule) -> _Conv:
    """``tuple[X, ...]`` (any length) or ``tuple[X, Y]`` (fixed) from a list or tuple."""
    args = get_args(tp)
    if len(args) == 2 and args[1] is Ellipsis:
        item = _compile(args[0], r)
        expects = f"an array of {item.expects}"

        def fn_seq(v: Any, key: str, source: str, error: type) -> Any:
            if not isinstance(v, _SEQ):
                raise _expected(error, source, key, expects, v)
            return tuple(item(x, f"{key}[{i}]", source, error) for i, x in enumerate(v))

        return _Conv(fn_seq, lambda v: isinstance(v, _SEQ), expects)
    items = [_compile(a, r) for a in args]
    expects = f"an array of {len(items)} entries"

    def fn_tuple(v: Any, key: str, source: str, error: type) -> Any:
        if not isinstance(v, _SEQ) or len(v) != len(items):
            raise _expected(error, source, key, expects, v)
        return tuple(c(x, f"{key}[{i}]", source, error) for i, (c, x) in enumerate(zip(items, v, strict=True)))

    return _Conv(fn_tuple, lambda v: isinstance(v, _SEQ), expects)


def _number(integer: bool, r: Rule) -> _Conv:
    """A float (or int) field: a fast path for the common value, :func:`check_number` else."""
    lo = -math.inf if r.lo is None else r.lo
    hi = math.inf if r.hi is None else r.hi
    exact = int if integer else float
    lo_open, hi_open, finite, plain = r.lo_open, r.hi_open, r.finite, r.choices is None

    def fn_num(v: Any, key: str, source: str, error: type) -> Any:
        # a NaN fails the comparisons, an inf fails v - v == 0: both take the slow path and fail there
        if type(v) is exact and plain and (v > lo if lo_open else v >= lo) and \
                (v < hi if hi_open else v <= hi) and (not finite or v - v == 0):
            return v
        return check_number(v, key, source, r, error, integer)

    return _Conv(fn_num, _is_int if integer else _is_real, "an integer" if integer else "a number")


def _bool(v: Any, key: str, source: str, error: type) -> bool:
    if not isinstance(v, _BOOL):
        raise _expected(error, source, key, "true or false", v)
    return bool(v)


def _string(v: Any, key: str, source: str, error: type, r: Rule) -> str:
    if not isinstance(v, str):
        raise _expected(error, source, key, "a string", v)
    return v if r.choices is None else check_choice(v, r.choices, key, source, error)


@lru_cache(maxsize=None)
def _plan(cls: type) -> dict[str, Converter]:
    """The compiled converters of ``cls``'s settings (internal fields left out), by name."""
    hints = typing.get_type_hints(cls)
    plan: dict[str, Converter] = {}
    for f in dataclasses.fields(cls):
        if f.metadata.get("internal"):
            continue
        r = f.metadata.get("rule", _NO_RULE)
        plan[f.name] = _compile(hints[f.name], r).fn
    return plan


def settings(cls: type) -> tuple[str, ...]:
    """The names of ``cls``'s settings: its keys in a file (internal fields left out)."""
    return tuple(_plan(cls))


def build(cls: type, table: Mapping[str, Any], source: str, prefix: str = "",
          error: type[Exception] = ConfigError, what: str = "key") -> Any:
    """A ``cls`` from a TOML table: every key known, every value converted, else ``error``."""
    plan = _plan(cls)
    check_keys(table, tuple(plan), source, prefix, error, what)
    return cls(**{name: plan[name](value, f"{prefix}.{name}" if prefix else name, source, error)
                  for name, value in table.items()})


def validate(obj: Any, source: str, error: type[Exception] = ConfigError) -> None:
    """Convert and check every setting of the dataclass ``obj`` in place (from ``__post_init__``)."""
    set_ = object.__setattr__
    for name, conv in _plan(obj.__class__).items():
        value = getattr(obj, name)
        new = conv(value, name, source, error)
        if new is not value:
            set_(obj, name, new)
