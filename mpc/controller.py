"""The linear MPC of the paper (eq. 6-12) with MATLAB MPC Toolbox semantics.

``MPC(model, config)`` solves the condensed QP of :mod:`mpc.qp` every sample with a backend
of :mod:`mpc.backends` (DAQP by default); ``AnalyticMPC(model, config)`` applies the
unconstrained optimum (eq. 10-12) as a gain computed once. Both follow the ``Controller``
protocol of ARCHITECTURE.md. One step at sample k reads as the equations:

  1. inputs checked (shape, finiteness, meaning: a ValueError naming the array; the common
     case is a few type and shape comparisons and one finiteness test on the whole buffer);
  2. estimator (:mod:`mpc.estimator`, the one Kalman filter), one mat-vec:
     [e; xa[k|k]] = [[-C_a, I], [I - M C_a, M]] [xa[k|k-1]; y(k)];
  3. QP parameter vector w = [xa[k|k]; u(k-1); r; v; 1] (u(k-1) written there by the
     previous step) and, in one mat-vec, the QP's vectors [g; l; u] (:mod:`mpc.qp`) and the
     certificate's row violations c: [g; l; u; c] = K w;
  4. solve (MPC):
     a. certificate: the moves' unconstrained minimiser dU0 = -Hm^-1 g_m with eps = 0 is
        the QP's exact optimum when it satisfies every row: c = [A z0 - u; l - A z0] on the
        sides with a bound, z0 = [dU0; 0], as the map K_c = [A_m N_m K_g - K_u; ...] of w
        (its values are the step's A z0 - u up to rounding, ~1e-16 of the rows' size), all
        <= 0 (the slack is decoupled from the moves and its linear cost is >= 0, so eps = 0
        is optimal too); then dU0 = N_m g_m (one mat-vec) and its stationarity residual
        Hm dU0 + g_m (one mat-vec) is computed and reported. SOLVED, no solver call
        (iterations 0, solver_status 0). Not for the "dense" reference backend, which
        always solves;
     a'. warm certificate: the rows active in the last accepted answer (a solver's or this
        certificate's; none after reset) tried as this QP's active set W: the equality-
        constrained minimiser of W in DAQP's form (H = R'R, M = A R^-1: S lambda = -(b_W +
        M_W R^-T g), S = M_W M_W', z = -R^-1 (R^-T g + M_W' lambda)), accepted when every
        dual pushes from its row's side and the KKT residual (:mod:`mpc.kkt`) is within
        KKT_TOL: the QP's optimum, as a solver's answer would be. SOLVED, no solver call
        (iterations 0, solver_status 0, active rows). Along a manoeuvre that rides a bound
        the active set rarely changes, so most constrained samples end here. Not for "dense";
     b. otherwise the primary backend's answer is used only if its KKT residual
        (:mod:`mpc.kkt`, two mat-vecs on the stacked buffer) is within the backend's
        tolerance; otherwise the exact solver solves the same QP (SOLVED_EXACT_FALLBACK);
        the plane is held only on a QP the exact solver certifies infeasible (INFEASIBLE);
  5. u(k) = u(k-1) + du(k) (clipped to the hard bounds at the last rounding bit);
  6. estimator time update xa[k+1|k] = A_a xa[k|k] + B_a u(k) + Bv_a v(k), one mat-vec on
     [w; z] written into the estimator's prior;
  7. the record: a ControlStep whose arrays are views of one copy of the buffer, and whose
     plan Y = f(w) + G dU, U = u(k-1) + Mb dU (one mat-vec on [w; z]) is computed when
     y_pred or u_pred is first read.

Every per-step vector lives in one buffer s = [y (nc); e (ny); w (nw); z (nz); u (nu); k]
(duals, innovation, parameters, QP variables z = [dU; eps_s], applied input, K w) so that
the fused maps above read and write slices of it, not copies; no numpy array is allocated per
step but the record's copy of [e; w; z; u] and what the solver returns (a few small Python
lists are: ``tolist`` for the norms and sums below). Per-step cost of this Python code on a
slow machine is the number of numpy calls, not their arithmetic: the mat-vecs are bound
``ndarray.dot(x, out)`` methods (half ``np.dot``'s call cost, the same bits), maxima are
``v[argmax(v)]``, small norms and the finiteness test run on Python floats.

Two implementations of the step (``step_core``): this module's Python code is the reference
(``step_core="python"``); mpc/_stepcore.c is its compiled twin (``"compiled"``, the default
where the extension is built, see ``STEP_CORES``): the same maps on the same buffer s, bound
once at construction, steps 2-7 as plain C loops in one call, the record built there too.
With the daqp backend step 4b runs there as well: DAQP's own C code (release 0.11.0, the daqp
package's, compiled into the extension from third_party/daqp) on a workspace set up as
:class:`mpc.backends.daqp_backend.DAQPBackend` sets up its model, so that no Python runs on
a solver step; what DAQP does not answer exactly goes to the same Python fallback
(``MPC._fall_back``). The other backends stay Python calls (step 4b: ``MPC._solve_qp``, then
the compiled KKT check and finish). Inputs off its common path (another dtype or shape, a non-finite value, the
first step after a reset without x0) go through :meth:`_Base._load`, so the errors are this
module's. The C loops sum in another order than numpy's BLAS: values agree to rounding,
statuses, counts and holds are identical (tests/test_mpc_stepcore.py; OSQP's iteration
count and polish outcome are not continuous in the data's last bit, see there); the compiled
DAQP and the daqp package take the same iterations to the same exit flags there.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np
from scipy.linalg import solve_triangular

from .backends import EXACT_BACKENDS, Outcome, QPSolution, make_backend
from .config import MPCConfig
from .estimator import FullStateEstimator, KalmanEstimator
from .kkt import KKTCheck
from .model import LinearModel
from .qp import CondensedQP, build_condensed_qp
from .types import KKT_TOL, ControlStep, QPStatus

try:
    from . import _stepcore       # the compiled step (mpc/_stepcore.c), built by pip install
except ImportError:               # pragma: no cover - a checkout whose extension is not built
    _stepcore = None  # type: ignore[assignment]

__all__ = ["MPC", "AnalyticMPC", "STEP_CORES"]

#: The implementations of a step: "compiled" (mpc/_stepcore.c, the default where it is built)
#: and "python" (this module's code, the reference the compiled one is tested against).
STEP_CORES = ("compiled", "python")

_F8 = np.dtype(np.float64)
_new = object.__new__
_set = object.__setattr__          # ControlStep is frozen: records are filled once, here
_perf = time.perf_counter
_SOLVED = Outcome.SOLVED
_INFEASIBLE = Outcome.INFEASIBLE
_hypot = math.hypot
_ST_SOLVED = QPStatus.SOLVED
_ST_UNC = QPStatus.UNCONSTRAINED
_ST_FB = QPStatus.SOLVED_EXACT_FALLBACK


class _Base:
    """Estimator, inputs, plan and record shared by MPC and AnalyticMPC."""

    def __init__(self, model: LinearModel, config: MPCConfig, step_core: str | None = None) -> None:
        if not isinstance(config, MPCConfig):
            raise TypeError("config: expected an MPCConfig")
        if not isinstance(model, LinearModel):
            raise TypeError("model: expected a LinearModel")
        self.step_core: str = _step_core_name(step_core)
        self._core: _stepcore.Core | None = None  # bound at the end of the subclass's __init__
        self.config = config
        self.Ts: float = config.Ts
        if model.Ts is None or abs(model.Ts - config.Ts) > 1e-12:
            model = model.discretize(config.Ts)
        self.model: LinearModel = model
        self.p = p = config.p
        self.nu, self.ny, self.nv = model.nu, model.ny, model.nv
        nu, ny = self.nu, self.ny
        self._full_state = config.estimator == "full_state"
        self.estimator: KalmanEstimator | FullStateEstimator = (
            FullStateEstimator(model) if self._full_state else KalmanEstimator.from_config(model, config))
        est = self.estimator
        self.qp: CondensedQP = build_condensed_qp(est.Aa, est.Ba, est.Bva, est.Ca, config)
        qp = self.qp
        ev = np.linalg.eigvalsh(qp.H)
        if not ev[0] > 1e-12 * max(1.0, ev[-1]):
            raise ValueError(
                f"y_weights/du_weights/u_weights: the QP Hessian is not positive definite "
                f"(smallest eigenvalue {ev[0]:.3g}): some move is not weighted at all; give "
                f"du_weights > 0 or output/input weights that see every move")
        self.nx, self.nd, self.nxa = model.nx, est.nd, est.nxa
        self._rprev = config.reference_preview
        self._vprev = config.disturbance_preview
        self._nm = qp.n_moves
        nc, nw, nz = qp.nc, qp.nw, qp.nz
        ny, nxa = self.ny, est.nxa
        # s = [y (nc); e (ny); w (nw); z (nz); u (nu); k]: duals, innovation, parameters, QP
        # variables, applied input, and the QP vectors k = K w of the step's parameter map
        # (MPC: [g; l; u; c], see MPC._parameter_map; empty for AnalyticMPC), so that the
        # certificate's stationarity map reads z and g in one slice (module docstring).
        self._o_e = nc
        self._o_w = o_w = nc + ny
        self._o_z = o_z = o_w + nw
        self._o_u = o_u = o_z + nz
        self._K: np.ndarray = self._parameter_map()
        self._s = np.zeros(o_u + nu + self._K.shape[0])
        self._k = self._s[o_u + nu:]               # K w
        self._y = self._s[:nc]                     # views into s
        self._ew = self._s[nc:o_w + nxa]           # [e; xa[k|k]], the estimator's output
        self._w = self._s[o_w:o_z]
        self._z = self._s[o_z:o_u]
        self._wz = self._s[o_w:o_u]                # [w; z]
        self._ewz = self._s[nc:o_u]                # [e; w; z]: what the finite check reads
        self._rec = self._s[nc:o_u + nu]           # [e; w; z; u]: one copy per step record
        self._w[qp.w_one] = 1.0
        self._wr = self._w[qp.w_r]                 # views into w
        self._wv = self._w[qp.w_v]
        # Plan [Y; U] = P [w; z]: Y = f + G dU (f = F w, mpc.qp), U = u(k-1) + Mb dU; built
        # lazily by the step record (mpc.types.ControlStep.y_pred / u_pred).
        nm = qp.n_moves
        self._pny = pny = p * ny
        pnu = p * nu
        P = np.zeros((pny + pnu, nw + nz))
        P[:pny, :nw] = qp.Kall[qp.f_rows]
        P[:pny, nw:nw + nm] = qp.G
        P[pny:, qp.w_u] = np.tile(np.eye(nu), (p, 1))
        P[pny:, nw:nw + nm] = qp.Mb
        self._P = np.ascontiguousarray(P)
        # The estimator's time update, linear in [w; z] too:
        # xa[k+1|k] = Aa xa[k|k] + Ba (u(k-1) + du(k)) + Bva v(k), written into its prior.
        self._prior = est.prior_buffer if est.stateful else None
        if self._prior is not None:
            Tx = np.zeros((nxa, nw + nz))
            Tx[:, qp.w_x] = est.Aa
            Tx[:, qp.w_u] = est.Ba
            Tx[:, nw:nw + nu] = est.Ba
            v0 = qp.w_v.start
            Tx[:, v0:v0 + self.nv] = est.Bva
            self._Tx = np.ascontiguousarray(Tx)
            self._time_update = self._Tx.dot   # bound ndarray.dot(x, out): half np.dot's call cost
        self._layout = _RecordLayout(self)
        self._u_prev = self._s[o_u:o_u + nu]       # u(k-1) until the step writes u(k) here
        self._wu = self._w[qp.w_u]                 # u(k-1) in w; the step carries u(k) over
        self._i_wu = o_w + qp.w_u.start if nu == 1 else -1   # ... as one scalar when nu = 1
        self._y_shape = (ny,)
        self._x_shape = (self.nx,)
        self._r_shape = (ny,) if qp.w_r.stop - qp.w_r.start == ny else None
        self._w_u = qp.w_u
        self.reset()

    # ------------------------------------------------------------------ protocol
    def reset(self, u_prev: np.ndarray | None = None, x0: np.ndarray | None = None) -> None:
        """Start a new run.

        Args:
            u_prev: (nu,) last applied input, rad (default 0).
            x0: (nx,) initial state estimate. Default (None): initialised from the first
                measurement (see KalmanEstimator.reset); disturbance estimates start at 0.
        """
        if u_prev is not None:
            u0 = np.asarray(u_prev, float)
            if u0.size != self.nu or not np.all(np.isfinite(u0)):
                raise ValueError(f"u_prev: expected {self.nu} finite value(s), got {u_prev!r}")
            self._check_start_input(u0.reshape(self.nu))
        if x0 is not None:
            xs = np.asarray(x0, float)
            if xs.size != self.nx or not np.all(np.isfinite(xs)):
                raise ValueError(f"x0: expected {self.nx} finite values, got {x0!r}")
            x0 = xs.reshape(self.nx)
        self._u_prev[:] = 0.0 if u_prev is None else np.asarray(u_prev, float).reshape(self.nu)
        self._wu[:] = self._u_prev
        self.estimator.reset(x0)
        self._reset_solver()
        if self._core is not None:
            self._core.set_pending(self.estimator.init_pending)

    def _check_start_input(self, u0: np.ndarray) -> None:
        """Refuse a start no first move can bring inside a hard input bound.

        With u0 outside [u_min, u_max] the first planned input must come back inside at
        once; a hard rate bound allows at most ``rate * Ts`` of that, so a start further out
        makes every QP infeasible (the controller could only hold). Starts it can recover
        from, or whose bound or rate is soft, are allowed.
        """
        cfg, nu = self.config, self.nu
        row = {name: cfg.expand(name, nu)[0] for name in
               ("u_min", "u_max", "u_min_ecr", "u_max_ecr", "rate_min", "rate_max", "rate_min_ecr", "rate_max_ecr")}
        Ts = cfg.Ts
        above = u0 - row["u_max"]
        below = row["u_min"] - u0
        reach_down = np.where(row["rate_min_ecr"] == 0, -row["rate_min"] * Ts, np.inf)
        reach_up = np.where(row["rate_max_ecr"] == 0, row["rate_max"] * Ts, np.inf)
        bad = ((row["u_max_ecr"] == 0) & (above > reach_down + 1e-12)) | \
              ((row["u_min_ecr"] == 0) & (below > reach_up + 1e-12))
        if np.any(bad):
            raise ValueError(f"u_prev: {u0.tolist()} is further outside the hard input bounds "
                             f"[{row['u_min'].tolist()}, {row['u_max'].tolist()}] than one move within the "
                             f"hard rate bound can recover, so every QP would be infeasible (soften a bound "
                             f"with an ECR > 0 or start inside it)")

    def _reset_solver(self) -> None:  # overridden
        pass

    def _parameter_map(self) -> np.ndarray:  # overridden
        """The (nk, nw) map K whose K w the step writes at s's tail (none here)."""
        return np.zeros((0, self.qp.nw))

    @property
    def u_prev(self) -> np.ndarray:
        """Last applied input (nu,), a copy."""
        return self._u_prev.copy()

    @property
    def x_prior(self) -> np.ndarray:
        """Estimator's prior xa[k|k-1] (nxa,) for the next step, a copy."""
        return self.estimator.x_prior

    def unconstrained_gain(self) -> np.ndarray:
        """(nu, nw) map from the QP parameter vector w (mpc.qp) to the unconstrained first
        move du(k) = -(H_m^-1 g(w))[:nu] (eq. 10), for analysis (mpc.analysis)."""
        qp = self.qp
        nm = qp.n_moves
        return -np.linalg.solve(qp.H[:nm, :nm], qp.Kall[:nm])[: qp.nu]

    # ------------------------------------------------------------------ inputs
    def _load(self, y_meas, r_preview, v_preview, x_meas) -> tuple[np.ndarray, np.ndarray | None]:
        """Check the run-time arrays and write s's e and w slots (innovation, xa[k|k], r, v;
        u(k-1) is already in w, written by the previous step or reset); the checked y_meas
        and x_meas (float64).

        Raises ValueError naming the array for a wrong shape, a non-finite entry or an
        array the model has no use for; the estimator's prior is not changed then. The
        common case (float64 arrays of the right shape, no disturbance) costs a few type
        and shape comparisons.
        """
        y = y_meas
        if type(y) is not np.ndarray or y.dtype is not _F8 or y.shape != self._y_shape:
            y = self._checked_measurement(y_meas)
        if x_meas is not None:
            x_meas = self._checked_state(x_meas)
        r = r_preview
        if type(r) is np.ndarray and r.shape == self._r_shape and r.dtype is _F8:
            self._wr[:] = r                            # r(k), held by the QP (the toolbox)
        else:
            self._load_reference(r_preview)
        if v_preview is not None or self.nv:
            self._load_disturbance(v_preview)
        self.estimator.correct(y, x_meas, self._ew)   # [e; xa[k|k]] into s
        # One finiteness test for everything e and w are made of (y, x_meas, r, v): a NaN or
        # inf anywhere makes the sum non-finite. The estimator's prior has not moved yet.
        if not math.isfinite(sum(self._ewz.tolist())):
            self._raise_not_finite(y, x_meas)
        return y, x_meas

    def _checked_measurement(self, y_meas) -> np.ndarray:
        y = _as_float(y_meas, "y_meas")
        if y.shape != self._y_shape:
            raise ValueError(f"y_meas: expected shape {self._y_shape} (outputs {self.model.output_names}), "
                             f"got {y.shape}")
        return y

    def _checked_state(self, x_meas) -> np.ndarray:
        if np.shape(x_meas) != self._x_shape:
            raise ValueError(f"x_meas: expected shape {self._x_shape} (states {self.model.state_names}), "
                             f"got {np.shape(x_meas)}")
        return _as_float(x_meas, "x_meas") if self._full_state else x_meas

    def _raise_not_finite(self, y: np.ndarray, x_meas: np.ndarray | None) -> None:
        """The ValueError naming the first run-time array with a NaN or inf."""
        for name, a in (("y_meas", y), ("x_meas", x_meas), ("r_preview", self._wr), ("v_preview", self._wv)):
            if a is not None and not np.isfinite(a).all():
                raise ValueError(f"{name}: must be finite, got {np.asarray(a).tolist()}")
        raise ValueError("y_meas: the estimate is not finite")  # pragma: no cover

    def _load_reference(self, r_preview) -> None:
        ny, p = self.ny, self.p
        r = r_preview if type(r_preview) is np.ndarray and r_preview.dtype == np.float64 \
            else _as_float(r_preview, "r_preview")
        if r.ndim == 1:
            if r.shape[0] != ny:
                raise ValueError(f"r_preview: expected ({ny},) or (rows <= p = {p}, {ny}) (outputs "
                                 f"{self.model.output_names}), got shape {r.shape}")
            rows = r.reshape(1, ny)
        elif r.ndim == 2 and r.shape[1] == ny and r.shape[0] >= 1:
            rows = r
        else:
            raise ValueError(f"r_preview: expected ({ny},) or (rows >= 1, {ny}) (outputs "
                             f"{self.model.output_names}), got shape {r.shape}")
        _fill(self._wr, rows, self._rprev, p)      # without look-ahead: r(k) held (the toolbox)

    def _load_disturbance(self, v_preview) -> None:
        nv, p = self.nv, self.p
        if v_preview is None:
            if nv:
                self._wv[:] = 0.0
            return
        if not nv:
            raise ValueError("v_preview: the model has no measured-disturbance input "
                             "(paper_model(measured_disturbance=True) adds one); pass None")
        v = _as_float(v_preview, "v_preview")
        if v.ndim == 1:
            v = v.reshape(1, -1)
        if v.ndim != 2 or v.shape[1] != nv or v.shape[0] < 1:
            raise ValueError(f"v_preview: expected ({nv},) or (rows >= 1, {nv}) for v(k..), got shape "
                             f"{np.shape(v_preview)}")
        _fill(self._wv, v, self._vprev, p)

    # ------------------------------------------------------------------ plan and record
    def _finish(self, eps: float, status: QPStatus, iters: int, t_solve: float, n_active: int,
                t0: float, code: int = 0, polish: int = 0, kkt: float = 0.0) -> ControlStep:
        """Apply u(k) = u(k-1) + dU[0] (dU in s's z slot), write the estimator's next prior
        and return the record (its plan is computed when first read)."""
        self._apply()
        if self._prior is not None:                    # xa[k+1|k] = Tx [w; z]
            self._time_update(self._wz, self._prior)
        rec = _new(_PlannedStep)
        _set(rec, "_r", self._rec.copy())
        if self._i_wu >= 0:                            # u(k) becomes the next step's u(k-1)
            s = self._s
            s[self._i_wu] = s[self._o_u]
        else:
            self._wu[:] = self._u_prev
        _set(rec, "_l", self._layout)
        _set(rec, "_plan", None)
        _set(rec, "_m", (eps, status, iters, t_solve,
                         not (status is _ST_SOLVED or status is _ST_UNC or status is _ST_FB),
                         n_active, _perf() - t0, code, polish, kkt))
        return rec

    def _apply(self) -> None:
        """u(k) = u(k-1) + du(k) into s's u slot (MPC clips du(k) to the hard bounds first)."""
        s = self._s
        if self._i_wu >= 0:                            # nu = 1: one float addition
            s[self._o_u] = s[self._i_wu] + s[self._o_z]
        else:
            np.add(self._wu, self._z[:self.nu], self._u_prev)

    # ------------------------------------------------------------------ the compiled step
    def _bind_core(self) -> None:
        """Bind the compiled step (mpc/_stepcore.c) to this controller's buffers, once."""
        if self.step_core == "compiled":
            assert _stepcore is not None
            self._core = _stepcore.Core(self._core_spec())

    def _core_spec(self) -> dict:
        """What mpc/_stepcore.c reads: sizes, offsets into s, the buffers it writes (s, the
        estimator's prior), the maps of the steps (transposed: column-major), the record's
        type and its slot descriptors."""
        qp, est = self.qp, self.estimator
        stateful = self._prior is not None
        spec = dict(
            ny=self.ny, nx=self.nx, nxa=self.nxa, nu=self.nu, nw=qp.nw, nz=qp.nz, nc=qp.nc, nm=qp.n_moves,
            nk=self._K.shape[0], p=self.p, o_e=self._o_e, o_w=self._o_w, o_z=self._o_z, o_u=self._o_u,
            o_k=self._o_u + self.nu, w_r=qp.w_r.start, nr=qp.w_r.stop - qp.w_r.start, w_v=qp.w_v.start,
            nvv=qp.w_v.stop - qp.w_v.start, nv=self.nv, w_u=qp.w_u.start,
            full_state=self._full_state, stateful=stateful, rprev=self._rprev, vprev=self._vprev,
            pending=est.init_pending, s=self._s, KT=_cm(self._K),
            scratch=np.zeros(self.nxa + 2 * self.ny + qp.nz + qp.n_moves),
            rec_type=_PlannedStep, layout=self._layout, copy=self._rec.copy,
            st_solved=_ST_SOLVED, st_unc=_ST_UNC, st_fb=_ST_FB, st_inf=QPStatus.INFEASIBLE,
            **{"d" + name: _PlannedStep.__dict__[name] for name in _PlannedStep.__slots__},  # slot descriptors
            analytic=True, certify=False, slack=False, clip=False, s_eps=0.0, slack_row=-1,
            warm_ok=False, daqp=False, kkt_tol=KKT_TOL, pivot_tol=WARM_PIVOT_TOL,
            g0=0, l0=0, c0=0, nck=0, nb=0)
        if isinstance(est, KalmanEstimator):
            spec["McT"] = _cm(est.correction_map)
        else:
            spec["CT"] = _cm(est.Ca)
        if stateful:
            spec.update(prior=self._prior, TxT=_cm(self._Tx))
        return spec

    def _load_and_resume(self, core: _stepcore.Core, y_meas, r_preview, v_preview, x_meas):
        """The compiled step for inputs off its path (``core.step`` returned None: other
        dtypes or shapes, non-finite values, the first step after a reset without x0):
        :meth:`_load` checks and loads them, with its errors, and the core goes on from the
        checked arrays (its own estimator correction, so that a step's values do not depend on
        which of the two read its inputs). Its record, or True when a QP is to be solved (MPC)."""
        y, x = self._load(y_meas, r_preview, v_preview, x_meas)
        return core.resume(self.estimator.init_pending, y, x if self._full_state else None)


