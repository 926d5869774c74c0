/* mpc._stepcore: the per-sample arithmetic of mpc.controller's MPC and AnalyticMPC in C.
 *
 * One Core object per controller, built once by mpc.controller (``_Base._bind_core``) from
 * a dict of the controller's preallocated numpy arrays (bound through the buffer protocol:
 * raw pointers, the buffers held until the core is freed) and of the record's Python type
 * and status objects. A step then passes only the run-time arrays. The Python code of
 * mpc.controller is the reference implementation: every loop here is the twin of a numbered
 * step of its module docstring, and anything off the common path (a wrong shape, a dtype
 * other than float64, a non-finite value, the first step after reset without x0) is handed
 * back to that Python code (return None), which checks it and raises its own errors.
 *
 *   step(y, r, v, x)  the whole step when the inputs are float64 buffers of the right shape:
 *                     estimator correction (2), w (3), K w and the certificate (4a), the
 *                     warm certificate (4a') or the analytic moves, then (5-7); returns the record, True when a QP must
 *                     be solved (Python calls the backend, then verify and finish), or None
 *                     (nothing done: Python loads the inputs, then calls resume)
 *   resume(pending, y, x)  after Python's load (its checks; r, v into w): the correction
 *                     from the checked y (and x, full state), K w onwards (never None)
 *   verify(sol, g)    a QPSolution's answer into s, its KKT residual (mpc.kkt) -> (kkt,
 *                     n_active); g is the step's own (in s already)
 *   finish(status, iterations, solve_time_s, kkt, n_active, code, polish) -> the record
 *                     (hold, 5, 6, 7), for a step on which a solver ran; an accepted answer's
 *                     active rows become the warm certificate's candidate
 *   set_pending(b)    at reset: whether the estimator initialises its prior on the next
 *                     correction; forgets the warm certificate's candidate active set
 *                     (then step returns None: Python's estimator does it)
 *   compute_lu()      l and u of the last QP into s (the certified step skips them)
 *   reset_solver()    a fresh DAQP workspace (no warm start), as at construction
 *   stepped           whether a step got as far as K w (for last_qp)
 *
 * With the daqp backend (spec["daqp"]) step 4b runs here too: DAQP 0.11.0's C code
 * (third_party/daqp, compiled into this module) on a workspace set up as mpc.backends.daqp_backend
 * sets up its model (the same H, A, zero linear term and no bounds, then its tolerances), updated
 * with the step's g, l, u and solved warm from the last active set; an optimal answer within
 * kkt_tol is the step's, exit flag -1 holds the plane (INFEASIBLE), and anything else is handed
 * back to Python's exact fallback as the tuple (exit flag, iterations, solve time); after any
 * exit flag but 1 the workspace is set up afresh (never warm-started from a failed active set).
 *
 * Matrices arrive column-major (the transposes, C-contiguous): y = A x is a sum of columns
 * scaled by x[j], j in order, which the compiler vectorises over the rows; every entry is
 * summed in the order of a textbook dot product (numpy's BLAS may sum in another order: the
 * results agree to rounding). No BLAS, no numpy C API.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>
#include <time.h>

#include "api.h"                             /* DAQP 0.11.0 (third_party/daqp) */

#define NBUF 32

typedef struct {
    PyObject_HEAD
    Py_buffer bufs[NBUF];
    int nbufs;
    PyObject *spec;                          /* the binding dict: keeps every object alive */
    /* sizes and offsets (mpc.controller: s = [y (nc); e (ny); w (nw); z (nz); u (nu); k]) */
    Py_ssize_t ny, nx, nxa, nu, nw, nz, nc, nm, nk, p;
    Py_ssize_t o_e, o_w, o_z, o_u, o_k;      /* offsets in s */
    Py_ssize_t w_r, nr, w_v, nvv, nv, w_u;   /* offsets in w and lengths */
    Py_ssize_t g0, l0, c0, nck;              /* in k = K w: g, [l; u], c; the certificate's rows */
    Py_ssize_t slack_row, nb, nskk;          /* KKT: eps >= 0 row, bounded sides, len [y..u] */
    int analytic, full_state, stateful, rprev, vprev, certify, slack, clip, warm_ok;
    int pending, stepped, lu_valid;
    double s_eps, t0, kkt_tol, pivot_tol;
    const double *M, *Rinv;                  /* the warm certificate's (4a'): M = A R^-1, R^-1 (H = R'R) */
    double *wbuf;                            /* its work: S, v = R^-T g, lambda, v + M_W' lambda */
    int *warm;                               /* its candidate rows, (row + 1) x side (+1 upper) */
    Py_ssize_t nwarm;                        /* ... how many (0: none) */
    int dq_on;                               /* the daqp backend: step 4b solved here */
    DAQPWorkspace *dq;                       /* its workspace (NULL: not set up) */
    DAQPProblem dq_qp;                       /* H, A, sense; f, bupper, blower point into s */
    double *dq_H, *dq_A, *dq_x, *dq_lam, *dq_f0, *dq_bu0, *dq_bl0;
    int *dq_sense;
    double dq_ptol, dq_dtol;                 /* DAQP's primal_tol, dual_tol, iter_limit */
    Py_ssize_t dq_iter_limit;
    double *s, *prior;
    const double *McT, *CT, *KT, *NmT, *HmT, *MsT, *Mp, *MpbT, *hard, *TxT;
    double *scratch;                         /* [prior; y] and residual vectors */
    double *v_kkt;                           /* the bounded sides' violations */
    double *w_qp;                            /* the last QP's w, for its l and u on demand */
    int *pos;                                /* side -> row of Mpb, or -1 */
    PyObject *rec_type, *layout, *copy;      /* _PlannedStep, its _RecordLayout, s-view.copy */
    PyObject *st_solved, *st_unc, *st_fb, *st_inf;
    PyObject *d_r, *d_l, *d_plan, *d_m;      /* the record's slot descriptors */
    PyObject *zero_i, *zero_f;
} Core;

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);     /* time.perf_counter's clock on Linux */
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

/* ------------------------------------------------------------------ small kernels */

/* y (nr) = A x with A given as AT (ncol x nr, C order): entry i summed over j in order. */
static void mv(const double *AT, Py_ssize_t nr, Py_ssize_t ncol, const double *x, double *y)
{
    Py_ssize_t i, j;
    if (ncol == 0) {
        for (i = 0; i < nr; i++) y[i] = 0.0;
        return;
    }
    {
        const double x0 = x[0];
        for (i = 0; i < nr; i++) y[i] = AT[i] * x0;
    }
    for (j = 1; j < ncol; j++) {
        const double xj = x[j];
        const double *a = AT + j * nr;
        for (i = 0; i < nr; i++) y[i] += a[i] * xj;
    }
}

