"""State estimation for the MPC: steady-state Kalman filter (toolbox default) or full state.

Disturbance model (MATLAB MPC Toolbox default): each measured output gets an additive
output disturbance d_j that is *integrated* white noise (optionally, see below, inputs get
an integrated input disturbance first),

    x[k+1] = Ad x[k] + Bd u[k] + Bvd v[k] + Bd w_u[k]      w_u ~ N(0, sigma_u^2)  (input noise)
    d[k+1] = d[k] + w_d[k]                                  w_d ~ N(0, sigma_d^2)
    y[k]   = C x[k] + E d[k] + n[k]                          n   ~ N(0, sigma_n^2)

unless adding the integrator to an output would make the augmented model unobservable;
as in the toolbox, such an output gets no disturbance state (static white noise only). On
eq. 13 that is the depth z, which the plant itself integrates: a constant depth bias is
then carried by the estimated depth, and the measured depth still tracks with zero
steady-state error. Pitch theta gets an integrator, so a constant pitch bias is estimated
as d_theta instead of being taken for a real pitch.

Optional unmeasured INPUT disturbance (``kalman_input_disturbance_std`` > 0 for an input;
the toolbox's ``setindist`` with integrated white noise): ``u + d_u`` drives the plant,
``d_u[k+1] = d_u[k] + w``. Output integrators are then chosen for observability of the
model that already carries the input disturbances. On eq. 13 this is what makes depth
offset-free under a constant moment or force mismatch (a plane-trim offset, an
out-of-trim vehicle): an output integrator on pitch alone absorbs such a mismatch as a
pitch-sensor bias and leaves a steady depth error (1.8 m for a 0.01 rad trim offset).

The filter is the "current" (filtered) form used by the toolbox at each sample k, and the
controller's only one (``correct`` then, after the move is chosen, ``predict``):

    innovation e = y[k] - C_a xa[k|k-1]
    xa[k|k]   = xa[k|k-1] + M e,          M = P C_a' (C_a P C_a' + R)^-1
    xa[k+1|k] = A_a xa[k|k] + B_a u[k] + Bv_a v[k]

with P the stabilising solution of the filter DARE (scipy.linalg.solve_discrete_are).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_discrete_are

from typing import TYPE_CHECKING

from .model import LinearModel

if TYPE_CHECKING:
    from .config import MPCConfig


__all__ = ["KalmanEstimator", "FullStateEstimator", "augment_output_disturbances"]


def _observable(A: np.ndarray, C: np.ndarray, tol: float = 1e-9) -> bool:
    """PBH test at every eigenvalue of A."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        M = np.vstack([lam * np.eye(n) - A, C])
        s = np.linalg.svd(M, compute_uv=False)
        if s[-1] <= tol * max(1.0, s[0]):
            return False
    return True


def augment_output_disturbances(model: LinearModel, Ad: np.ndarray | None = None,
                                 C: np.ndarray | None = None) -> tuple[np.ndarray, tuple[int, ...]]:
    """Choose integrated output disturbances the toolbox way.

    Args:
        model: the discrete model.
        Ad, C: the (possibly input-disturbance-augmented) pair to add output integrators
            to; default the model's own.

    Returns:
        (E, channels): E is (ny, nd) mapping d to y; channels the output indices that have
        an integrator, in order. An output whose integrator would destroy observability of
        the augmented model is skipped.
    """
    Ad = model.discrete[0] if Ad is None else Ad
    C = model.C if C is None else C
    nx, ny = Ad.shape[0], model.ny
    chosen: list[int] = []
    for j in range(ny):
        trial = chosen + [j]
        nd = len(trial)
        E = np.zeros((ny, nd))
        for c, jj in enumerate(trial):
            E[jj, c] = 1.0
        Aa = np.block([[Ad, np.zeros((nx, nd))], [np.zeros((nd, nx)), np.eye(nd)]])
        Ca = np.hstack([C, E])
        if _observable(Aa, Ca):
            chosen = trial
    E = np.zeros((ny, len(chosen)))
    for c, jj in enumerate(chosen):
        E[jj, c] = 1.0
    return E, tuple(chosen)