class _RecordLayout:
    """Where a step record's arrays sit in its copy r = [e; w; z; u] of the controller's
    buffer, and the plan map P ([Y; U] = P [w; z])."""

    __slots__ = ("e", "x", "d", "du", "u", "wz", "P", "pny", "p", "ny", "nu")

    def __init__(self, c: "_Base") -> None:
        ny, nx, nxa, nw, nz, nu = c.ny, c.nx, c.nxa, c.qp.nw, c.qp.nz, c.nu
        self.e = slice(0, ny)
        self.x = slice(ny, ny + nx)
        self.d = slice(ny + nx, ny + nxa)
        self.du = slice(ny + nw, ny + nw + nu)
        self.u = slice(ny + nw + nz, ny + nw + nz + nu)
        self.wz = slice(ny, ny + nw + nz)
        self.P, self.pny, self.p, self.ny, self.nu = c._P, c._pny, c.p, ny, nu


class _PlannedStep(ControlStep):
    """The controllers' ControlStep: the same fields, its arrays read from one private copy
    of the controller's buffer (views into it), the plan y_pred / u_pred computed on first
    read (one mat-vec, then kept). Immutable like ControlStep; pickles as a ControlStep."""

    __slots__ = ("_r", "_l", "_plan", "_m")
    _r: np.ndarray              # private copy of the controller's record buffer
    _l: _RecordLayout
    _plan: np.ndarray | None    # [y_pred; u_pred] flattened, None until first read
    _m: tuple                   # the scalar fields, in the order of the properties below

    epsilon = property(lambda s: s._m[0])
    status = property(lambda s: s._m[1])
    iterations = property(lambda s: s._m[2])
    solve_time_s = property(lambda s: s._m[3])
    held = property(lambda s: s._m[4])
    n_active = property(lambda s: s._m[5])
    step_time_s = property(lambda s: s._m[6])
    solver_status = property(lambda s: s._m[7])
    polish_status = property(lambda s: s._m[8])
    kkt_residual = property(lambda s: s._m[9])

    u = property(lambda s: s._r[s._l.u])
    du = property(lambda s: s._r[s._l.du])
    x_est = property(lambda s: s._r[s._l.x])
    d_est = property(lambda s: s._r[s._l.d])
    innovation = property(lambda s: s._r[s._l.e])

    def _planned(self) -> np.ndarray:
        plan = self._plan
        if plan is None:
            L = self._l
            plan = L.P @ self._r[L.wz]
            _set(self, "_plan", plan)
        return plan

    @property
    def y_pred(self) -> np.ndarray:
        L = self._l
        return self._planned()[:L.pny].reshape(L.p, L.ny)

    @property
    def u_pred(self) -> np.ndarray:
        L = self._l
        return self._planned()[L.pny:].reshape(L.p, L.nu)

    def __reduce__(self):
        return ControlStep, tuple(getattr(self, f.name) for f in dataclasses.fields(ControlStep))


