/* scipy's RK45, step for step, in C: the Dormand-Prince 5(4) pair (Hairer, Norsett and Wanner, "Solving ODEs
 * I", II.5) with scipy.integrate.RK45's initial step, error norm, step control and quartic dense output, so that
 * the same rhs gives the same steps. It integrates the generated kernel's bg_rhs: the Co-Simulation FMU's
 * integrator, and simulate(method="RK45") of a module whose rhs is compiled. */

#include <float.h>
#include <stdlib.h>
#include <string.h>

static const double bg_rk_c[6] = {0.0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1.0};
static const double bg_rk_a[6][5] = {
    {0},
    {1.0 / 5},
    {3.0 / 40, 9.0 / 40},
    {44.0 / 45, -56.0 / 15, 32.0 / 9},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
};
static const double bg_rk_b[6] = {35.0 / 384, 0.0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84};
static const double bg_rk_e[7] = {-71.0 / 57600, 0.0, 71.0 / 16695, -71.0 / 1920, 17253.0 / 339200, -22.0 / 525,
                                  1.0 / 40};
/* the quartic dense output's coefficients (Shampine's, with the optimal c_6, as scipy's RK45.P) */
static const double bg_rk_p[7][4] = {
    {1.0, -8048581381.0 / 2820520608, 8663915743.0 / 2820520608, -12715105075.0 / 11282082432},
    {0.0, 0.0, 0.0, 0.0},
    {0.0, 131558114200.0 / 32700410799, -68118460800.0 / 10900136933, 87487479700.0 / 32700410799},
    {0.0, -1754552775.0 / 470086768, 14199869525.0 / 1410260304, -10690763975.0 / 1880347072},
    {0.0, 127303824393.0 / 49829197408, -318862633887.0 / 49829197408, 701980252875.0 / 199316789632},
    {0.0, -282668133.0 / 205662961, 2019193451.0 / 616988883, -1453857185.0 / 822651844},
    {0.0, 40617522.0 / 29380423, -110615467.0 / 29380423, 69997945.0 / 29380423},
};

typedef struct {
    bg_model *M;
    int n;
    double rtol, max_step, t_bound;
    double t, t_old, h_abs;
    long nfev, steps, rejected;
    double *atol, *y, *y_old, *f, *y_new, *work, *k[7];
    double *memory;
    void (*release)(void *); /* free, or the FMU environment's freeMemory */
} bg_rk45;

static double bg_rms(const double *v, int n)
{
    double s = 0.0;
    int i;
    for (i = 0; i < n; i++) s += v[i] * v[i];
    return sqrt(s) / sqrt((double)n);
}

/* out = sum of c[j] k[j] over the first ``terms`` stages (1 to 7), added up in the order of j from 0.0, as
 * scipy's dot; one sweep over the states, the stages' test hoisted out of the loop by the branch predictor */
static void bg_stage_sum(int n, int terms, const double *c, double *const *k, double *restrict out)
{
    const double *k0 = k[0], *k1 = k[1], *k2 = k[2], *k3 = k[3], *k4 = k[4], *k5 = k[5], *k6 = k[6];
    int i;
    for (i = 0; i < n; i++) {
        double v = 0.0;
        v += k0[i] * c[0];
        if (terms > 1) v += k1[i] * c[1];
        if (terms > 2) v += k2[i] * c[2];
        if (terms > 3) v += k3[i] * c[3];
        if (terms > 4) v += k4[i] * c[4];
        if (terms > 5) v += k5[i] * c[5];
        if (terms > 6) v += k6[i] * c[6];
        out[i] = v;
    }
}

static void bg_rk45_f(bg_rk45 *S, double t, const double *y, double *f)
{
    bg_rhs(S->M, t, y, f);
    S->nfev++;
}

/* scipy's select_initial_step (Hairer, Norsett and Wanner, II.4), for an error estimator of order 4 */
static double bg_rk45_first_step(bg_rk45 *S)
{
    const int n = S->n;
    double d0, d1, d2, h0, h1, interval = fabs(S->t_bound - S->t), best;
    int i;
    if (interval == 0.0) return 0.0;
    for (i = 0; i < n; i++) {
        S->work[i] = S->atol[i] + fabs(S->y[i]) * S->rtol; /* scale */
        S->y_new[i] = S->y[i] / S->work[i];
    }
    d0 = bg_rms(S->y_new, n);
    for (i = 0; i < n; i++) S->y_new[i] = S->f[i] / S->work[i];
    d1 = bg_rms(S->y_new, n);
    h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    h0 = fmin(h0, interval);
    for (i = 0; i < n; i++) S->y_new[i] = S->y[i] + h0 * S->f[i];
    bg_rk45_f(S, S->t + h0, S->y_new, S->k[1]);
    for (i = 0; i < n; i++) S->y_new[i] = (S->k[1][i] - S->f[i]) / S->work[i];
    d2 = bg_rms(S->y_new, n) / h0;
    if (d1 <= 1e-15 && d2 <= 1e-15) h1 = fmax(1e-6, h0 * 1e-3);
    else h1 = pow(0.01 / fmax(d1, d2), 1.0 / 5);
    best = fmin(100 * h0, h1);
    best = fmin(best, interval);
    return fmin(best, S->max_step);
}