/* The 2-norm with math.hypot's special values (an inf wins over a NaN), scaled by the
 * largest entry (no overflow or underflow); math.hypot rounds differently, at the last bit. */
static double norm2(const double *v, Py_ssize_t n)
{
    double mx = 0.0, acc = 0.0;
    int nan = 0;
    Py_ssize_t i;
    for (i = 0; i < n; i++) {
        double a = fabs(v[i]);
        if (a != a) nan = 1;
        else if (a > mx) mx = a;
    }
    if (isinf(mx)) return mx;
    if (nan) return NAN;
    if (mx == 0.0) return 0.0;
    for (i = 0; i < n; i++) {
        double q = v[i] / mx;
        acc += q * q;
    }
    return mx * sqrt(acc);
}

/* ------------------------------------------------------------------ run-time arrays */

/* A float64 buffer of 1 or 2 dimensions: 1 and ok, or 0 (no Python error left set). */
static int get_f8(PyObject *o, Py_buffer *b)
{
    if (PyObject_GetBuffer(o, b, PyBUF_RECORDS_RO) < 0) {
        PyErr_Clear();
        return 0;
    }
    if (b->itemsize != 8 || b->format == NULL || strcmp(b->format, "d") != 0 || b->ndim < 1 || b->ndim > 2) {
        PyBuffer_Release(b);
        return 0;
    }
    return 1;
}

static inline double at1(const Py_buffer *b, Py_ssize_t i)
{
    return *(const double *)((const char *)b->buf + i * b->strides[0]);
}

static inline double at2(const Py_buffer *b, Py_ssize_t i, Py_ssize_t j)
{
    return *(const double *)((const char *)b->buf + i * b->strides[0] + j * b->strides[1]);
}

/* mpc.controller._fill: the (rows, n) samples of b (a 1-D b is one row) into dst (len
 * p * n with preview, n without): with preview the first p rows, the last one held to the
 * horizon's end; without it the first row alone. 0 when b's shape is not (n,) or (rows, n). */
static int fill(const Py_buffer *b, Py_ssize_t n, int preview, Py_ssize_t p, double *dst)
{
    Py_ssize_t rows, i, j, k;
    if (b->ndim == 1) {
        if (b->shape[0] != n) return 0;
        rows = 1;
    } else {
        if (b->shape[1] != n || b->shape[0] < 1) return 0;
        rows = b->shape[0];
    }
    k = preview ? p : 1;
    for (i = 0; i < k; i++) {
        Py_ssize_t src = i < rows ? i : rows - 1;
        for (j = 0; j < n; j++)
            dst[i * n + j] = b->ndim == 1 ? at1(b, j) : at2(b, src, j);
    }
    return 1;
}

/* Step 2, the estimator correction, from y (a float64 (ny,) buffer) and x_meas into s's
 * [e; xa[k|k]]; with the Kalman filter an x_meas of shape (nx,) is ignored (as Python's _load
 * does; another shape is Python's error). 0: not handled (nothing written). */
static int correct(Core *c, const Py_buffer *by, PyObject *xo)
{
    Py_buffer bx;
    double *e = c->s + c->o_e;
    Py_ssize_t i, ny = c->ny;
    if (xo != Py_None) {
        if (!get_f8(xo, &bx)) return 0;
        if (bx.ndim != 1 || bx.shape[0] != c->nx) {
            PyBuffer_Release(&bx);
            return 0;
        }
        if (c->full_state)                    /* x into s first: e = y - C x reads it there */
            for (i = 0; i < c->nx; i++) e[ny + i] = at1(&bx, i);
        PyBuffer_Release(&bx);
    } else if (c->full_state) {
        return 0;                             /* Python's error: x_meas is required */
    }
    if (c->full_state) {                      /* [e; x] = [y - C x; x] */
        mv(c->CT, ny, c->nx, e + ny, c->scratch);
        for (i = 0; i < ny; i++) e[i] = at1(by, i) - c->scratch[i];
    } else {                                  /* [e; xa[k|k]] = Mc [xa[k|k-1]; y] */
        double *py = c->scratch;
        memcpy(py, c->prior, (size_t)c->nxa * sizeof(double));
        for (i = 0; i < ny; i++) py[c->nxa + i] = at1(by, i);
        mv(c->McT, ny + c->nxa, c->nxa + ny, py, e);
    }
    return 1;
}

/* Step 2 and 3 (r, v into w) from float64 buffers, then the finiteness test of Python's
 * _load (the sum of [e; w; z]). 0: not this path (nothing persistent moved). */
static int load_fast(Core *c, PyObject *yo, PyObject *ro, PyObject *vo, PyObject *xo)
{
    Py_buffer by, br, bv;
    double *s = c->s, *w = s + c->o_w, sum = 0.0;
    Py_ssize_t i, ny = c->ny;
    int ok = 0;
    if (c->pending || !get_f8(yo, &by)) return 0;
    if (by.ndim != 1 || by.shape[0] != ny) goto release_y;
    if (!get_f8(ro, &br)) goto release_y;
    if (!fill(&br, ny, c->rprev, c->p, w + c->w_r)) goto release_r;
    if (vo != Py_None) {
        if (c->nv == 0 || !get_f8(vo, &bv)) goto release_r;
        i = fill(&bv, c->nv, c->vprev, c->p, w + c->w_v);
        PyBuffer_Release(&bv);
        if (!i) goto release_r;
    } else if (c->nv) {
        memset(w + c->w_v, 0, (size_t)c->nvv * sizeof(double));
    }
    if (!correct(c, &by, xo)) goto release_r;
    for (i = c->o_e; i < c->o_u; i++) sum += s[i];
    ok = isfinite(sum);
release_r:
    PyBuffer_Release(&br);
release_y:
    PyBuffer_Release(&by);
    return ok;
}

/* ------------------------------------------------------------------ record */

static int set_slot(PyObject *descr, PyObject *obj, PyObject *value)
{
    int rc = Py_TYPE(descr)->tp_descr_set(descr, obj, value);
    Py_DECREF(value);
    return rc;
}

/* Steps 5-7: clip and apply, time update, the record (mpc.controller _Base._finish). The
 * scalar objects are borrowed. */