def _step_core_name(step_core: str | None) -> str:
    """The step implementation a controller uses (STEP_CORES): None means "compiled" where the
    extension is built, else "python"."""
    if step_core is None:
        return "python" if _stepcore is None else "compiled"
    if step_core not in STEP_CORES:
        raise ValueError(f"step_core: must be one of {STEP_CORES} or None, got {step_core!r}")
    if step_core == "compiled" and _stepcore is None:
        raise ValueError("step_core: 'compiled' needs the extension mpc._stepcore, which is not built here "
                         "(pip install -e . builds it)")
    return step_core


#: A pivot of the warm certificate's Cholesky factor below this share of S's largest diagonal
#: entry: the active rows are (nearly) dependent, not a regular active set; the solver decides.
WARM_PIVOT_TOL = 1e-12


def _cholesky_solve(S: np.ndarray, rhs: np.ndarray) -> np.ndarray | None:
    """x with S x = rhs for the small symmetric S (k x k, k <= the QP's variables) by
    Cholesky, the loops of mpc/_stepcore.c's; None when a pivot is not above
    WARM_PIVOT_TOL x max(diag S) (S not safely positive definite)."""
    k = S.shape[0]
    L = np.zeros((k, k))
    floor = WARM_PIVOT_TOL * float(np.max(np.diag(S)))
    for j in range(k):
        d = S[j, j] - float(L[j, :j] @ L[j, :j])
        if not d > floor:
            return None
        L[j, j] = math.sqrt(d)
        for i in range(j + 1, k):
            L[i, j] = (S[i, j] - float(L[i, :j] @ L[j, :j])) / L[j, j]
    x = np.zeros(k)
    for i in range(k):                      # L t = rhs
        x[i] = (rhs[i] - float(L[i, :i] @ x[:i])) / L[i, i]
    for i in reversed(range(k)):            # L' x = t
        x[i] = (x[i] - float(L[i + 1:, i] @ x[i + 1:])) / L[i, i]
    return x


