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
