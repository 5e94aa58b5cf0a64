/* The damped second-order Runge-Kutta-Chebyshev method (Sommeijer, Shampine and Verwer, "RKC: an explicit
 * solver for parabolic PDEs", 1998) in C, step for step as bondgraph_runtime/rkc.py: the same stage count,
 * error estimate, step controller, power iteration and cubic Hermite dense output, so that the same rhs gives
 * the same steps. It integrates the generated kernel's bg_rhs: simulate(method="RKC") of a module whose rhs
 * is compiled. */

#include <float.h>
#include <stdlib.h>
#include <string.h>

#define BG_RKC_DAMPING (2.0 / 13.0)
#define BG_RKC_MAX_STAGES 250
#define BG_RKC_RHO_SAFETY 1.2
#define BG_RKC_RHO_EVERY 25
#define BG_RKC_POWER_ITERATIONS 50
#define BG_RKC_POWER_TOLERANCE 0.01

typedef struct {
    bg_model *M;
    int n, norm_max, stages;
    double rtol, max_step, t_bound;
    double t, t_old, h, rho, h_previous, error_previous;
    int have_previous, since, have_direction;
    long nfev, steps, rejected, n_spectral, nfev_spectral, most_stages;
    /* the recurrence of ``stages`` stages (index 0..stages), as rkc_coefficients */
    double mu[BG_RKC_MAX_STAGES + 1], nu[BG_RKC_MAX_STAGES + 1], mu_tilde[BG_RKC_MAX_STAGES + 1];
    double gamma_tilde[BG_RKC_MAX_STAGES + 1], c[BG_RKC_MAX_STAGES + 1];
    double *atol, *y, *y_old, *f, *f_old, *y_new, *f_new, *hf0, *a, *b, *work, *direction;
    double *memory;
    void (*release)(void *); /* free, or the FMU environment's freeMemory */
} bg_rkc;

static void bg_rkc_f(bg_rkc *S, double t, const double *y, double *f)
{
    bg_rhs(S->M, t, y, f);
    S->nfev++;
}

static double bg_rkc_norm2(const double *v, int n)
{
    double s = 0.0;
    int i;
    for (i = 0; i < n; i++) s += v[i] * v[i];
    return sqrt(s);
}

/* the max or rms norm of v[i] / w[i]; NaN when any entry is NaN */
static double bg_rkc_scaled_norm(const bg_rkc *S, const double *v, const double *w)
{
    double s = 0.0;
    int i;
    if (S->norm_max) {
        for (i = 0; i < S->n; i++) {
            const double e = fabs(v[i] / w[i]);
            if (e != e) return e;
            if (e > s) s = e;
        }
        return s;
    }
    for (i = 0; i < S->n; i++) s += (v[i] / w[i]) * (v[i] / w[i]);
    return sqrt(s / S->n);
}

static void bg_rkc_coefficients(bg_rkc *S, int s)
{
    double t[BG_RKC_MAX_STAGES + 1], dt[BG_RKC_MAX_STAGES + 1], d2t[BG_RKC_MAX_STAGES + 1];
    double b[BG_RKC_MAX_STAGES + 1], a[BG_RKC_MAX_STAGES + 1], w0, w1;
    int j;
    if (S->stages == s) return;
    w0 = 1.0 + BG_RKC_DAMPING / ((double)s * s);
    memset(t, 0, sizeof t);
    memset(dt, 0, sizeof dt);
    memset(d2t, 0, sizeof d2t);
    t[0] = 1.0;
    t[1] = w0;
    dt[1] = 1.0;
    for (j = 2; j <= s; j++) {
        t[j] = 2.0 * w0 * t[j - 1] - t[j - 2];
        dt[j] = 2.0 * t[j - 1] + 2.0 * w0 * dt[j - 1] - dt[j - 2];
        d2t[j] = 4.0 * dt[j - 1] + 2.0 * w0 * d2t[j - 1] - d2t[j - 2];
    }
    w1 = dt[s] / d2t[s];
    for (j = 2; j <= s; j++) b[j] = d2t[j] / (dt[j] * dt[j]);
    b[0] = b[1] = b[2];
    for (j = 0; j <= s; j++) a[j] = 1.0 - b[j] * t[j];
    memset(S->mu, 0, sizeof S->mu);
    memset(S->nu, 0, sizeof S->nu);
    memset(S->mu_tilde, 0, sizeof S->mu_tilde);
    memset(S->gamma_tilde, 0, sizeof S->gamma_tilde);
    memset(S->c, 0, sizeof S->c);
    S->mu_tilde[1] = b[1] * w1;
    S->c[1] = S->mu_tilde[1];
    for (j = 2; j <= s; j++) {
        S->mu[j] = 2.0 * b[j] * w0 / b[j - 1];
        S->nu[j] = -b[j] / b[j - 2];
        S->mu_tilde[j] = 2.0 * b[j] * w1 / b[j - 1];
        S->gamma_tilde[j] = -a[j - 1] * S->mu_tilde[j];
        S->c[j] = S->mu[j] * S->c[j - 1] + S->nu[j] * S->c[j - 2] + S->mu_tilde[j] + S->gamma_tilde[j];
    }
    S->stages = s;
}

