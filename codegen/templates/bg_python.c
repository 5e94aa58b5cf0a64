/* The compiled rhs a generated Python module can use in place of its own (bondgraph_runtime/ckernel.py): a
 * plain C interface around the generated kernel bondgraph_model.c. */
#include <stdlib.h>
#include <string.h>

#define BG_SAMPLED_OUTPUTS
#include "bondgraph_model.c"

#if defined(_WIN32)
#define BG_EXPORT __declspec(dllexport)
#else
#define BG_EXPORT __attribute__((visibility("default")))
#endif

/* the version of this interface */
BG_EXPORT int bondgraph_kernel_abi(void) { return 2; }

/* states, scalar parameters, per-lane parameters */
BG_EXPORT void bondgraph_kernel_sizes(long *n)
{
    n[0] = BG_N_STATES;
    n[1] = BG_N_PARAMETERS;
    n[2] = BG_N_LANE_PARAMETERS;
}

/* a model with the default parameters (NULL when out of memory) */
BG_EXPORT void *bondgraph_kernel_new(void)
{
    bg_model *M = (bg_model *)calloc(1, sizeof(bg_model));
    if (!M) return NULL;
    memcpy(M->p, bg_parameter_defaults, sizeof(double) * BG_N_PARAMETERS);
    bg_lane_defaults(M);
    bg_constants(M);
    return M;
}

/* bind the parameters: p[BG_N_PARAMETERS], lp[BG_N_LANE_PARAMETERS] arrays the caller keeps alive */
BG_EXPORT void bondgraph_kernel_bind(void *model, const double *p, const double *const *lp)
{
    bg_model *M = (bg_model *)model;
    int k;
    memcpy(M->p, p, sizeof(double) * BG_N_PARAMETERS);
    for (k = 0; k < BG_N_LANE_PARAMETERS; k++) M->lp[k] = lp[k];
    bg_constants(M);
}

BG_EXPORT void bondgraph_kernel_rhs(void *model, double t, const double *x, double *dx)
{
    bg_rhs((bg_model *)model, t, x, dx);
}

BG_EXPORT void bondgraph_kernel_free(void *model) { free(model); }

/* how many numbers bondgraph_kernel_outputs writes per sample (< 0: the kernel cannot compute every output) */
BG_EXPORT long bondgraph_kernel_n_outputs(void) { return BG_N_SAMPLED; }

/* every time-varying output at m samples: t[m], x[m][BG_N_STATES] into y[m][bondgraph_kernel_n_outputs()] */
BG_EXPORT void bondgraph_kernel_outputs(void *model, long m, const double *t, const double *x, double *y)
{
    long k;
    if (BG_N_SAMPLED <= 0) return;
    for (k = 0; k < m; k++)
        bg_sampled_outputs((bg_model *)model, t[k], x + (size_t)k * BG_N_STATES, y + (size_t)k * BG_N_SAMPLED);
}

/* ---------------------------------------------------------------- what every solver below shares */

/* a solver seen through its step and its last step's interpolant */
typedef struct {
    void *solver;
    int (*step)(void *);
    void (*dense)(const void *, double, double *);
    const double *t, *t_bound, *y; /* its time, end and state, read after each step */
    int n;
} bg_stepper;

/* the last step's interpolant at ts[0..m-1], into out (n rows, m columns); 1 when out of memory */
static int bg_dense_columns(const bg_stepper *S, int m, const double *ts, double *out)
{
    double *y = (double *)malloc(sizeof(double) * S->n);
    int i, k;
    if (!y) return 1;
    for (k = 0; k < m; k++) {
        S->dense(S->solver, ts[k], y);
        for (i = 0; i < S->n; i++) out[(size_t)i * m + k] = y[i];
    }
    free(y);
    return 0;
}

/* at most max_steps steps, ended early at t_bound or once m rows are written: with ts (and out), the
 * interpolant at each sample ts[0..m-1] a step passes (sample k's state is row k of out); with out and t_out
 * but no ts, each step's end (its time in t_out[k], its state row k of out); with none of them, nothing.
 * m >= 1 with out. *steps and *rows: how many; returns the last step's code (0: accepted) */
static int bg_advance(const bg_stepper *S, long max_steps, long m, const double *ts, double *t_out, double *out,
                      long *steps, long *rows)
{
    int code = 0;
    *steps = *rows = 0;
    while (*steps < max_steps && *S->t < *S->t_bound) {
        code = S->step(S->solver);
        if (code != 0) break;
        ++*steps;
        if (ts != NULL)
            for (; *rows < m && ts[*rows] <= *S->t; ++*rows) S->dense(S->solver, ts[*rows], out + (size_t)*rows * S->n);
        else if (out != NULL) {
            t_out[*rows] = *S->t;
            memcpy(out + (size_t)*rows * S->n, S->y, sizeof(double) * S->n);
            ++*rows;
        }
        if (out != NULL && *rows >= m) break;
    }
    return code;
}

