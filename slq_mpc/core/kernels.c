/*
 * Constrained SLQ hot-path kernels, compiled together with the CasADi-generated
 * problem functions (slq_f, slq_lq, slq_ev, slq_g1, slq_phi, slq_g2) into one shared library
 * (codegen.compile_problem; the ctypes front end is compiled.py).
 *
 * This file holds what every part shares (the generated functions' declarations, return
 * codes, work areas, dimensions and coefficient offsets) and includes the parts:
 *   kernels_linalg.c       small dense linear algebra
 *   kernels_integrators.c  adaptive Dormand-Prince 5(4) and Bogacki-Shampine 3(2)
 *   kernels_rollout.c      policy, input projection, closed-loop rollout, node evaluations
 *   kernels_projection.c   constraint projection: Riccati coefficients (slq_project)
 *   kernels_riccati.c      backward Riccati sweep and controller update (slq_riccati)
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
int slq_g2(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
int slq_g2_work(casadi_int *a, casadi_int *r, casadi_int *iw, casadi_int *w);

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
    slq_g2_work(&a, &r, &iw, &w); if (iw > iwmax) iwmax = iw; if (w > wmax) wmax = w;
    if ((size_t)wmax + 1 > g_wsz) { free(g_w); g_wsz = wmax + 1; g_w = malloc(g_wsz * sizeof(double)); }
    if ((size_t)iwmax + 1 > g_iwsz) { free(g_iw); g_iwsz = iwmax + 1; g_iw = malloc(g_iwsz * sizeof(casadi_int)); }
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

/* 1 if all n entries of v are finite */
static int allfinite(int n, const double *v) {
    for (int i = 0; i < n; ++i) if (!isfinite(v[i])) return 0;
    return 1;
}

/* The kernels are split by concept into the files below, compiled as this one translation
 * unit so that the compiler sees (and inlines) them together, exactly as one file. */
#include "kernels_linalg.c"
#include "kernels_integrators.c"
#include "kernels_rollout.c"
#include "kernels_projection.c"
#include "kernels_riccati.c"
