"""The calibration against eq. 13: which parameters are fitted, within which bounds, and how.

:data:`CALIBRATION_PARAMETERS` (with the reason for each range) and :data:`CALIBRATION_FIXED`
(with the reason for each value) define the search; :func:`design_from_values` maps a point
of it to an :class:`~auvsim.plant.calibration.design.AUVDesign`; :func:`calibrate` runs the
bounded fit (:mod:`.fit`) of the design's closed-form linearisation (:mod:`.derivatives`)
against a target (A, B) in the measures of :mod:`.features`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from auvsim.plant.calibration.design import AUVDesign
from auvsim.plant.calibration.features import (
    calibration_features,
    frequency_responses,
    row_shares,
    symlog,
)
from auvsim.plant.calibration.fit import FitParameter, FitResult, fit_least_squares

__all__ = ["CALIBRATION_FIXED", "CALIBRATION_PARAMETERS", "Calibration", "calibrate",
           "design_from_values", "values_from_design"]

#: Fitted parameters, their plausible ranges and why (the design is built by
#: :func:`design_from_values`; diameter, BG, plane size follow from the ratios).
CALIBRATION_PARAMETERS: tuple[FitParameter, ...] = (
    FitParameter("length_m", 1.0, 6.0, "m",
                 "torpedo AUVs: REMUS 100 1.6 m, REMUS 600 3.3 m, Bluefin-21 4.9 m, HUGIN 1000 4.5-5.5 m"),
    FitParameter("fineness", 5.0, 12.0, "-",
                 "L/D: HUGIN 1000 ~6.9, REMUS 100 8.4, Bluefin-21 9.3, Mk 48 torpedo 11"),
    FitParameter("k_pitch_over_length", 0.18, 0.28, "-",
                 "hull pitch radius of gyration / L: homogeneous spheroid 0.224 +-25 % for mass "
                 "concentrated amidships / at the ends"),
    FitParameter("bg_over_diameter", 0.01, 0.20, "-",
                 "CG below CB / D: REMUS 100 0.105; below 1 % D ballast tolerance dominates, "
                 "above 20 % D leaves no room for payload"),
    FitParameter("plane_chord_over_diameter", 0.1, 0.6, "-",
                 "plane root chord 2c / D: REMUS 100 0.41"),
    FitParameter("plane_span_over_diameter", 0.1, 0.8, "-",
                 "span of one plane half / D: REMUS 100 0.57; beyond 0.8 D a side the tail "
                 "planes outspan the hull's handling envelope"),
    FitParameter("plane_station", -0.95, -0.80, "-",
                 "plane shaft x / (L/2): on the tail cone, REMUS 100 -0.85"),
    FitParameter("plane_cl_alpha", 1.5, 3.5, "1/rad",
                 "low-aspect-ratio fin lift slope: Helmbold AR 1.8 gives 2.4, Prestero's REMUS "
                 "fin with body carry-over 3.12"),
    FitParameter("hull_cn_alpha", 0.5, 2.5, "1/rad",
                 "hull normal-force slope on pi D^2/4: Prestero/Hoerner REMUS 1.5-2"),
    FitParameter("hull_cd0", 0.1, 0.4, "-",
                 "hull axial drag on the frontal area: streamlined bodies 0.1, up to 0.4 "
                 "(REMUS 100 with its appendages 0.42 [F])"),
)

#: The fixed (not fitted) values, with why.
CALIBRATION_FIXED: dict[str, tuple[float, str]] = {
    "xg_m": (0.0, "CG under the CB: the vehicle is ballasted to trim level with the plane at zero "
                  "(an offset only buys A[w,theta] at the price of a trimmed plane angle)"),
    "plane_thickness_ratio": (0.5, "semi-thickness / semi-chord of the fins' and plane's FLUID "
                                   "ellipsoid: MuJoCo's Kutta lift of an ellipsoid is linear only for "
                                   "tan(alpha) < (c/a)^2 and plateaus beyond; 0.5 keeps it within 5 % "
                                   "of linear to 5 deg and 15 % to 10 deg (0.12, a NACA 0012's real "
                                   "thickness, loses 36 % by 1 deg)"),
    "plane_cd0": (0.03, "fin profile drag on the planform incl. hull interference (Hoerner: "
                        "0.01-0.02 section drag, plus gaps)"),
    "plane_cf": (0.0056, "turbulent flat-plate friction at Re ~ 4e5 (Hoerner)"),
}


def design_from_values(values: Mapping[str, float], base: AUVDesign | None = None) -> AUVDesign:
    """The :class:`AUVDesign` of a set of :data:`CALIBRATION_PARAMETERS` values."""
    base = AUVDesign() if base is None else base
    L = float(values["length_m"])
    D = L / float(values["fineness"])
    fixed = {k: v for k, (v, _why) in CALIBRATION_FIXED.items()}
    return base.replace(
        length_m=L, diameter_m=D,
        k_pitch_over_length=float(values["k_pitch_over_length"]),
        bg_m=float(values["bg_over_diameter"]) * D,
        plane_semichord_m=0.5 * float(values["plane_chord_over_diameter"]) * D,
        plane_semispan_m=0.5 * float(values["plane_span_over_diameter"]) * D,
        plane_station=float(values["plane_station"]),
        plane_cl_alpha=float(values["plane_cl_alpha"]),
        hull_cn_alpha=float(values["hull_cn_alpha"]),
        hull_cd0=float(values["hull_cd0"]),
        **fixed,
    )


def values_from_design(design: AUVDesign) -> dict[str, float]:
    """Inverse of :func:`design_from_values` (for starting points and reports)."""
    D, L = design.diameter_m, design.length_m
    return {
        "length_m": L, "fineness": L / D, "k_pitch_over_length": design.k_pitch_over_length,
        "bg_over_diameter": design.bg_m / D,
        "plane_chord_over_diameter": 2.0 * design.plane_semichord_m / D,
        "plane_span_over_diameter": 2.0 * design.plane_semispan_m / D,
        "plane_station": design.plane_station, "plane_cl_alpha": design.plane_cl_alpha,
        "hull_cn_alpha": design.hull_cn_alpha, "hull_cd0": design.hull_cd0,
    }


@dataclass(frozen=True, eq=False)
class Calibration:
    """Result of :func:`calibrate`.

    Attributes:
        design: the best-fitting plausible design.
        fit: the :class:`FitResult`; ``residuals`` / ``entries_fit`` / ``entries_target`` are
            per feature of :func:`calibration_features` (unweighted symlog differences,
            ~ log-ratios); ``cost`` includes the weights and frequency-response terms.
        target_A, target_B: the matrices fitted (eq. 13 unless told otherwise).
        A, B: the analytic model of ``design`` at ``speed_mps``.
        speed_mps: the fit's speed, m/s.
        symlog_floor: relative floor of the symlog normalisation.
        pole_weight: total squared weight of the characteristic-polynomial residuals.
        weights: (11,) the weights of the feature residuals.
        io_weight: total squared weight of the frequency-response terms.
        io_log_ratio: (2, 5) complex ln(G / G_target) of theta/delta, z/delta at
            :data:`IO_FREQUENCIES_RAD_S`.
    """

    design: AUVDesign
    fit: FitResult
    target_A: np.ndarray
    target_B: np.ndarray
    A: np.ndarray
    B: np.ndarray
    speed_mps: float
    symlog_floor: float
    pole_weight: float
    weights: np.ndarray
    io_weight: float
    io_log_ratio: np.ndarray


def calibrate(target_A: np.ndarray, target_B: np.ndarray, speed_mps: float = 5.0,
              params: Sequence[FitParameter] = CALIBRATION_PARAMETERS,
              base: AUVDesign | None = None, n_starts: int = 8, seed: int = 0,
              symlog_floor: float = 0.1, pole_weight: float = 1.0,
              density_kgm3: float = 1025.0, gravity_mps2: float = 9.81,
              viscosity: float = 0.00122, x0: Mapping[str, float] | None = None,
              fixed_values: Mapping[str, float] | None = None,
              weighting: str = "shares", io_weight: float = 4.0) -> Calibration:
    """Fit the plausible design whose analytic linearisation is closest to (A, B).

    Residual of feature k (:func:`calibration_features`: the 8 physical entries, then the 3
    characteristic-polynomial coefficients): ``w_k (symlog(model_k, s_k) - symlog(target_k, s_k))``
    with ``s_k = symlog_floor * |target_k|``, i.e. close to ``w_k ln(model_k / target_k)``:
    a factor 3 too small costs as much as a factor 3 too large, a sign error about twice
    the log-ratio.

    Weights (``weighting="shares"``, default): ``w_k^2`` = the entry's dynamical share of
    its row (:func:`row_shares` of the target; each row sums to 1) and ``pole_weight / 3``
    for each polynomial coefficient, so the heave row, the pitch row and the poles count
    one unit each (with ``pole_weight = 1``). Equal weights (``"equal"``) let the fit trade
    B[w] = 0.085, which moves eq. 13's heave rate by 0.3 %, one for one against the
    plane's pitch authority B[q]: as the ratio B[q]/B[w] ~ (plane lever) / (pitch radius of
    gyration)^2 is ~2/m for any torpedo against eq. 13's 256/m, the equal-weight optimum
    simply shrinks the plane until both are off by the same factor. The polynomial terms
    keep the poles in view (entries alone can be matched "on average" by an open-loop
    unstable vehicle, while eq. 13 is stable).

    Input-output terms (``io_weight``, default 4: two units per transfer function): the
    complex log-ratios ``ln(G(jw) / G_13(jw))`` (real part: gain, imaginary: phase in rad) of
    theta/delta and z/delta at :data:`IO_FREQUENCIES_RAD_S`. Eq. 13's entry pattern is not
    one a torpedo can have (see models/auv_ellipsoid/README.md), so entries alone pick an arbitrary
    compromise - with share weights a vehicle whose theta/delta is 1/37 of eq. 13's at every
    frequency; the frequency-response terms ask for the plant the eq. 13 controller expects.
    With weight 2 the optimum is a small-plane vehicle whose theta/delta gain is still a
    factor 4 low; with 4 it is within a factor 1.1-1.9 over 0.2-5 rad/s (the report of
    experiments/calibrate_vehicle.py lists the alternatives).

    Args:
        target_A: (4, 4) target state matrix; target_B: (4,) or (4, 1) target input matrix.
        speed_mps: speed of the fit, m/s.
        params: the fitted parameters (default :data:`CALIBRATION_PARAMETERS`).
        base: design supplying every field not fitted.
        n_starts, seed: multi-start of :func:`fit_least_squares`.
        symlog_floor: relative floor of the normalisation (> 0).
        pole_weight: total squared weight of the 3 characteristic-polynomial residuals
            (>= 0; 0: entries only).
        weighting: "shares" (default) or "equal" weights of the 8 entries.
        io_weight: total squared weight of the frequency-response terms (>= 0).
        density_kgm3, gravity_mps2, viscosity: fluid and gravity of the scene.
        x0: starting values (default: ``base``'s, clipped into the box).
        fixed_values: values of :data:`CALIBRATION_PARAMETERS` names held fixed (leave them
            out of ``params``), e.g. ``{"length_m": 1.6}`` for the best vehicle of that length.
    """
    if symlog_floor <= 0:
        raise ValueError(f"symlog_floor: must be > 0, got {symlog_floor}")
    if pole_weight < 0:
        raise ValueError(f"pole_weight: must be >= 0, got {pole_weight}")
    target = calibration_features(target_A, target_B)
    if np.any(target == 0):
        raise ValueError("target_A/target_B: every physical entry must be non-zero")
    s = symlog_floor * np.abs(target)
    if weighting == "shares":
        w = np.concatenate([np.sqrt(row_shares(target_A, target_B)), np.full(3, np.sqrt(pole_weight / 3.0))])
    elif weighting == "equal":
        w = np.concatenate([np.ones(8), np.full(3, np.sqrt(pole_weight / 3.0))])
    else:
        raise ValueError(f"weighting: must be 'shares' or 'equal', got {weighting!r}")

    fixed = dict(fixed_values or {})
    clash = [p.name for p in params if p.name in fixed]
    if clash:
        raise ValueError(f"fixed_values: {clash} are also fitted parameters")

    if io_weight < 0:
        raise ValueError(f"io_weight: must be >= 0, got {io_weight}")
    g13 = frequency_responses(target_A, target_B)
    w_io = np.sqrt(io_weight / (2 * g13.size)) if io_weight > 0 else 0.0
    s_target = symlog(target, s)

    def residual(values: Mapping[str, float]) -> np.ndarray:
        des = design_from_values({**values, **fixed}, base)
        A, B = des.geometry(density_kgm3, gravity_mps2, viscosity).state_space(speed_mps)
        r = w * (symlog(calibration_features(A, B), s) - s_target)
        lr = np.log(frequency_responses(A, B) / g13).ravel()
        return np.concatenate([r, w_io * lr.real, w_io * lr.imag])

    base_d = AUVDesign() if base is None else base
    start = dict(values_from_design(base_d)) if x0 is None else dict(x0)
    start = {p.name: min(max(start[p.name], p.lower + 0.01 * (p.upper - p.lower)),
                         p.upper - 0.01 * (p.upper - p.lower)) for p in params}
    n_res = target.size + 2 * g13.size
    fit = fit_least_squares(residual, params, np.zeros(n_res), np.ones(n_res), x0=start,
                            n_starts=n_starts, seed=seed)
    design = design_from_values({**fit.values, **fixed}, base)
    A, B = design.geometry(density_kgm3, gravity_mps2, viscosity).state_space(speed_mps)
    feats = calibration_features(A, B)
    fit = dataclasses.replace(fit, entries_fit=feats, entries_target=target,
                              residuals=symlog(feats, s) - s_target, scales=s)
    return Calibration(design=design, fit=fit, target_A=np.asarray(target_A, dtype=float),
                       target_B=np.asarray(target_B, dtype=float).reshape(4, 1), A=A, B=B,
                       speed_mps=float(speed_mps), symlog_floor=float(symlog_floor),
                       pole_weight=float(pole_weight), weights=w, io_weight=float(io_weight),
                       io_log_ratio=np.log(frequency_responses(A, B) / g13))
