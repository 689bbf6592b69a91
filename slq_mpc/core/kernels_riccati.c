/*
 * Part of the kernels translation unit: included by kernels.c, not compiled alone.
 * Backward Riccati sweep and the controller update at the nodes.
 */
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

/* The controller at a node with coefficients co and sweep state y = [S, s, se]:
 *   L = -W G - Ct,  l = -W (r + Bt s),  le = -W Bt se - et,  G = Pt + Bt S. */
static inline __attribute__((always_inline)) void controller(
        const int nx, const int nu, const double *co, const double *y, ric_ctx *c, double *L,
        double *l, double *le) {
    const double *Pt = co + CO_PT, *Bt = co + CO_BT, *Ct = co + CO_CT, *W = co + CO_W;
    const double *rv = co + CO_R, *et = co + CO_ET;
    const double *S = y, *s = y + nx * nx, *se = s + nx;
    double *G = c->G, *v1 = c->v1;
    memcpy(G, Pt, sizeof(double) * nu * nx);
    mm(nu, nx, nx, Bt, S, G, 1);
    mm(nu, nu, nx, W, G, L, 0);
    for (int i = 0; i < nu * nx; ++i) L[i] = -L[i] - Ct[i];
    memcpy(v1, rv, sizeof(double) * nu);
    mv(nu, nx, Bt, s, v1, 1);
    mv(nu, nu, W, v1, l, 0);
    mv(nu, nx, Bt, se, v1, 0);
    mv(nu, nu, W, v1, le, 0);
    for (int i = 0; i < nu; ++i) {
        l[i] = -l[i];
        le[i] = -le[i] - et[i];
    }
}

/*
 * Integrate the Riccati-like equations backward from tf (S = Qf, s = qf, se = 0) over the
 * nodes t[0..n-1], adaptively within each interval, and compute the controller at each node.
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
            rc = (method == METHOD_BS3 ? bs3 : dp5)(ric_rhs, &c, ny, -t[k + 1], -t[k], y, &hk,
                                                    rtol, atol, hmax, 1e-9 * (t[n - 1] - t[0]),
                                                    0, &tfail, &steps, ws);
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
        double *L = Lk + (size_t)k * nu * nx;
        controller(nx, nu, coef + (size_t)k * cs, y, &c, L, lk + (size_t)k * nu,
                   lek + (size_t)k * nu);
        if (!allfinite(nu * nx, L)) { rc = SLQ_E_NONFINITE; info[0] = k; break; }
    }
    info[1] = steps;
    free(buf);
    return rc;
}