static PyObject *finish_step(Core *c, int held, PyObject *status, PyObject *iters, PyObject *tsolve,
                             PyObject *kkt, PyObject *nact, PyObject *code, PyObject *polish)
{
    double *s = c->s, *z = s + c->o_z, *u = s + c->o_u, *wu = s + c->o_w + c->w_u, eps = 0.0;
    Py_ssize_t i, nu = c->nu;
    PyObject *r, *m, *rec;
    if (held) {
        memset(z, 0, (size_t)c->nz * sizeof(double));
    } else if (!c->analytic) {
        eps = c->slack ? c->s_eps * z[c->nz - 1] : 0.0;
        if (eps < 0.0) eps = 0.0;            /* eps >= 0 holds to rounding */
    }
    for (i = 0; i < nu; i++) {               /* 5: u(k) = u(k-1) + du(k), clipped (MPC) */
        double d = z[i], up = wu[i];
        if (c->clip) {
            const double *h = c->hard;       /* rows du_min, du_max, u_min, u_max */
            double a = h[i] > d ? h[i] : d;
            a = h[nu + i] < a ? h[nu + i] : a;
            a = up + a;
            a = h[2 * nu + i] > a ? h[2 * nu + i] : a;
            a = h[3 * nu + i] < a ? h[3 * nu + i] : a;
            a = a - up;
            if (a != d) z[i] = a;            /* a rounding sliver */
            d = a;
        }
        u[i] = up + d;
    }
    if (c->stateful)                          /* 6: xa[k+1|k] = Tx [w; z] */
        mv(c->TxT, c->nxa, c->nw + c->nz, s + c->o_w, c->prior);
    r = PyObject_CallNoArgs(c->copy);         /* 7: one copy of [e; w; z; u] */
    if (r == NULL) return NULL;
    for (i = 0; i < nu; i++) wu[i] = u[i];    /* u(k) becomes the next step's u(k-1) */
    m = PyTuple_New(10);
    if (m == NULL) {
        Py_DECREF(r);
        return NULL;
    }
    Py_INCREF(status); Py_INCREF(iters); Py_INCREF(tsolve); Py_INCREF(nact);
    Py_INCREF(code); Py_INCREF(polish); Py_INCREF(kkt);
    PyTuple_SET_ITEM(m, 0, PyFloat_FromDouble(eps));
    PyTuple_SET_ITEM(m, 1, status);
    PyTuple_SET_ITEM(m, 2, iters);
    PyTuple_SET_ITEM(m, 3, tsolve);
    PyTuple_SET_ITEM(m, 4, PyBool_FromLong(held));
    PyTuple_SET_ITEM(m, 5, nact);
    PyTuple_SET_ITEM(m, 7, code);
    PyTuple_SET_ITEM(m, 8, polish);
    PyTuple_SET_ITEM(m, 9, kkt);
    rec = ((PyTypeObject *)c->rec_type)->tp_alloc((PyTypeObject *)c->rec_type, 0);
    if (rec == NULL) {
        Py_DECREF(r);
        PyTuple_SET_ITEM(m, 6, Py_NewRef(Py_None));
        Py_DECREF(m);
        return NULL;
    }
    if (set_slot(c->d_r, rec, r) < 0 || set_slot(c->d_l, rec, Py_NewRef(c->layout)) < 0 ||
        set_slot(c->d_plan, rec, Py_NewRef(Py_None)) < 0) {
        PyTuple_SET_ITEM(m, 6, Py_NewRef(Py_None));
        Py_DECREF(m);
        Py_DECREF(rec);
        return NULL;
    }
    PyTuple_SET_ITEM(m, 6, PyFloat_FromDouble(now_s() - c->t0));
    if (set_slot(c->d_m, rec, m) < 0) {
        Py_DECREF(rec);
        return NULL;
    }
    return rec;
}

/* ------------------------------------------------------------------ steps 3-4 */

/* The l and u rows of K w, from the step's own w (w_qp: the step then writes u(k) into w). */
static void compute_lu(Core *c)
{
    double *k = c->s + c->o_k, *w = c->w_qp;
    Py_ssize_t nc = c->nc, nw = c->nw, nk = c->nk, i, j;
    for (i = 0; i < 2 * nc; i++) k[c->l0 + i] = c->KT[c->l0 + i] * w[0];
    for (j = 1; j < nw; j++) {
        const double *a = c->KT + j * nk + c->l0;
        const double wj = w[j];
        for (i = 0; i < 2 * nc; i++) k[c->l0 + i] += a[i] * wj;
    }
    c->lu_valid = 1;
}

/* [g; c] = the g and certificate rows of K w, one column sweep each block. */
static void compute_gc(Core *c)
{
    double *k = c->s + c->o_k, *w = c->s + c->o_w;
    Py_ssize_t nw = c->nw, nk = c->nk, nz = c->nz, nck = c->nck, i, j;
    memcpy(c->w_qp, w, (size_t)nw * sizeof(double));
    for (i = 0; i < nz; i++) k[c->g0 + i] = c->KT[c->g0 + i] * w[0];
    for (i = 0; i < nck; i++) k[c->c0 + i] = c->KT[c->c0 + i] * w[0];
    for (j = 1; j < nw; j++) {
        const double *a = c->KT + j * nk;
        const double wj = w[j];
        for (i = 0; i < nz; i++) k[c->g0 + i] += a[c->g0 + i] * wj;
        for (i = 0; i < nck; i++) k[c->c0 + i] += a[c->c0 + i] * wj;
    }
    c->lu_valid = 0;
}

static double kkt_residual(Core *c, Py_ssize_t *n_act);

/* The rows with a nonzero dual in the answer in s (y in s[:nc]), with the side each dual
 * pushes from, become the next step's candidate active set (mpc.controller MPC._set_warm);
 * none when there are more than nz of them (not a regular active set). */
static void set_warm(Core *c)
{
    const double *y = c->s;
    Py_ssize_t i, n = 0;
    for (i = 0; i < c->nc; i++) {
        if (y[i] == 0.0) continue;
        if (n == c->nz) { c->nwarm = 0; return; }
        c->warm[n++] = (int)(i + 1) * (y[i] > 0.0 ? 1 : -1);
    }
    c->nwarm = n;
}

