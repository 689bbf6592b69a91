/*
 * Constrained SLQ hot-path kernels, compiled together with the CasADi-generated
 * problem functions (slq_f, slq_lq, slq_ev, slq_phi) into one shared library.
 *
 * All matrices are row-major. Per node k the arrays are contiguous blocks.
 * Return codes: >= 0 success (rollout: number of nodes), < 0 error (see SLQ_E_*),
 * with the failing node / time written to info[0], info[1].
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef double casadi_real;
typedef long long int casadi_int;

int slq_f(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
int slq_lq(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
int slq_ev(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
int slq_f_work(casadi_int *a, casadi_int *r, casadi_int *iw, casadi_int *w);
int slq_lq_work(casadi_int *a, casadi_int *r, casadi_int *iw, casadi_int *w);
int slq_ev_work(casadi_int *a, casadi_int *r, casadi_int *iw, casadi_int *w);
int slq_g1(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
int slq_g1_work(casadi_int *a, casadi_int *r, casadi_int *iw, casadi_int *w);
int slq_phi(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
int slq_phi_work(casadi_int *a, casadi_int *r, casadi_int *iw, casadi_int *w);

#define SLQ_E_NONFINITE -1
#define SLQ_E_MAXNODES -2
#define SLQ_E_RANK -3
#define SLQ_E_RNOTPD -4
#define SLQ_E_STEP -5
#define SLQ_E_DENSE -6      /* rollout: more nodes in one policy interval than allowed */

/* ---------------------------------------------------------------- work areas */
static casadi_real *g_w = 0;
static casadi_int *g_iw = 0;
static size_t g_wsz = 0, g_iwsz = 0;

static void ensure_work(void) {
    casadi_int a, r, iw, w, iwmax = 0, wmax = 0;
    slq_f_work(&a, &r, &iw, &w); if (iw > iwmax) iwmax = iw; if (w > wmax) wmax = w;
    slq_lq_work(&a, &r, &iw, &w); if (iw > iwmax) iwmax = iw; if (w > wmax) wmax = w;
    slq_ev_work(&a, &r, &iw, &w); if (iw > iwmax) iwmax = iw; if (w > wmax) wmax = w;
    slq_g1_work(&a, &r, &iw, &w); if (iw > iwmax) iwmax = iw; if (w > wmax) wmax = w;
    slq_phi_work(&a, &r, &iw, &w); if (iw > iwmax) iwmax = iw; if (w > wmax) wmax = w;
    if ((size_t)wmax + 1 > g_wsz) { free(g_w); g_wsz = wmax + 1; g_w = malloc(g_wsz * sizeof(double)); }
    if ((size_t)iwmax + 1 > g_iwsz) { free(g_iw); g_iwsz = iwmax + 1; g_iw = malloc(g_iwsz * sizeof(casadi_int)); }
}

/* ---------------------------------------------------------------- small dense linear algebra */
/* The products below skip exact-zero left factors (the structural zeros of e.g. B, D, At):
 * adding a * b = 0 leaves a finite sum unchanged, so the result is the same bit for bit. Each
 * row of C is accumulated over p in increasing order with fused multiply-adds, as the plain
 * triple loop compiled with -ffp-contract=fast does; rows of the compile-time lengths SLQ_NX
 * and SLQ_N1 are held in vector registers (rows_fixed).
 * acc: 0 for C = product, +1 for C += product, -1 for C -= product.
 * The left factor of row i, column p is A[i * si + p * sp] (mm: si = k, sp = 1; mtm: si = 1,
 * sp = m). */
/* c[n] += a * b[n] */
static inline void row_axpy(int n, double a, const double *restrict b, double *restrict c) {
    for (int j = 0; j < n; ++j) c[j] += a * b[j];
}
#define ROW_MAXV 8   /* rows_fixed holds rows of up to 4 * ROW_MAXV + 3 doubles */
typedef double v4d __attribute__((vector_size(32)));
/* Rows i0 .. i0 + nrow - 1 (nrow = 1 or 2) of C[. x n] (acc)= sum_p a_ip B[p, :], for a
 * compile-time n <= 4 * ROW_MAXV + 3: always inlined with constant n and nrow, so the rows stay
 * in vector registers and each row of B is loaded once for both. A zero a_ip of one row beside
 * a nonzero one of the other adds 0 * b: the same finite sum. */
static inline __attribute__((always_inline)) void rows_block(
        int i0, const int nrow, int k, const int n, const double *restrict A, int si, int sp,
        const double *restrict B, double *restrict C, int acc) {
    const int nv = n / 4, nr = n % 4;
    const double sign = acc < 0 ? -1.0 : 1.0;
    v4d r[2][ROW_MAXV];
    double tail[2][3];
    for (int q = 0; q < nrow; ++q) {
        const double *ci = C + (i0 + q) * n;
#pragma GCC unroll 16
        for (int v = 0; v < nv; ++v) {
            if (acc) memcpy(&r[q][v], ci + 4 * v, sizeof(v4d)); else r[q][v] = (v4d){0, 0, 0, 0};
        }
        for (int e = 0; e < nr; ++e) tail[q][e] = acc ? ci[4 * nv + e] : 0.0;
    }
    for (int p = 0; p < k; ++p) {
        double a[2] = {0.0, 0.0};
        int any = 0;
        for (int q = 0; q < nrow; ++q) {
            a[q] = sign * A[(i0 + q) * si + p * sp];
            any |= a[q] != 0.0;
        }
        if (!any) continue;
        const double *bp = B + p * n;
#pragma GCC unroll 16
        for (int v = 0; v < nv; ++v) {
            v4d bv;
            memcpy(&bv, bp + 4 * v, sizeof(v4d));
            for (int q = 0; q < nrow; ++q) r[q][v] += a[q] * bv;
        }
        for (int q = 0; q < nrow; ++q)
            for (int e = 0; e < nr; ++e) tail[q][e] += a[q] * bp[4 * nv + e];
    }
    for (int q = 0; q < nrow; ++q) {
        double *ci = C + (i0 + q) * n;
#pragma GCC unroll 16
        for (int v = 0; v < nv; ++v) memcpy(ci + 4 * v, &r[q][v], sizeof(v4d));
        for (int e = 0; e < nr; ++e) ci[4 * nv + e] = tail[q][e];
    }
}
/* C[m x n] (acc)= sum_p a_ip B[p, :] for a compile-time n, two rows at a time */
static inline __attribute__((always_inline)) void rows_fixed(
        int m, int k, const int n, const double *restrict A, int si, int sp,
        const double *restrict B, double *restrict C, int acc) {
    int i = 0;
    for (; i + 1 < m; i += 2) rows_block(i, 2, k, n, A, si, sp, B, C, acc);
    if (i < m) rows_block(i, 1, k, n, A, si, sp, B, C, acc);
}
/* C[m x n] (acc)= sum_p a_ip B[p, :], any n (the compile-time sizes SLQ_NX, SLQ_N1 of the
 * problem in vector registers) */