/* a solver's step, dense output, advance and free, for a solver type bg_NAME with fields t, t_bound, y, n
 * and functions bg_NAME_step (0: a step was accepted; 1: the step size fell below round-off), bg_NAME_dense
 * and bg_NAME_free; dense gives the last step's interpolant at ts[0..m-1] into out (n rows, m columns) and
 * returns 1 when out of memory; advance steps and samples as bg_advance */
#define BG_SOLVER_EXPORTS(NAME)                                                                                \
    BG_EXPORT int bondgraph_##NAME##_step(void *solver) { return bg_##NAME##_step((bg_##NAME *)solver); }    \
    static int bg_##NAME##_step_of(void *S) { return bg_##NAME##_step((bg_##NAME *)S); }                     \
    static void bg_##NAME##_dense_of(const void *S, double tau, double *y)                                   \
    {                                                                                                          \
        bg_##NAME##_dense((const bg_##NAME *)S, tau, y);                                                     \
    }                                                                                                          \
    static bg_stepper bg_##NAME##_stepper(void *solver)                                                      \
    {                                                                                                          \
        bg_##NAME *S = (bg_##NAME *)solver;                                                                  \
        bg_stepper view = {solver, bg_##NAME##_step_of, bg_##NAME##_dense_of, &S->t, &S->t_bound, S->y, S->n}; \
        return view;                                                                                           \
    }                                                                                                          \
    BG_EXPORT int bondgraph_##NAME##_dense(void *solver, int m, const double *ts, double *out)               \
    {                                                                                                          \
        const bg_stepper view = bg_##NAME##_stepper(solver);                                                 \
        return bg_dense_columns(&view, m, ts, out);                                                            \
    }                                                                                                          \
    BG_EXPORT int bondgraph_##NAME##_advance(void *solver, long max_steps, long m, const double *ts,         \
                                             double *t_out, double *out, long *counts)                       \
    {                                                                                                          \
        const bg_stepper view = bg_##NAME##_stepper(solver);                                                 \
        return bg_advance(&view, max_steps, m, ts, t_out, out, counts, counts + 1);                            \
    }                                                                                                          \
    BG_EXPORT void bondgraph_##NAME##_free(void *solver) { bg_##NAME##_free((bg_##NAME *)solver); }

/* ---------------------------------------------------------------- scipy's RK45 in C (bg_rk45.c) */
#include "bg_rk45.c"

BG_EXPORT void *bondgraph_rk45_new(void *model, double t0, const double *y0, double t_bound, double rtol,
                                   const double *atol, double max_step, double first_step)
{
    return bg_rk45_new((bg_model *)model, t0, y0, t_bound, rtol, atol, max_step, first_step, NULL, NULL);
}

/* info: t, t_old, rhs calls, steps, rejected steps, the next step size; y: the state */
BG_EXPORT void bondgraph_rk45_get(void *solver, double *info, double *y)
{
    const bg_rk45 *S = (const bg_rk45 *)solver;
    info[0] = S->t;
    info[1] = S->t_old;
    info[2] = (double)S->nfev;
    info[3] = (double)S->steps;
    info[4] = (double)S->rejected;
    info[5] = S->h_abs;
    memcpy(y, S->y, sizeof(double) * S->n);
}

BG_SOLVER_EXPORTS(rk45)

/* ---------------------------------------------------------------- Runge-Kutta-Chebyshev in C (bg_rkc.c) */
#include "bg_rkc.c"

BG_EXPORT void *bondgraph_rkc_new(void *model, double t0, const double *y0, double t_bound, double rtol,
                                  const double *atol, double max_step, double first_step, int norm_max)
{
    return bg_rkc_new((bg_model *)model, t0, y0, t_bound, rtol, atol, max_step, first_step, norm_max, NULL,
                      NULL);
}

/* info: t, t_old, rhs calls, steps, rejected steps, the next step size, spectral radius estimates, their rhs
 * calls, the most stages, the spectral radius; y: the state */
BG_EXPORT void bondgraph_rkc_get(void *solver, double *info, double *y)
{
    const bg_rkc *S = (const bg_rkc *)solver;
    info[0] = S->t;
    info[1] = S->t_old;
    info[2] = (double)S->nfev;
    info[3] = (double)S->steps;
    info[4] = (double)S->rejected;
    info[5] = S->h;
    info[6] = (double)S->n_spectral;
    info[7] = (double)S->nfev_spectral;
    info[8] = (double)S->most_stages;
    info[9] = S->rho;
    memcpy(y, S->y, sizeof(double) * S->n);
}

BG_SOLVER_EXPORTS(rkc)
