"""The condensed MPC quadratic program (paper eq. 6-9), built once per controller.

Decision vector ``z = [dU; eps_s]``: the free moves (one per block of the control horizon,
``nb * nu`` entries, block-major) and one scaled slack ``eps_s = eps / s_eps`` (eps = the
ECR slack of eq. 7-8; always present, 0 when no bound is soft).

Everything the QP needs at time k is affine in one "parameter vector"

    w = [x_a (nxa) ; u_prev (nu) ; r (p*ny, or ny without preview) ;
         v (p*nv, or nv without preview) ; 1]

so that, per step, ONE dense mat-vec ``K @ w`` gives the linear cost term ``g``, both
bound vectors ``l``, ``u`` and the free response ``f`` of the outputs (``Kall @ w`` gives g,
the offsets ``E w`` and f):

    J(z) = 1/2 z' H z + g(w)' z + const
    l0 - E w  <=  A z  <=  u0 - E w
    Y = f(w) + G dU            (predicted outputs y(k+1..k+p), stacked step-major)

Prediction (x_a includes any output-disturbance states, held constant over the horizon):

    x(k+i+1) = Ap x(k+i) + Bp u(k+i) + Bvp v(k+i),  y = Cp x
    u(k+i)   = u_prev + sum_{j<=i} du(k+j),  du nonzero only at block starts

Conditioning. rho_eps = 1e5 * max weight sits many orders of magnitude above the move
Hessian. Two things keep the solve accurate: the slack is rescaled, ``eps = s_eps * eps_s``
with ``s_eps = sqrt(mean(diag H_moves) / rho_eps)``, so that H's slack entry equals the mean
move entry (this leaves the minimiser unchanged and keeps H itself well conditioned for the
dense reference solve and the Cholesky factor); the OSQP backend (mpc.backends) solves
the problem preconditioned by that Cholesky factor, with an identity Hessian.

Options (MPCConfig): ``slack_linear_weight`` rho_lin adds rho_lin * eps to J (linear term
rho_lin * s_eps on eps_s); ``y_bound_start`` i0 drops the output-bound rows of y(k+1) ..
y(k+i0-1). "None" bounds are stored as +-inf in ``l0``/``u0`` and as +-1e30 (the solvers'
infinity, which swallows any finite offset in double precision) in ``K``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import MPCConfig

__all__ = ["CondensedQP", "build_condensed_qp", "prediction_matrices", "QP_INF"]

#: The solvers' infinity: a bound at or beyond it is "none" (OSQP, DAQP, mpc.dense_qp).
QP_INF = 1e30


@dataclass(frozen=True, eq=False)
class CondensedQP:
    """The QP data and the per-step maps; see the module docstring. Read-only arrays.

    Attributes:
        H: (nz, nz) Hessian (moves + scaled slack), symmetric positive definite.
        A: (nc, nz) constraint matrix.
        l0, u0: (nc,) constant parts of the bounds (may be +-inf).
        Kall: (nz + nc + p*ny, nw) stacked [Kg; E; F] so that Kall @ w = [g; E w; f].
        K: (nz + 2 nc + p*ny, nw) so that K @ w = [g; l; u; f] (l = l0 - E w, u = u0 - E w,
            "none" as +-QP_INF).
        G: (p*ny, nb*nu) output response to the moves.
        Mb: (p*nu, nb*nu) input sequence response to the moves (u = u_prev + Mb dU).
        slack_scale: s_eps (eps = s_eps * z[-1]).
        has_slack: whether z has a slack entry (always True, see build_condensed_qp).
        n_moves: nb * nu.
        row_kind: (nc,) int codes 0 = u, 1 = du, 2 = y, 3 = slack >= 0.
        hard_rows: (nc,) bool, rows with no slack coefficient (hard) except the slack row.
    """

    H: np.ndarray
    A: np.ndarray
    l0: np.ndarray
    u0: np.ndarray
    Kall: np.ndarray
    K: np.ndarray
    G: np.ndarray
    Mb: np.ndarray
    slack_scale: float
    has_slack: bool
    n_moves: int
    nz: int
    nc: int
    nw: int
    p: int
    nu: int
    ny: int
    nxa: int
    nv: int
    # slices of w
    w_x: slice
    w_u: slice
    w_r: slice
    w_v: slice
    w_one: int
    row_kind: np.ndarray
    hard_rows: np.ndarray
    rho_eps: float
    # Hard input bounds at step 0 (for the final safety clip): per-sample u and du.
    u0_min_hard: np.ndarray
    u0_max_hard: np.ndarray
    du0_min_hard: np.ndarray
    du0_max_hard: np.ndarray

    @property
    def l_rows(self) -> slice:
        """Rows of l in K @ w (g is rows 0..nz, u follows l, f follows u)."""
        return slice(self.nz, self.nz + self.nc)

    @property
    def u_rows(self) -> slice:
        return slice(self.nz + self.nc, self.nz + 2 * self.nc)

    @property
    def g_rows(self) -> slice:
        return slice(0, self.nz)

    @property
    def off_rows(self) -> slice:
        return slice(self.nz, self.nz + self.nc)

    @property
    def f_rows(self) -> slice:
        return slice(self.nz + self.nc, self.nz + self.nc + self.p * self.ny)

    def bounds(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(g, l, u, f) for parameter vector w (allocating; the controller uses buffers)."""
        out = self.Kall @ w
        off = out[self.off_rows]
        return out[self.g_rows], self.l0 - off, self.u0 - off, out[self.f_rows]


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


