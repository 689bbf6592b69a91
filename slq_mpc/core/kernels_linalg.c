/*
 * Part of the kernels translation unit: included by kernels.c, not compiled alone.
 * Small dense linear algebra: register-blocked matrix products, Cholesky.
 */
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
