/* The compiled rhs a generated Python module can use in place of its own (bondgraph_runtime/ckernel.py): a
 * plain C interface around the generated kernel bondgraph_model.c. */
#include <stdlib.h>
#include <string.h>

#include "bondgraph_model.c"

#if defined(_WIN32)
#define BG_EXPORT __declspec(dllexport)
#else
#define BG_EXPORT __attribute__((visibility("default")))
#endif

/* the version of this interface */
BG_EXPORT int bondgraph_kernel_abi(void) { return 1; }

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