/* Step 4a' (MPC._warm_certified): the candidate active set W tried as this QP's: A_W z = b_W
 * with b the side's bound, solved in the factor H = R'R as DAQP poses it: v = R^-T g,
 * S lambda = -(b_W + M_W v) with S = M_W M_W' (Cholesky: 0 when a pivot is not above
 * pivot_tol x max(diag S); 0 too when a dual pushes from the other side than its row's),
 * z = -R^-1 (v + M_W' lambda), y = lambda on W; 1 and its KKT residual when that is within
 * kkt_tol. l and u must be in s (compute_lu). Overwrites s's y
 * and z slots either way. */
static int warm_certify(Core *c, double *kkt, Py_ssize_t *n_act)
{
    const Py_ssize_t k = c->nwarm, nz = c->nz, nc = c->nc;
    double *s = c->s, *y = s, *z = s + c->o_z, *kv = s + c->o_k, *g = kv + c->g0;
    double *S = c->wbuf, *v = S + nz * nz, *lam = v + nz, *t = lam + nz;
    const double *Ri = c->Rinv;
    double floor = 0.0;
    Py_ssize_t a, b, i, j;
    if (k == 0) return 0;
    for (i = 0; i < nz; i++) {                        /* v = R^-T g = (R^-1)' g */
        double acc = 0.0;
        for (j = 0; j < nz; j++) acc += Ri[j * nz + i] * g[j];
        v[i] = acc;
    }
    for (a = 0; a < k; a++) {                         /* S = M_W M_W', rhs = -(b_W + M_W v) */
        const Py_ssize_t row = abs(c->warm[a]) - 1;
        const double *ma = c->M + row * nz;
        double acc = 0.0, bound = c->warm[a] > 0 ? kv[c->l0 + nc + row] : kv[c->l0 + row];
        for (b = 0; b < k; b++) {
            const double *mb = c->M + (Py_ssize_t)(abs(c->warm[b]) - 1) * nz;
            double sab = 0.0;
            for (i = 0; i < nz; i++) sab += ma[i] * mb[i];
            S[a * k + b] = sab;
        }
        for (i = 0; i < nz; i++) acc += ma[i] * v[i];
        lam[a] = -(bound + acc);
        if (S[a * k + a] > floor) floor = S[a * k + a];
    }
    floor *= c->pivot_tol;
    for (j = 0; j < k; j++) {                         /* S = L L' in place (lower triangle) */
        double d = S[j * k + j];
        for (b = 0; b < j; b++) d -= S[j * k + b] * S[j * k + b];
        if (!(d > floor)) return 0;
        S[j * k + j] = sqrt(d);
        for (i = j + 1; i < k; i++) {
            double e = S[i * k + j];
            for (b = 0; b < j; b++) e -= S[i * k + b] * S[j * k + b];
            S[i * k + j] = e / S[j * k + j];
        }
    }
    for (i = 0; i < k; i++) {                         /* L t = rhs */
        double e = lam[i];
        for (b = 0; b < i; b++) e -= S[i * k + b] * lam[b];
        lam[i] = e / S[i * k + i];
    }
    for (i = k - 1; i >= 0; i--) {                    /* L' lambda = t */
        double e = lam[i];
        for (b = i + 1; b < k; b++) e -= S[b * k + i] * lam[b];
        lam[i] = e / S[i * k + i];
    }
    for (a = 0; a < k; a++)                           /* a dual pushing the wrong way: not W */
        if (c->warm[a] > 0 ? lam[a] < 0.0 : lam[a] > 0.0) return 0;
    for (i = 0; i < nz; i++) {                        /* t = v + M_W' lambda */
        double acc = v[i];
        for (a = 0; a < k; a++) acc += c->M[(Py_ssize_t)(abs(c->warm[a]) - 1) * nz + i] * lam[a];
        t[i] = acc;
    }
    for (i = 0; i < nz; i++) {                        /* z = -R^-1 t */
        double acc = 0.0;
        for (j = 0; j < nz; j++) acc += Ri[i * nz + j] * t[j];
        z[i] = -acc;
    }
    memset(y, 0, (size_t)nc * sizeof(double));
    for (a = 0; a < k; a++) y[abs(c->warm[a]) - 1] = lam[a];
    *kkt = kkt_residual(c, n_act);
    return *kkt <= c->kkt_tol;
}

/* ------------------------------------------------------------------ step 4b with DAQP */

static void dq_free(Core *c)
{
    if (c->dq == NULL) return;
    free_daqp_workspace(c->dq);              /* its settings too */
    free_daqp_ldp(c->dq);
    free(c->dq);
    c->dq = NULL;
}

/* A workspace of (H, A) with an empty active set, as DAQPBackend._new_model sets up its model:
 * zero linear term, no bounds, no sense flags, DAQP's default settings, then primal_tol,
 * dual_tol and iter_limit. -1 and a Python error when DAQP refuses H. */
