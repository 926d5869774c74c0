"""A minimal exact-discretisation closed loop for tests and benchmarks of the controllers.

Not the project's closed-loop runner (that is ``auvsim.sim.closed_loop``): this one knows only
a discrete LTI plant at the controller's sample time, so a controller can be checked against
closed-form facts without any of the plant side.

    x[k+1] = Ad x[k] + Bd u[k] (+ Bvd v[k]),   y[k] = C x[k] + bias + noise[k]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .model import LinearModel
from .types import ControlStep

__all__ = ["LoopResult", "simulate_linear", "depth_step_reference"]


@dataclass(frozen=True)
class LoopResult:
    """Signals of a run of N samples at Ts.

    Attributes:
        t: (N,) sample times k*Ts, s.
        x: (N+1, nx) plant states (x[0] initial), marine order [theta, w, q, z].
        y: (N, ny) measured outputs given to the controller.
        u: (N, nu) applied inputs, rad.
        r: (N+p, ny) reference samples r(k), k = 0..N+p-1.
        steps: the controller's records, one per sample.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    r: np.ndarray
    steps: tuple[ControlStep, ...]

    def output(self, model: LinearModel, name: str) -> np.ndarray:
        """(N+1,) true state trajectory of state ``name`` (not the noisy measurement)."""
        return self.x[:, model.state_names.index(name)]


def depth_step_reference(ny: int, t_step_s: float = 0.0, z0_m: float = 0.0, z1_m: float = 10.0,
                         depth_index: int = 0) -> Callable[[np.ndarray], np.ndarray]:
    """Reference r(t) (len(t), ny): depth z0 before t_step, z1 from t_step on; others 0."""
    def ref(t: np.ndarray) -> np.ndarray:
        r = np.zeros((len(t), ny))
        r[:, depth_index] = np.where(np.asarray(t) >= t_step_s - 1e-9, z1_m, z0_m)
        return r
    return ref


def simulate_linear(ctrl, duration_s: float, reference: Callable[[np.ndarray], np.ndarray],
                    plant: LinearModel | None = None, x0: Sequence[float] | None = None,
                    u0: Sequence[float] | None = None, output_bias: Sequence[float] | None = None,
                    noise_std: Sequence[float] | None = None, seed: int = 0,
                    v: Callable[[np.ndarray], np.ndarray] | None = None,
                    full_state: bool = False, reset_x0: bool = True,
                    v_known: bool = True) -> LoopResult:
    """Fly ``ctrl`` on the exact ZOH discretisation of ``plant`` (default ``ctrl.model``).

    Args:
        ctrl: a Controller (MPC, AnalyticMPC, ...).
        duration_s: simulated time, s (N = round(duration_s / Ts) samples).
        reference: r(t) -> (len(t), ny), output units.
        plant: plant model (continuous or discrete; discretised at ctrl.Ts).
        x0: (nx,) initial plant state (default 0). u0: (nu,) initial input (default 0).
        output_bias: (ny,) constant bias added to every measurement.
        noise_std: (ny,) std of white measurement noise (numpy Generator from ``seed``).
        v: disturbance v(t) -> (len(t), nv) applied to the plant (through Bv) and, when
            ``v_known``, passed to the controller as its measured-disturbance preview
            (else the controller is given zeros).
        full_state: also pass x_meas = the true state.
        reset_x0: reset the controller with x0 as its initial estimate (else None: the
            controller initialises from its first measurement).
    """
    Ts = ctrl.Ts
    plant = ctrl.model if plant is None else plant
    if plant.Ts is None or abs(plant.Ts - Ts) > 1e-12:
        plant = plant.discretize(Ts)
    N = int(round(duration_s / Ts))
    p = ctrl.config.p
    preview = getattr(ctrl.config, "reference_preview", True)
    nx, nu, ny = plant.nx, plant.nu, plant.ny
    x = np.zeros(nx) if x0 is None else np.asarray(x0, float).copy()
    u_prev = np.zeros(nu) if u0 is None else np.asarray(u0, float)
    bias = np.zeros(ny) if output_bias is None else np.asarray(output_bias, float)
    rng = np.random.default_rng(seed)
    nstd = None if noise_std is None else np.asarray(noise_std, float)
    t_all = np.arange(N + p + 1) * Ts
    r_all = np.asarray(reference(t_all), float)
    v_all = None if v is None else np.asarray(v(t_all), float).reshape(len(t_all), -1)
    ctrl.reset(u_prev=u_prev, x0=x.copy() if reset_x0 else None)
    X = np.zeros((N + 1, nx))
    X[0] = x
    Y = np.zeros((N, ny))
    U = np.zeros((N, nu))
    steps = []
    for k in range(N):
        y = plant.C @ x + bias
        if nstd is not None:
            y = y + nstd * rng.standard_normal(ny)
        vp = None if v_all is None else (v_all[k:k + p + 1] if v_known
                                         else np.zeros_like(v_all[k:k + p + 1]))
        r_k = r_all[k + 1:k + 1 + p] if preview else r_all[k]   # MATLAB: r(k) held without look-ahead
        st = ctrl.step(y, r_k, vp, x_meas=x.copy() if full_state else None)
        u = st.u
        x = plant.Ad @ x + plant.Bd @ u
        if v_all is not None and plant.nv:
            x = x + plant.Bvd @ v_all[k]
        X[k + 1] = x
        Y[k] = y
        U[k] = u
        steps.append(st)
    return LoopResult(t=np.arange(N) * Ts, x=X, y=Y, u=U, r=r_all, steps=tuple(steps))
