"""The controller interface the closed loop flies (MPC, PID or any policy), in code.

ARCHITECTURE.md describes it; :func:`auvsim.sim.closed_loop.run_closed_loop` takes any object that
satisfies :class:`Controller`. ``mpc.MPC``, ``mpc.AnalyticMPC`` and ``mpc.CascadedPID`` do.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from mpc.model import LinearModel
from mpc.types import ControlStep


class ControllerConfig(Protocol):
    """The part of a controller's configuration the loop reads."""

    p: int  #: prediction (preview) horizon, samples: the reference rows the loop hands over


@runtime_checkable
class LookAheadConfig(Protocol):
    """A configuration that chooses MATLAB's reference look-ahead (``mpc.MPCConfig``)."""

    p: int
    reference_preview: bool  #: True: r(k+1..k+p) each sample; False: r(k) held


class Controller(Protocol):
    """What the closed loop needs from a controller.

    ``Ts`` (s) is its sample time; ``model`` its own linear model (``output_names`` give the
    order of ``y_meas``, ``state_names`` that of ``x_meas``); ``config.p`` the preview rows.
    """

    Ts: float
    model: LinearModel
    config: ControllerConfig

    def reset(self, u_prev: np.ndarray | None = None, x0: np.ndarray | None = None) -> None:
        """Forget the past; ``u_prev`` (nu,) rad the input applied before the first step."""

    def step(self, y_meas: np.ndarray, r_preview: np.ndarray, v_preview: np.ndarray | None = None,
             x_meas: np.ndarray | None = None) -> ControlStep:
        """One sample: ``y_meas`` (ny,) measured outputs, ``r_preview`` (ny,) r(k) or (p, ny)
        r(k+1..k+p), ``v_preview`` (p+1, nv) measured disturbance, ``x_meas`` (nx,) the true
        state (used only with full-state feedback)."""


class _AugmentedEstimator(Protocol):
    Aa: np.ndarray
    Ba: np.ndarray
    Ca: np.ndarray
    Bva: np.ndarray


@runtime_checkable
class EstimatingController(Protocol):
    """A controller that predicts with its estimator's augmented model (``mpc.MPC``)."""

    estimator: _AugmentedEstimator


@dataclass(frozen=True)
class PredictionModel:
    """The controller's own discrete prediction model at its ``Ts``, augmented with its
    integrating disturbance states when its estimator adds them::

        xa[k+1] = Ad xa[k] + Bd u[k] + Bvd v[k],    y[k] = C xa[k]

    Ad (n, n), Bd (n, nu), C (ny, n), Bvd (n, nv) (nv = 0 without a measured disturbance).
    :func:`auvsim.results.metrics.model_replay_errors` replays it with the inputs actually applied.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    Bvd: np.ndarray

    @classmethod
    def of(cls, controller: Controller) -> "PredictionModel":
        """The model ``controller`` predicts with (its estimator's, else its own
        ``model`` discretised at ``controller.Ts``)."""
        if isinstance(controller, EstimatingController):
            est = controller.estimator
            return cls(Ad=est.Aa, Bd=est.Ba, C=est.Ca, Bvd=est.Bva)
        model = controller.model
        Ts = float(controller.Ts)
        if model.Ad is None or model.Ts != Ts:
            model = model.discretize(Ts)
        assert model.Ad is not None  # discretised above
        nx = model.Ad.shape[0]
        return cls(Ad=np.asarray(model.Ad), Bd=np.asarray(model.Bd), C=np.asarray(model.C),
                   Bvd=np.asarray(model.Bvd) if model.Bvd is not None else np.zeros((nx, 0)))