static int dq_setup(Core *c)
{
    const Py_ssize_t nz = c->nz, nc = c->nc;
    Py_ssize_t i;
    double t_setup = 0.0;
    int flag;
    dq_free(c);
    c->dq = calloc(1, sizeof(DAQPWorkspace));
    if (c->dq == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    for (i = 0; i < nz; i++) c->dq_f0[i] = 0.0;
    for (i = 0; i < nc; i++) {
        c->dq_bu0[i] = DAQP_INF;
        c->dq_bl0[i] = -DAQP_INF;
        c->dq_sense[i] = 0;
    }
    c->dq_qp = (DAQPProblem){.n = (int)nz, .m = (int)nc, .ms = 0, .H = c->dq_H, .f = c->dq_f0,
                             .A = c->dq_A, .bupper = c->dq_bu0, .blower = c->dq_bl0,
                             .sense = c->dq_sense, .break_points = NULL, .nh = 0, .problem_type = 0};
    flag = setup_daqp_main(&c->dq_qp, c->dq, &t_setup, 0);   /* with DAQP's default settings */
    if (flag < 0) {
        free(c->dq);                         /* setup_daqp_main freed what it had allocated */
        c->dq = NULL;
        PyErr_Format(PyExc_ValueError, "backend 'daqp': setup failed (exitflag %d); the QP Hessian "
                     "must be positive definite", flag);
        return -1;
    }
    c->dq->settings->primal_tol = c->dq_ptol;
    c->dq->settings->dual_tol = c->dq_dtol;
    c->dq->settings->iter_limit = (int)c->dq_iter_limit;
    return 0;
}

/* Step 4b (MPC._solve_qp with the daqp backend): DAQP on the step's g, l, u (in s: compute_lu
 * first), warm from its last active set. Returns the record (SOLVED within kkt_tol, or held
 * INFEASIBLE), or (exit flag, iterations, solve time) for Python's exact fallback. */
static PyObject *dq_solve(Core *c)
{
    double *s = c->s, *kv = s + c->o_k, kkt = NAN;
    DAQPResult res = {.x = c->dq_x, .lam = c->dq_lam};
    Py_ssize_t n_act = 0;
    PyObject *it, *ts, *kk, *na, *code, *rec;
    c->dq_qp.f = kv + c->g0;                 /* the vectors only: H's factor and M are kept */
    c->dq_qp.blower = kv + c->l0;
    c->dq_qp.bupper = kv + c->l0 + c->nc;
    daqp_update_ldp(DAQP_UPDATE_v | DAQP_UPDATE_d, c->dq, &c->dq_qp);
    daqp_solve(&res, c->dq);
    if (res.exitflag == 1) {                 /* the answer into s's y and z, verified */
        memcpy(s, c->dq_lam, (size_t)c->nc * sizeof(double));
        memcpy(s + c->o_z, c->dq_x, (size_t)c->nz * sizeof(double));
        kkt = kkt_residual(c, &n_act);
    } else if (dq_setup(c) < 0) {            /* never warm-start from a failed solve's active set */
        return NULL;
    }
    if (res.exitflag != -1 && !(res.exitflag == 1 && kkt <= c->kkt_tol))
        return Py_BuildValue("(iid)", res.exitflag, res.iter, res.solve_time);
    it = PyLong_FromLong(res.iter);
    ts = PyFloat_FromDouble(res.solve_time);
    kk = PyFloat_FromDouble(kkt);
    na = PyLong_FromSsize_t(n_act);
    code = PyLong_FromLong(res.exitflag);
    rec = NULL;
    if (it && ts && kk && na && code) {
        if (res.exitflag == 1) {
            set_warm(c);
            rec = finish_step(c, 0, c->st_solved, it, ts, kk, na, code, c->zero_i);
        } else {                             /* infeasible: hold u(k-1) */
            rec = finish_step(c, 1, c->st_inf, it, ts, kk, c->zero_i, code, c->zero_i);
        }
    }
    Py_XDECREF(it);
    Py_XDECREF(ts);
    Py_XDECREF(kk);
    Py_XDECREF(na);
    Py_XDECREF(code);
    return rec;
}

static PyObject *after_load(Core *c)
{
    double *s = c->s, *z = s + c->o_z, *k = s + c->o_k;
    Py_ssize_t i, nm = c->nm;
    if (c->analytic) {                       /* dU = Kmoves w */
        mv(c->KT, nm, c->nw, s + c->o_w, z);
        return finish_step(c, 0, c->st_unc, c->zero_i, c->zero_f, c->zero_f, c->zero_i, c->zero_i, c->zero_i);
    }
    compute_gc(c);                           /* [g; c] = K w */
    c->stepped = 1;
    if (c->certify) {
        const double *cv = k + c->c0, *g = k + c->g0;
        int ok = 1;
        for (i = 0; i < c->nck; i++)
            if (!(cv[i] <= 0.0)) { ok = 0; break; }   /* a NaN fails too */
        if (ok) {                            /* 4a: z = [dU0; 0], dU0 = Nm g_m */
            double *r = c->scratch, kkt;
            PyObject *kk, *rec;
            mv(c->NmT, nm, nm, g, z);
            z[c->nz - 1] = 0.0;
            mv(c->HmT, nm, nm, z, r);        /* Hm dU0 + g_m */
            for (i = 0; i < nm; i++) r[i] += g[i];
            kkt = norm2(r, nm) / (1.0 + norm2(g, c->nz));
            kk = PyFloat_FromDouble(kkt);
            if (kk == NULL) return NULL;
            rec = finish_step(c, 0, c->st_solved, c->zero_i, c->zero_f, kk, c->zero_i, c->zero_i, c->zero_i);
            Py_DECREF(kk);
            return rec;
        }
    }
    compute_lu(c);
    if (c->warm_ok && c->nwarm) {            /* 4a': the last answer's active set */
        double kkt;
        Py_ssize_t n_act;
        if (warm_certify(c, &kkt, &n_act)) {
            PyObject *kk = PyFloat_FromDouble(kkt), *na, *rec;
            if (kk == NULL) return NULL;
            na = PyLong_FromSsize_t(n_act);
            if (na == NULL) { Py_DECREF(kk); return NULL; }
            set_warm(c);
            rec = finish_step(c, 0, c->st_solved, c->zero_i, c->zero_f, kk, na, c->zero_i, c->zero_i);
            Py_DECREF(kk);
            Py_DECREF(na);
            return rec;
        }
    }
    if (c->dq_on) return dq_solve(c);        /* 4b here */
    Py_RETURN_TRUE;
}

/* ------------------------------------------------------------------ methods */

static PyObject *Core_step(Core *c, PyObject *const *args, Py_ssize_t nargs)
{
    c->t0 = now_s();
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "step(y, r, v, x): 4 arguments");
        return NULL;
    }
    if (!load_fast(c, args[0], args[1], args[2], args[3])) Py_RETURN_NONE;
    return after_load(c);
}

/* After Python's _load (its checks, r and v in w): the correction again, here, from the
 * checked y and x (full state; None otherwise), so that both loaders give the same bits. */
static PyObject *Core_resume(Core *c, PyObject *const *args, Py_ssize_t nargs)
{
    Py_buffer by;
    int b, ok;
    if (nargs != 3) {
        PyErr_SetString(PyExc_TypeError, "resume(pending, y, x): 3 arguments");
        return NULL;
    }
    if ((b = PyObject_IsTrue(args[0])) < 0) return NULL;
    c->pending = b;
    if (!get_f8(args[1], &by)) {
        PyErr_SetString(PyExc_ValueError, "resume: y must be a float64 vector of the outputs");
        return NULL;
    }
    ok = by.ndim == 1 && by.shape[0] == c->ny && correct(c, &by, args[2]);
    PyBuffer_Release(&by);
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "resume: y (ny,) and, with full state, x (nx,) as float64");
        return NULL;
    }
    return after_load(c);
}

static PyObject *Core_set_pending(Core *c, PyObject *arg)
{
    int b = PyObject_IsTrue(arg);
    if (b < 0) return NULL;
    c->pending = b;
    c->nwarm = 0;                            /* reset: no candidate active set */
    Py_RETURN_NONE;
}

static PyObject *Core_reset_solver(Core *c, PyObject *Py_UNUSED(ignored))
{
    if (c->dq_on && dq_setup(c) < 0) return NULL;
    Py_RETURN_NONE;
}