def _cm(M: np.ndarray) -> np.ndarray:
    """M column-major (its transpose, C-contiguous float64), as mpc/_stepcore.c reads maps."""
    return np.ascontiguousarray(np.asarray(M, dtype=np.float64).T)


def _fill(buf: np.ndarray, rows: np.ndarray, preview: bool, p: int) -> None:
    """Write the (rows, n) samples into w's slot ``buf``: with preview the first p rows (fewer:
    the last one held to the horizon's end), without it the first row alone (held by the QP)."""
    if preview:
        n = min(rows.shape[0], p)
        b = buf.reshape(p, rows.shape[1])
        b[:n] = rows[:n]
        b[n:] = rows[n - 1]
    else:
        buf[:] = rows[0]


def _as_float(a, name: str) -> np.ndarray:
    try:
        return np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected an array of numbers, got {a!r}") from None


def _certificate_rows(qp: CondensedQP, Nm: np.ndarray) -> np.ndarray:
    """(rows, nw) map from w to the violations [A z0 - u; l - A z0] of the rows with a bound
    (none-bounds and the slack row eps >= 0 left out) by z0 = [dU0; 0], dU0 = Nm g_m(w) =
    -Hm^-1 g_m(w): the unconstrained minimiser satisfies every row iff all are <= 0. The map
    is the product of the step's own maps (K's g, l and u rows, A), so its values equal the
    step's A z0 - u up to rounding (~1e-16 of the rows' size)."""
    nm, nc = qp.n_moves, qp.nc
    Ku, Kl = qp.K[qp.u_rows], qp.K[qp.l_rows]
    Az0 = qp.A[:, :nm] @ (Nm @ qp.K[qp.g_rows][:nm])          # (nc, nw): w -> A z0
    hi = np.isfinite(qp.u0)
    lo = np.isfinite(qp.l0)
    if qp.has_slack:
        lo[nc - 1] = False                                     # eps = 0 meets eps >= 0
    return np.vstack([Az0[hi] - Ku[hi], Kl[lo] - Az0[lo]])