static inline void rows_any(int m, int k, int n, const double *restrict A, int si, int sp,
                            const double *restrict B, double *restrict C, int acc) {
#if defined(SLQ_NX) && SLQ_NX <= 4 * ROW_MAXV + 3
    if (n == SLQ_NX) { rows_fixed(m, k, SLQ_NX, A, si, sp, B, C, acc); return; }
#endif
#if defined(SLQ_N1) && SLQ_N1 <= 4 * ROW_MAXV + 3
    if (n == SLQ_N1) { rows_fixed(m, k, SLQ_N1, A, si, sp, B, C, acc); return; }
#endif
    const double sign = acc < 0 ? -1.0 : 1.0;
    for (int i = 0; i < m; ++i) {
        double *ci = C + i * n;
        if (!acc) memset(ci, 0, sizeof(double) * n);
        for (int p = 0; p < k; ++p) {
            const double a = sign * A[i * si + p * sp];
            if (a == 0.0) continue;
            row_axpy(n, a, B + p * n, ci);
        }
    }
}
/* C[m x n] (acc)= A[m x k] * B[k x n] */
static inline void mm(int m, int k, int n, const double *restrict A, const double *restrict B,
                      double *restrict C, int acc) {
    rows_any(m, k, n, A, k, 1, B, C, acc);
}
/* C[m x n] (acc)= A^T * B with A [k x m], B [k x n] */
static inline void mtm(int k, int m, int n, const double *restrict A, const double *restrict B,
                       double *restrict C, int acc) {
    rows_any(m, k, n, A, 1, m, B, C, acc);
}
/* y[m] = A[m x n] x (+= if acc) */
static inline void mv(int m, int n, const double *A, const double *x, double *y, int acc) {
    for (int i = 0; i < m; ++i) {
        double s = acc ? y[i] : 0.0;
        for (int j = 0; j < n; ++j) s += A[i * n + j] * x[j];
        y[i] = s;
    }
}
/* y[n] = A^T x with A [m x n] (+= if acc) */
static inline void mtv(int m, int n, const double *A, const double *x, double *y, int acc) {
    if (!acc) memset(y, 0, sizeof(double) * n);
    for (int i = 0; i < m; ++i) {
        double xi = x[i];
        for (int j = 0; j < n; ++j) y[j] += A[i * n + j] * xi;
    }
}
/* T[n x m] = A^T with A [m x n] */
static inline void transpose(int m, int n, const double *restrict A, double *restrict T) {
    for (int i = 0; i < m; ++i)
        for (int j = 0; j < n; ++j) T[j * m + i] = A[i * n + j];
}
/* C[m x n] = A[m x k] * B[k x n] with every product rounded before it is added (no fused
 * multiply-add), skipping exact-zero entries of A: bit for bit the plain dot-product loops
 * of slq_project, which the compiler vectorises without contraction. */
static void mm_unfused(int m, int k, int n, const double *restrict A, const double *restrict B,
                       double *restrict C) {
    memset(C, 0, sizeof(double) * m * n);
    for (int i = 0; i < m; ++i)
        for (int p = 0; p < k; ++p) {
            const double a = A[i * k + p];
            if (a == 0.0) continue;
            for (int j = 0; j < n; ++j) {
                volatile double ab = a * B[p * n + j];
                C[i * n + j] += ab;
            }
        }
}
/* In-place Cholesky of SPD M (n x n) -> lower L. Returns 0 or the 1-based failing pivot. */
static int chol(int n, double *M, double reltol) {
    double scale = 0.0;
    for (int i = 0; i < n; ++i) if (fabs(M[i * n + i]) > scale) scale = fabs(M[i * n + i]);
    if (scale == 0.0) scale = 1.0;
    for (int j = 0; j < n; ++j) {
        double d = M[j * n + j];
        for (int k = 0; k < j; ++k) d -= M[j * n + k] * M[j * n + k];
        if (!(d > reltol * scale)) return j + 1;
        d = sqrt(d);
        M[j * n + j] = d;
        for (int i = j + 1; i < n; ++i) {
            double s = M[i * n + j];
            for (int k = 0; k < j; ++k) s -= M[i * n + k] * M[j * n + k];
            M[i * n + j] = s / d;
        }
        for (int i = 0; i < j; ++i) M[i * n + j] = 0.0;
    }
    return 0;
}
/* Solve (L L^T) X = B in place, B is n x m (row-major, columns are right-hand sides). */
static int lower_is_diagonal(int n, const double *L) {
    for (int i = 1; i < n; ++i)
        for (int k = 0; k < i; ++k) if (L[i * n + k] != 0.0) return 0;
    return 1;
}
static void chol_solve(int n, int m, const double *L, double *B) {
    if (lower_is_diagonal(n, L)) {   /* e.g. a diagonal R: the substitutions only divide */
        for (int i = 0; i < n; ++i)
            for (int c = 0; c < m; ++c) B[i * m + c] = B[i * m + c] / L[i * n + i] / L[i * n + i];
        return;
    }
    for (int c = 0; c < m; ++c) {
        for (int i = 0; i < n; ++i) {
            double s = B[i * m + c];
            for (int k = 0; k < i; ++k) s -= L[i * n + k] * B[k * m + c];
            B[i * m + c] = s / L[i * n + i];
        }
        for (int i = n - 1; i >= 0; --i) {
            double s = B[i * m + c];
            for (int k = i + 1; k < n; ++k) s -= L[k * n + i] * B[k * m + c];
            B[i * m + c] = s / L[i * n + i];
        }
    }
}

