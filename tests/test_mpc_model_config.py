"""mpc.model and mpc.config: eq. 13 as printed, ZOH, and configuration validation."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

import mpc
from mpc import MPCConfig, load_controller_configs, paper_model

from auvsim.paths import CONTROLLER_TOML, REPO_ROOT


# ---------------------------------------------------------------------------- model
def test_paper_model_is_eq13_as_printed() -> None:
    m = paper_model()
    A = np.array([[0, 0, 1, 0], [0.0175, -1.273, -3.559, 0], [-0.052, 1.273, -2.661, 0],
                  [-5, 1, 0, 0]])
    B = np.array([[0], [0.085], [21.79], [0]])
    np.testing.assert_array_equal(m.A, A)
    np.testing.assert_array_equal(m.B, B)
    assert m.state_names == ("theta", "w", "q", "z")
    assert m.output_names == ("z", "theta")
    np.testing.assert_array_equal(m.C, [[0, 0, 0, 1], [1, 0, 0, 0]])
    assert m.nv == 0
    # The poles the design has to live with: an integrator in z and a slow mode.
    poles = np.sort_complex(np.linalg.eigvals(m.A))
    assert np.min(np.abs(poles)) < 1e-12
    assert np.any(np.abs(poles + 0.0055) < 1e-4)


def test_outputs_and_measured_disturbance() -> None:
    m = paper_model(outputs=("theta",), measured_disturbance=True)
    np.testing.assert_array_equal(m.C, [[1, 0, 0, 0]])
    np.testing.assert_array_equal(m.Bv, [[0], [0], [0], [1]])  # v enters dz/dt
    with pytest.raises(ValueError, match="outputs"):
        paper_model(outputs=("depth",))
    with pytest.raises(ValueError, match="outputs"):
        paper_model(outputs=("z", "z"))


def test_zoh_matches_matrix_exponential() -> None:
    m = paper_model(measured_disturbance=True).discretize(0.2)
    # Van Loan: expm([[A, B], [0, 0]] Ts) = [[Ad, Bd], [0, I]]
    n, k = 4, 2
    M = np.zeros((n + k, n + k))
    M[:n, :n] = m.A
    M[:n, n:] = np.hstack([m.B, m.Bv])
    E = expm(M * 0.2)
    np.testing.assert_allclose(m.Ad, E[:n, :n], atol=1e-13)
    np.testing.assert_allclose(m.Bd, E[:n, n:n + 1], atol=1e-13)
    np.testing.assert_allclose(m.Bvd, E[:n, n + 1:], atol=1e-13)
    assert m.Ts == 0.2
    assert not m.Ad.flags.writeable


def test_linear_model_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError, match="A"):
        mpc.LinearModel(A=np.ones((2, 3)), B=np.ones((2, 1)), C=np.ones((1, 2)))
    with pytest.raises(ValueError, match="C"):
        mpc.LinearModel(A=np.eye(2), B=np.ones((2, 1)), C=np.ones((1, 3)))
    with pytest.raises(ValueError, match="Ts"):
        paper_model().discretize(-1.0)
    with pytest.raises(ValueError, match="A"):
        mpc.LinearModel(A=np.array([[np.nan]]), B=np.ones((1, 1)), C=np.ones((1, 1)))


def test_mpc_imports_neither_mujoco_nor_auvsim() -> None:
    code = ("import sys, mpc, mpc.simulate, mpc.analysis; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('mujoco', 'auvsim', 'rerun')]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


# ---------------------------------------------------------------------------- config
def test_defaults_follow_the_paper() -> None:
    c = MPCConfig(Ts=0.1)
    assert (c.p, c.m) == (10, 2)
    assert c.u_min_ecr == c.u_max_ecr == c.rate_min_ecr == c.rate_max_ecr == 0.0   # hard
    assert c.y_min_ecr == c.y_max_ecr == 1.0                                         # soft
    assert c.resolved_rho_eps() == pytest.approx(1e5 * 1.0)    # 1e5 x largest weight
    assert MPCConfig(Ts=0.1, y_weights=(1.0, 12.0)).resolved_rho_eps() == pytest.approx(1.2e6)
    assert c.estimator == "kalman"
    assert c.blocks == (1, 9)
    assert MPCConfig(Ts=0.1, p=10, m=(2, 3, 5)).blocks == (2, 3, 5)


def test_broadcasting_of_weights() -> None:
    c = MPCConfig(Ts=0.1, p=4, y_weights=(1.0, 2.0), du_weights=0.5,
                  u_weights=[[1.0], [2.0], [3.0], [4.0]])
    np.testing.assert_array_equal(c.expand("y_weights", 2), [[1, 2]] * 4)
    np.testing.assert_array_equal(c.expand("du_weights", 1), [[0.5]] * 4)
    np.testing.assert_array_equal(c.expand("u_weights", 1), [[1], [2], [3], [4]])
    with pytest.raises(ValueError, match="y_weights"):
        c.expand("y_weights", 3)


@pytest.mark.parametrize("kwargs, name", [
    (dict(qp_eps_abs=0.0, qp_eps_rel=0.0), "qp_eps_abs"),
    (dict(qp_max_iter=10**12), "qp_max_iter"),
    (dict(rho_eps=1e-300), "rho_eps"),
    (dict(y_min=(-1.0, -0.3), y_min_ecr=(1.0, 1.0, 1.0)), "y_min_ecr"),
    (dict(p=0), "p"),
    (dict(p=-3), "p"),
    (dict(p=5, m=6), "m"),
    (dict(m=0), "m"),
    (dict(p=10, m=(2, 3)), "m"),
    (dict(y_weights=-1.0), "y_weights"),
    (dict(du_weights=(1.0, -0.1)), "du_weights"),
    (dict(u_weights=math.nan), "u_weights"),
    (dict(y_weights=math.inf), "y_weights"),
    (dict(u_min=0.5, u_max=0.4), "u_min"),
    (dict(rate_min=0.1), "rate_min"),
    (dict(u_max=math.nan), "u_max"),
    (dict(u_min=math.inf), "u_min"),
    (dict(y_min_ecr=-1.0), "y_min_ecr"),
    (dict(u_target=math.inf), "u_target"),
    (dict(y_weights=[[1.0, 0.0]] * 3), "y_weights"),     # (3, n) but p = 10
    (dict(Ts=0.0), "Ts"),
    (dict(Ts=math.nan), "Ts"),
    (dict(estimator="luenberger"), "estimator"),
    (dict(rho_eps=-1.0), "rho_eps"),
    (dict(kalman_measurement_std=0.0), "kalman_measurement_std"),
])
def test_bad_configuration_names_the_parameter(kwargs: dict, name: str) -> None:
    args = {"Ts": 0.1, **kwargs}
    with pytest.raises(ValueError, match=rf"^MPCConfig: {name}: expected "):
        MPCConfig(**args)


def test_shape_mismatch_with_the_model_names_the_parameter() -> None:
    model = paper_model()   # ny = 2, nu = 1
    with pytest.raises(ValueError, match="y_weights"):
        mpc.MPC(model, MPCConfig(Ts=0.1, y_weights=(1.0, 0.0, 0.0)))
    with pytest.raises(ValueError, match="u_min"):
        mpc.MPC(model, MPCConfig(Ts=0.1, u_min=(-1.0, -1.0), u_max=(1.0, 1.0)))


def test_hard_output_bound_is_allowed_with_a_warning() -> None:
    with pytest.warns(UserWarning, match="y_max_ecr"):
        MPCConfig(Ts=0.1, y_max=(math.inf, 0.35), y_max_ecr=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        MPCConfig(Ts=0.1, y_max=(math.inf, 0.35))          # soft: no warning


def test_from_mapping_errors_name_key_and_source() -> None:
    ok = MPCConfig.from_mapping({"Ts": 0.2, "p": 20, "m": [5, 15], "y_weights": [1, 0]},
                                source="x.toml")
    assert ok.m == (5, 15) and ok.source == "x.toml"
    cases = [
        ({"Ts": 0.2, "horizon": 3}, "horizon"),
        ({"Ts": 0.2, "p": 2.5}, "p"),
        ({"Ts": 0.2, "p": True}, "p"),
        ({"Ts": "fast"}, "Ts"),
        ({"Ts": math.inf}, "Ts"),
        ({"Ts": 0.2, "y_weights": [1, "a"]}, "y_weights"),
        ({"Ts": 0.2, "y_weights": [1, math.nan]}, "y_weights"),
        ({"Ts": 0.2, "reference_preview": 1}, "reference_preview"),
        ({"Ts": 0.2, "u_min": 1.0, "u_max": 0.0}, "u_min"),
        ({"Ts": 0.2, "p": -1}, "p"),
        ({"p": 10}, "Ts"),
    ]
    for d, key in cases:
        with pytest.raises(ValueError, match=rf"^x\.toml: {key}: "):
            MPCConfig.from_mapping(d, source="x.toml")


def test_to_mapping_round_trip() -> None:
    c = MPCConfig(Ts=0.2, p=20, m=(5, 15), y_weights=(1.0, 3.0), y_max=(math.inf, 0.3))
    assert MPCConfig.from_mapping(c.to_mapping(), source="rt") == c


def test_controller_toml_loads_both_variants() -> None:
    cfgs = load_controller_configs(str(CONTROLLER_TOML))
    assert set(cfgs) == {"unconstrained", "constrained"}
    unc, con = cfgs["unconstrained"], cfgs["constrained"]
    assert np.all(np.isinf(unc.u_min)) and np.all(np.isinf(np.asarray(unc.y_max)))
    assert con.u_min == -0.4 and con.u_max == 0.4
    assert con.rate_min == -0.5 and con.rate_max == 0.5
    assert con.y_max == (math.inf, 0.35) and con.y_max_ecr == 1.0
    # Same tuning otherwise: the constrained variant differs only by its bounds.
    for f in ("Ts", "p", "m", "y_weights", "du_weights", "u_weights", "estimator"):
        assert getattr(unc, f) == getattr(con, f)


def test_controller_toml_unknown_table_or_key_is_an_error(tmp_path: Path) -> None:
    text = CONTROLLER_TOML.read_text()
    bad = tmp_path / "c.toml"
    bad.write_text(text.replace("\n[constraints]\n", "\n[constraints]\nu_mx = 0.3\n"))
    with pytest.raises(ValueError, match=r"^\S*c\.toml \[mpc\]\+\[constraints\]: u_mx: unknown MPC setting"):
        load_controller_configs(str(bad))
    bad.write_text(text + "\n[estimatr]\nx = 1\n")
    with pytest.raises(ValueError, match="estimatr"):
        load_controller_configs(str(bad))
    bad.write_text("[mpc\nTs = 1")
    with pytest.raises(ValueError, match=r"c\.toml"):
        load_controller_configs(str(bad))