static int bg_rkc_stages(double h, double rho)
{
    const double root = sqrt(1.0 + 1.54 * h * rho);
    const int s = root < BG_RKC_MAX_STAGES ? 1 + (int)root : BG_RKC_MAX_STAGES;
    return s < 2 ? 2 : (s > BG_RKC_MAX_STAGES ? BG_RKC_MAX_STAGES : s);
}

/* rkc.py's rkc_stage_cap */
static double bg_rkc_stage_cap(double rho)
{
    return 0.99 * ((double)BG_RKC_MAX_STAGES * BG_RKC_MAX_STAGES - 1.0) / (1.54 * rho);
}

/* rkc.py's rkc_start_vector */
static void bg_rkc_start_vector(double *v, int n, int shift)
{
    int i;
    for (i = 0; i < n; i++) v[i] = fmod((double)(i + shift) * 0.6180339887498949, 1.0) - 0.5;
}

/* the nonlinear power iteration of rkc.py's _estimate_radius, about (t, y) with f = f(t, y); NaN when rhs is
 * never finite there */
static double bg_rkc_radius(bg_rkc *S, double t, const double *y, const double *f)
{
    const int n = S->n;
    double *v = S->direction, *probe = S->work, *difference = S->b;
    double size, y_norm, radius, estimate = 0.0, largest = 0.0, previous, length;
    const double small = sqrt(DBL_EPSILON);
    int i, iteration, converged = 0, seen = 0;
    if (!S->have_direction) bg_rkc_start_vector(v, n, 0);
    size = bg_rkc_norm2(v, n);
    y_norm = bg_rkc_norm2(y, n);
    radius = y_norm > 0.0 ? y_norm * small : small;
    for (i = 0; i < n; i++) v[i] = v[i] * (radius / size);
    for (iteration = 0; iteration < BG_RKC_POWER_ITERATIONS; iteration++) {
        for (i = 0; i < n; i++) probe[i] = y[i] + v[i];
        bg_rkc_f(S, t, probe, difference);
        for (i = 0; i < n; i++) difference[i] = difference[i] - f[i];
        S->nfev_spectral++;
        length = bg_rkc_norm2(difference, n);
        if (isfinite(length)) {
            previous = estimate;
            estimate = length / radius;
            seen = 1;
            if (estimate > largest) largest = estimate;
            if (iteration >= 1 && fabs(estimate - previous) <= BG_RKC_POWER_TOLERANCE * estimate) {
                converged = 1;
                break;
            }
        }
        if (length == 0.0 || !isfinite(length)) { /* a direction f does not see: try another one */
            bg_rkc_start_vector(difference, n, iteration + 1);
            length = bg_rkc_norm2(difference, n);
        }
        for (i = 0; i < n; i++) v[i] = difference[i] * (radius / length);
    }
    S->have_direction = 1;
    S->n_spectral++;
    S->since = 0;
    if (!seen) return NAN;
    if (!converged) estimate = largest;
    return BG_RKC_RHO_SAFETY * (estimate > 1e-300 ? estimate : 1e-300);
}