/* ---------------------------------------------------------------- dimensions */
/* The library is compiled per problem with -DSLQ_NX=.. -DSLQ_NU=..: compile-time sizes let
 * the compiler unroll and vectorise the small matrix products of the Riccati sweep. */
#ifdef SLQ_NX
#define NX_(v) SLQ_NX
#define NU_(v) SLQ_NU
#else
#define NX_(v) (v)
#define NU_(v) (v)
#endif
typedef struct { int nx, nu, n1, n2, np; } dims_t;

/* size of one node of slq_lq output */
static int lq_size(const dims_t *d) {
    int nx = d->nx, nu = d->nu;
    return nx * nx + nx * nu + nx + nu + nx * nx + nu * nu + nx * nu
        + d->n1 * nx + d->n1 * nu + d->n1 + d->n2 * nx + d->n2 + 1;
}
/* size of one node of Riccati coefficients */
int slq_coef_size(int nx, int nu) {
    return 2 * nx * nx + 3 * nu * nx + nu * nu + 2 * nx + 2 * nu;
}
/* offsets inside a coefficient block */
#define CO_AT 0
#define CO_QT (nx * nx)
#define CO_PT (2 * nx * nx)
#define CO_BT (2 * nx * nx + nu * nx)
#define CO_CT (2 * nx * nx + 2 * nu * nx)
#define CO_W (2 * nx * nx + 3 * nu * nx)
#define CO_QV (2 * nx * nx + 3 * nu * nx + nu * nu)
#define CO_CE (CO_QV + nx)
#define CO_R (CO_CE + nx)
#define CO_ET (CO_R + nu)

/* ---------------------------------------------------------------- policy evaluation */
typedef struct {
    int n; const double *t, *uff, *K; int idx;
} policy_t;

static void policy_eval(policy_t *pol, const dims_t *d, double t, const double *x, double *u) {
    int nx = d->nx, nu = d->nu, n = pol->n;
    int i = pol->idx;
    if (i > n - 2) i = n - 2;
    if (i < 0) i = 0;
    while (i > 0 && t < pol->t[i]) --i;
    while (i < n - 2 && t >= pol->t[i + 1]) ++i;
    pol->idx = i;
    double w = (t - pol->t[i]) / (pol->t[i + 1] - pol->t[i]);
    if (w < 0.0) w = 0.0;
    if (w > 1.0) w = 1.0;
    const double *u0 = pol->uff + i * nu, *u1 = u0 + nu;
    const double *K0 = pol->K + (size_t)i * nu * nx, *K1 = K0 + nu * nx;
    for (int a = 0; a < nu; ++a) {
        double s = (1 - w) * u0[a] + w * u1[a];
        for (int b = 0; b < nx; ++b) s += ((1 - w) * K0[a * nx + b] + w * K1[a * nx + b]) * x[b];
        u[a] = s;
    }
}

static int allfinite(int n, const double *v) {
    for (int i = 0; i < n; ++i) if (!isfinite(v[i])) return 0;
    return 1;
}

