/*
 * Part of the kernels translation unit: included by kernels.c, not compiled alone.
 * Constraint projection: the Riccati coefficients of the projected LQ problem.
 */
/* ---------------------------------------------------------------- constraint projection */
/* workspace of one node's projection */
typedef struct { double *Rc, *Ri, *RiDt, *M, *Dd, *tmp, *RCt, *Dt; } proj_ws;

/* The constraint part at one node: W = (I - D+ D) R^-1, Ct = D+ C, et = D+ e (zero without
 * state-input constraints). 0, SLQ_E_RNOTPD or SLQ_E_RANK with the failing pivot in *piv. */
static inline __attribute__((always_inline)) int project_constraints(
        const int nx, const int nu, int n1, const double *R, const double *C, const double *D,
        const double *e, double rank_tol, proj_ws *w, double *Ct, double *et, double *W,
        int *piv) {
    double *Rc = w->Rc, *Ri = w->Ri, *RiDt = w->RiDt, *M = w->M, *Dd = w->Dd, *tmp = w->tmp;
    double *Dt = w->Dt;
    /* R^-1 */
    memcpy(Rc, R, sizeof(double) * nu * nu);
    *piv = chol(nu, Rc, 1e-14);
    if (*piv) return SLQ_E_RNOTPD;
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
        *piv = chol(n1, M, rank_tol);
        if (*piv) return SLQ_E_RANK;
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
    return 0;
}

/* The projected state cost at one node: Qt = Q + Ct^T R Ct - P Ct - (P Ct)^T + rho F^T F
 * (symmetrized) and qt = q - Ct^T r + rho F^T h. */
static inline __attribute__((always_inline)) void projected_cost(
        const int nx, const int nu, int n1, int n2, double rho, const double *q,
        const double *r, const double *Q, const double *R, const double *P, const double *F,
        const double *h, const double *Ct, proj_ws *w, double *Qt, double *qv) {
    double *tmp = w->tmp, *RCt = w->RCt;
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
    memcpy(qv, q, sizeof(double) * nx);
    if (n1 > 0)
        for (int j = 0; j < nx; ++j) {
            double s = 0.0;
            for (int a = 0; a < nu; ++a) s += Ct[a * nx + j] * r[a];
            qv[j] -= s;
        }
    if (n2 > 0 && rho > 0)
        for (int j = 0; j < nx; ++j) {
            double s = 0.0;
            for (int a = 0; a < n2; ++a) s += F[a * nx + j] * h[a];
            qv[j] += rho * s;
        }
}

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
    proj_ws w;
    w.Rc = ws; w.Ri = w.Rc + nu * nu; w.RiDt = w.Ri + nu * nu; w.M = w.RiDt + nu * m1;
    w.Dd = w.M + m1 * m1; w.tmp = w.Dd + nu * m1; w.RCt = w.tmp + ntmp; w.Dt = w.RCt + nu * nx;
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
        int piv = 0;
        rc = project_constraints(nx, nu, n1, R, C, D, e, rank_tol, &w, Ct, et, W, &piv);
        if (rc) { info[0] = k; info[1] = piv; break; }
        /* At = A - B Ct */
        mm_unfused(nx, nu, nx, B, Ct, w.tmp);
        for (int i = 0; i < nx * nx; ++i) At[i] = A[i] - w.tmp[i];
        projected_cost(nx, nu, n1, n2, rho, q, r, Q, R, P, F, h, Ct, &w, Qt, qv);
        /* ce = Ct^T R et */
        memset(ce, 0, sizeof(double) * nx);
        if (n1 > 0) {
            double *Ret = w.tmp;
            mv(nu, nu, R, et, Ret, 0);
            mtv(nu, nx, Ct, Ret, ce, 0);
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
