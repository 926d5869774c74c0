"""MPC configuration with the semantics of MATLAB's MPC Toolbox (paper eq. 6-9).

Cost (eq. 9), at time k, over the prediction horizon i = 0..p-1:

    J = sum_i  || Wy_{i+1} (y(k+i+1|k) - r(k+i+1)) ||^2
             + || Wdu_i  du(k+i|k) ||^2
             + || Wu_i   (u(k+i|k) - u_target_i) ||^2
      + rho_eps * eps^2

with the weights given as *standard deviations-like* scale factors exactly as in the toolbox
(``Weights.OutputVariables`` etc.): the cost uses their squares.

Moves: the control horizon ``m`` is either an int (moves at steps 0..m-1, du = 0 after) or a
blocking vector of move lengths summing to p (the input changes only at the start of each
block and is held within it).

Bounds (eq. 7-8), each side with its ECR (Equal Concern for Relaxation, >= 0; 0 = hard):

    u_min - eps*V <= u(k+i|k)      <= u_max + eps*V                 i = 0..p-1
    rate_min*Ts - eps*V <= du(k+i|k) <= rate_max*Ts + eps*V          (rate bounds in units/s)
    y_min - eps*V <= y(k+i+1|k)    <= y_max + eps*V

Rate bounds are given at the API in SI units per second (rad/s for the stern plane) and
converted to per-sample move bounds ``du = rate * Ts``; input-rate *weights* apply to the
per-sample move ``du`` (toolbox convention). Defaults as the paper says: input and rate
bounds hard (ECR 0), output bounds soft (ECR 1), one slack eps >= 0 weighted by
``rho_eps = 1e5 * max(all weights)`` (``slack_weight = "paper"``, the default, as the paper
states it) or by MATLAB's fixed ``Weights.ECR = 1e5`` (``slack_weight = "matlab"``; the
current toolbox's default); an explicit ``rho_eps`` overrides both. A hard output bound
(ECR 0) is allowed and warned about.

Options beyond the toolbox (defaults off, i.e. the toolbox's formulation):
``slack_linear_weight`` adds ``rho_lin * eps`` to J (an exact penalty: with rho_lin above
the soft constraints' multipliers the soft bound holds exactly whenever it can);
``y_bound_start`` = i0 applies the output bounds from y(k+i0) on instead of y(k+1) (an
output of relative degree r cannot be moved at y(k+1) much by du(k); bounding it there
anyway makes the first move fight the bound, see experiments/configs/controller.toml).

Each weight, bound and ECR is a scalar (broadcast), a per-channel sequence of length n, or a
per-horizon-step (p, n) nested sequence. Values are stored as floats / tuples so the record
is hashable and comparable; :meth:`MPCConfig.expand` gives the (p, n) arrays.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, Mapping, Union

import numpy as np

from .schema import INTERNAL, ConfigError, check_keys, check_table, fail, label, rule, settings, validate
import os
import tomllib

__all__ = ["MPCConfig", "ESTIMATORS", "BACKEND_NAMES", "SLACK_WEIGHT_RULES", "load_controller_configs"]

Array = Union[float, tuple]  # scalar, (n,) tuple, or (p, n) tuple of tuples

ESTIMATORS = ("kalman", "full_state")
BACKEND_NAMES = ("daqp", "osqp", "dense")          # see mpc.backends
SLACK_WEIGHT_RULES = ("paper", "matlab")
#: MATLAB's fixed ECR weight (Weights.ECR default, MPC Toolbox "Specify Constraints").
MATLAB_ECR_WEIGHT = 1e5

# Which stored fields are "profiles" (scalar / per channel / per step), and their channel kind.
_WEIGHTS = ("y_weights", "du_weights", "u_weights")
_PROFILES: dict[str, str] = {
    "y_weights": "y", "du_weights": "u", "u_weights": "u", "u_target": "u",
    "u_min": "u", "u_max": "u", "u_min_ecr": "u", "u_max_ecr": "u",
    "rate_min": "u", "rate_max": "u", "rate_min_ecr": "u", "rate_max_ecr": "u",
    "y_min": "y", "y_max": "y", "y_min_ecr": "y", "y_max_ecr": "y",
}


_WEIGHT = rule(0.0, shape="profile")                 # finite, >= 0
_BOUND = rule(shape="profile", finite=False)         # +-inf = no bound (sides checked below)
_ECR = rule(0.0, shape="profile")                    # finite, >= 0 (0 = hard)
_STD = rule(0.0, lo_open=True, shape="vector")       # finite, > 0


@dataclass(frozen=True)
class MPCConfig:
    """Validated, immutable MPC settings. See the module docstring for the semantics.

    Attributes (units SI; u is the stern-plane angle delta in rad):
        Ts: controller sample time, s.
        p: prediction horizon, samples.
        m: control horizon (int) or blocking vector (tuple of block lengths summing to p).
        y_weights, du_weights, u_weights: cost weights (toolbox scale factors, squared in J).
        u_target: input target for the u_weights term (rad).
        u_min/u_max (rad), rate_min/rate_max (rad/s), y_min/y_max (output units): bounds;
            +-inf = none. Each with an ECR ``*_ecr`` >= 0 (0 = hard).
        rho_eps: slack weight; None -> the rule ``slack_weight`` names.
        slack_weight: "paper" (1e5 * max(all weights), 1e5 if all are 0; the paper's rule,
            default) or "matlab" (a fixed 1e5, the toolbox's Weights.ECR default).
        slack_linear_weight: rho_lin >= 0 of an added linear slack cost rho_lin * eps
            (0 = the toolbox's purely quadratic penalty).
        y_bound_start: i0 in 1..p; output bounds apply to y(k+i0..k+p) (1 = the toolbox).
        backend: QP solver of MPC, one of BACKEND_NAMES ("daqp" default; mpc.backends).
        reference_preview: use the whole r_preview (look-ahead); False holds r_preview[0]
            over the horizon (the toolbox default without look-ahead).
        disturbance_preview: use the whole v_preview; False holds v_preview[0].
        estimator: "kalman" (steady-state Kalman filter on the model augmented with
            integrated white noise on the measured outputs) or "full_state".
        kalman_measurement_std: (ny,) or scalar, std of the white measurement noise
            (toolbox default 1: unit-variance white noise, unit scale factors).
        kalman_disturbance_std: (ny,) or scalar, std of the per-sample increments of the
            integrated output disturbance; None (default) = Ts, the toolbox's default
            integrator (unit white noise through the ZOH discretisation of 1/s, which gives
            an increment Ts * w per sample).
        kalman_input_noise_std: (nu,) or scalar, std of white noise entering with u (rad;
            default 1, unit variance as the toolbox's other noise inputs).
        kalman_input_disturbance_std: (nu,) or scalar >= 0, std of the per-sample increments
            of an integrated unmeasured disturbance added to each input (rad); 0 (default,
            the toolbox's) = none. See mpc/estimator.py for when it is needed.
        qp_eps_abs, qp_eps_rel, qp_max_iter, qp_polishing, qp_check_termination,
            qp_eps_infeasible, qp_time_limit_s: OSQP settings (qp_eps_infeasible sets both
            eps_prim_inf and eps_dual_inf: at OSQP's default 1e-4 it certified some
            always-feasible soft-bounded QPs at p = 100 "infeasible"; time limit 0 = none).
            Tolerance 3e-4 with polishing (which recovers the exact active-set solution) and
            a rho update every 25 iterations (qp_adaptive_rho_interval; 0 = OSQP's own
            choice) cut the worst-case iterations on a constraint-heavy 30 m step at p = 50
            from ~2200 to ~700 (p99 step 1.8 -> 0.75 ms) at the same closed-loop accuracy
            (benchmarks/bench_mpc.py, tests/test_mpc_controller.py).
            The defaults are a loose
            ADMM tolerance (1e-4) finished by OSQP's solution polishing, which recovers the
            exact active-set solution; on the preconditioned QP (see mpc.controller) that
            matches a dense exact solve to ~1e-12 in closed loop when polishing succeeds.
    """

    Ts: float = field(metadata=rule(0.0, lo_open=True))
    p: int = field(default=10, metadata=rule(1))
    m: int | tuple[int, ...] = field(default=2, metadata=rule(1))
    y_weights: Array = field(default=1.0, metadata=_WEIGHT)
    du_weights: Array = field(default=0.1, metadata=_WEIGHT)
    u_weights: Array = field(default=0.0, metadata=_WEIGHT)
    u_target: Array = field(default=0.0, metadata=rule(shape="profile"))
    u_min: Array = field(default=-math.inf, metadata=_BOUND)
    u_max: Array = field(default=math.inf, metadata=_BOUND)
    u_min_ecr: Array = field(default=0.0, metadata=_ECR)
    u_max_ecr: Array = field(default=0.0, metadata=_ECR)
    rate_min: Array = field(default=-math.inf, metadata=_BOUND)
    rate_max: Array = field(default=math.inf, metadata=_BOUND)
    rate_min_ecr: Array = field(default=0.0, metadata=_ECR)
    rate_max_ecr: Array = field(default=0.0, metadata=_ECR)
    y_min: Array = field(default=-math.inf, metadata=_BOUND)
    y_max: Array = field(default=math.inf, metadata=_BOUND)
    y_min_ecr: Array = field(default=1.0, metadata=_ECR)
    y_max_ecr: Array = field(default=1.0, metadata=_ECR)
    rho_eps: float | None = field(default=None, metadata=rule(1e-8))
    slack_weight: str = field(default="paper", metadata=rule(choices=SLACK_WEIGHT_RULES))
    slack_linear_weight: float = field(default=0.0, metadata=rule(0.0))
    y_bound_start: int = field(default=1, metadata=rule(1))
    backend: str = field(default="daqp", metadata=rule(choices=BACKEND_NAMES))
    reference_preview: bool = False
    disturbance_preview: bool = False
    estimator: str = field(default="kalman", metadata=rule(choices=ESTIMATORS))
    kalman_measurement_std: Array = field(default=1.0, metadata=_STD)
    kalman_disturbance_std: Array | None = field(default=None, metadata=_STD)
    kalman_input_noise_std: Array = field(default=1.0, metadata=_STD)
    kalman_input_disturbance_std: Array = field(default=0.0, metadata=rule(0.0, shape="vector"))
    qp_eps_abs: float = field(default=3e-4, metadata=rule(0.0))
    qp_eps_rel: float = field(default=3e-4, metadata=rule(0.0))
    # then the exact solver takes over (QPStatus.SOLVED_EXACT_FALLBACK)
    qp_max_iter: int = field(default=1000, metadata=rule(1, 2**31 - 1))
    qp_polishing: bool = True
    qp_check_termination: int = field(default=5, metadata=rule(1, 2**31 - 1))
    qp_adaptive_rho_interval: int = field(default=25, metadata=rule(0, 10**6))  # 0 = OSQP's choice
    qp_eps_infeasible: float = field(default=1e-7, metadata=rule(0.0))
    qp_time_limit_s: float = field(default=0.0, metadata=rule(0.0))
    # Not a setting: where the values came from, for error messages.
    source: str = field(default="<code>", compare=False, repr=False, metadata=INTERNAL)

    # ------------------------------------------------------------------ validation
    def __post_init__(self) -> None:
        where = label(self.source, MPCConfig)
        validate(self, where)  # each field on its own: type, range, shape (mpc.schema)
        # then what several fields say together, each error naming the field it blames
        err = functools.partial(fail, ConfigError, where)
        shapes = {name: np.shape(getattr(self, name)) for name in _PROFILES}
        _check_horizons(self, shapes, err)
        _check_bounds(self, shapes, err)
        _warn_hard_output_bounds(self, shapes, where)

    # ------------------------------------------------------------------ helpers
    @property
    def blocks(self) -> tuple[int, ...]:
        """Block lengths of the moves (sum p): int m -> (1,)*(m-1) + (p-m+1,)."""
        if isinstance(self.m, int):
            return (1,) * (self.m - 1) + (self.p - self.m + 1,)
        return tuple(self.m)

    @property
    def n_moves(self) -> int:
        """Number of free moves per input (the number of blocks)."""
        return len(self.blocks)

    def symmetric_bound(self, lo: str, hi: str, j: int = 0) -> float | None:
        """min(|lo|, |hi|) of the bound pair ``lo``/``hi`` (e.g. ``"u_min"``, ``"u_max"``) at
        the first sample, channel ``j``: the symmetric bound the metrics and the PID use;
        None when both sides are unbounded."""
        lo_v, hi_v = (float(np.ravel(getattr(self, name))[j] if np.ndim(getattr(self, name))
                            else getattr(self, name)) for name in (lo, hi))
        if math.isinf(lo_v) and math.isinf(hi_v):
            return None
        return min(abs(lo_v), abs(hi_v))

    def expand(self, name: str, n: int) -> np.ndarray:
        """The (p, n) array of profile ``name`` (weight/bound/ECR) for n channels.

        Raises ValueError naming the parameter when a per-channel length is not n.
        """
        if name not in _PROFILES:
            raise KeyError(name)
        v = np.asarray(getattr(self, name), dtype=float)
        if v.ndim == 0:
            return np.full((self.p, n), float(v))
        if v.ndim == 1:
            if v.shape[0] != n:
                raise ValueError(f"{name}: per-channel list has length {v.shape[0]}, "
                                 f"the model has {n} {'outputs' if _PROFILES[name] == 'y' else 'inputs'}")
            return np.tile(v, (self.p, 1))
        if v.shape[1] != n:
            raise ValueError(f"{name}: per-step array has {v.shape[1]} columns, the model has {n} "
                             f"{'outputs' if _PROFILES[name] == 'y' else 'inputs'}")
        return v.copy()

    def channel_vector(self, name: str, n: int) -> np.ndarray:
        """(n,) vector of estimator setting ``name`` (kalman_disturbance_std None -> Ts)."""
        raw = getattr(self, name)
        v = np.asarray(self.Ts if raw is None else raw, dtype=float)
        if v.ndim == 0:
            return np.full(n, float(v))
        if v.shape[0] != n:
            raise ValueError(f"{name}: length {v.shape[0]}, expected {n}")
        return v.copy()

    def resolved_rho_eps(self) -> float:
        """rho_eps; else "paper": 1e5 * max weight (1e5 if every weight is 0), "matlab": 1e5."""
        if self.rho_eps is not None:
            return self.rho_eps
        if self.slack_weight == "matlab":
            return MATLAB_ECR_WEIGHT
        wmax = max(float(np.max(np.asarray(getattr(self, w)))) for w in _WEIGHTS)
        # The paper's rule read literally: rho_eps multiplies eps^2 in J, the weights are
        # the toolbox's scale factors (squared inside J), rho_eps = 1e5 * max(w).
        return 1e5 * (wmax if wmax > 0 else 1.0)

    def replace(self, **changes: Any) -> "MPCConfig":
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def to_mapping(self) -> dict[str, Any]:
        """Plain dict (TOML-friendly: lists, floats, bools) of every setting."""
        out: dict[str, Any] = {}
        for f in fields(self):
            if f.name == "source":
                continue
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                v = [list(r) if isinstance(r, tuple) else r for r in v]
            if v is None:
                continue
            out[f.name] = v
        return out

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_mapping(cls, d: Mapping[str, Any], source: str = "<mapping>") -> "MPCConfig":
        """Build from a TOML-loaded mapping with keys named as the fields.

        Unknown key, wrong type, out-of-range, NaN or inf values raise ValueError naming the
        key and ``source``.
        """
        check_table(d, "", source)
        check_keys(d, settings(cls), source, what="MPC setting")
        if "Ts" not in d:
            raise fail(ConfigError, source, "Ts", "required setting missing")
        # "default" spells the toolbox default (None) in a file, where None cannot be written.
        kwargs: dict[str, Any] = {k: None if k in _DEFAULTABLE and v == "default" else v for k, v in d.items()}
        return cls(**kwargs, source=source)


Fail = Callable[[str, str], ConfigError]  # (key, message) -> the error naming the config's source


def _check_horizons(c: MPCConfig, shapes: dict[str, tuple[int, ...]], err: Fail) -> None:
    """m, y_bound_start and the per-step profiles against the prediction horizon p."""
    p = c.p
    if isinstance(c.m, int):
        if c.m > p:
            raise err("m", f"expected a control horizon <= p = {p}, got {c.m}")
    elif sum(c.m) != p:
        raise err("m", f"expected a blocking vector summing to p = {p}, got {c.m} (sum {sum(c.m)})")
    if c.y_bound_start > p:
        raise err("y_bound_start", f"expected an integer in [1, p = {p}], got {c.y_bound_start}")
    for name, shape in shapes.items():
        if len(shape) == 2 and shape[0] != p:
            raise err(name, f"expected a per-step array of p = {p} rows, got shape {shape}")
    if c.qp_eps_abs == 0.0 and c.qp_eps_rel == 0.0:
        raise err("qp_eps_abs", "expected qp_eps_abs or qp_eps_rel > 0 (OSQP could never stop), got both 0")


def _check_bounds(c: MPCConfig, shapes: dict[str, tuple[int, ...]], err: Fail) -> None:
    """Bounds: matching shapes with their ECRs, lower <= upper, a reachable input target, du = 0 allowed."""
    _check_ecr_shapes(shapes, err)
    for lo, hi in (("u_min", "u_max"), ("rate_min", "rate_max"), ("y_min", "y_max")):
        _check_bound_pair(c, lo, hi, err)
    _check_input_target(c, err)
    # Moves after the control horizon (and within blocks) are zero, so du = 0 must be allowed.
    if np.any(np.asarray(c.rate_min) > 0):
        raise err("rate_min", f"expected <= 0 (moves after the control horizon are zero), got {c.rate_min!r}")
    if np.any(np.asarray(c.rate_max) < 0):
        raise err("rate_max", f"expected >= 0 (moves after the control horizon are zero), got {c.rate_max!r}")


def _check_ecr_shapes(shapes: dict[str, tuple[int, ...]], err: Fail) -> None:
    """Each bound and its ECR have shapes that broadcast (matching channel counts)."""
    for name in _PROFILES:
        if name.endswith("_ecr"):
            bound = name[: -len("_ecr")]
            try:
                np.broadcast_shapes(shapes[bound], shapes[name])
            except ValueError:
                raise err(name, f"expected the shape of {bound} {shapes[bound]}, got {shapes[name]}") from None


def _check_bound_pair(c: MPCConfig, lo: str, hi: str, err: Fail) -> None:
    """A lower bound below +inf, an upper one above -inf, matching shapes, lower <= upper."""
    a, b = np.asarray(getattr(c, lo)), np.asarray(getattr(c, hi))
    if np.any(a == math.inf):
        raise err(lo, f"expected a lower bound below +inf, got {getattr(c, lo)!r}")
    if np.any(b == -math.inf):
        raise err(hi, f"expected an upper bound above -inf, got {getattr(c, hi)!r}")
    try:
        shape = np.broadcast_shapes(a.shape, b.shape)
    except ValueError:
        raise err(hi, f"expected the shape of {lo} {a.shape}, got {b.shape}") from None
    if np.any(np.broadcast_to(a, shape) > np.broadcast_to(b, shape)):
        raise err(lo, f"expected {lo} <= {hi} = {getattr(c, hi)!r}, got {getattr(c, lo)!r}")


def _check_input_target(c: MPCConfig, err: Fail) -> None:
    """The input target must be reachable: outside a hard input bound the u_weights term
    pulls every plan against that bound for ever."""
    ut = np.asarray(c.u_target)
    for bnd, ecr, sign in (("u_min", "u_min_ecr", -1.0), ("u_max", "u_max_ecr", 1.0)):
        b, e = np.asarray(getattr(c, bnd)), np.asarray(getattr(c, ecr))
        try:
            shape = np.broadcast_shapes(ut.shape, b.shape, e.shape)
        except ValueError:
            raise err("u_target", f"expected the shape of {bnd} {b.shape}, got {ut.shape}") from None
        utb, bb, eb = (np.broadcast_to(a, shape) for a in (ut, b, e))
        if np.any((eb == 0) & (sign * (utb - bb) > 0)):
            raise err("u_target", f"expected a target inside the hard input bounds, got {c.u_target!r}: "
                                  f"outside the hard bound {bnd} = {getattr(c, bnd)!r} (ECR 0)")


def _warn_hard_output_bounds(c: MPCConfig, shapes: dict[str, tuple[int, ...]], where: str) -> None:
    """A hard output bound is allowed, but may make the QP infeasible (paper, sec. 3.1)."""
    for bnd, ecr in (("y_min", "y_min_ecr"), ("y_max", "y_max_ecr")):
        shape = np.broadcast_shapes(shapes[bnd], shapes[ecr])
        b = np.broadcast_to(np.asarray(getattr(c, bnd)), shape)
        e = np.broadcast_to(np.asarray(getattr(c, ecr)), shape)
        if np.any(np.isfinite(b) & (e == 0)):
            warnings.warn(f"{where}: {ecr}: a hard output bound ({bnd}, ECR 0) may make the QP "
                          f"infeasible under disturbances or model mismatch", UserWarning, stacklevel=4)


#: Settings whose default (None) a file writes as the string "default".
_DEFAULTABLE = ("rho_eps", "kalman_disturbance_std")


def load_controller_configs(path: str, text: str | None = None) -> dict[str, MPCConfig]:
    """Load ``experiments/configs/controller.toml``-style tuning.

    The file has a table ``[mpc]`` (settings common to both variants) and a table
    ``[constraints]`` (settings added on top of ``[mpc]`` for the constrained variant).
    A named configuration derived from another file says ``base = "other.toml"`` (relative
    to this file) at the top: the base's tables are read first and this file's keys
    replace or add to them (e.g. ``controller_offset_free.toml``).
    Returns ``{"unconstrained": MPCConfig, "constrained": MPCConfig}``.
    """
    base, cons = _read_controller_tables(path, text, ())
    return {
        "unconstrained": MPCConfig.from_mapping(base, source=f"{path} [mpc]"),
        "constrained": MPCConfig.from_mapping({**base, **cons},
                                              source=f"{path} [mpc]+[constraints]"),
    }


def _read_controller_tables(path: str, text: str | None, seen: tuple[str, ...]
                            ) -> tuple[dict[str, Any], dict[str, Any]]:
    """([mpc], [constraints]) of a controller file, its ``base`` chain merged in."""

    try:
        if text is None:
            with open(path, "rb") as fh:
                doc = tomllib.load(fh)
        else:
            doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise fail(ConfigError, path, "", f"not valid TOML ({exc})") from None
    check_keys(doc, ("mpc", "constraints", "base"), path, what="table ([mpc], [constraints] and an optional "
                                                              "base = \"file.toml\")")
    mpc_t: dict[str, Any] = {}
    cons_t: dict[str, Any] = {}
    if "base" in doc:
        if not isinstance(doc["base"], str):
            raise fail(ConfigError, path, "base", f"expected a file name, got {doc['base']!r}")
        base_path = os.path.join(os.path.dirname(os.path.abspath(path)), doc["base"])
        if os.path.abspath(base_path) in seen or os.path.abspath(base_path) == os.path.abspath(path):
            raise fail(ConfigError, path, "base", f"expected a file that is not its own base, got {doc['base']!r}, "
                                                  "which makes a cycle of base files")
        if not os.path.exists(base_path):
            raise fail(ConfigError, path, "base", f"no file {base_path}")
        mpc_t, cons_t = _read_controller_tables(base_path, None, seen + (os.path.abspath(path),))
    elif "mpc" not in doc:
        raise fail(ConfigError, path, "mpc", "expected a table of MPC settings, got none (the table is required)")
    for name, table in (("mpc", mpc_t), ("constraints", cons_t)):
        t = doc.get(name, {})
        if not isinstance(t, dict):
            raise fail(ConfigError, path, name, f"expected a table, got {t!r}")
        table.update(t)
    return mpc_t, cons_t