class MPC(_Base):
    """Constrained linear MPC (paper eq. 6-9), one QP per sample.

    Args:
        model: the controller's LinearModel (continuous; discretised at config.Ts by ZOH).
        config: MPCConfig.
        backend: overrides ``config.backend``: "daqp" (default, exact dual active set),
            "osqp" (ADMM, sparse) or "dense" (the in-project reference, slow).
        step_core: "compiled" (mpc/_stepcore.c: the step's arithmetic in C, with daqp its
            solve too; osqp and dense through their Python calls), "python" (this module's code, the reference
            implementation), or None (default): "compiled" where the extension is built, else
            "python". Both give the same statuses, counts and errors, and values equal to
            rounding (tests/test_mpc_stepcore.py); ``self.step_core`` says which runs.

    ``step(y_meas (ny,), r_preview, v_preview, x_meas) -> ControlStep``:
        y_meas: (ny,) measured outputs y(k) (model.output_names order; m, rad).
        r_preview: (ny,) the reference now, r(k), held over the horizon (the toolbox without
            look-ahead); with ``reference_preview`` a (rows, ny) look-ahead r(k+1..k+p)
            (fewer rows: the last is held). Without preview a 2-D array's first row is used.
        v_preview: None, (nv,) v(k), or (rows, nv) v(k..k+p) with ``disturbance_preview``;
            only for a model with a measured-disturbance input.
        x_meas: (nx,) measured state, required with ``estimator = "full_state"``.
    """

    def __init__(self, model: LinearModel, config: MPCConfig, backend: str | None = None,
                 step_core: str | None = None) -> None:
        name = config.backend if backend is None else backend
        if backend is not None and not isinstance(backend, str):
            raise ValueError(f"backend: must be a backend name, got {backend!r}")
        self.backend = name
        super().__init__(model, config, step_core)
        qp = self.qp
        nm = qp.n_moves
        nglu = qp.nz + 2 * qp.nc
        k = self._k                                    # K w = [g; l; u; c] (_parameter_map)
        self._g, self._l, self._u = k[qp.g_rows], k[qp.l_rows], k[qp.u_rows]
        self._c = k[nglu:]
        # max(c) as c[argmax(c)]: ufunc.reduce costs several times argmax here; a NaN is the max
        self._c_argmax, self._c_item = self._c.argmax, self._c.item
        self._gm = self._g[:nm]
        # The certificate's stationarity residual Hm dU0 + g_m, one mat-vec on the slice
        # [dU0; eps; u; g_m] of s.
        o_z, o_g = self._o_z, self._o_u + self.nu
        Mst = np.zeros((nm, o_g + nm - o_z))
        Mst[:, :nm] = self._Hm
        Mst[:, o_g - o_z:] = np.eye(nm)
        self._Mst = Mst
        self._zg = self._s[o_z:o_g + nm]
        # The step's mat-vecs as bound ndarray.dot(x, out) (half np.dot's call cost, same bits).
        self._qp_vectors = self._K.dot
        self._unconstrained_moves = self._Nm.dot
        self._stationarity = self._Mst.dot
        self._r0 = np.zeros(nm)
        self._nm = nm
        self._s_eps = qp.slack_scale
        self._nz = qp.nz
        self._kkt = KKTCheck(qp.H, qp.A, qp.K[qp.g_rows], qp.K[qp.l_rows], qp.K[qp.u_rows],
                             gap=self.ny, tail=self.nu)
        self._slack_row = qp.nc - 1 if qp.has_slack else -1        # the eps >= 0 row
        self._s_kkt = self._s[:self._o_u + self.nu]   # [y; e; w; z; u], what the check reads
        self._zm = self._z[:nm]
        # A representative linear term for OSQP's cost scaling: a unit reference error on
        # every output from rest.
        w_rep = np.zeros(qp.nw)
        w_rep[qp.w_one] = 1.0
        w_rep[qp.w_r] = 1.0
        g_rep = (self._K @ w_rep)[qp.g_rows]
        self._primary = make_backend(name, qp.H, qp.A, config, g_rep)
        # The exact solver that takes over when the primary falls short, then the other one.
        chain = {"osqp": ("daqp", "dense"), "daqp": ("dense",), "dense": ("daqp",)}[name]
        self._fallbacks = tuple(make_backend(n, qp.H, qp.A, config) for n in chain)
        self._primary_exact = name in EXACT_BACKENDS
        # Hard bounds on the first move (per-sample du and u), for the final clip.
        self._hard0 = (qp.du0_min_hard.copy(), qp.du0_max_hard.copy(),
                       qp.u0_min_hard.copy(), qp.u0_max_hard.copy())
        self._hard0_f = tuple(float(b[0]) for b in self._hard0) if self.nu == 1 else None
        self._stepped = False
        self._code = self._polish = 0             # the primary backend's raw status of the last step
        self._bind_core()
        # An answer into s and its KKT residual: _verify's compiled twin (None: _verify itself;
        # no bound method of self is kept, which would make the controller a reference cycle).
        self._check = None if self._core is None else self._core.verify

    def _core_spec(self) -> dict:
        qp = self.qp
        Ms, Mp, Mpb, pos = self._kkt.maps
        spec = super()._core_spec()
        spec.update(
            analytic=False, certify=self._certify, slack=self._slack_row >= 0, clip=True,
            s_eps=float(self._s_eps), slack_row=self._slack_row, g0=qp.g_rows.start, l0=qp.l_rows.start,
            c0=qp.nz + 2 * qp.nc, nck=self._c.size, nb=Mpb.shape[0], NmT=_cm(self._Nm), HmT=_cm(self._Hm),
            MsT=_cm(Ms), Mp=np.ascontiguousarray(Mp), MpbT=_cm(Mpb), v_kkt=np.zeros(Mpb.shape[0]), w_qp=np.zeros(qp.nw),
            pos=np.asarray(pos, dtype=np.int32), hard=np.ascontiguousarray(np.vstack(self._hard0), dtype=np.float64),
            warm_ok=self._warm_ok, M=self._M, Rinv=self._Rinv, wbuf=np.zeros(qp.nz * qp.nz + 3 * qp.nz),
            warm=np.zeros(qp.nz, dtype=np.int32))
        if self.backend == "daqp":           # step 4b in C too: DAQP's C code, set up as DAQPBackend's
            dq: Any = self._primary              # a DAQPBackend: its settings
            spec.update(
                daqp=True, daqp_primal_tol=dq.primal_tol, daqp_dual_tol=dq.dual_tol, daqp_iter_limit=dq.iter_limit,
                H=np.array(qp.H, dtype=float, order="C"), A=np.array(qp.A, dtype=float, order="C"),
                daqp_x=np.zeros(qp.nz), daqp_lam=np.zeros(qp.nc), daqp_f0=np.zeros(qp.nz),
                daqp_bu0=np.zeros(qp.nc), daqp_bl0=np.zeros(qp.nc), daqp_sense=np.zeros(qp.nc, dtype=np.int32))
        return spec

    def _parameter_map(self) -> np.ndarray:
        """K with K w = [g; l; u; c]: the QP's vectors (mpc.qp) and c, the rows' violations by
        the unconstrained certificate's z0 = [dU0; 0] (step 4a, module docstring).

        Certified only if the slack is decoupled from the moves and its linear cost is a
        constant >= 0: then eps = 0 minimises it too, with the dual -g_eps on eps >= 0;
        complementarity holds with zero duals elsewhere, and the stationarity residual
        Hm dU0 + g_m, zero up to rounding, is computed and reported as the KKT residual.
        Not for the "dense" reference, which always solves.
        """
        qp = self.qp
        nm = qp.n_moves
        Kg = qp.K[qp.g_rows]
        self._certify = bool(self.backend != "dense" and qp.has_slack and nm > 0 and not np.any(qp.H[:nm, nm:])
                             and np.all(Kg[-1] >= 0) and not np.any(Kg[-1, :qp.w_one]))
        self._Hm = np.ascontiguousarray(qp.H[:nm, :nm])
        self._Nm = np.ascontiguousarray(-np.linalg.inv(self._Hm))
        # The warm certificate's (step 4a'; not for "dense", which always solves): H = R'R,
        # R^-1 and M = A R^-1.
        self._warm_ok = self.backend != "dense"
        R = np.linalg.cholesky(qp.H).T
        self._Rinv = np.ascontiguousarray(solve_triangular(R, np.eye(qp.nz)))
        self._M = np.ascontiguousarray(qp.A @ self._Rinv)
        Kc = _certificate_rows(qp, self._Nm) if self._certify else np.zeros((0, qp.nw))
        return np.ascontiguousarray(np.vstack([qp.K[:qp.nz + 2 * qp.nc], Kc]))

    def _reset_solver(self) -> None:
        # Fresh solver state: a run after reset() is bit-identical to a run on a new controller.
        self._warm: tuple[np.ndarray, np.ndarray] | None = None   # no candidate active set
        if hasattr(self, "_primary"):             # not yet built during _Base.__init__
            if self._core is None or self.backend != "daqp":   # else the core's own DAQP solves
                self._primary.reset()
            for fb in self._fallbacks:
                fb.reset()
        if self._core is not None:
            self._core.reset_solver()

    # ------------------------------------------------------------------ step
    def step(self, y_meas: np.ndarray, r_preview: np.ndarray,
             v_preview: np.ndarray | None = None,
             x_meas: np.ndarray | None = None) -> ControlStep:
        """One sample; see the class docstring. The returned arrays are not shared."""
        core = self._core
        if core is None:
            return self._step_python(y_meas, r_preview, v_preview, x_meas)
        rec = core.step(y_meas, r_preview, v_preview, x_meas)
        if rec is None:                                # inputs off the compiled path
            rec = self._load_and_resume(core, y_meas, r_preview, v_preview, x_meas)
        if rec is True:                                # step 4b: the solver, from Python
            res = self._solve_qp(self._g, self._l, self._u)
        elif type(rec) is tuple:                       # step 4b: the compiled DAQP fell short
            self._code, self._polish = rec[0], 0
            res = self._fall_back(self._g, self._l, self._u, rec[1], rec[2])
        else:
            return rec
        return core.finish(*res, self._code, self._polish)

    def _step_python(self, y_meas: np.ndarray, r_preview: np.ndarray, v_preview: np.ndarray | None,
                     x_meas: np.ndarray | None) -> ControlStep:
        """The reference implementation of :meth:`step` (``step_core = "python"``)."""
        t0 = _perf()
        self._load(y_meas, r_preview, v_preview, x_meas)
        self._qp_vectors(self._w, self._k)              # [g; l; u; c] = K w
        self._stepped = True
        status, iters, t_solve, kkt, n_active = self._solve(self._g, self._l, self._u)
        if status is not _ST_SOLVED and not status.ok:  # infeasible: hold u(k-1)
            self._z[:] = 0.0
            return self._finish(0.0, status, iters, t_solve, 0, t0, self._code, self._polish, math.nan)
        eps = self._s_eps * float(self._z[-1]) if self._slack_row >= 0 else 0.0
        if eps < 0.0:                                  # eps >= 0 holds to rounding
            eps = 0.0
        return self._finish(eps, status, iters, t_solve, n_active, t0, self._code, self._polish, kkt)

    def _verify(self, sol: QPSolution, g: np.ndarray) -> tuple[float, int]:
        """Load the answer into s's y and z slots; its KKT residual and its number of
        active constraint rows (the eps >= 0 row not counted)."""
        self._y[:] = sol.y
        self._z[:] = sol.x
        kkt, active = self._kkt.residual(self._s_kkt, g)
        n_active = active.size
        if n_active and active[-1] == self._slack_row:
            n_active -= 1
        return kkt, n_active

    def _solve(self, g: np.ndarray, l: np.ndarray, u: np.ndarray
               ) -> tuple[QPStatus, int, float, float, int]:
        """(status, iterations, solver time, KKT residual, active rows) of the answer now in
        s (see the module docstring, step 4); a status that is not ok means hold."""
        if self._certify and (not self._c.size or self._c_item(self._c_argmax()) <= 0.0):
            return self._certified(g)
        if self._warm is not None:
            res = self._warm_certified(self._warm, g, l, u)
            if res is not None:
                return res
        res = self._solve_qp(g, l, u)
        if self._warm_ok and (res[0] is _ST_SOLVED or res[0] is _ST_FB):
            self._set_warm()
        return res

    def _set_warm(self) -> None:
        """The rows with a nonzero dual in the answer now in s (and the side each dual pushes
        from) become the next step's candidate active set; none when there are more rows than
        QP variables (not a regular active set)."""
        rows = self._y.nonzero()[0]
        self._warm = (rows, self._y[rows] > 0.0) if 0 < rows.size <= self._nz else None

    def _warm_certified(self, warm: tuple[np.ndarray, np.ndarray], g: np.ndarray, l: np.ndarray,
                        u: np.ndarray) -> tuple[QPStatus, int, float, float, int] | None:
        """Step 4a': the last answer's active set W (``warm``: rows, upper side) tried as this QP's:
        the equality-constrained minimiser of W (A_W z = b_W, b the side's bound), solved as
        DAQP poses it, in the factor H = R'R: with M = A R^-1 and v = R^-T g, S lambda =
        -(b_W + M_W v) for S = M_W M_W' and z = -R^-1 (v + M_W' lambda). Accepted, SOLVED
        with no solver call, when every dual pushes from its row's side (lambda >= 0 at an
        upper bound, <= 0 at a lower) and the KKT residual with those duals is within
        KKT_TOL (then it is the QP's answer to that tolerance, as a solver's would be); None
        (the solver runs) otherwise or when S is singular."""
        rows, upper = warm
        MW = self._M[rows]
        v = self._Rinv.T @ g                           # R^-T g
        b = np.where(upper, u[rows], l[rows])
        lam = _cholesky_solve(MW @ MW.T, -(b + MW @ v))
        if lam is None or np.any(np.where(upper, lam < 0.0, lam > 0.0)):
            return None                                # singular, or a dual pushes the wrong way
        y = np.zeros(self.qp.nc)
        y[rows] = lam
        z = -(self._Rinv @ (v + MW.T @ lam))
        kkt, n_active = self._verify(QPSolution(z, y, _SOLVED, 0, 0, 0.0), g)
        if not kkt <= KKT_TOL:
            return None
        self._code = self._polish = 0
        self._set_warm()
        return _ST_SOLVED, 0, 0.0, kkt, n_active

    def _solve_qp(self, g: np.ndarray, l: np.ndarray, u: np.ndarray
                  ) -> tuple[QPStatus, int, float, float, int]:
        """Step 4b, the QP the certificate did not answer: the primary backend, verified, or
        the exact solvers (:meth:`_fall_back`)."""
        sol = self._primary.solve(g, l, u)
        self._code, self._polish = sol.code, sol.polish
        if sol.outcome is _SOLVED:
            kkt, n_active = (self._check or self._verify)(sol, g)
            if kkt <= self._primary.kkt_tol:
                return _ST_SOLVED, sol.iterations, sol.solve_time_s, kkt, n_active
        elif sol.outcome is _INFEASIBLE and self._primary_exact:
            return QPStatus.INFEASIBLE, sol.iterations, sol.solve_time_s, math.nan, 0
        return self._fall_back(g, l, u, sol.iterations, sol.solve_time_s)

    def _certified(self, g: np.ndarray) -> tuple[QPStatus, int, float, float, int]:
        """Step 4a: z = [dU0; 0] into s, SOLVED with no solver call; the reported residual is
        the stationarity residual |Hm dU0 + g_m| / (1 + |g|) (the rows hold, see c)."""
        self._unconstrained_moves(self._gm, self._zm)  # z = [dU0; 0], dU0 = Nm g_m
        self._z[-1] = 0.0
        r = self._r0
        self._stationarity(self._zg, r)                # Hm dU0 + g_m, computed
        self._code = self._polish = 0
        return _ST_SOLVED, 0, 0.0, _hypot(*r.tolist()) / (1.0 + _hypot(*g.tolist())), 0

    def _fall_back(self, g: np.ndarray, l: np.ndarray, u: np.ndarray, iters: int, t_solve: float
                   ) -> tuple[QPStatus, int, float, float, int]:
        """Step 4b: the exact solvers on the QP the primary fell short on (its iterations and
        time included)."""
        for fb in self._fallbacks:
            s2 = fb.solve(g, l, u)
            iters += s2.iterations
            t_solve += s2.solve_time_s
            if s2.outcome is _INFEASIBLE:
                return QPStatus.INFEASIBLE, iters, t_solve, math.nan, 0
            if s2.outcome is _SOLVED:
                kkt, n_active = (self._check or self._verify)(s2, g)
                if kkt <= KKT_TOL:
                    if hasattr(self._primary, "warm_start"):
                        self._primary.warm_start(s2.x, s2.y)   # the exact pair for next time
                    return QPStatus.SOLVED_EXACT_FALLBACK, iters, t_solve, kkt, n_active
        return QPStatus.NUMERICAL, iters, t_solve, math.nan, 0

    def _apply(self) -> None:
        """The first move (s's z[:nu]) inside the hard du and u bounds, then u(k) = u(k-1) +
        du(k) into s's u slot: the plant never sees a violation, not even the rounding-level
        one a verified answer may carry (<= KKT_TOL scale)."""
        z = self._z
        if self._hard0_f is not None:                  # nu = 1: plain floats
            dmin, dmax, umin, umax = self._hard0_f
            d = float(z[0])
            up = float(self._w[self._w_u.start])
            c = min(max(up + min(max(d, dmin), dmax), umin), umax) - up
            if c != d:                                 # a rounding sliver
                z[0] = c
            self._s[self._o_u] = up + c
            return
        dlo, dhi, ulo, uhi = self._hard0
        upv = self._w[self._w_u]
        du = z[: self.nu]
        du[:] = np.minimum(np.maximum(upv + np.minimum(np.maximum(du, dlo), dhi), ulo), uhi) - upv
        np.add(upv, du, out=self._u_prev)

    def last_qp(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(H, g, l, u) of the last QP (constraint matrix ``self.qp.A``; "none" = +-1e30),
        copies, for verification."""
        core = self._core
        if not (self._stepped or (core is not None and core.stepped)):
            raise RuntimeError("last_qp: no step taken yet")
        if core is not None:
            core.compute_lu()                  # the compiled certified step leaves l, u for later
        return self.qp.H, self._g.copy(), self._l.copy(), self._u.copy()


class AnalyticMPC(_Base):
    """The unconstrained MPC law (paper eq. 10-12) as a gain computed once.

    dU* = -H_m^-1 g(w) with g(w) = K w, so the first move is ``du(k) = gain @ w`` with
    ``gain = -(H_m^-1 K)[:nu]`` (eq. 10; the gains on the state estimate, u(k-1), the
    reference and the measured disturbance are the column blocks ``gain_x``, ``gain_u``,
    ``gain_r``, ``gain_v``). Constraints in the config are ignored; status UNCONSTRAINED.
    ``step`` and ``step_core`` as :class:`MPC`'s.
    """

    def __init__(self, model: LinearModel, config: MPCConfig, step_core: str | None = None) -> None:
        super().__init__(model, config, step_core)
        qp = self.qp
        nm = qp.n_moves
        Kmoves = -np.linalg.solve(qp.H[:nm, :nm], qp.Kall[:nm])     # (nm, nw): dU = Kmoves w
        gain = Kmoves[: qp.nu].copy()
        gain.setflags(write=False)
        self.gain = gain                                             # (nu, nw): eq. 10
        self._K = np.ascontiguousarray(Kmoves)
        self._moves = self._K.dot                  # dU = Kmoves w (bound ndarray.dot)
        self._zm = self._z[:nm]
        self._bind_core()

    @property
    def gain_x(self) -> np.ndarray:
        """(nu, nxa) gain on the state estimate [x; d]."""
        return self.gain[:, self.qp.w_x]

    @property
    def gain_u(self) -> np.ndarray:
        """(nu, nu) gain on u(k-1)."""
        return self.gain[:, self.qp.w_u]

    @property
    def gain_r(self) -> np.ndarray:
        """(nu, nr) gain on the reference (p*ny with preview, ny without)."""
        return self.gain[:, self.qp.w_r]

    @property
    def gain_v(self) -> np.ndarray:
        """(nu, nvv) gain on the measured disturbance."""
        return self.gain[:, self.qp.w_v]

    def step(self, y_meas: np.ndarray, r_preview: np.ndarray,
             v_preview: np.ndarray | None = None,
             x_meas: np.ndarray | None = None) -> ControlStep:
        core = self._core
        if core is not None:
            rec = core.step(y_meas, r_preview, v_preview, x_meas)
            return self._load_and_resume(core, y_meas, r_preview, v_preview, x_meas) if rec is None else rec
        t0 = _perf()
        self._load(y_meas, r_preview, v_preview, x_meas)
        self._moves(self._w, self._zm)
        return self._finish(0.0, QPStatus.UNCONSTRAINED, 0, 0.0, 0, t0)
