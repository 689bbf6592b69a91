/*
 * Part of the kernels translation unit: included by kernels.c, not compiled alone.
 * Adaptive integrators: Dormand-Prince 5(4) and Bogacki-Shampine 3(2), with FSAL.
 */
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
/* called after each accepted step with its end time and state; nonzero stops the integration */
typedef int (*step_cb)(void *ctx, double t, const double *y);

/* ---------------------------------------------------------------- the two methods' stages */
/* (e / (atol + rtol max(|y|, |ynew|)))^2: one term of the error norm */
static inline double scaled_square(double e, double y, double ynew, double rtol, double atol) {
    double sc = atol + rtol * fmax(fabs(y), fabs(ynew));
    return (e / sc) * (e / sc);
}
/* Dormand-Prince 5(4) step of size h from (t, y) with k[0 .. n) = f(t, y): the stages
 * k (7 n; k[6 n ..) = f(t + h, ynew), first same as last), the 5th-order solution ynew and
 * the sum of the squared scaled errors. */
static inline double dp5_stages(rhs_fn f, void *ctx, int n, double t, double h,
                                const double *y, double *k, double *ytmp, double *ynew,
                                double rtol, double atol) {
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
        err += scaled_square(e, y[i], ynew[i], rtol, atol);
    }
    return err;
}
/* Bogacki-Shampine 3(2) step, as dp5_stages with 4 stages (k[3 n ..) = f(t + h, ynew)). */
static inline double bs3_stages(rhs_fn f, void *ctx, int n, double t, double h,
                                const double *y, double *k, double *ytmp, double *ynew,
                                double rtol, double atol) {
    double *k1 = k, *k2 = k + n, *k3 = k + 2 * n, *k4 = k + 3 * n;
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
        err += scaled_square(e, y[i], ynew[i], rtol, atol);
    }
    return err;
}

/* ---------------------------------------------------------------- adaptive integration */
#define METHOD_DP5 0
#define METHOD_BS3 1
/*
 * One adaptive integration from t0 to t1 (t1 > t0) of dimension n with FSAL, by dp5_stages
 * or bs3_stages (method, a compile-time constant in each caller). Calls cb(ctx, t, y) after
 * each accepted step when given. *h_io is the step guess in/out; *nsteps (if given) counts
 * the accepted steps. ws: (stages + 2) n doubles. Returns 0 or an error code, the time in
 * *tfail. The step after an accepted one is h 0.9 err^-1/(q+1) (q the order of the
 * embedded error estimate), at most 5x and hmax; after a rejected one h 0.9 err^-1/q, at
 * least h / 5 and hmin.
 */
static inline __attribute__((always_inline)) int integrate(
        const int method, rhs_fn f, void *ctx, int n, double t0, double t1, double *y,
        double *h_io, double rtol, double atol, double hmax, double hmin, step_cb cb,
        double *tfail, int *nsteps, double *ws) {
    const int nk = method == METHOD_BS3 ? 4 : 7;
    const double grow = method == METHOD_BS3 ? -1.0 / 3 : -0.2;
    const double shrink = method == METHOD_BS3 ? -1.0 / 3 : -0.25;
    double *k = ws, *ytmp = ws + nk * n, *ynew = ytmp + n;
    double t = t0, h = *h_io;
    if (h > hmax) h = hmax;
    if (h <= 0) h = fmin(hmax, t1 - t0);
    f(ctx, t, y, k);
    int steps = 0;
    while (t < t1) {
        int last = 0;
        if (t + h >= t1 - 1e-12 * fabs(t1)) { h = t1 - t; last = 1; }
        double err = method == METHOD_BS3
            ? bs3_stages(f, ctx, n, t, h, y, k, ytmp, ynew, rtol, atol)
            : dp5_stages(f, ctx, n, t, h, y, k, ytmp, ynew, rtol, atol);
        err = sqrt(err / (n > 0 ? n : 1));
        if (!isfinite(err)) { *tfail = t; return SLQ_E_NONFINITE; }
        if (err <= 1.0 || h <= hmin) {
            t = last ? t1 : t + h;
            memcpy(y, ynew, sizeof(double) * n);
            memcpy(k, k + (nk - 1) * n, sizeof(double) * n); /* FSAL */
            ++steps;
            if (!allfinite(n, y)) { *tfail = t; return SLQ_E_NONFINITE; }
            if (cb) { int rc = cb(ctx, t, y); if (rc) { *tfail = t; return rc; } }
            double fac = err > 0 ? 0.9 * pow(err, grow) : 5.0;
            if (fac > 5.0) fac = 5.0;
            if (!last) *h_io = h;
            h *= fac;
            if (h > hmax) h = hmax;
        } else {
            double fac = 0.9 * pow(err, shrink);
            if (fac < 0.2) fac = 0.2;
            h *= fac;
            if (h < hmin) h = hmin;
        }
    }
    if (nsteps) *nsteps += steps;
    return 0;
}

/* Dormand-Prince 5(4) (ws: 9 n doubles), for the rollouts and the default backward pass */
static int dp5(rhs_fn f, void *ctx, int n, double t0, double t1, double *y, double *h_io,
               double rtol, double atol, double hmax, double hmin, step_cb cb, double *tfail,
               int *nsteps, double *ws) {
    return integrate(METHOD_DP5, f, ctx, n, t0, t1, y, h_io, rtol, atol, hmax, hmin, cb, tfail,
                     nsteps, ws);
}
/* Bogacki-Shampine 3(2) (3 evaluations per step, ws: 6 n doubles), for the backward pass at
 * loose receding-horizon tolerances */
static int bs3(rhs_fn f, void *ctx, int n, double t0, double t1, double *y, double *h_io,
               double rtol, double atol, double hmax, double hmin, step_cb cb, double *tfail,
               int *nsteps, double *ws) {
    return integrate(METHOD_BS3, f, ctx, n, t0, t1, y, h_io, rtol, atol, hmax, hmin, cb, tfail,
                     nsteps, ws);
}