static PyObject *Core_compute_lu(Core *c, PyObject *Py_UNUSED(ignored))
{
    if (c->stepped && !c->lu_valid) compute_lu(c);
    Py_RETURN_NONE;
}

/* mpc.kkt.KKTCheck.residual's twin on the answer in s (y in s[:nc], z in its slot; g the
 * step's, in s): max(r_stat, r_prim, r_comp), and the rows with a nonzero dual less the
 * eps >= 0 row into *n_act. */
static double kkt_residual(Core *c, Py_ssize_t *n_act)
{
    double *s = c->s, *y = s, *g = s + c->o_k + c->g0, *r = c->scratch, *v = c->v_kkt;
    double cs, stat, prim = 0.0, comp = 0.0, res;
    Py_ssize_t i, nc = c->nc, n_active = 0, last = -1;
    mv(c->MsT, c->nz, c->nskk, s, r);                /* H z + g + A' y */
    mv(c->MpbT, c->nb, c->nskk - nc, s + nc, v);     /* bounded sides of [A z - u; l - A z] */
    cs = 1.0 + norm2(g, c->nz);
    stat = norm2(r, c->nz) / cs;
    if (c->nb) {                                     /* max(v), a NaN is the max */
        prim = v[0];
        for (i = 0; i < c->nb; i++) {
            if (v[i] != v[i]) { prim = v[i]; break; }
            if (v[i] > prim) prim = v[i];
        }
    }
    for (i = 0; i < nc; i++) {                       /* complementarity on the active rows */
        double yi = y[i], vi;
        Py_ssize_t side, j;
        if (yi == 0.0) continue;
        n_active++;
        last = i;
        side = yi > 0.0 ? i : nc + i;                /* the side the dual pushes from */
        j = c->pos[side];
        if (j >= 0) {
            vi = v[j];
        } else {                                     /* a none side: the full map's row */
            const double *a = c->Mp + side * (c->nskk - nc);
            Py_ssize_t q;
            vi = 0.0;
            for (q = 0; q < c->nskk - nc; q++) vi += a[q] * s[nc + q];
        }
        comp += yi > 0.0 ? -yi * vi : yi * vi;
    }
    res = stat;                                      /* Python's max(stat, prim, |comp| / c) */
    if (prim > res) res = prim;
    if (fabs(comp) / cs > res) res = fabs(comp) / cs;
    if (res != res) res = NAN;
    if (n_active && last == c->slack_row) n_active--;
    *n_act = n_active;
    return res;
}

/* A solve's answer (sol = QPSolution (x (nz), y (nc), ...); g is the step's, already in s)
 * into s and its KKT residual, mpc.kkt.KKTCheck.residual's twin: (max(r_stat, r_prim,
 * r_comp), rows with a nonzero dual less the eps >= 0 row). */
static PyObject *Core_verify(Core *c, PyObject *const *args, Py_ssize_t nargs)
{
    Py_buffer bx, by;
    PyObject *xo, *yo;
    double *s = c->s, *y = s, *z = s + c->o_z, res;
    Py_ssize_t i, nc = c->nc, n_active = 0;
    if (nargs != 2 || !PyTuple_Check(args[0]) || PyTuple_GET_SIZE(args[0]) < 2) {
        PyErr_SetString(PyExc_TypeError, "verify(sol, g): sol a QPSolution");
        return NULL;
    }
    xo = PyTuple_GET_ITEM(args[0], 0);
    yo = PyTuple_GET_ITEM(args[0], 1);
    if (!get_f8(xo, &bx)) {
        PyErr_SetString(PyExc_ValueError, "verify: x must be a float64 vector");
        return NULL;
    }
    if (!get_f8(yo, &by)) {
        PyBuffer_Release(&bx);
        PyErr_SetString(PyExc_ValueError, "verify: y must be a float64 vector");
        return NULL;
    }
    if (bx.ndim != 1 || bx.shape[0] != c->nz || by.ndim != 1 || by.shape[0] != nc) {
        PyBuffer_Release(&bx);
        PyBuffer_Release(&by);
        PyErr_Format(PyExc_ValueError, "verify: expected x (%zd,) and y (%zd,)", c->nz, nc);
        return NULL;
    }
    for (i = 0; i < nc; i++) y[i] = at1(&by, i);
    for (i = 0; i < c->nz; i++) z[i] = at1(&bx, i);
    PyBuffer_Release(&bx);
    PyBuffer_Release(&by);
    res = kkt_residual(c, &n_active);
    return Py_BuildValue("(dn)", res, n_active);
}

static PyObject *Core_finish(Core *c, PyObject *const *args, Py_ssize_t nargs)
{
    PyObject *status;
    int held;
    if (nargs != 7) {
        PyErr_SetString(PyExc_TypeError, "finish(status, iterations, solve_time_s, kkt, n_active, code, polish)");
        return NULL;
    }
    status = args[0];
    held = !(status == c->st_solved || status == c->st_unc || status == c->st_fb);
    if (!held && c->warm_ok) set_warm(c);    /* the answer's active set for the next step */
    return finish_step(c, held, status, args[1], args[2], args[3], args[4], args[5], args[6]);
}

static PyObject *Core_get_stepped(Core *c, void *Py_UNUSED(closure))
{
    return PyBool_FromLong(c->stepped);
}

/* ------------------------------------------------------------------ construction */

static int get_ssize(PyObject *spec, const char *key, Py_ssize_t *out)
{
    PyObject *o = PyDict_GetItemString(spec, key);
    if (o == NULL) {
        PyErr_Format(PyExc_KeyError, "stepcore: missing %s", key);
        return -1;
    }
    *out = PyLong_AsSsize_t(o);
    return (*out == -1 && PyErr_Occurred()) ? -1 : 0;
}

static int get_flag(PyObject *spec, const char *key, int *out)
{
    PyObject *o = PyDict_GetItemString(spec, key);
    if (o == NULL) {
        PyErr_Format(PyExc_KeyError, "stepcore: missing %s", key);
        return -1;
    }
    *out = PyObject_IsTrue(o);
    return *out < 0 ? -1 : 0;
}

static PyObject *get_obj(PyObject *spec, const char *key)
{
    PyObject *o = PyDict_GetItemString(spec, key);
    if (o == NULL) PyErr_Format(PyExc_KeyError, "stepcore: missing %s", key);
    return o;                                         /* borrowed: spec keeps it */
}

