"""What the calibration compares between two marine models (A, B) of x = [theta, w, q, z].

* :data:`ENTRY_NAMES`, :func:`entries_of`: the 8 entries of (A, B) that carry physics (the
  theta and z rows are kinematic).
* :func:`char_poly`: the characteristic polynomial of the (theta, w, q) block (the poles).
* :func:`calibration_features`: both, 11 numbers (:data:`FEATURE_NAMES`).
* :func:`symlog`: the signed logarithm whose differences are log-ratios.
* :func:`frequency_responses`: theta/delta and z/delta at :data:`IO_FREQUENCIES_RAD_S`.
* :func:`row_shares`: each entry's dynamical share of its row (the fit's weights).
* :func:`mismatch`: one model against a reference in these measures (the reports' record).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from scipy import signal

__all__ = ["ENTRY_NAMES", "FEATURE_NAMES", "IO_FREQUENCIES_RAD_S", "calibration_features", "char_poly",
           "entries_of", "frequency_responses", "mismatch", "row_shares", "symlog"]

#: The entries of (A, B) that carry physics (rows theta and z are kinematic), as
#: (name, matrix, row, column).
ENTRY_NAMES: tuple[tuple[str, str, int, int], ...] = (
    ("A[w,theta]", "A", 1, 0),
    ("A[w,w]", "A", 1, 1),
    ("A[w,q]", "A", 1, 2),
    ("A[q,theta]", "A", 2, 0),
    ("A[q,w]", "A", 2, 1),
    ("A[q,q]", "A", 2, 2),
    ("B[w]", "B", 1, 0),
    ("B[q]", "B", 2, 0),
)


def entries_of(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """The 8 physical entries of ``(A, B)`` in :data:`ENTRY_NAMES` order.

    Args:
        A: (4, 4) continuous state matrix for x = [theta, w, q, z], 1/s.
        B: (4,) or (4, 1) input matrix for delta (rad).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(4, 1)
    if A.shape != (4, 4):
        raise ValueError(f"A: expected shape (4, 4), got {A.shape}")
    return np.array([(A if mat == "A" else B)[i, j] for _, mat, i, j in ENTRY_NAMES])