/* ---------------------------------------------------------------- Dormand-Prince 5(4) tableau */
static const double DP_C[7] = {0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1.0, 1.0};
static const double DP_A[7][6] = {
    {0},
    {1.0 / 5},
    {3.0 / 40, 9.0 / 40},
    {44.0 / 45, -56.0 / 15, 32.0 / 9},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
    {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
/* error coefficients b5 - b4 */
static const double DP_E[7] = {71.0 / 57600, 0, -71.0 / 16695, 71.0 / 1920, -17253.0 / 339200,
                               22.0 / 525, -1.0 / 40};

typedef void (*rhs_fn)(void *ctx, double t, const double *y, double *dy);

/*
 * One adaptive DP5 integration from t0 to t1 (t1 > t0) of dimension n with FSAL.
 * Calls on_step(ctx, t, y) after each accepted step when given. h is the step
 * guess in/out. Returns 0 or an error code.
 */
typedef int (*step_cb)(void *ctx, double t, const double *y);

static int dp5(rhs_fn f, void *ctx, int n, double t0, double t1, double *y, double *h_io,
               double rtol, double atol, double hmax, double hmin, step_cb cb, double *tfail,
               int *nsteps, double *ws) {
    double *k = ws;              /* 7 * n */
    double *ytmp = ws + 7 * n;   /* n */
    double *ynew = ytmp + n;     /* n */
    double t = t0, h = *h_io;
    if (h > hmax) h = hmax;
    if (h <= 0) h = fmin(hmax, t1 - t0);
    f(ctx, t, y, k);
    int steps = 0;
    while (t < t1) {
        int last = 0;
        if (t + h >= t1 - 1e-12 * fabs(t1)) { h = t1 - t; last = 1; }
        for (int s = 1; s < 7; ++s) {
            for (int i = 0; i < n; ++i) {
                double acc = y[i];
                for (int j = 0; j < s; ++j) acc += h * DP_A[s][j] * k[j * n + i];
                ytmp[i] = acc;
            }
            f(ctx, t + DP_C[s] * h, ytmp, k + s * n);
        }
        /* 5th-order solution is stage 7's input (row 6 of A) */
        for (int i = 0; i < n; ++i) {
            double acc = y[i];
            for (int j = 0; j < 6; ++j) acc += h * DP_A[6][j] * k[j * n + i];
            ynew[i] = acc;
        }
        double err = 0.0;
        for (int i = 0; i < n; ++i) {
            double e = 0.0;
            for (int j = 0; j < 7; ++j) e += DP_E[j] * k[j * n + i];
            e *= h;
            double sc = atol + rtol * fmax(fabs(y[i]), fabs(ynew[i]));
            err += (e / sc) * (e / sc);
        }
        err = sqrt(err / (n > 0 ? n : 1));
        if (!isfinite(err)) { *tfail = t; return SLQ_E_NONFINITE; }
        if (err <= 1.0 || h <= hmin) {
            t = last ? t1 : t + h;
            memcpy(y, ynew, sizeof(double) * n);
            memcpy(k, k + 6 * n, sizeof(double) * n); /* FSAL */
            ++steps;
            if (!allfinite(n, y)) { *tfail = t; return SLQ_E_NONFINITE; }
            if (cb) { int rc = cb(ctx, t, y); if (rc) { *tfail = t; return rc; } }
            double fac = err > 0 ? 0.9 * pow(err, -0.2) : 5.0;
            if (fac > 5.0) fac = 5.0;
            if (!last) *h_io = h;
            h *= fac;
            if (h > hmax) h = hmax;
        } else {
            double fac = 0.9 * pow(err, -0.25);
            if (fac < 0.2) fac = 0.2;
            h *= fac;
            if (h < hmin) h = hmin;
        }
    }
    if (nsteps) *nsteps += steps;
    return 0;
}


/*
 * Bogacki-Shampine 3(2) with FSAL (3 evaluations per step): same interface as dp5, for the
 * backward pass at loose receding-horizon tolerances.
 */
static int bs3(rhs_fn f, void *ctx, int n, double t0, double t1, double *y, double *h_io,
               double rtol, double atol, double hmax, double hmin, step_cb cb, double *tfail,
               int *nsteps, double *ws) {
    double *k1 = ws, *k2 = ws + n, *k3 = ws + 2 * n, *k4 = ws + 3 * n;
    double *ytmp = ws + 4 * n, *ynew = ws + 5 * n;
    double t = t0, h = *h_io;
    if (h > hmax) h = hmax;
    if (h <= 0) h = fmin(hmax, t1 - t0);
    f(ctx, t, y, k1);
    int steps = 0;
    while (t < t1) {
        int last = 0;
        if (t + h >= t1 - 1e-12 * fabs(t1)) { h = t1 - t; last = 1; }
        for (int i = 0; i < n; ++i) ytmp[i] = y[i] + 0.5 * h * k1[i];
        f(ctx, t + 0.5 * h, ytmp, k2);
        for (int i = 0; i < n; ++i) ytmp[i] = y[i] + 0.75 * h * k2[i];
        f(ctx, t + 0.75 * h, ytmp, k3);
        for (int i = 0; i < n; ++i)
            ynew[i] = y[i] + h * (2.0 / 9 * k1[i] + 1.0 / 3 * k2[i] + 4.0 / 9 * k3[i]);
        f(ctx, t + h, ynew, k4);
        double err = 0.0;
        for (int i = 0; i < n; ++i) {
            double e = h * (-5.0 / 72 * k1[i] + 1.0 / 12 * k2[i] + 1.0 / 9 * k3[i] - 1.0 / 8 * k4[i]);
            double sc = atol + rtol * fmax(fabs(y[i]), fabs(ynew[i]));
            err += (e / sc) * (e / sc);
        }
        err = sqrt(err / (n > 0 ? n : 1));
        if (!isfinite(err)) { *tfail = t; return SLQ_E_NONFINITE; }
        if (err <= 1.0 || h <= hmin) {
            t = last ? t1 : t + h;
            memcpy(y, ynew, sizeof(double) * n);
            memcpy(k1, k4, sizeof(double) * n);
            ++steps;
            if (!allfinite(n, y)) { *tfail = t; return SLQ_E_NONFINITE; }
            if (cb) { int rc = cb(ctx, t, y); if (rc) { *tfail = t; return rc; } }
            double fac = err > 0 ? 0.9 * pow(err, -1.0 / 3) : 5.0;
            if (fac > 5.0) fac = 5.0;
            if (!last) *h_io = h;
            h *= fac;
            if (h > hmax) h = hmax;
        } else {
            double fac = 0.9 * pow(err, -1.0 / 3);
            if (fac < 0.2) fac = 0.2;
            h *= fac;
            if (h < hmin) h = hmin;
        }
    }
    if (nsteps) *nsteps += steps;
    return 0;
}

/* ---------------------------------------------------------------- forward rollout */
typedef struct {
    dims_t d; policy_t pol; const double *p;
    double *tout, *xout, *uout; int nout, maxout;
    double *u; double viol2;
    int project; double *pw;   /* projection on/off, its workspace */
    int max_interval, cur_idx, in_idx;  /* node cap per policy interval (0: none), counter */
} roll_ctx;

/*
 * Second-order correction of the forward pass: move u onto g1(x, u, t) = 0 by one Newton
 * step in the metric W = diag(d2L/du2)^-1,
 *     u <- u - W D^T (D W D^T)^-1 g1(x, u, t),   D = dg1/du at (x, u).
 * Exact for constraints affine in u (all kinematic rolling / velocity constraints). At a
 * feasible nominal the projected closed loop has the same first-order behaviour as
 * u_ff + K x (K already satisfies C + D K = 0 there), so the LQ model is unchanged; what it
 * removes is the second-order drift off g1 = 0 away from the nominal (docs/algorithm.md).
 * Left unprojected where D W D^T is not positive definite.
 */
static void project_input(roll_ctx *c, double t, const double *x, double *u) {
    int nu = c->d.nu, n1 = c->d.n1;
    double *g = c->pw, *D = g + n1, *wd = D + n1 * nu, *M = wd + nu, *WDt = M + n1 * n1;
    const double *arg[4] = {x, u, &t, c->p};
    double *res[1] = {g};
    slq_g1(arg, res, g_iw, g_w, 0);
    for (int a = 0; a < nu; ++a) wd[a] = 1.0 / (wd[a] > 1e-12 ? wd[a] : 1e-12);
    for (int a = 0; a < nu; ++a)
        for (int j = 0; j < n1; ++j) WDt[a * n1 + j] = wd[a] * D[j * nu + a];
    mm(n1, nu, n1, D, WDt, M, 0);
    if (chol(n1, M, 1e-10)) return;
    chol_solve(n1, 1, M, g);                       /* g <- (D W D^T)^-1 g1 */
    for (int a = 0; a < nu; ++a) {
        double s = 0.0;
        for (int j = 0; j < n1; ++j) s += WDt[a * n1 + j] * g[j];
        u[a] -= s;
    }
}

/* Augmented closed-loop state y = [x, J_run, ISE(g1), ISE(g2)]: the running cost and the
 * constraint ISEs are integrated with the same error control as the state. */
static void roll_rhs(void *vc, double t, const double *y, double *dy) {
    roll_ctx *c = (roll_ctx *)vc;
    int nx = c->d.nx;
    double ev[4];
    policy_eval(&c->pol, &c->d, t, y, c->u);
    if (c->project) project_input(c, t, y, c->u);
    const double *arg[4] = {y, c->u, c->p, 0};
    double *res[1] = {dy};
    slq_f(arg, res, g_iw, g_w, 0);
    const double *arg2[4] = {y, c->u, &t, c->p};
    double *res2[1] = {ev};
    slq_ev(arg2, res2, g_iw, g_w, 0);
    dy[nx] = ev[0]; dy[nx + 1] = ev[1]; dy[nx + 2] = ev[2];
}

static int roll_cb(void *vc, double t, const double *x) {
    roll_ctx *c = (roll_ctx *)vc;
    if (c->nout >= c->maxout) return SLQ_E_MAXNODES;
    int nx = c->d.nx, nu = c->d.nu;
    double *u = c->uout + (size_t)c->nout * nu, ev[4];
    c->tout[c->nout] = t;
    memcpy(c->xout + (size_t)c->nout * nx, x, sizeof(double) * nx);
    policy_eval(&c->pol, &c->d, t, x, u);
    if (c->max_interval > 0) {
        if (c->pol.idx != c->cur_idx) { c->cur_idx = c->pol.idx; c->in_idx = 0; }
        if (++c->in_idx > c->max_interval) return SLQ_E_DENSE;
    }
    if (c->project) project_input(c, t, x, u);
    if (!allfinite(nu, u)) return SLQ_E_NONFINITE;
    const double *arg[4] = {x, u, &t, c->p};
    double *res[1] = {ev};
    slq_ev(arg, res, g_iw, g_w, 0);
    if (ev[3] > c->viol2) c->viol2 = ev[3];
    c->nout++;
    return 0;
}

/*
 * Closed-loop rollout x' = f(x, u_ff(t) + K(t) x) from (t0, x0) to tf with adaptive DP5.
 * Accepted steps are the new nodes: tout (maxout), xout (maxout*nx), uout (maxout*nu).
 * max_interval > 0 stops with SLQ_E_DENSE once more than that many nodes fall into one
 * interval of the policy grid (a line-search candidate gone stiff or divergent).
 * Returns the number of nodes or an error code; info[0] = failing time.
 */
int slq_rollout(int nx, int nu, int n1, int n2, int np,
                int npol, const double *pt, const double *puff, const double *pK,
                const double *p, double t0, const double *x0, double tf,
                double rtol, double atol, double hmax, double hmin, int project,
                int maxout, int max_interval, double *tout, double *xout, double *uout,
                double *info) {
    ensure_work();
    roll_ctx c;
    c.max_interval = max_interval; c.cur_idx = -1; c.in_idx = 0;
    c.project = project && n1 > 0;
    c.pw = c.project ? malloc(sizeof(double) * (2 * n1 + 2 * n1 * nu + nu + n1 * n1 + 4)) : 0;
    c.d.nx = nx; c.d.nu = nu; c.d.n1 = n1; c.d.n2 = n2; c.d.np = np;
    c.pol.n = npol; c.pol.t = pt; c.pol.uff = puff; c.pol.K = pK; c.pol.idx = 0;
    c.p = p; c.tout = tout; c.xout = xout; c.uout = uout; c.nout = 0; c.maxout = maxout;
    c.viol2 = 0.0;
    int ny = nx + 3;
    double *ws = malloc(sizeof(double) * (10 * ny + nu + 8));
    c.u = ws + 9 * ny;
    double *y = ws + 9 * ny + nu;
    memcpy(y, x0, sizeof(double) * nx);
    y[nx] = y[nx + 1] = y[nx + 2] = 0.0;
    double tfail = t0;
    int rc = roll_cb(&c, t0, y);
    double h = hmax;
    int steps = 0;
    if (rc == 0)
        rc = dp5(roll_rhs, &c, ny, t0, tf, y, &h, rtol, atol, hmax, hmin, roll_cb, &tfail,
                 &steps, ws);
    info[0] = tfail;
    info[1] = y[nx]; info[2] = y[nx + 1]; info[3] = y[nx + 2]; info[4] = sqrt(c.viol2);
    free(ws);
    if (rc < 0) return rc;
    return c.nout;
}

/* ---------------------------------------------------------------- LQ approximation at all nodes */
int slq_lq_all(int nx, int nu, int n1, int n2, int np, int n, const double *t, const double *x,
               const double *u, const double *p, double *out, double *info) {
    ensure_work();
    dims_t d = {nx, nu, n1, n2, np};
    int sz = lq_size(&d);
    for (int k = 0; k < n; ++k) {
        const double *arg[4] = {x + (size_t)k * nx, u + (size_t)k * nu, t + k, p};
        double *res[1] = {out + (size_t)k * sz};
        slq_lq(arg, res, g_iw, g_w, 0);
        if (!allfinite(sz, out + (size_t)k * sz)) { info[0] = k; return SLQ_E_NONFINITE; }
    }
    return 0;
}

/* Terminal cost at xf: out = [Phi, dPhi/dx (nx), d2Phi/dx2 (nx*nx, row-major)]. */
int slq_terminal(const double *xf, const double *p, double *out) {
    ensure_work();
    const double *arg[2] = {xf, p};
    double *res[1] = {out};
    slq_phi(arg, res, g_iw, g_w, 0);
    return 0;
}

/* Cost / constraint evaluation at all nodes: out[k] = [L, |g1|^2, |g2|^2, limit viol^2]. */
int slq_eval_all(int nx, int nu, int n1, int n2, int np, int n, const double *t, const double *x,
                 const double *u, const double *p, double *out) {
    ensure_work();
    for (int k = 0; k < n; ++k) {
        const double *arg[4] = {x + (size_t)k * nx, u + (size_t)k * nu, t + k, p};
        double *res[1] = {out + (size_t)k * 4};
        slq_ev(arg, res, g_iw, g_w, 0);
    }
    return 0;
}

/* ---------------------------------------------------------------- constraint projection */
/*
 * From the LQ blocks build the Riccati coefficients of the projected problem
 * (see docs/algorithm.md):  D+ = R^-1 D^T (D R^-1 D^T)^-1,  Ct = D+ C,  et = D+ e,
 * At = A - B Ct,  Qt = Q + Ct^T R Ct - P Ct - (P Ct)^T + rho F^T F,
 * qt = q - Ct^T r + rho F^T h,  W = (I - D+ D) R^-1,  ce = Ct^T R et.
 * Returns 0, SLQ_E_RNOTPD (R not positive definite) or SLQ_E_RANK (D lost row rank);
 * info[0] = node index, info[1] = failing pivot.
 */
int slq_project(int nx_, int nu_, int n1, int n2, int np, int n, const double *lq, double rho,
                double rank_tol, double *coef, double *info) {
    const int nx = NX_(nx_), nu = NU_(nu_);
    dims_t d = {nx, nu, n1, n2, np};
    int sz = lq_size(&d), cs = slq_coef_size(nx, nu);
    int mx = nx > nu ? nx : nu, m1 = n1 > 0 ? n1 : 1;
    size_t ntmp = (size_t)mx * mx + (size_t)m1 * mx + mx;
    double *ws = malloc(sizeof(double) * (2 * nu * nu + 3 * nu * m1 + m1 * m1 + ntmp + nu * nx
                                          + 8));
    double *Rc = ws, *Ri = Rc + nu * nu, *RiDt = Ri + nu * nu, *M = RiDt + nu * m1;
    double *Dd = M + m1 * m1, *tmp = Dd + nu * m1;
    double *RCt = tmp + ntmp, *Dt = RCt + nu * nx;
    int rc = 0;
    for (int k = 0; k < n && rc == 0; ++k) {
        const double *b = lq + (size_t)k * sz;
        const double *A = b, *B = A + nx * nx, *q = B + nx * nu, *r = q + nx, *Q = r + nu;
        const double *R = Q + nx * nx, *P = R + nu * nu, *C = P + nx * nu, *D = C + n1 * nx;
        const double *e = D + n1 * nu, *F = e + n1, *h = F + n2 * nx;
        double *co = coef + (size_t)k * cs;
        double *At = co + CO_AT, *Qt = co + CO_QT, *Pt = co + CO_PT, *Bt = co + CO_BT;
        double *Ct = co + CO_CT, *W = co + CO_W, *qv = co + CO_QV, *ce = co + CO_CE;
        double *rv = co + CO_R, *et = co + CO_ET;
        /* R^-1 */
        memcpy(Rc, R, sizeof(double) * nu * nu);
        int piv = chol(nu, Rc, 1e-14);
        if (piv) { info[0] = k; info[1] = piv; rc = SLQ_E_RNOTPD; break; }
        memset(Ri, 0, sizeof(double) * nu * nu);
        for (int i = 0; i < nu; ++i) Ri[i * nu + i] = 1.0;
        chol_solve(nu, nu, Rc, Ri);
        memset(Ct, 0, sizeof(double) * nu * nx);
        memset(et, 0, sizeof(double) * nu);
        memcpy(W, Ri, sizeof(double) * nu * nu);
        if (n1 > 0) {
            /* RiDt = R^-1 D^T (nu x n1) */
            transpose(n1, nu, D, Dt);
            mm(nu, nu, n1, Ri, Dt, RiDt, 0);
            mm(n1, nu, n1, D, RiDt, M, 0);
            piv = chol(n1, M, rank_tol);
            if (piv) { info[0] = k; info[1] = piv; rc = SLQ_E_RANK; break; }
            /* Dd = RiDt M^-1  -> solve M Dd^T = RiDt^T */
            transpose(nu, n1, RiDt, tmp);
            chol_solve(n1, nu, M, tmp);
            transpose(n1, nu, tmp, Dd);
            mm(nu, n1, nx, Dd, C, Ct, 0);
            mv(nu, n1, Dd, e, et, 0);
            /* W = R^-1 - Dd (R^-1 D^T)^T */
            transpose(nu, n1, RiDt, Dt);                   /* Dt <- (R^-1 D^T)^T */
            mm_unfused(nu, n1, nu, Dd, Dt, tmp);
            for (int i = 0; i < nu * nu; ++i) W[i] -= tmp[i];
        }
        /* At = A - B Ct */
        mm_unfused(nx, nu, nx, B, Ct, tmp);
        for (int i = 0; i < nx * nx; ++i) At[i] = A[i] - tmp[i];
        /* Qt = Q + Ct^T R Ct - P Ct - (P Ct)^T + rho F^T F */
        memcpy(Qt, Q, sizeof(double) * nx * nx);
        if (n1 > 0) {
            mm(nu, nu, nx, R, Ct, RCt, 0);                 /* R Ct (nu x nx) */
            mtm(nu, nx, nx, Ct, RCt, Qt, 1);               /* += Ct^T R Ct */
            mm(nx, nu, nx, P, Ct, tmp, 0);                 /* P Ct (nx x nx) */
            for (int i = 0; i < nx; ++i)
                for (int j = 0; j < nx; ++j) Qt[i * nx + j] -= tmp[i * nx + j] + tmp[j * nx + i];
        }
        if (n2 > 0 && rho > 0) {
            for (int i = 0; i < nx; ++i)
                for (int j = 0; j < nx; ++j) {
                    double s = 0.0;
                    for (int a = 0; a < n2; ++a) s += F[a * nx + i] * F[a * nx + j];
                    Qt[i * nx + j] += rho * s;
                }
        }
        for (int i = 0; i < nx; ++i)   /* symmetrize */
            for (int j = i + 1; j < nx; ++j) {
                double s = 0.5 * (Qt[i * nx + j] + Qt[j * nx + i]);
                Qt[i * nx + j] = Qt[j * nx + i] = s;
            }
        /* qt = q - Ct^T r + rho F^T h ; ce = Ct^T R et */
        memcpy(qv, q, sizeof(double) * nx);
        memset(ce, 0, sizeof(double) * nx);
        if (n1 > 0) {
            for (int j = 0; j < nx; ++j) {
                double s = 0.0;
                for (int a = 0; a < nu; ++a) s += Ct[a * nx + j] * r[a];
                qv[j] -= s;
            }
            double *Ret = tmp;
            mv(nu, nu, R, et, Ret, 0);
            mtv(nu, nx, Ct, Ret, ce, 0);
        }
        if (n2 > 0 && rho > 0)
            for (int j = 0; j < nx; ++j) {
                double s = 0.0;
                for (int a = 0; a < n2; ++a) s += F[a * nx + j] * h[a];
                qv[j] += rho * s;
            }
        /* Pt = P^T (nu x nx), Bt = B^T (nu x nx), r */
        for (int i = 0; i < nu; ++i)
            for (int j = 0; j < nx; ++j) { Pt[i * nx + j] = P[j * nu + i]; Bt[i * nx + j] = B[j * nu + i]; }
        memcpy(rv, r, sizeof(double) * nu);
        if (!allfinite(cs, co)) { info[0] = k; info[1] = 0; rc = SLQ_E_NONFINITE; }
    }
    free(ws);
    return rc;
}

/* ---------------------------------------------------------------- backward Riccati sweep */
typedef struct {
    int nx, nu, cs;
    const double *c0, *c1; double ta, tb, tf_ref; /* interval [ta, tb], coefficients at ends */
    double *cw;  /* interpolated coefficients */
    double *G, *WG, *v1, *v2, *M;
} ric_ctx;

/* out[n] = (1 - w) a + w b */
static inline void lerp(int n, double w, const double *a, const double *b, double *out) {
    for (int i = 0; i < n; ++i) out[i] = (1 - w) * a[i] + w * b[i];
}

/* y = [S (nx*nx), s (nx), se (nx)], integrated in tau = -t, so dy/dtau = -dy/dt. */
static void ric_rhs(void *vc, double tau, const double *y, double *dy) {
    ric_ctx *c = (ric_ctx *)vc;
    const int nx = NX_(c->nx), nu = NU_(c->nu), cs = c->cs;
    double t = -tau;
    double w = (t - c->ta) / (c->tb - c->ta);
    if (w < 0) w = 0;
    if (w > 1) w = 1;
    /* Ct is not needed here (only at the nodes) */
    lerp(CO_CT, w, c->c0, c->c1, c->cw);
    lerp(cs - CO_W, w, c->c0 + CO_W, c->c1 + CO_W, c->cw + CO_W);
    const double *co = c->cw;
    const double *At = co + CO_AT, *Qt = co + CO_QT, *Pt = co + CO_PT, *Bt = co + CO_BT;
    const double *W = co + CO_W, *qv = co + CO_QV, *ce = co + CO_CE, *rv = co + CO_R;
    const double *et = co + CO_ET;
    const double *S = y, *s = y + nx * nx, *se = s + nx;
    double *dS = dy, *ds = dy + nx * nx, *dse = ds + nx;
    double *G = c->G, *WG = c->WG, *v1 = c->v1, *v2 = c->v2;
    /* G = Pt + Bt S (nu x nx) */
    memcpy(G, Pt, sizeof(double) * nu * nx);
    mm(nu, nx, nx, Bt, S, G, 1);
    mm(nu, nu, nx, W, G, WG, 0);
    /* dS = Qt + At^T S + S At - G^T W G */
    double *M = c->M;
    mtm(nx, nx, nx, At, S, M, 0);   /* S symmetric: S At = (At^T S)^T */
    for (int i = 0; i < nx; ++i)
        for (int j = 0; j < nx; ++j) dS[i * nx + j] = Qt[i * nx + j] + M[i * nx + j] + M[j * nx + i];
    mtm(nu, nx, nx, G, WG, dS, -1);
    /* ds = qt + At^T s - G^T W (r + Bt s) */
    memcpy(v1, rv, sizeof(double) * nu);
    mv(nu, nx, Bt, s, v1, 1);
    mv(nu, nu, W, v1, v2, 0);
    memcpy(ds, qv, sizeof(double) * nx);
    mtv(nx, nx, At, s, ds, 1);
    for (int p = 0; p < nu; ++p) for (int j = 0; j < nx; ++j) ds[j] -= G[p * nx + j] * v2[p];
    /* dse = At^T se - G^T W Bt se + ce - G^T et */
    mv(nu, nx, Bt, se, v1, 0);
    mv(nu, nu, W, v1, v2, 0);
    memcpy(dse, ce, sizeof(double) * nx);
    mtv(nx, nx, At, se, dse, 1);
    for (int p = 0; p < nu; ++p)
        for (int j = 0; j < nx; ++j) dse[j] -= G[p * nx + j] * (v2[p] + et[p]);
}

/*
 * Integrate the Riccati-like equations backward from tf (S = Qf, s = qf, se = 0) over the
 * nodes t[0..n-1], adaptively within each interval, and compute the controller at each node:
 *   L = -W G - Ct,  l = -W (r + Bt s),  le = -W Bt se - et,  G = Pt + Bt S.
 * Outputs S (n*nx*nx), Lk (n*nu*nx), lk (n*nu), lek (n*nu). info[0] = failing node,
 * info[1] = total steps.
 */
int slq_riccati(int nx_, int nu_, int n, const double *t, const double *coef, const double *Qf,
                const double *qf, double rtol, double atol, double hmax, int method,
                double *Sout, double *Lk, double *lk, double *lek, double *info) {
    const int nx = NX_(nx_), nu = NU_(nu_);
    int cs = slq_coef_size(nx, nu);
    int ny = nx * nx + 2 * nx;
    double *buf = malloc(sizeof(double) * (ny * 10 + cs + 4 * nu * nx + 4 * nu + nx * nx + 8));
    double *y = buf, *ws = y + ny;
    ric_ctx c;
    c.nx = nx; c.nu = nu; c.cs = cs;
    c.cw = ws + 9 * ny;
    c.G = c.cw + cs; c.WG = c.G + nu * nx; c.v1 = c.WG + nu * nx; c.v2 = c.v1 + nu;
    c.M = c.v2 + nu;
    memcpy(y, Qf, sizeof(double) * nx * nx);
    memcpy(y + nx * nx, qf, sizeof(double) * nx);
    memset(y + nx * nx + nx, 0, sizeof(double) * nx);
    int rc = 0, steps = 0;
    double h = hmax, tfail = 0;
    for (int k = n - 1; k >= 0; --k) {
        if (k < n - 1) {
            c.c0 = coef + (size_t)k * cs; c.c1 = coef + (size_t)(k + 1) * cs;
            c.ta = t[k]; c.tb = t[k + 1];
            double hk = fmin(h, t[k + 1] - t[k]);
            rc = (method == 1 ? bs3 : dp5)(ric_rhs, &c, ny, -t[k + 1], -t[k], y, &hk, rtol,
                                           atol, hmax, 1e-9 * (t[n - 1] - t[0]), 0, &tfail,
                                           &steps, ws);
            if (hk > 0) h = hk;
            if (rc) { info[0] = k; break; }
            /* symmetrize S */
            for (int i = 0; i < nx; ++i)
                for (int j = i + 1; j < nx; ++j) {
                    double s = 0.5 * (y[i * nx + j] + y[j * nx + i]);
                    y[i * nx + j] = y[j * nx + i] = s;
                }
        }
        memcpy(Sout + (size_t)k * nx * nx, y, sizeof(double) * nx * nx);
        /* controller at node k */
        const double *co = coef + (size_t)k * cs;
        const double *Pt = co + CO_PT, *Bt = co + CO_BT, *Ct = co + CO_CT, *W = co + CO_W;
        const double *rv = co + CO_R, *et = co + CO_ET;
        const double *S = y, *s = y + nx * nx, *se = s + nx;
        double *G = c.G, *L = Lk + (size_t)k * nu * nx, *v1 = c.v1;
        memcpy(G, Pt, sizeof(double) * nu * nx);
        mm(nu, nx, nx, Bt, S, G, 1);
        mm(nu, nu, nx, W, G, L, 0);
        for (int i = 0; i < nu * nx; ++i) L[i] = -L[i] - Ct[i];
        memcpy(v1, rv, sizeof(double) * nu);
        mv(nu, nx, Bt, s, v1, 1);
        mv(nu, nu, W, v1, lk + (size_t)k * nu, 0);
        mv(nu, nx, Bt, se, v1, 0);
        mv(nu, nu, W, v1, lek + (size_t)k * nu, 0);
        for (int i = 0; i < nu; ++i) {
            lk[(size_t)k * nu + i] = -lk[(size_t)k * nu + i];
            lek[(size_t)k * nu + i] = -lek[(size_t)k * nu + i] - et[i];
        }
        if (!allfinite(nu * nx, L)) { rc = SLQ_E_NONFINITE; info[0] = k; break; }
    }
    info[1] = steps;
    free(buf);
    return rc;
}