/* a solver at (t0, y0) (NULL when out of memory); first_step > 0 is used as the first step; its memory from
 * alloc (zeroed, as calloc) and back to release, or calloc and free where either is NULL */
static bg_rk45 *bg_rk45_new(bg_model *M, double t0, const double *y0, double t_bound, double rtol,
                            const double *atol, double max_step, double first_step,
                            void *(*alloc)(size_t, size_t), void (*release)(void *))
{
    const int n = BG_N_STATES;
    bg_rk45 *S;
    int s;
    if (!alloc || !release) alloc = calloc, release = free;
    S = (bg_rk45 *)alloc(1, sizeof(bg_rk45));
    if (!S) return NULL;
    S->release = release;
    S->memory = (double *)alloc(14 * (size_t)n, sizeof(double));
    if (!S->memory) {
        release(S);
        return NULL;
    }
    S->atol = S->memory;
    S->y = S->memory + n;
    S->y_old = S->memory + 2 * n;
    S->f = S->memory + 3 * n;
    S->y_new = S->memory + 4 * n;
    S->work = S->memory + 5 * n;
    for (s = 0; s < 7; s++) S->k[s] = S->memory + (7 + s) * (size_t)n;
    S->M = M;
    S->n = n;
    S->rtol = rtol;
    S->max_step = max_step;
    S->t_bound = t_bound;
    S->t = S->t_old = t0;
    memcpy(S->atol, atol, sizeof(double) * n);
    memcpy(S->y, y0, sizeof(double) * n);
    bg_rk45_f(S, t0, S->y, S->f);
    S->h_abs = first_step > 0 ? first_step : bg_rk45_first_step(S);
    return S;
}

static void bg_rk45_free(bg_rk45 *S)
{
    if (!S) return;
    S->release(S->memory);
    S->release(S);
}

/* one accepted step, as scipy's RungeKutta._step_impl: 0, or 1 when the step size fell below 10 ulp of t */
static int bg_rk45_step(bg_rk45 *S)
{
    const int n = S->n;
    const double t = S->t;
    const double min_step = 10 * fabs(nextafter(t, INFINITY) - t);
    double h_abs = S->h_abs, h, t_new = t, error;
    int rejected = 0, i, s;
    double **k = S->k;
    if (S->h_abs > S->max_step) h_abs = S->max_step;
    else if (S->h_abs < min_step) h_abs = min_step;
    for (;;) {
        if (h_abs < min_step) return 1;
        h = h_abs;
        t_new = t + h;
        if (t_new - S->t_bound > 0) t_new = S->t_bound;
        h = t_new - t;
        h_abs = fabs(h);
        memcpy(k[0], S->f, sizeof(double) * n);
        for (s = 1; s < 6; s++) {
            bg_stage_sum(n, s, bg_rk_a[s], k, S->work);
            for (i = 0; i < n; i++) S->work[i] = S->y[i] + S->work[i] * h;
            bg_rk45_f(S, t + bg_rk_c[s] * h, S->work, k[s]);
        }
        bg_stage_sum(n, 6, bg_rk_b, k, S->y_new);
        for (i = 0; i < n; i++) S->y_new[i] = S->y[i] + h * S->y_new[i];
        bg_rk45_f(S, t + h, S->y_new, k[6]);
        bg_stage_sum(n, 7, bg_rk_e, k, S->work);
        for (i = 0; i < n; i++) {
            const double u = fabs(S->y[i]), v = fabs(S->y_new[i]);
            const double larger = (u > v || u != u) ? u : v; /* np.maximum: a NaN wins */
            S->work[i] = S->work[i] * h / (S->atol[i] + larger * S->rtol);
        }
        error = bg_rms(S->work, n);
        if (error < 1) {
            double factor = error == 0 ? 10.0 : fmin(10.0, 0.9 * pow(error, -0.2));
            if (rejected) factor = fmin(1.0, factor);
            h_abs *= factor;
            break;
        }
        h_abs *= fmax(0.2, 0.9 * pow(error, -0.2)); /* fmax: a non-finite error shrinks the step fivefold */
        rejected = 1;
        S->rejected++;
    }
    memcpy(S->y_old, S->y, sizeof(double) * n);
    memcpy(S->y, S->y_new, sizeof(double) * n);
    memcpy(S->f, k[6], sizeof(double) * n);
    S->t_old = t;
    S->t = t_new;
    S->h_abs = h_abs;
    S->steps++;
    return 0;
}

/* the last step's quartic interpolant at time tau, into y */
static void bg_rk45_dense(const bg_rk45 *S, double tau, double *y)
{
    const double h = S->t - S->t_old, x = (tau - S->t_old) / h;
    const double p[4] = {x, x * x, x * x * x, x * x * x * x};
    int i, j, r;
    for (i = 0; i < S->n; i++) {
        double v = 0.0;
        for (r = 0; r < 4; r++) {
            double q = 0.0;
            for (j = 0; j < 7; j++) q += S->k[j][i] * bg_rk_p[j][r];
            v += q * p[r];
        }
        y[i] = h * v + S->y_old[i];
    }
}