def prediction_matrices(Ap: np.ndarray, Bp: np.ndarray, Bvp: np.ndarray, Cp: np.ndarray,
                        p: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Phi (p*ny, nx), Gu (p*ny, p*nu), Gv (p*ny, p*nv): Y = Phi x + Gu U + Gv V.

    Row block i is y(k+i+1); column block j of Gu/Gv is u(k+j)/v(k+j), j = 0..p-1.
    """
    nx = Ap.shape[0]
    ny, nu, nv = Cp.shape[0], Bp.shape[1], Bvp.shape[1]
    Phi = np.zeros((p * ny, nx))
    Gu = np.zeros((p * ny, p * nu))
    Gv = np.zeros((p * ny, p * nv))
    # Markov parameters C A^i B, C A^i Bv, i = 0..p-1
    CA = Cp.copy()
    mk_u, mk_v = [], []
    for i in range(p):
        mk_u.append(CA @ Bp)
        mk_v.append(CA @ Bvp)
        CA = CA @ Ap
        Phi[i * ny:(i + 1) * ny] = CA  # C A^{i+1}
    for i in range(p):
        for j in range(i + 1):
            Gu[i * ny:(i + 1) * ny, j * nu:(j + 1) * nu] = mk_u[i - j]
            if nv:
                Gv[i * ny:(i + 1) * ny, j * nv:(j + 1) * nv] = mk_v[i - j]
    return Phi, Gu, Gv


def build_condensed_qp(Ap: np.ndarray, Bp: np.ndarray, Bvp: np.ndarray, Cp: np.ndarray,
                       cfg: MPCConfig) -> CondensedQP:
    """Assemble the condensed QP for the (augmented) discrete prediction model.

    Args:
        Ap, Bp, Bvp, Cp: discrete prediction model, (nxa, nxa), (nxa, nu), (nxa, nv),
            (ny, nxa); output disturbances (if any) are states of Ap with identity dynamics.
        cfg: validated configuration (its per-channel lengths are checked here).
    """
    p = cfg.p
    nxa, nu = Bp.shape
    ny, nv = Cp.shape[0], Bvp.shape[1]
    # Profiles (p, n); raise ValueError naming the parameter on channel-count mismatch.
    prof = {name: cfg.expand(name, ny if kind == "y" else nu) for name, kind in _PROFILE_KINDS}
    prof["rate_min"], prof["rate_max"] = prof["rate_min"] * cfg.Ts, prof["rate_max"] * cfg.Ts
    Phi, Gu, Gv = prediction_matrices(Ap, Bp, Bvp, Cp, p)
    starts, S, Mb = _move_maps(cfg.blocks, p, nu)
    nmov = S.shape[1]
    G = Gu @ Mb
    # Cost weights: the squared scale factors (eq. 9).
    Qy, Rdu, Ru = (prof[n].reshape(-1) ** 2 for n in ("y_weights", "du_weights", "u_weights"))
    Hm = G.T @ (Qy[:, None] * G) + S.T @ (Rdu[:, None] * S) + Mb.T @ (Ru[:, None] * Mb)
    Hm = 0.5 * (Hm + Hm.T)
    lay = _parameter_layout(cfg, p, nxa, nu, ny, nv)
    nw = lay.nw
    # Free response f(w) = Phi x + Gu 1 u_prev + Gv V.
    F = Phi @ lay.Xmap + Gu @ lay.Umap + Gv @ lay.Vmap
    # Linear cost term g(w) = G' Qy (f - R) + Mb' Ru (1 u_prev - Ut).
    Kg_m = G.T @ (Qy[:, None] * (F - lay.Rmap)) + \
        Mb.T @ (Ru[:, None] * (lay.Umap - prof["u_target"].reshape(-1, 1) @ lay.one))

    # Constraints (eq. 7-8). The slack is always a variable, even with no soft bound: its row
    # eps >= 0 is then always active, which keeps OSQP's solution polishing meaningful (and
    # silent: OSQP prints a line on every solve whose active set is empty).
    rho = cfg.resolved_rho_eps()
    diag_m = np.diag(Hm)
    hscale = float(np.mean(diag_m)) if nmov and np.mean(diag_m) > 0 else 1.0
    s_eps = float(np.sqrt(hscale / rho))
    nz = nmov + 1
    rows = _constraint_rows(_bound_families(prof, starts, Mb, G, F, lay.Umap, nmov, nw,
                                            (cfg.y_bound_start - 1) * ny))
    Araw, Eraw, lraw, uraw, kraw, hard = _stack_rows(rows, s_eps, nz, nw)
    nc = Araw.shape[0]

    H = np.zeros((nz, nz))
    H[:nmov, :nmov] = Hm
    Kg = np.zeros((nz, nw))
    Kg[:nmov] = Kg_m
    # The QP is J / 2 (J = z'Hm z + 2 g'z + const): J's slack terms rho eps^2 + rho_lin eps
    # with eps = s_eps eps_s give H's entry rho s_eps^2 and g's entry rho_lin s_eps / 2.
    H[-1, -1] = rho * s_eps ** 2
    Kg[-1, lay.w_one] = 0.5 * cfg.slack_linear_weight * s_eps
    Kall = np.vstack([Kg, Eraw, F])
    Kvec = np.vstack([Kg, np.clip(lraw, -QP_INF, QP_INF)[:, None] @ lay.one - Eraw,
                      np.clip(uraw, -QP_INF, QP_INF)[:, None] @ lay.one - Eraw, F])

    umin, umax, dmin, dmax = prof["u_min"], prof["u_max"], prof["rate_min"], prof["rate_max"]
    hard_u = (prof["u_min_ecr"][0] == 0), (prof["u_max_ecr"][0] == 0)
    return CondensedQP(
        H=_ro(H), A=_ro(Araw), l0=_ro(lraw), u0=_ro(uraw), Kall=_ro(Kall), K=_ro(Kvec), G=_ro(G), Mb=_ro(Mb),
        slack_scale=s_eps, has_slack=True, n_moves=nmov, nz=nz, nc=nc, nw=nw,
        p=p, nu=nu, ny=ny, nxa=nxa, nv=nv, w_x=lay.w_x, w_u=lay.w_u, w_r=lay.w_r, w_v=lay.w_v,
        w_one=lay.w_one, row_kind=_ro(kraw).astype(int), hard_rows=np.asarray(hard, bool), rho_eps=rho,
        u0_min_hard=_ro(np.where(hard_u[0], umin[0], -np.inf)),
        u0_max_hard=_ro(np.where(hard_u[1], umax[0], np.inf)),
        du0_min_hard=_ro(np.where(prof["rate_min_ecr"][0] == 0, dmin[0], -np.inf)),
        du0_max_hard=_ro(np.where(prof["rate_max_ecr"][0] == 0, dmax[0], np.inf)),
    )


#: The profiles the QP reads, with their channel kind (outputs "y" or inputs "u").
_PROFILE_KINDS = (("y_weights", "y"), ("du_weights", "u"), ("u_weights", "u"), ("u_target", "u"),
                  ("u_min", "u"), ("u_max", "u"), ("u_min_ecr", "u"), ("u_max_ecr", "u"),
                  ("rate_min", "u"), ("rate_max", "u"), ("rate_min_ecr", "u"), ("rate_max_ecr", "u"),
                  ("y_min", "y"), ("y_max", "y"), ("y_min_ecr", "y"), ("y_max_ecr", "y"))


def _move_maps(blocks: tuple[int, ...], p: int, nu: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(starts, S, Mb): the block start samples, moves -> per-sample du (S, (p nu, nb nu)) and
    moves -> input sequence (Mb = T S, T the running sum over the horizon)."""
    nmov = len(blocks) * nu
    starts = np.concatenate([[0], np.cumsum(blocks)[:-1]]).astype(int)
    S = np.zeros((p * nu, nmov))
    for b, s in enumerate(starts):
        S[s * nu:(s + 1) * nu, b * nu:(b + 1) * nu] = np.eye(nu)
    T = np.kron(np.tril(np.ones((p, p))), np.eye(nu))
    return starts, S, T @ S


@dataclass(frozen=True)
class _Layout:
    """The parameter vector's slices and the maps from w to X = x_a, U = u_prev repeated,
    R (the stacked reference) and V (the stacked disturbance); ``one`` (1, nw) picks the 1."""

    w_x: slice
    w_u: slice
    w_r: slice
    w_v: slice
    w_one: int
    nw: int
    Xmap: np.ndarray
    Umap: np.ndarray
    Rmap: np.ndarray
    Vmap: np.ndarray
    one: np.ndarray


def _parameter_layout(cfg: MPCConfig, p: int, nxa: int, nu: int, ny: int, nv: int) -> _Layout:
    """w = [x_a; u_prev; r; v; 1] (module docstring), held or previewed r and v."""
    nr = p * ny if cfg.reference_preview else ny
    nvv = (p * nv if cfg.disturbance_preview else nv) if nv else 0
    w_x = slice(0, nxa)
    w_u = slice(nxa, nxa + nu)
    w_r = slice(nxa + nu, nxa + nu + nr)
    w_v = slice(w_r.stop, w_r.stop + nvv)
    w_one = w_v.stop
    nw = w_one + 1
    Rmap = np.zeros((p * ny, nw))
    Rmap[:, w_r] = np.eye(p * ny) if cfg.reference_preview else np.kron(np.ones((p, 1)), np.eye(ny))
    Vmap = np.zeros((p * nv, nw))
    if nv:
        Vmap[:, w_v] = np.eye(p * nv) if cfg.disturbance_preview else np.kron(np.ones((p, 1)), np.eye(nv))
    Umap = np.zeros((p * nu, nw))        # u_prev repeated
    Umap[:, w_u] = np.kron(np.ones((p, 1)), np.eye(nu))
    Xmap = np.zeros((nxa, nw))
    Xmap[:, w_x] = np.eye(nxa)
    one = np.zeros((1, nw))
    one[0, w_one] = 1.0
    return _Layout(w_x, w_u, w_r, w_v, w_one, nw, Xmap, Umap, Rmap, Vmap, one)


def _bound_families(prof: dict[str, np.ndarray], starts: np.ndarray, Mb: np.ndarray, G: np.ndarray,
                    F: np.ndarray, Umap: np.ndarray, nmov: int, nw: int, yb: int) -> list[tuple]:
    """Per family (kind 0 = u, 1 = du, 2 = y from row yb on): coefficient on dU (rows x nmov),
    offset map (rows x nw), lower and upper bounds, and their ECRs."""
    def flat(name: str, rows=slice(None)) -> np.ndarray:
        return prof[name].reshape(-1)[rows]

    def at_starts(name: str) -> np.ndarray:
        return prof[name][starts].reshape(-1)

    return [
        (0, Mb, Umap, flat("u_min"), flat("u_max"), flat("u_min_ecr"), flat("u_max_ecr")),
        (1, np.eye(nmov), np.zeros((nmov, nw)), at_starts("rate_min"), at_starts("rate_max"),
         at_starts("rate_min_ecr"), at_starts("rate_max_ecr")),
        (2, G[yb:], F[yb:], flat("y_min", slice(yb, None)), flat("y_max", slice(yb, None)),
         flat("y_min_ecr", slice(yb, None)), flat("y_max_ecr", slice(yb, None))),
    ]


def _constraint_rows(fams: list[tuple]) -> list[tuple]:
    """The rows (coefficient on dU, offset map, slack coefficient, lower, upper, kind): one
    hard row holding both hard sides of a bound, one row per soft side
    (Cz z + vlo eps >= lo - E w, Cz z - vhi eps <= hi - E w); none-bounds give no row."""
    rows: list[tuple] = []
    for kind, Cz, Ew, lo, hi, vlo, vhi in fams:
        for i in range(Cz.shape[0]):
            flo, fhi = np.isfinite(lo[i]), np.isfinite(hi[i])
            soft_lo, soft_hi = flo and vlo[i] > 0, fhi and vhi[i] > 0
            hard_lo, hard_hi = flo and not soft_lo, fhi and not soft_hi
            if hard_lo or hard_hi:
                rows.append((Cz[i], Ew[i], 0.0, lo[i] if hard_lo else -np.inf, hi[i] if hard_hi else np.inf, kind))
            if soft_lo:
                rows.append((Cz[i], Ew[i], vlo[i], lo[i], np.inf, kind))
            if soft_hi:
                rows.append((Cz[i], Ew[i], -vhi[i], -np.inf, hi[i], kind))
    return rows


def _stack_rows(rows: list[tuple], s_eps: float, nz: int, nw: int) -> tuple[np.ndarray, ...]:
    """(A, E, l0, u0, kinds, hard) of the rows (slack coefficient scaled by s_eps), exact
    duplicates dropped (e.g. u within one block, the held input after the last move), then
    the slack's row eps >= 0."""
    if rows:
        Cz, Ew, v, lo, hi, kinds = zip(*rows, strict=True)
        Araw = np.hstack([np.array(Cz), (np.array(v) * s_eps)[:, None]])
        Eraw = np.array(Ew)
        lraw, uraw = np.array(lo, dtype=float), np.array(hi, dtype=float)
        kraw = np.array(kinds, dtype=int)
        key = np.hstack([Araw, Eraw, np.nan_to_num(lraw, posinf=1e300, neginf=-1e300)[:, None],
                         np.nan_to_num(uraw, posinf=1e300, neginf=-1e300)[:, None]])
        _, first = np.unique(key, axis=0, return_index=True)
        keep = np.sort(first)
        Araw, Eraw, lraw, uraw, kraw = Araw[keep], Eraw[keep], lraw[keep], uraw[keep], kraw[keep]
        hard = Araw[:, -1] == 0.0
    else:
        Araw, Eraw = np.zeros((0, nz)), np.zeros((0, nw))
        lraw = uraw = np.zeros(0)
        kraw, hard = np.zeros(0, int), np.zeros(0, bool)
    srow = np.zeros((1, nz))
    srow[0, -1] = 1.0
    return (np.vstack([Araw, srow]), np.vstack([Eraw, np.zeros((1, nw))]), np.append(lraw, 0.0),
            np.append(uraw, np.inf), np.append(kraw, 3), np.append(hard, False))