/* A C-contiguous float64 (or int32, kind 'i') array of n items from spec[key], held. */
static void *get_array(Core *c, PyObject *spec, const char *key, Py_ssize_t n, int writable, char kind)
{
    PyObject *o = get_obj(spec, key);
    Py_buffer *b;
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (o == NULL) return NULL;
    if (c->nbufs >= NBUF) {
        PyErr_SetString(PyExc_RuntimeError, "stepcore: too many arrays");
        return NULL;
    }
    b = &c->bufs[c->nbufs];
    if (PyObject_GetBuffer(o, b, flags) < 0) return NULL;
    c->nbufs++;
    if (kind == 'd' ? (b->itemsize != 8 || strcmp(b->format, "d") != 0)
                    : (b->itemsize != 4 || strcmp(b->format, "i") != 0)) {
        PyErr_Format(PyExc_TypeError, "stepcore: %s must be %s", key, kind == 'd' ? "float64" : "int32");
        return NULL;
    }
    if (b->len != n * b->itemsize) {
        PyErr_Format(PyExc_ValueError, "stepcore: %s has %zd items, expected %zd", key, b->len / b->itemsize, n);
        return NULL;
    }
    return b->buf;
}

static int load_sizes(Core *c, PyObject *spec)
{
    struct { const char *key; Py_ssize_t *dst; } sz[] = {
        {"ny", &c->ny}, {"nx", &c->nx}, {"nxa", &c->nxa}, {"nu", &c->nu}, {"nw", &c->nw},
        {"nz", &c->nz}, {"nc", &c->nc}, {"nm", &c->nm}, {"nk", &c->nk}, {"p", &c->p},
        {"o_e", &c->o_e}, {"o_w", &c->o_w}, {"o_z", &c->o_z}, {"o_u", &c->o_u}, {"o_k", &c->o_k},
        {"w_r", &c->w_r}, {"nr", &c->nr}, {"w_v", &c->w_v}, {"nvv", &c->nvv}, {"nv", &c->nv},
        {"w_u", &c->w_u}, {"g0", &c->g0}, {"l0", &c->l0}, {"c0", &c->c0},
        {"nck", &c->nck}, {"slack_row", &c->slack_row}, {"nb", &c->nb},
    };
    struct { const char *key; int *dst; } fl[] = {
        {"analytic", &c->analytic}, {"full_state", &c->full_state}, {"stateful", &c->stateful},
        {"rprev", &c->rprev}, {"vprev", &c->vprev}, {"certify", &c->certify}, {"slack", &c->slack},
        {"clip", &c->clip}, {"pending", &c->pending}, {"warm_ok", &c->warm_ok}, {"daqp", &c->dq_on},
    };
    size_t i;
    PyObject *o;
    for (i = 0; i < sizeof(sz) / sizeof(sz[0]); i++)
        if (get_ssize(spec, sz[i].key, sz[i].dst) < 0) return -1;
    for (i = 0; i < sizeof(fl) / sizeof(fl[0]); i++)
        if (get_flag(spec, fl[i].key, fl[i].dst) < 0) return -1;
    if ((o = get_obj(spec, "s_eps")) == NULL) return -1;
    c->s_eps = PyFloat_AsDouble(o);
    if (c->s_eps == -1.0 && PyErr_Occurred()) return -1;
    if ((o = get_obj(spec, "kkt_tol")) == NULL) return -1;
    c->kkt_tol = PyFloat_AsDouble(o);
    if (c->kkt_tol == -1.0 && PyErr_Occurred()) return -1;
    if ((o = get_obj(spec, "pivot_tol")) == NULL) return -1;
    c->pivot_tol = PyFloat_AsDouble(o);
    if (c->pivot_tol == -1.0 && PyErr_Occurred()) return -1;
    c->nskk = c->o_u + c->nu;
    return 0;
}

static int load_arrays(Core *c, PyObject *spec)
{
    Py_ssize_t ns = c->o_k + (c->analytic ? 0 : c->nk), nkkt = c->analytic ? 0 : c->nskk;
    if (!(c->s = get_array(c, spec, "s", ns, 1, 'd'))) return -1;
    if (!(c->KT = get_array(c, spec, "KT", c->nk * c->nw, 0, 'd'))) return -1;
    if (!(c->scratch = get_array(c, spec, "scratch", c->nxa + c->ny + c->nz + c->nm + c->ny, 1, 'd'))) return -1;
    if (c->full_state) {
        if (!(c->CT = get_array(c, spec, "CT", c->nx * c->ny, 0, 'd'))) return -1;
    } else {
        if (!(c->McT = get_array(c, spec, "McT", (c->nxa + c->ny) * (c->ny + c->nxa), 0, 'd'))) return -1;
    }
    if (c->stateful) {
        if (!(c->prior = get_array(c, spec, "prior", c->nxa, 1, 'd'))) return -1;
        if (!(c->TxT = get_array(c, spec, "TxT", (c->nw + c->nz) * c->nxa, 0, 'd'))) return -1;
    }
    if (c->analytic) return 0;
    if (!(c->NmT = get_array(c, spec, "NmT", c->nm * c->nm, 0, 'd'))) return -1;
    if (!(c->HmT = get_array(c, spec, "HmT", c->nm * c->nm, 0, 'd'))) return -1;
    if (!(c->MsT = get_array(c, spec, "MsT", nkkt * c->nz, 0, 'd'))) return -1;
    if (!(c->Mp = get_array(c, spec, "Mp", 2 * c->nc * (nkkt - c->nc), 0, 'd'))) return -1;
    if (!(c->MpbT = get_array(c, spec, "MpbT", (nkkt - c->nc) * c->nb, 0, 'd'))) return -1;
    if (!(c->v_kkt = get_array(c, spec, "v_kkt", c->nb, 1, 'd'))) return -1;
    if (!(c->w_qp = get_array(c, spec, "w_qp", c->nw, 1, 'd'))) return -1;
    if (!(c->pos = get_array(c, spec, "pos", 2 * c->nc, 0, 'i'))) return -1;
    if (!(c->hard = get_array(c, spec, "hard", 4 * c->nu, 0, 'd'))) return -1;
    if (!(c->M = get_array(c, spec, "M", c->nc * c->nz, 0, 'd'))) return -1;
    if (!(c->Rinv = get_array(c, spec, "Rinv", c->nz * c->nz, 0, 'd'))) return -1;
    if (!(c->wbuf = get_array(c, spec, "wbuf", c->nz * c->nz + 3 * c->nz, 1, 'd'))) return -1;
    if (!(c->warm = get_array(c, spec, "warm", c->nz, 1, 'i'))) return -1;
    if (!c->dq_on) return 0;
    {
        PyObject *o;
        if ((o = get_obj(spec, "daqp_primal_tol")) == NULL) return -1;
        c->dq_ptol = PyFloat_AsDouble(o);
        if ((o = get_obj(spec, "daqp_dual_tol")) == NULL) return -1;
        c->dq_dtol = PyFloat_AsDouble(o);
        if (PyErr_Occurred() || get_ssize(spec, "daqp_iter_limit", &c->dq_iter_limit) < 0) return -1;
    }
    if (!(c->dq_H = get_array(c, spec, "H", c->nz * c->nz, 1, 'd'))) return -1;
    if (!(c->dq_A = get_array(c, spec, "A", c->nc * c->nz, 1, 'd'))) return -1;
    if (!(c->dq_x = get_array(c, spec, "daqp_x", c->nz, 1, 'd'))) return -1;
    if (!(c->dq_lam = get_array(c, spec, "daqp_lam", c->nc, 1, 'd'))) return -1;
    if (!(c->dq_f0 = get_array(c, spec, "daqp_f0", c->nz, 1, 'd'))) return -1;
    if (!(c->dq_bu0 = get_array(c, spec, "daqp_bu0", c->nc, 1, 'd'))) return -1;
    if (!(c->dq_bl0 = get_array(c, spec, "daqp_bl0", c->nc, 1, 'd'))) return -1;
    if (!(c->dq_sense = get_array(c, spec, "daqp_sense", c->nc, 1, 'i'))) return -1;
    return dq_setup(c);
}

