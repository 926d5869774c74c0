"""A script's TOML configuration, validated by the one engine (mpc.schema), with command-line overrides.

A script describes its configuration as a frozen dataclass (field types and ``_rng``-style
range metadata, exactly as :mod:`auvsim.config.scenario` does); :func:`load_script_config` reads the
TOML file, checks that every key without a default is present, validates every value with the
engine of :mod:`mpc.schema` (errors name the file and the dotted key) and applies the options given on
the command line (errors name the option and the key). Defaults live in the TOML file
shipped in ``experiments/configs/``, not in code.
"""

from __future__ import annotations

import copy
import dataclasses
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from auvsim.cli import InputError
from auvsim.config.scenario import ScenarioError, read_toml
from mpc.schema import build, rule

__all__ = ["config_from_mapping", "load_script_config", "value_range"]

T = TypeVar("T")


def value_range(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False) -> dict[str, Any]:
    """Field metadata of a number's allowed range [lo, hi] (``lo_open``: lo itself excluded):
    :func:`mpc.schema.rule`, the one validation engine's."""
    return rule(lo, hi, lo_open=lo_open)


def _check_required(cls: type, data: Mapping[str, Any], source: str, prefix: str) -> None:
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.metadata.get("internal"):
            continue
        key = f"{prefix}{f.name}"
        no_default = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if f.name not in data:
            if no_default:
                raise ScenarioError(f"{source}: {key}: expected a value, got none (the key is missing)")
            continue
        tp = hints[f.name]
        if isinstance(tp, type) and dataclasses.is_dataclass(tp) and isinstance(data[f.name], Mapping):
            _check_required(tp, data[f.name], source, f"{key}.")


def config_from_mapping(cls: type[T], data: Mapping[str, Any], source: str) -> T:
    """``cls`` built from TOML-shaped ``data``; a missing, unknown or bad key is a
    :class:`~auvsim.config.scenario.ScenarioError` naming ``source`` and the key."""
    _check_required(cls, data, source, "")
    try:
        cfg = build(cls, data, source, error=ScenarioError)
    except ScenarioError:
        raise
    except ValueError as exc:  # a check across keys in the dataclass's __post_init__
        raise ScenarioError(f"{source}: {exc}") from None
    if any(f.name == "source" for f in dataclasses.fields(cfg)):
        cfg = dataclasses.replace(cfg, source=source)
    return cfg


def load_script_config(cls: type[T], path: Path | str, options: Mapping[str, Any] | None = None,
                       keys: Mapping[str, str] | None = None) -> T:
    """Read ``path`` into ``cls`` and apply command-line ``options`` at their dotted ``keys``.

    Args:
        cls: the configuration dataclass.
        path: the TOML file.
        options: option name (e.g. ``"--starts"``) -> value, None = not given.
        keys: option name -> dotted key of the file (e.g. ``"starts"``).

    Raises:
        ScenarioError: the file is missing, not TOML, or has a missing, unknown or bad key.
        InputError: an option's value is bad (the message names the option and the key).
    """
    source = str(path)
    data = read_toml(path, ScenarioError, "configuration")
    cfg = config_from_mapping(cls, data, source)
    for option, value in (options or {}).items():
        if value is None:
            continue
        key = (keys or {})[option]
        edited = copy.deepcopy(data)
        node = edited
        *parents, last = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[last] = value
        try:
            cfg = config_from_mapping(cls, edited, source)
        except ScenarioError as exc:
            msg = str(exc)
            if msg.startswith(f"{source}: "):
                msg = msg[len(source) + 2:]
            raise InputError(f"{option} {value}: {msg}") from None
        data = edited
    return cfg
