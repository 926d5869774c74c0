"""Static PNG figures of closed-loop runs (the paper's figures 5-10 and their companions).

Several runs of one scenario (controller variants, or plants) are overlaid per figure.
matplotlib runs on the Agg backend: no display is needed.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from auvsim.sim.closed_loop import RunResult  # noqa: E402
from auvsim.results.metrics import Bounds  # noqa: E402

#: (file stem, paper figure, title, y label)
FIGURES: tuple[tuple[str, str, str, str], ...] = (
    ("fig05_noise", "Fig. 5", "Measurement noise n(t) on depth", "n (m)"),
    ("fig06_depth", "Fig. 6", "Depth z(t) (solid) and reference r(t) (dashed)", "depth (m, down +)"),
    ("fig07_delta", "Fig. 7", "Control signal: stern-plane angle delta(t)", "delta (rad)"),
    ("fig08_pitch_rate", "Fig. 8", "Pitch rate q(t)", "q (rad/s)"),
    ("fig09_heave", "Fig. 9", "Heave velocity w(t)", "w (m/s)"),
    ("fig10_pitch", "Fig. 10", "Pitch angle theta(t)", "theta (rad, nose-up +)"),
    ("fig07b_plane_rate", "Companion to Fig. 7", "Plane rate of the command, (delta(k) - delta(k-1)) / Ts",
     "d delta / dt (rad/s)"),
    ("fig11_slack", "Companion", "ECR slack epsilon of the soft bounds (eq. 7-8; 0 = met)", "epsilon"),
)

_SIGNAL = {
    "fig07_delta": "delta_cmd_rad",
    "fig08_pitch_rate": "pitch_rate_rad_s",
    "fig09_heave": "heave_mps",
    "fig10_pitch": "pitch_rad",
    "fig07b_plane_rate": "delta_rate_rad_s",
    "fig11_slack": "epsilon",
}
#: figure -> which bound it shows (a key of ``bound_kinds``) and its field in Bounds
_LIMIT = {"fig07_delta": ("delta", "delta_rad"), "fig07b_plane_rate": ("delta_rate", "delta_rate_rad_s"),
          "fig10_pitch": ("theta", "theta_rad")}


def paper_figures(runs: Mapping[str, RunResult], out_dir: Path | str, bounds: Bounds | None = None,
                  bound_kinds: Mapping[str, str] | None = None) -> list[Path]:
    """Write figures 5-10, the plane rate and the slack for the labelled ``runs`` into
    ``out_dir``; returns the paths.

    ``bounds``: the symmetric bounds to draw; ``bound_kinds``: "hard" or "soft" for
    "delta", "delta_rate" and "theta" (the legend says which, e.g. "soft bound +-0.35").
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for stem, fig_no, title, ylabel in FIGURES:
        fig, ax = plt.subplots(figsize=(8, 3.6), dpi=110)
        _plot_runs(ax, stem, runs)
        if bounds is not None and stem in _LIMIT:
            _draw_bound(ax, stem, bounds, bound_kinds or {})
        if stem == "fig06_depth":
            ax.invert_yaxis()  # depth positive down, drawn downward
        ax.set_title(f"{fig_no}: {title}")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        fig.tight_layout()
        path = out / f"{stem}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def _plot_runs(ax: Any, stem: str, runs: Mapping[str, RunResult]) -> None:
    """The signal of figure ``stem`` for each labelled run (the noise of the first only; the
    reference with the first run's depth)."""
    for i, (label, res) in enumerate(runs.items()):
        s = res.signals
        color = f"C{i}"
        if stem == "fig05_noise":
            if i > 0:
                continue  # every run of one scenario sees the same noise realisation
            ax.plot(s["t"], s["depth_meas_m"] - s["depth_m"], color=color, lw=0.8, label=label)
        elif stem == "fig06_depth":
            ax.plot(s["t"], s["depth_m"], color=color, lw=1.6, label=f"z, {label}")
            if i == 0:
                ax.plot(s["t"], s["reference_depth_m"], "k--", lw=1.2, label="r")
        else:
            ax.plot(s["t"], s[_SIGNAL[stem]], color=color, lw=1.4, label=label)


def _draw_bound(ax: Any, stem: str, bounds: Bounds, bound_kinds: Mapping[str, str]) -> None:
    """The symmetric bound figure ``stem`` shows (none when unset), labelled hard or soft."""
    key, field = _LIMIT[stem]
    limit = getattr(bounds, field)
    if limit is None:
        return
    kind = bound_kinds.get(key, "")
    style = {"hard": ("0.2", "--"), "soft": ("0.5", ":")}.get(kind, ("0.5", ":"))
    for sign in (-1, 1):
        ax.axhline(sign * limit, color=style[0], ls=style[1], lw=1.0,
                   label=f"{kind + ' ' if kind else ''}bound \u00b1{limit:g}" if sign > 0 else None)


def prediction_figure(res: RunResult, out_dir: Path | str, horizons: tuple[int, ...] = (1, 10)) -> Path:
    """The controller's j-step-ahead depth predictions against the true depth."""
    out = Path(out_dir)
    s = res.signals
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=110)
    ax.plot(s["t"], s["depth_m"], "k", lw=1.6, label="true depth")
    if "z" in res.output_names:
        jz = res.output_names.index("z")
        p = res.y_pred.shape[1]
        for i, j in enumerate(sorted({*horizons, p})):
            if j <= p:
                ax.plot(s["t"] + j * res.Ts, res.y_pred[:, j - 1, jz], f"C{i}", lw=1.0, label=f"{j}-step prediction")
    ax.invert_yaxis()
    ax.set_xlabel("time (s)")
    ax.set_ylabel("depth (m, down +)")
    ax.set_title(f"MPC predictions against the {res.plant_name} plant")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / "predictions.png"
    fig.savefig(path)
    plt.close(fig)
    return path


def overlay_depth(runs: Mapping[str, RunResult], path: Path | str) -> Path:
    """Depth of several runs against the common reference."""
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=110)
    for i, (label, res) in enumerate(runs.items()):
        s = res.signals
        if i == 0:
            ax.plot(s["t"], s["reference_depth_m"], "k--", lw=1.0, label="reference")
        ax.plot(s["t"], s["depth_m"], f"C{i}", lw=1.2, label=label)
    ax.invert_yaxis()
    ax.set_xlabel("time (s)")
    ax.set_ylabel("depth (m, down +)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