def symlog(x: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Signed logarithm ``sign(x) ln(1 + |x| / scale)``: differences of it are log-ratios
    for entries well above ``scale`` and stay finite through a sign change."""
    return np.sign(x) * np.log1p(np.abs(x) / scale)


def char_poly(A: np.ndarray) -> np.ndarray:
    """(3,) coefficients [c2, c1, c0] of det(sI - A3) = s^3 + c2 s^2 + c1 s + c0 of the
    (theta, w, q) block of A (4, 4); the z integrator is left out. Their signs and sizes fix
    the three non-trivial poles (all positive: stable)."""
    A = np.asarray(A, dtype=float)
    if A.shape != (4, 4):
        raise ValueError(f"A: expected shape (4, 4), got {A.shape}")
    return np.poly(A[:3, :3])[1:].real


def calibration_features(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(11,) what the calibration matches: the 8 entries of :data:`ENTRY_NAMES`, then the
    characteristic-polynomial coefficients of :func:`char_poly`."""
    return np.concatenate([entries_of(A, B), char_poly(A)])


FEATURE_NAMES: tuple[str, ...] = tuple(n for n, *_ in ENTRY_NAMES) + ("charpoly c2", "charpoly c1",
                                                                      "charpoly c0")


#: Frequencies (rad/s) at which the calibration compares theta/delta and z/delta: the band
#: of a depth autopilot (eq. 13's pitch-heave mode is at 2.8 rad/s, its slow pole 0.0055 1/s).
IO_FREQUENCIES_RAD_S: tuple[float, ...] = (0.2, 0.5, 1.0, 2.0, 5.0)


def frequency_responses(A: np.ndarray, B: np.ndarray,
                        freqs_rad_s: Sequence[float] = IO_FREQUENCIES_RAD_S) -> np.ndarray:
    """(2, n) complex theta/delta (rad/rad, of the (theta, w, q) block) and z/delta (m/rad)
    at the frequencies ``freqs_rad_s``."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(4, 1)
    out = np.empty((2, len(freqs_rad_s)), dtype=complex)
    for r, (idx, n) in enumerate(((0, 3), (3, 4))):
        for k, w in enumerate(freqs_rad_s):
            out[r, k] = np.linalg.solve(1j * w * np.eye(n) - A[:n, :n], B[:n, 0])[idx]
    return out


def row_shares(A: np.ndarray, B: np.ndarray, pulse_s: float = 1.0, horizon_s: float = 10.0
               ) -> np.ndarray:
    """(8,) dynamical share of each physical entry in its row (:data:`ENTRY_NAMES` order).

    Share of entry (i, j) = ``|A_ij| rms(x_j) / sum_j' |A_ij'| rms(x_j')`` (B with rms(delta)),
    the RMS values taken over the model's own response to a unit plane pulse of ``pulse_s``
    seconds, over ``horizon_s`` seconds. Each of the two rows (w, q) sums to 1. For eq. 13:
    w row [0.007, 0.37, 0.62, 0.003], q row [0.012, 0.23, 0.28, 0.48]: B[w] and A[w,theta]
    hardly move the heave rate, B[q] is half of the pitch acceleration.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(4, 1)
    if not (pulse_s > 0 and horizon_s > pulse_s):
        raise ValueError(f"pulse_s/horizon_s: need 0 < pulse_s < horizon_s, got {pulse_s}, {horizon_s}")
    t = np.linspace(0.0, horizon_s, 2001)
    u = np.where(t < pulse_s, 1.0, 0.0)
    _, y, _ = signal.lsim(signal.StateSpace(A, B, np.eye(4), np.zeros((4, 1))), u, t)
    x = np.array([*np.sqrt(np.mean(y[:, :3] ** 2, axis=0)), np.sqrt(np.mean(u ** 2))])
    out = np.zeros(8)
    for r, i in enumerate((1, 2)):
        c = np.abs(np.array([A[i, 0], A[i, 1], A[i, 2], B[i, 0]])) * x
        out[4 * r:4 * r + 4] = c / c.sum()
    return out



def mismatch(A: np.ndarray, B: np.ndarray, A_ref: np.ndarray, B_ref: np.ndarray,
             floor: float = 0.1) -> dict[str, Any]:
    """Mismatch of a marine (A, B) against a reference, in the calibration's own measure.

    ``rms`` is the root-mean-square symlog residual over the 11 calibration features (8
    entries + 3 characteristic-polynomial coefficients, floors ``floor`` x the reference's),
    i.e. roughly the RMS natural-log ratio; ``max_abs`` its largest term; ``ratios`` the plain
    model / reference ratios of the features; ``io_*`` the complex log-ratios of theta/delta
    and z/delta at :data:`IO_FREQUENCIES_RAD_S` (gain: real part, phase in degrees).

    Args:
        A, B: (4, 4), (4,) or (4, 1) the model; A_ref, B_ref: the reference, same shapes.
    """
    f, fr = calibration_features(A, B), calibration_features(A_ref, B_ref)
    s = floor * np.abs(fr)
    r = symlog(f, s) - symlog(fr, s)
    lr = np.log(frequency_responses(A, B) / frequency_responses(A_ref, B_ref))
    return {"rms": float(np.sqrt(np.mean(r ** 2))), "max_abs": float(np.max(np.abs(r))),
            "io_rms_gain": float(np.sqrt(np.mean(lr.real ** 2))),
            "io_rms_phase_deg": float(np.degrees(np.sqrt(np.mean(lr.imag ** 2)))),
            "io_gain_log_ratio": {"theta/delta": lr[0].real.tolist(), "z/delta": lr[1].real.tolist()},
            "io_phase_deg": {"theta/delta": np.degrees(lr[0].imag).tolist(),
                             "z/delta": np.degrees(lr[1].imag).tolist()},
            "residuals": dict(zip(FEATURE_NAMES, r.tolist(), strict=False)),
            "ratios": dict(zip(FEATURE_NAMES, (f / fr).tolist(), strict=False))}
