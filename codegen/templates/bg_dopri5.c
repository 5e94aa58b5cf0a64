/* Dormand and Prince's 5(4) pair (Hairer, Norsett and Wanner, "Solving ODEs I", II.5) with the step control
 * of scipy's RK45: the co-simulation FMU's own integrator. The error of a step is the RMS norm of
 * err_i / (atol * scale_i + rtol * max(|x_i|, |x_new_i|)); a step whose rhs is not finite is rejected. */

typedef struct {
    double rtol, atol, max_step;
    double h;             /* the step size to try next (0: choose one) */
    long steps, rejected, rhs_calls;
    double *k[7], *x_new, *scale;
} bg_dopri;

static const double bg_dp_c[7] = {0.0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1.0, 1.0};
static const double bg_dp_a[7][6] = {
    {0},
    {1.0 / 5},
    {3.0 / 40, 9.0 / 40},
    {44.0 / 45, -56.0 / 15, 32.0 / 9},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
    {35.0 / 384, 0.0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84},
};
/* the 5th-order weights are the last row of a (first same as last); e = b5 - b4 */
static const double bg_dp_e[7] = {71.0 / 57600, 0.0, -71.0 / 16695, 71.0 / 1920, -17253.0 / 339200, 22.0 / 525,
                                  -1.0 / 40};

static int bg_finite(const double *v, int n)
{
    int i;
    for (i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* Advance x from t to t_end. 0: done; 1: the step size fell below round-off; 2: the rhs is not finite at
 * the start. k[0] holds f(t, x) on entry when have_f is set. */
static int bg_dopri_advance(bg_dopri *S, bg_model *M, double *t, double t_end, double *x, int have_f)
{
    const int n = BG_N_STATES;
    double **k = S->k;
    int i, j, s;
    if (!have_f) {
        bg_rhs(M, *t, x, k[0]);
        S->rhs_calls++;
    }
    if (!bg_finite(k[0], n)) return 2;
    if (S->h <= 0.0) { /* Hairer's starting step, as scipy's select_initial_step */
        double d0 = 0.0, d1 = 0.0, h0;
        for (i = 0; i < n; i++) {
            double sc = S->atol * S->scale[i] + S->rtol * fabs(x[i]);
            d0 += (x[i] / sc) * (x[i] / sc);
            d1 += (k[0][i] / sc) * (k[0][i] / sc);
        }
        d0 = sqrt(d0 / n);
        d1 = sqrt(d1 / n);
        h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
        S->h = fmin(h0, S->max_step);
    }
    while (*t < t_end) {
        double h = fmin(S->h, S->max_step), err = 0.0, factor;
        int last = 0;
        if (*t + 1.01 * h >= t_end) { /* the end, without leaving a sliver of round-off after it */
            h = t_end - *t;
            last = 1;
        }
        if (h < 10.0 * fabs(*t) * 2.220446049250313e-16 + 1e-300) return 1;
        for (s = 1; s < 7; s++) {
            for (i = 0; i < n; i++) {
                double v = x[i];
                for (j = 0; j < s; j++) v += h * bg_dp_a[s][j] * k[j][i];
                S->x_new[i] = v;
            }
            bg_rhs(M, *t + bg_dp_c[s] * h, S->x_new, k[s]);
        }
        S->rhs_calls += 6;
        if (bg_finite(k[6], n)) {
            for (i = 0; i < n; i++) {
                double e = 0.0, sc;
                for (s = 0; s < 7; s++) e += bg_dp_e[s] * k[s][i];
                sc = S->atol * S->scale[i] + S->rtol * fmax(fabs(x[i]), fabs(S->x_new[i]));
                e = h * e / sc;
                err += e * e;
            }
            err = sqrt(err / n);
        } else {
            err = INFINITY;
        }
        if (err <= 1.0) {
            double *swap;
            *t = last ? t_end : *t + h;
            for (i = 0; i < n; i++) x[i] = S->x_new[i];
            swap = k[0]; k[0] = k[6]; k[6] = swap; /* first same as last */
            factor = err == 0.0 ? 10.0 : fmin(10.0, 0.9 * pow(err, -0.2));
            if (!last || factor < 1.0) S->h = h * factor;
            S->steps++;
        } else {
            factor = isfinite(err) ? fmax(0.2, 0.9 * pow(err, -0.2)) : 0.2;
            S->h = h * factor;
            S->rejected++;
        }
    }
    return 0;
}
