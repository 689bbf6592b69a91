/*
 * Curvature kernels of the exact-Hessian (Lagrangian) LQ model, compiled together with the
 * CasADi-generated slq_lh into a second library that is built only when a solver asks for
 * hessian_model = lagrangian (codegen.CurvatureModel).
 *
 *   slq_costate:  first-order costate of the projected problem at the nominal,
 *                 -d lam/dt = At^T lam + qt, lam(tf) = dPhi/dx (implicit trapezoid
 *                 backwards over the nodes);
 *   slq_lh_all:   d2(lam' f + nu' g1)/dz2, z = (x, u), at every node.
 * Row-major; return 0, or -1 (singular trapezoid step / NaN) with the node in info[0].
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef double casadi_real;
typedef long long int casadi_int;

int slq_lh(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
int slq_lh_work(casadi_int *a, casadi_int *r, casadi_int *iw, casadi_int *w);

/* Solve M y = b in place (M n x n, destroyed) by Gaussian elimination with partial pivoting. */
static int gauss_solve(int n, double *M, double *b) {
    for (int c = 0; c < n; ++c) {
        int piv = c;
        for (int r = c + 1; r < n; ++r)
            if (fabs(M[r * n + c]) > fabs(M[piv * n + c])) piv = r;
        if (!(fabs(M[piv * n + c]) > 0.0)) return -1;
        if (piv != c) {
            for (int j = 0; j < n; ++j) {
                double t = M[c * n + j]; M[c * n + j] = M[piv * n + j]; M[piv * n + j] = t;
            }
            double t = b[c]; b[c] = b[piv]; b[piv] = t;
        }
        for (int r = c + 1; r < n; ++r) {
            double f = M[r * n + c] / M[c * n + c];
            if (f == 0.0) continue;
            for (int j = c; j < n; ++j) M[r * n + j] -= f * M[c * n + j];
            b[r] -= f * b[c];
        }
    }
    for (int r = n - 1; r >= 0; --r) {
        double s = b[r];
        for (int j = r + 1; j < n; ++j) s -= M[r * n + j] * b[j];
        b[r] = s / M[r * n + r];
    }
    return 0;
}

/* At, qv: rows of the coefficient array (stride cs, offsets o_at, o_qv). lam: n x nx out. */
int slq_costate(int nx, int n, const double *t, const double *coef, int cs, int o_at, int o_qv,
                const double *gT, double *lam, double *info) {
    double *M = malloc(sizeof(double) * (nx * nx + nx));
    double *rhs = M + nx * nx;
    int rc = 0;
    memcpy(lam + (size_t)(n - 1) * nx, gT, sizeof(double) * nx);
    for (int k = n - 1; k > 0 && rc == 0; --k) {
        const double h = t[k] - t[k - 1];
        const double *Ak = coef + (size_t)k * cs + o_at, *Am = coef + (size_t)(k - 1) * cs + o_at;
        const double *qk = coef + (size_t)k * cs + o_qv, *qm = coef + (size_t)(k - 1) * cs + o_qv;
        const double *lk = lam + (size_t)k * nx;
        /* (I - h/2 Am^T) lam_{k-1} = lam_k + h/2 (Ak^T lam_k + qk + qm) */
        for (int j = 0; j < nx; ++j) {
            double s = 0.0;
            for (int i = 0; i < nx; ++i) s += Ak[i * nx + j] * lk[i];
            rhs[j] = lk[j] + 0.5 * h * (s + qk[j] + qm[j]);
        }
        for (int i = 0; i < nx; ++i)
            for (int j = 0; j < nx; ++j)
                M[i * nx + j] = (i == j ? 1.0 : 0.0) - 0.5 * h * Am[j * nx + i];
        if (gauss_solve(nx, M, rhs)) { rc = -1; info[0] = k - 1; break; }
        for (int j = 0; j < nx; ++j)
            if (!isfinite(rhs[j])) { rc = -1; info[0] = k - 1; }
        memcpy(lam + (size_t)(k - 1) * nx, rhs, sizeof(double) * nx);
    }
    free(M);
    return rc;
}

int slq_lh_all(int nx, int nu, int n1, int np, int n, const double *t, const double *x,
               const double *u, const double *p, const double *lam, const double *nu_m,
               double *out, double *info) {
    casadi_int a, r, iw, w;
    slq_lh_work(&a, &r, &iw, &w);
    casadi_int *iwb = malloc(sizeof(casadi_int) * (iw + 1));
    double *wb = malloc(sizeof(double) * (w + 1));
    const int nz = nx + nu, m1 = n1 > 0 ? n1 : 1;
    int rc = 0;
    (void)np;
    for (int k = 0; k < n; ++k) {
        const double *arg[6] = {x + (size_t)k * nx, u + (size_t)k * nu, t + k, p,
                                lam + (size_t)k * nx, nu_m + (size_t)k * m1};
        double *res[1] = {out + (size_t)k * nz * nz};
        slq_lh(arg, res, iwb, wb, 0);
        for (int i = 0; i < nz * nz; ++i)
            if (!isfinite(res[0][i])) { rc = -1; info[0] = k; break; }
        if (rc) break;
    }
    free(iwb);
    free(wb);
    return rc;
}