static int load_objects(Core *c, PyObject *spec)
{
    struct { const char *key; PyObject **dst; } ob[] = {
        {"rec_type", &c->rec_type}, {"layout", &c->layout}, {"copy", &c->copy},
        {"st_solved", &c->st_solved}, {"st_unc", &c->st_unc}, {"st_fb", &c->st_fb},
        {"d_r", &c->d_r}, {"d_l", &c->d_l}, {"d_plan", &c->d_plan}, {"d_m", &c->d_m},
        {"st_inf", &c->st_inf},
    };
    size_t i;
    for (i = 0; i < sizeof(ob) / sizeof(ob[0]); i++)
        if ((*ob[i].dst = get_obj(spec, ob[i].key)) == NULL) return -1;
    if (!PyType_Check(c->rec_type)) {
        PyErr_SetString(PyExc_TypeError, "stepcore: rec_type must be a type");
        return -1;
    }
    for (i = 6; i < 10; i++)
        if (Py_TYPE(*ob[i].dst)->tp_descr_set == NULL) {
            PyErr_Format(PyExc_TypeError, "stepcore: %s must be a slot descriptor", ob[i].key);
            return -1;
        }
    c->zero_i = PyLong_FromLong(0);
    c->zero_f = PyFloat_FromDouble(0.0);
    return (c->zero_i && c->zero_f) ? 0 : -1;
}

static int Core_init(Core *c, PyObject *args, PyObject *kwds)
{
    PyObject *spec;
    if (kwds != NULL && PyDict_GET_SIZE(kwds)) {
        PyErr_SetString(PyExc_TypeError, "Core(spec): no keywords");
        return -1;
    }
    if (!PyArg_ParseTuple(args, "O!:Core", &PyDict_Type, &spec)) return -1;
    if (c->spec != NULL) {
        PyErr_SetString(PyExc_RuntimeError, "Core: already initialised");
        return -1;
    }
    Py_INCREF(spec);
    c->spec = spec;
    if (load_sizes(c, spec) < 0 || load_arrays(c, spec) < 0 || load_objects(c, spec) < 0) return -1;
    return 0;
}

static void Core_dealloc(Core *c)
{
    int i;
    dq_free(c);
    for (i = 0; i < c->nbufs; i++) PyBuffer_Release(&c->bufs[i]);
    Py_XDECREF(c->zero_i);
    Py_XDECREF(c->zero_f);
    Py_XDECREF(c->spec);
    Py_TYPE(c)->tp_free((PyObject *)c);
}

static PyMethodDef Core_methods[] = {
    {"step", (PyCFunction)(void (*)(void))Core_step, METH_FASTCALL,
     "step(y, r, v, x) -> record, True (a QP to solve) or None (Python loads the inputs)"},
    {"resume", (PyCFunction)(void (*)(void))Core_resume, METH_FASTCALL,
     "resume(pending, y, x) -> record or True, after Python checked the inputs and loaded r, v"},
    {"verify", (PyCFunction)(void (*)(void))Core_verify, METH_FASTCALL,
     "verify(sol, g) -> (kkt residual, n_active); the QPSolution's answer is written into s"},
    {"finish", (PyCFunction)(void (*)(void))Core_finish, METH_FASTCALL,
     "finish(status, iterations, solve_time_s, kkt, n_active, code, polish) -> record"},
    {"set_pending", (PyCFunction)Core_set_pending, METH_O,
     "set_pending(b): the estimator initialises its prior on the next correction"},
    {"reset_solver", (PyCFunction)Core_reset_solver, METH_NOARGS,
     "reset_solver(): a fresh DAQP workspace (no warm start), with the daqp backend"},
    {"compute_lu", (PyCFunction)Core_compute_lu, METH_NOARGS,
     "compute_lu(): the last QP's l and u into s"},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef Core_getset[] = {
    {"stepped", (getter)Core_get_stepped, NULL, "whether a step reached K w", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject CoreType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "mpc._stepcore.Core",
    .tp_basicsize = sizeof(Core),
    .tp_dealloc = (destructor)Core_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Core(spec): one controller's step arithmetic bound to its buffers (module docstring)",
    .tp_methods = Core_methods,
    .tp_getset = Core_getset,
    .tp_init = (initproc)Core_init,
    .tp_new = PyType_GenericNew,
};

static struct PyModuleDef moddef = {
    PyModuleDef_HEAD_INIT, "mpc._stepcore",
    "The compiled step of mpc.controller (see the comment at the top of mpc/_stepcore.c).",
    -1, NULL, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__stepcore(void)
{
    PyObject *m;
    if (PyType_Ready(&CoreType) < 0) return NULL;
    m = PyModule_Create(&moddef);
    if (m == NULL) return NULL;
    Py_INCREF(&CoreType);
    if (PyModule_AddObject(m, "Core", (PyObject *)&CoreType) < 0) {
        Py_DECREF(&CoreType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
