/*
 * Part of the kernels translation unit: included by kernels.c, not compiled alone.
 * Forward pass: the policy, the input projection onto g1 = 0, the closed-loop rollout,
 * and the LQ approximation, cost and terminal evaluations at its nodes.
 */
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

/* ---------------------------------------------------------------- forward rollout */
typedef struct {
    dims_t d; policy_t pol; const double *p;
    double *tout, *xout, *uout; int nout, maxout;
    double *u; double viol2;
    int project; double *pw;   /* projection on/off, its workspace */
    int max_interval, cur_idx, in_idx;  /* node cap per policy interval (0: none), counter */
    const double *lam; double *g2v;  /* g2 multipliers on the policy nodes (or 0), g2 buffer */
    double rho;                      /* penalty of g2 in the augmented Lagrangian */
} roll_ctx;

/* lambda(t)' g2(x, t) + rho/2 |g2(x, t)|^2 with lambda linear between the policy nodes (the
 * interval that policy_eval located for t): the augmented-Lagrangian term of g2. */
static double multiplier_term(roll_ctx *c, double t, const double *x) {
    int n2 = c->d.n2, i = c->pol.idx;
    double w = (t - c->pol.t[i]) / (c->pol.t[i + 1] - c->pol.t[i]);
    if (w < 0.0) w = 0.0;
    if (w > 1.0) w = 1.0;
    const double *arg[3] = {x, &t, c->p};
    double *res[1] = {c->g2v};
    slq_g2(arg, res, g_iw, g_w, 0);
    const double *l0 = c->lam + (size_t)i * n2, *l1 = l0 + n2;
    double s = 0.0;
    for (int a = 0; a < n2; ++a)
        s += ((1 - w) * l0[a] + w * l1[a] + 0.5 * c->rho * c->g2v[a]) * c->g2v[a];
    return s;
}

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

/* Augmented closed-loop state y = [x, J_run, ISE(g1), ISE(g2)] (and the augmented-Lagrangian
 * term int lambda' g2 + rho/2 |g2|^2 dt when multipliers are given): the running cost, the
 * constraint ISEs and that term are integrated with the same error control as the state. */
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
    if (c->lam) dy[nx + 3] = multiplier_term(c, t, y);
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
 * lam (npol*n2, or 0): multipliers of g2 on the policy nodes, linear between them; with
 * them int lambda' g2 + rho/2 |g2|^2 dt is integrated as one more error-controlled state
 * (info[5]).
 * Returns the number of nodes or an error code; info[0] = failing time.
 */
int slq_rollout(int nx, int nu, int n1, int n2, int np,
                int npol, const double *pt, const double *puff, const double *pK,
                const double *lam, double rho, const double *p, double t0, const double *x0, double tf,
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
    c.lam = n2 > 0 ? lam : 0; c.rho = rho;
    int ny = nx + (c.lam ? 4 : 3);
    double *ws = malloc(sizeof(double) * (10 * ny + nu + n2 + 8));
    c.u = ws + 9 * ny;
    double *y = ws + 9 * ny + nu;
    c.g2v = y + ny;
    memcpy(y, x0, sizeof(double) * nx);
    y[nx] = y[nx + 1] = y[nx + 2] = 0.0;
    if (c.lam) y[nx + 3] = 0.0;
    double tfail = t0;
    int rc = roll_cb(&c, t0, y);
    double h = hmax;
    int steps = 0;
    if (rc == 0)
        rc = dp5(roll_rhs, &c, ny, t0, tf, y, &h, rtol, atol, hmax, hmin, roll_cb, &tfail,
                 &steps, ws);
    info[0] = tfail;
    info[1] = y[nx]; info[2] = y[nx + 1]; info[3] = y[nx + 2]; info[4] = sqrt(c.viol2);
    info[5] = c.lam ? y[nx + 3] : 0.0;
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