/* rkc.py's _first_step */
static double bg_rkc_first_step(bg_rkc *S)
{
    const int n = S->n;
    double h = fmin(fmin(S->max_step, S->t_bound - S->t), 1.0 / S->rho), curvature;
    const double min_step = 10 * fabs(nextafter(S->t, INFINITY) - S->t);
    int i;
    if (h < min_step) h = min_step;
    for (i = 0; i < n; i++) S->a[i] = S->y[i] + h * S->f[i];
    bg_rkc_f(S, S->t + h, S->a, S->b);
    for (i = 0; i < n; i++) {
        S->work[i] = S->atol[i] + S->rtol * fabs(S->y[i]);
        S->b[i] = S->b[i] - S->f[i];
    }
    curvature = bg_rkc_scaled_norm(S, S->b, S->work) / h;
    if (curvature > 0.0 && isfinite(curvature)) h = fmin(h, sqrt(0.2 / curvature));
    return h;
}

/* a solver at (t0, y0) (NULL when out of memory); first_step > 0 is used as the first step; its memory from
 * alloc (zeroed, as calloc) and back to release, or calloc and free where either is NULL */
static bg_rkc *bg_rkc_new(bg_model *M, double t0, const double *y0, double t_bound, double rtol,
                          const double *atol, double max_step, double first_step, int norm_max,
                          void *(*alloc)(size_t, size_t), void (*release)(void *))
{
    const int n = BG_N_STATES;
    bg_rkc *S;
    double **slots[12];
    int k;
    if (!alloc || !release) alloc = calloc, release = free;
    S = (bg_rkc *)alloc(1, sizeof(bg_rkc));
    if (!S) return NULL;
    S->release = release;
    S->memory = (double *)alloc(12 * (size_t)n, sizeof(double));
    if (!S->memory) {
        release(S);
        return NULL;
    }
    slots[0] = &S->atol, slots[1] = &S->y, slots[2] = &S->y_old, slots[3] = &S->f, slots[4] = &S->f_old;
    slots[5] = &S->y_new, slots[6] = &S->f_new, slots[7] = &S->hf0, slots[8] = &S->a, slots[9] = &S->b;
    slots[10] = &S->work, slots[11] = &S->direction;
    for (k = 0; k < 12; k++) *slots[k] = S->memory + (size_t)k * n;
    S->M = M;
    S->n = n;
    S->norm_max = norm_max;
    S->rtol = rtol;
    S->max_step = max_step;
    S->t_bound = t_bound;
    S->t = S->t_old = t0;
    memcpy(S->atol, atol, sizeof(double) * n);
    memcpy(S->y, y0, sizeof(double) * n);
    bg_rkc_f(S, t0, S->y, S->f);
    S->rho = bg_rkc_radius(S, t0, S->y, S->f); /* NaN: the caller refuses the start (native.py) */
    if (isfinite(S->rho)) S->h = first_step > 0 ? first_step : bg_rkc_first_step(S);
    return S;
}

static void bg_rkc_free(bg_rkc *S)
{
    if (!S) return;
    S->release(S->memory);
    S->release(S);
}

/* the state after one step of s stages from (t, y, f), into y_new, as rkc.py's _stage_sweep: the recurrence on
 * the increments D_j = Y_j - y, which rotate through a, b and y_old; the stage's state y + D_j sits in f_old
 * and its rate in work (the last step's dense output is spent once a new step starts) */
static void bg_rkc_sweep(bg_rkc *S, double t, double h, int s)
{
    const int n = S->n;
    double *const spare[3] = {S->a, S->b, S->y_old};
    double *before = NULL, *last = spare[0], *f_last = S->work, *probe = S->f_old;
    int i, j, k;
    bg_rkc_coefficients(S, s);
    for (i = 0; i < n; i++) {
        S->hf0[i] = h * S->f[i];
        last[i] = S->mu_tilde[1] * S->hf0[i];
    }
    for (j = 2; j <= s; j++) {
        const double mu = S->mu[j], nu = S->nu[j], step = S->mu_tilde[j] * h, gamma = S->gamma_tilde[j];
        double *target = NULL;
        for (k = 0; k < 3; k++)
            if (spare[k] != before && spare[k] != last) {
                target = spare[k];
                break;
            }
        for (i = 0; i < n; i++) probe[i] = S->y[i] + last[i];
        bg_rkc_f(S, t + S->c[j - 1] * h, probe, f_last);
        if (before == NULL) /* D_0 = 0 */
            for (i = 0; i < n; i++) target[i] = mu * last[i] + nu * 0.0 + step * f_last[i] + gamma * S->hf0[i];
        else
            for (i = 0; i < n; i++)
                target[i] = mu * last[i] + nu * before[i] + step * f_last[i] + gamma * S->hf0[i];
        before = last;
        last = target;
    }
    for (i = 0; i < n; i++) S->y_new[i] = S->y[i] + last[i];
}

