"""The one record of the vehicle's state, and the one definition of the marine state order.

Every plant (eq. 13, linearised, full MuJoCo) reports a :class:`MarineState`; the closed loop,
the dm_control task and the metrics read only it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, TypeVar

import numpy as np

#: The marine state x = [theta, w, q, z] of eq. 13, in this order everywhere on the plant side
#: (the standalone controller library, which cannot import auvsim, states it as
#: ``mpc.model.PAPER_STATE_NAMES``; tests/test_plants_metrics.py holds the two equal).
STATE_NAMES: tuple[str, ...] = ("theta", "w", "q", "z")
#: Index of each marine state in x.
THETA, W, Q, Z = (STATE_NAMES.index(n) for n in ("theta", "w", "q", "z"))


@dataclass(frozen=True, slots=True)
class MarineState:
    """The vehicle's state at time ``t`` (NED world, FRD body, SI, rad), of the body origin
    o = centre of buoyancy; velocities relative to the water.

    theta: pitch, rad, + nose-up.              w: heave velocity, m/s (FRD, + down).
    q: pitch rate, rad/s (FRD, + nose-up).     z: depth of o, m, + down.
    u: surge velocity, m/s (FRD).              delta: actual stern-plane angle, rad
                                               (+ gives a nose-up moment).
    t: simulation time, s.                     position_ned_m: (3,) position of o, m, NED.
    quat_nb_wxyz: (4,) attitude, body FRD -> NED, wxyz.
    delta_cmd: the plane command now held, rad.
    thrust_N: propulsive force on the hull along body x, N (the propeller's (1 - t) T when the
        vehicle has one; nan for a plant without propulsion).
    v: sway, m/s (FRD); phi, psi: roll, yaw, rad; p, r: roll and yaw rates, rad/s (FRD): zero
        for the longitudinal linear plants.
    propeller_rpm: propeller shaft speed, rev/min (nan without a propeller).
    """

    t: float
    theta: float
    w: float
    q: float
    z: float
    delta: float
    u: float
    position_ned_m: np.ndarray
    quat_nb_wxyz: np.ndarray
    delta_cmd: float
    thrust_N: float = float("nan")
    propeller_rpm: float = float("nan")
    v: float = 0.0
    phi: float = 0.0
    psi: float = 0.0
    p: float = 0.0
    r: float = 0.0

    def x(self) -> np.ndarray:
        """(4,) marine state [theta, w, q, z] (order :data:`STATE_NAMES`)."""
        return np.array([self.theta, self.w, self.q, self.z])


_T = TypeVar("_T")


def positional_maker(cls: type[_T]) -> Callable[..., _T]:
    """A fast constructor of the frozen slots dataclass ``cls``: ``make(v1, ..., vn)`` takes a
    value for every field, in field order, and fills the slots directly (no ``__init__``, no
    defaults, no checks; a wrong number of values is a TypeError): about a third of the cost
    of ``cls(...)`` in the per-sample loop. The record is the same as ``cls(v1, ..., vn)``
    (equal, immutable).

    The function is generated with one slot store per field written out (no loop over the
    fields: half the cost of a loop in the per-sample path)."""
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    env: dict[str, Any] = {"_new": object.__new__, "_cls": cls}
    env.update({f"_put{i}": getattr(cls, name).__set__ for i, name in enumerate(names)})
    params = ", ".join(f"_v{i}" for i in range(len(names)))
    stores = "".join(f"    _put{i}(rec, _v{i})\n" for i in range(len(names)))
    src = f"def make_{cls.__name__}({params}, /):\n    rec = _new(_cls)\n{stores}    return rec\n"
    exec(compile(src, f"<positional_maker {cls.__qualname__}>", "exec"), env)  # noqa: S102  (fixed text)
    make: Callable[..., _T] = env[f"make_{cls.__name__}"]
    return make


#: ``make_state(t, theta, w, q, z, delta, u, position_ned_m, quat_nb_wxyz, delta_cmd, thrust_N,
#: propeller_rpm, v, phi, psi, p, r)``: a :class:`MarineState`, every field given, in order.
make_state = positional_maker(MarineState)