class KalmanEstimator:
    """Steady-state Kalman filter on the output-disturbance-augmented discrete model.

    Args:
        model: discrete LinearModel (``model.Ts`` set).
        measurement_std: (ny,) std of the white measurement noise n (output units).
        disturbance_std: (ny,) std of the per-sample increments of the output disturbances
            (used for the outputs that get an integrator).
        input_noise_std: (nu,) std of white noise entering with u (input units).

    One sample: :meth:`correct` (measurement update) gives xa[k|k]; the time update
    xa[k+1|k] = Aa xa[k|k] + Ba u(k) + Bva v(k) is linear in the controller's parameter
    vector and plan, so the controller computes it in the same mat-vec as its plan (rows
    built from Aa, Ba, Bva, mpc.controller) and hands it back with :meth:`set_prior`.

    Attributes:
        Aa, Ba, Bva, Ca: augmented prediction model, used by the MPC's QP as well.
        E, channels: disturbance-to-output map and which outputs carry an integrator.
        M: (nxa, ny) filter gain; P: (nxa, nxa) prior error covariance.
    """

    def __init__(self, model: LinearModel, measurement_std: np.ndarray,
                 disturbance_std: np.ndarray, input_noise_std: np.ndarray,
                 input_disturbance_std: np.ndarray | None = None) -> None:
        if not model.is_discrete:
            raise ValueError("model: the estimator needs a discrete model (call discretize(Ts))")
        self.model = model
        nx, nu, ny, nv = model.nx, model.nu, model.ny, model.nv
        # Input disturbances first (u + d_u, integrated), then output integrators.
        sdu = np.zeros(nu) if input_disturbance_std is None else np.asarray(input_disturbance_std, float)
        self.input_channels = tuple(int(i) for i in np.flatnonzero(sdu > 0))
        ni = len(self.input_channels)
        Bdu = np.asarray(model.Bd)[:, list(self.input_channels)]
        A1 = np.block([[model.Ad, Bdu], [np.zeros((ni, nx)), np.eye(ni)]])
        C1 = np.hstack([model.C, np.zeros((ny, ni))])
        E, channels = augment_output_disturbances(model, A1, C1)
        no = E.shape[1]
        nd = ni + no
        self.E, self.channels = E, channels
        self.nx, self.nd, self.nxa = nx, nd, nx + nd
        self.Aa = np.block([[A1, np.zeros((nx + ni, no))], [np.zeros((no, nx + ni)), np.eye(no)]])
        _, Bd, Bvd = model.discrete
        self.Ba = np.vstack([Bd, np.zeros((nd, nu))])
        self.Bva = np.vstack([Bvd, np.zeros((nd, nv))])
        self.Ca = np.hstack([C1, E])
        sd = np.asarray(disturbance_std, float)[list(channels)] if no else np.zeros(0)
        sd = np.concatenate([sdu[list(self.input_channels)], sd])
        # Process noise: input noise through Bd, integrated-white-noise on the disturbances.
        Gw = np.block([[model.Bd, np.zeros((nx, nd))], [np.zeros((nd, nu)), np.eye(nd)]])
        Qw = np.diag(np.concatenate([np.asarray(input_noise_std, float) ** 2, sd ** 2]))
        Q = Gw @ Qw @ Gw.T
        R = np.diag(np.asarray(measurement_std, float) ** 2)
        try:
            P = solve_discrete_are(self.Aa.T, self.Ca.T, Q, R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise ValueError(f"estimator: the Kalman filter DARE has no stabilising solution "
                             f"for this model and noise setting ({exc})") from None
        self.P = P
        S = self.Ca @ P @ self.Ca.T + R
        self.M = np.linalg.solve(S, self.Ca @ P).T          # (nxa, ny)
        self.L = self.Aa @ self.M                             # predictor-form gain
        self._pinvC = np.linalg.pinv(model.C)
        # The measurement update as one map on [prior; y]:
        #   [e; xa[k|k]] = [[-Ca, I], [I - M Ca, M]] [xa[k|k-1]; y(k)]
        nxa = self.nxa
        Mc = np.zeros((ny + nxa, nxa + ny))
        Mc[:ny, :nxa] = -self.Ca
        Mc[:ny, nxa:] = np.eye(ny)
        Mc[ny:, :nxa] = np.eye(nxa) - self.M @ self.Ca
        Mc[ny:, nxa:] = self.M
        self._Mc = np.ascontiguousarray(Mc)
        self._update = self._Mc.dot            # bound ndarray.dot(x, out): half np.dot's call cost
        self._py = np.zeros(nxa + ny)          # [prior; y]
        self._prior = self._py[:nxa]           # a view: the time update writes here
        self._py_y = self._py[nxa:]
        self._init_pending = False

    @classmethod
    def from_config(cls, model: LinearModel, config: "MPCConfig") -> "KalmanEstimator":
        """The estimator an :class:`~mpc.config.MPCConfig` asks for."""
        return cls(
            model,
            config.channel_vector("kalman_measurement_std", model.ny),
            config.channel_vector("kalman_disturbance_std", model.ny),
            config.channel_vector("kalman_input_noise_std", model.nu),
            config.channel_vector("kalman_input_disturbance_std", model.nu),
        )

    @property
    def x_prior(self) -> np.ndarray:
        """(nxa,) prior estimate xa[k|k-1] for the next correction (a copy)."""
        return self._prior.copy()

    def reset(self, x0: np.ndarray | None = None) -> None:
        """Prior xa[0|-1] = [x0, 0]. With x0 None, the first :meth:`correct` starts from the
        least-norm x with C x = y (for eq. 13 with outputs (z, theta): z and theta measured,
        w = q = 0) and zero disturbances, so a run away from the origin does not begin with
        a huge innovation."""
        self._prior[:] = 0.0
        self._init_pending = x0 is None
        if x0 is not None:
            self._prior[: self.nx] = x0

    #: the estimate carries state between samples (the controller must call set_prior)
    stateful = True

    def correct(self, y: np.ndarray, x_meas: np.ndarray | None, out: np.ndarray) -> None:
        """Measurement update with y (ny,): writes [e; xa[k|k]] into ``out`` (ny + nxa,), the
        innovation e = y - Ca xa[k|k-1] and xa[k|k] = xa[k|k-1] + M e, in one mat-vec.

        ``x_meas`` is not used (the interface is shared with FullStateEstimator). The prior
        is left unchanged until the time update (:meth:`set_prior` or ``prior_buffer``).
        """
        if self._init_pending and np.isfinite(y).all():
            self._init_pending = False
            self._prior[: self.nx] = self._pinvC @ y
        self._py_y[:] = y
        self._update(self._py, out)

    @property
    def init_pending(self) -> bool:
        """Whether the next :meth:`correct` first sets the prior from y (reset without x0)."""
        return self._init_pending

    @property
    def correction_map(self) -> np.ndarray:
        """(ny + nxa, nxa + ny) the measurement update's map [[-Ca, I], [I - M Ca, M]]:
        [e; xa[k|k]] = map @ [xa[k|k-1]; y(k)] (read-only view)."""
        v = self._Mc.view()
        v.setflags(write=False)
        return v

    @property
    def prior_buffer(self) -> np.ndarray:
        """(nxa,) the prior xa[k+1|k] itself (not a copy): the controller writes its time
        update here (mpc.controller)."""
        return self._prior

    def set_prior(self, x: np.ndarray) -> None:
        """The time update's result xa[k+1|k] = Aa xa[k|k] + Ba u(k) + Bva v(k) (nxa,)."""
        self._prior[:] = x


class FullStateEstimator:
    """Full-state feedback: the estimate is the measured true state x_meas; no disturbances."""

    def __init__(self, model: LinearModel) -> None:
        self.model = model
        self.nx = model.nx
        self.nd = 0
        self.nxa = model.nx
        self.E = np.zeros((model.ny, 0))
        self.channels: tuple[int, ...] = ()
        self.Aa, self.Ba, self.Bva = model.discrete
        self.Ca = model.C
        self._C = np.asarray(model.C)

    @property
    def x_prior(self) -> np.ndarray:
        return np.zeros(self.nx)

    def reset(self, x0: np.ndarray | None = None) -> None:  # stateless
        return None

    stateful = False

    def correct(self, y: np.ndarray, x_meas: np.ndarray | None, out: np.ndarray) -> None:
        """Writes [e; x_meas] into ``out`` (ny + nx,), e = y - C x_meas the innovation.
        x_meas (nx,) is required."""
        if x_meas is None:
            raise ValueError("x_meas: required with estimator = 'full_state'")
        ny = self._C.shape[0]
        out[ny:] = x_meas
        out[:ny] = y - self._C @ out[ny:]

    #: no prior to update (the controller skips its time update)
    prior_buffer = None
    #: no prior to initialise from the first measurement
    init_pending = False

    def set_prior(self, x: np.ndarray) -> None:  # stateless
        return None