/* one accepted step, as rkc.py's RKC._step_impl: 0; 1 when the step size fell below 10 ulp of t; 2 when rhs
 * is not finite about the state (no spectral radius) */
static int bg_rkc_step(bg_rkc *S)
{
    const int n = S->n;
    const double t = S->t;
    const double min_step = 10 * fabs(nextafter(t, INFINITY) - t);
    double h, t_new, error, factor;
    int rejected = 0, i, s;
    for (;;) {
        if (S->since >= BG_RKC_RHO_EVERY) {
            const double radius = bg_rkc_radius(S, t, S->y, S->f);
            if (!isfinite(radius)) return 2;
            S->rho = radius;
        }
        h = fmin(fmin(S->h, S->max_step), bg_rkc_stage_cap(S->rho));
        if (!rejected) {
            if (h < min_step) h = min_step; /* as scipy's: a remnant of a few ulps is still a step */
        } else if (h < min_step)
            return 1;
        t_new = t + h;
        if (t_new > S->t_bound) t_new = S->t_bound;
        h = t_new - t; /* the step's end lands on t_bound exactly */
        s = bg_rkc_stages(h, S->rho);
        if (s > S->most_stages) S->most_stages = s;
        bg_rkc_sweep(S, t, h, s);
        bg_rkc_f(S, t_new, S->y_new, S->f_new);
        for (i = 0; i < n; i++) {
            const double u = fabs(S->y[i]), v = fabs(S->y_new[i]);
            const double larger = (u > v || u != u) ? u : v; /* np.maximum: a NaN wins */
            S->a[i] = 0.8 * (S->y[i] - S->y_new[i]) + 0.4 * h * (S->f[i] + S->f_new[i]);
            S->work[i] = S->atol[i] + S->rtol * larger;
        }
        error = bg_rkc_scaled_norm(S, S->a, S->work);
        if (error <= 1.0 && isfinite(error)) break;
        S->rejected++;
        rejected = 1;
        S->h = h * (!isfinite(error) ? 0.1 : fmax(0.1, 0.8 * pow(error, -1.0 / 3.0)));
        if (S->since > 0) S->since = BG_RKC_RHO_EVERY;
    }
    S->since++;
    if (error == 0.0) factor = 10.0;
    else if (!S->have_previous || S->error_previous == 0.0) factor = 0.8 * pow(error, -1.0 / 3.0);
    else factor = 0.8 * (h / S->h_previous) * pow(S->error_previous, 1.0 / 3.0) / pow(error, 2.0 / 3.0);
    factor = fmin(10.0, fmax(0.1, factor));
    if (rejected) factor = fmin(1.0, factor);
    S->have_previous = 1;
    S->h_previous = h;
    S->error_previous = error;
    S->h = h * factor;
    memcpy(S->y_old, S->y, sizeof(double) * n);
    memcpy(S->f_old, S->f, sizeof(double) * n);
    memcpy(S->y, S->y_new, sizeof(double) * n);
    memcpy(S->f, S->f_new, sizeof(double) * n);
    S->t_old = t;
    S->t = t_new;
    S->steps++;
    return 0;
}

/* the last step's cubic Hermite interpolant at time tau, into y (rkc.py's HermiteStep: y_old plus the
 * increment) */
static void bg_rkc_dense(const bg_rkc *S, double tau, double *y)
{
    const double hs = S->t - S->t_old, s = (tau - S->t_old) / hs, s2 = s * s, s3 = s * s * s;
    const double c_f0 = s3 - 2 * s2 + s, c_y1 = 3 * s2 - 2 * s3, c_f1 = s3 - s2;
    int i;
    for (i = 0; i < S->n; i++)
        y[i] = S->y_old[i] + (c_y1 * (S->y[i] - S->y_old[i]) + c_f0 * (hs * S->f_old[i]) + c_f1 * (hs * S->f[i]));
}
