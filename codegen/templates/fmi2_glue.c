/* The FMI 2.0 interface of a bondgraph FMU, for Model Exchange and Co-Simulation alike, around the
 * generated kernel bondgraph_model.c (bg_model, bg_check, bg_constants, bg_rhs, bg_outputs, bg_atol_scale).
 *
 * Value references: the states [0, N), their derivatives [N, 2N), the parameters [2N, 2N + P), the outputs
 * after them, then the co-simulation integrator's rtol, atol and max_step. */
#include <float.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_types.h"
#include "fmi2_config.h"
#include "bondgraph_model.c"

/* the Co-Simulation integrator, as the scene's C-kernel settings choose it (fmi2_config.h): RKC, or RK45 */
#if BG_CS_RKC
#include "bg_rkc.c"
typedef bg_rkc bg_cs_solver;
#define bg_cs_new(M, t, y, t_bound, rtol, atol, max_step, alloc, release) \
    bg_rkc_new(M, t, y, t_bound, rtol, atol, max_step, 0.0, 1, alloc, release)
#define bg_cs_step bg_rkc_step
#define bg_cs_free bg_rkc_free
#define bg_cs_started(R) isfinite((R)->rho) /* RKC's first spectral radius estimate */
#else
#include "bg_rk45.c"
typedef bg_rk45 bg_cs_solver;
#define bg_cs_new(M, t, y, t_bound, rtol, atol, max_step, alloc, release) \
    bg_rk45_new(M, t, y, t_bound, rtol, atol, max_step, 0.0, alloc, release)
#define bg_cs_step bg_rk45_step
#define bg_cs_free bg_rk45_free
#define bg_cs_started(R) 1
#endif

#define BG_VR_DER BG_N_STATES
#define BG_VR_PAR (2 * BG_N_STATES)
#define BG_VR_OUT (BG_VR_PAR + BG_N_PARAMETERS)
#define BG_VR_SOLVER (BG_VR_OUT + BG_N_OUTPUTS)
#define BG_N_VR (BG_VR_SOLVER + 3)

typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    fmi2Type type;
    int logging, initialised, terminated;
    double t;
    double x[BG_N_STATES], dx[BG_N_STATES], y[BG_N_OUTPUTS > 0 ? BG_N_OUTPUTS : 1];
    int dx_valid, y_valid;
    bg_model *M;
    double rtol, atol, max_step; /* the Co-Simulation integrator's settings */
    bg_cs_solver *R;             /* its state between steps (NULL: start afresh at the next step) */
    double *work;                /* each state's absolute tolerance */
} bg_instance;

static void bg_log(bg_instance *c, fmi2Status status, const char *category, const char *message)
{
    if (c && c->cb.logger && (status >= fmi2Error || c->logging))
        c->cb.logger(c->cb.componentEnvironment, c->name, status, category, "%s", message);
}

/* the environment's allocateMemory and freeMemory where it gives both, else calloc and free: the same pair
 * the integrators take (bg_rk45_new, bg_rkc_new) */
static int bg_own_memory(const bg_instance *c) { return c->cb.allocateMemory && c->cb.freeMemory; }

static void *bg_alloc(bg_instance *c, size_t n, size_t size)
{
    return bg_own_memory(c) ? c->cb.allocateMemory(n, size) : calloc(n, size);
}

static void bg_free(bg_instance *c, void *p)
{
    if (!p) return;
    if (bg_own_memory(c)) c->cb.freeMemory(p);
    else free(p);
}

static void bg_invalidate(bg_instance *c)
{
    c->dx_valid = c->y_valid = 0;
}

/* the integrator starts afresh at the next step (the states, parameters or settings changed) */
static void bg_restart(bg_instance *c)
{
    bg_cs_free(c->R);
    c->R = NULL;
}

static void bg_reset_values(bg_instance *c)
{
    memcpy(c->M->p, bg_parameter_defaults, sizeof(double) * BG_N_PARAMETERS);
    bg_lane_defaults(c->M);
    memcpy(c->x, bg_x0, sizeof(double) * BG_N_STATES);
    c->rtol = BG_CS_RTOL;
    c->atol = BG_CS_ATOL;
    c->max_step = BG_CS_MAX_STEP;
    bg_restart(c);
    c->t = 0.0;
    c->initialised = c->terminated = 0;
    bg_constants(c->M);
    bg_invalidate(c);
}

static void bg_derivatives(bg_instance *c)
{
    if (!c->dx_valid) {
        bg_rhs(c->M, c->t, c->x, c->dx);
        c->dx_valid = 1;
    }
}

static void bg_output_values(bg_instance *c)
{
    if (!c->y_valid) {
        bg_outputs(c->M, c->t, c->x, c->y);
        c->y_valid = 1;
    }
}

FMI2_EXPORT const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_EXPORT const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    (void)n; (void)cats;
    ((bg_instance *)c)->logging = on;
    return fmi2OK;
}

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                                          const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                                          fmi2Boolean logging)
{
    bg_instance *c;
    bg_instance probe;
    (void)resources; (void)visible;
    if (!functions || !name) return NULL;
    memcpy((void *)&probe.cb, functions, sizeof(fmi2CallbackFunctions));
    probe.name = (char *)name;
    probe.logging = 1;
    if (!guid || strcmp(guid, BG_GUID) != 0) {
        bg_log(&probe, fmi2Error, "logStatusError", "the GUID does not match this FMU's modelDescription.xml");
        return NULL;
    }
    if (type != BG_FMI_TYPE) {
        bg_log(&probe, fmi2Error, "logStatusError", BG_FMI_TYPE == fmi2CoSimulation
               ? "this FMU was exported for Co-Simulation (bondgraph export-fmu --fmi-type model-exchange makes one "
                 "for Model Exchange)"
               : "this FMU was exported for Model Exchange (bondgraph export-fmu --fmi-type co-simulation makes one "
                 "for Co-Simulation)");
        return NULL;
    }
    c = (bg_instance *)bg_alloc(&probe, 1, sizeof(bg_instance));
    if (!c) return NULL;
    memcpy((void *)&c->cb, functions, sizeof(fmi2CallbackFunctions));
    c->type = type;
    c->logging = logging;
    c->name = (char *)bg_alloc(c, strlen(name) + 1, 1);
    c->M = (bg_model *)bg_alloc(c, 1, sizeof(bg_model));
    c->work = (double *)bg_alloc(c, (size_t)BG_N_STATES, sizeof(double));
    if (!c->name || !c->M || !c->work) {
        bg_log(&probe, fmi2Error, "logStatusError", "out of memory");
        bg_free(c, c->name); bg_free(c, c->M); bg_free(c, c->work); bg_free(c, c);
        return NULL;
    }
    strcpy(c->name, name);
    bg_reset_values(c);
    return c;
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component comp)
{
    bg_instance *c = (bg_instance *)comp;
    if (!c) return;
    bg_restart(c);
    bg_free(c, c->work);
    bg_free(c, c->M);
    bg_free(c, c->name);
    bg_free(c, c);
}

FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tolerance_defined, fmi2Real tolerance,
                                           fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop)
{
    bg_instance *c = (bg_instance *)comp;
    (void)stop_defined; (void)stop;
    if (tolerance_defined && tolerance > 0) c->rtol = tolerance;
    c->t = start;
    bg_invalidate(c);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component comp)
{
    (void)comp;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    bg_instance *c = (bg_instance *)comp;
    const char *problem = bg_check(c->M);
    if (problem) {
        bg_log(c, fmi2Error, "logStatusError", problem);
        return fmi2Error;
    }
    bg_constants(c->M);
    c->initialised = 1;
    bg_restart(c);
    bg_invalidate(c);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component comp)
{
    ((bg_instance *)comp)->terminated = 1;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component comp)
{
    bg_reset_values((bg_instance *)comp);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    bg_instance *c = (bg_instance *)comp;
    size_t k;
    for (k = 0; k < nvr; k++) {
        unsigned int r = vr[k];
        if (r < BG_VR_DER) {
            value[k] = c->x[r];
        } else if (r < BG_VR_PAR) {
            bg_derivatives(c);
            value[k] = c->dx[r - BG_VR_DER];
        } else if (r < BG_VR_OUT) {
            value[k] = c->M->p[r - BG_VR_PAR];
        } else if (r < BG_VR_SOLVER) {
            bg_output_values(c);
            value[k] = c->y[r - BG_VR_OUT];
        } else if (r < BG_N_VR) {
            value[k] = r == BG_VR_SOLVER ? c->rtol : (r == BG_VR_SOLVER + 1 ? c->atol : c->max_step);
        } else {
            bg_log(c, fmi2Error, "logStatusError", "fmi2GetReal: unknown value reference");
            return fmi2Error;
        }
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[])
{
    bg_instance *c = (bg_instance *)comp;
    size_t k;
    int parameters = 0;
    double before[BG_N_PARAMETERS > 0 ? BG_N_PARAMETERS : 1];
    memcpy(before, c->M->p, sizeof(double) * BG_N_PARAMETERS); /* restored when the new values are refused */
    for (k = 0; k < nvr; k++) {
        unsigned int r = vr[k];
        if (r < BG_VR_DER) {
            c->x[r] = value[k];
            bg_restart(c);
        } else if (r >= BG_VR_PAR && r < BG_VR_OUT) {
            c->M->p[r - BG_VR_PAR] = value[k];
            parameters = 1;
        } else if (r >= BG_VR_SOLVER && r < BG_N_VR) {
            if (!(value[k] > 0)) {
                bg_log(c, fmi2Error, "logStatusError", "the integrator's rtol, atol and max_step must be > 0");
                return fmi2Error;
            }
            if (r == BG_VR_SOLVER) c->rtol = value[k];
            else if (r == BG_VR_SOLVER + 1) c->atol = value[k];
            else c->max_step = value[k];
            bg_restart(c);
        } else {
            memcpy(c->M->p, before, sizeof(double) * BG_N_PARAMETERS);
            bg_log(c, fmi2Error, "logStatusError", "fmi2SetReal: the value reference is not settable");
            return fmi2Error;
        }
    }
    if (parameters && c->initialised) {
        const char *problem = bg_check(c->M);
        if (problem) {
            memcpy(c->M->p, before, sizeof(double) * BG_N_PARAMETERS);
            bg_log(c, fmi2Error, "logStatusError", problem);
            return fmi2Error;
        }
    }
    if (parameters) {
        bg_constants(c->M);
        bg_restart(c);
    }
    bg_invalidate(c);
    return fmi2OK;
}

/* no integer, boolean or string variables */
static fmi2Status bg_none(bg_instance *c, size_t nvr)
{
    if (nvr == 0) return fmi2OK;
    bg_log(c, fmi2Error, "logStatusError", "this FMU has only Real variables");
    return fmi2Error;
}

FMI2_EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer v[])
{ (void)vr; (void)v; return bg_none((bg_instance *)c, nvr); }
FMI2_EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean v[])
{ (void)vr; (void)v; return bg_none((bg_instance *)c, nvr); }
FMI2_EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String v[])
{ (void)vr; (void)v; return bg_none((bg_instance *)c, nvr); }
FMI2_EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Integer v[])
{ (void)vr; (void)v; return bg_none((bg_instance *)c, nvr); }
FMI2_EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Boolean v[])
{ (void)vr; (void)v; return bg_none((bg_instance *)c, nvr); }
FMI2_EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String v[])
{ (void)vr; (void)v; return bg_none((bg_instance *)c, nvr); }

/* FMU states, their serialisation and directional derivatives are not offered (canGetAndSetFMUstate and
 * providesDirectionalDerivative are false in modelDescription.xml) */
static fmi2Status bg_unsupported(fmi2Component c, const char *what)
{
    bg_log((bg_instance *)c, fmi2Error, "logStatusError", what);
    return fmi2Error;
}

FMI2_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{ (void)s; return bg_unsupported(c, "fmi2GetFMUstate is not supported"); }
FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{ (void)s; return bg_unsupported(c, "fmi2SetFMUstate is not supported"); }
FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{ (void)s; return bg_unsupported(c, "fmi2FreeFMUstate is not supported"); }
FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{ (void)s; (void)n; return bg_unsupported(c, "fmi2SerializedFMUstateSize is not supported"); }
FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{ (void)s; (void)b; (void)n; return bg_unsupported(c, "fmi2SerializeFMUstate is not supported"); }
FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{ (void)s; (void)b; (void)n; return bg_unsupported(c, "fmi2DeSerializeFMUstate is not supported"); }
FMI2_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                                    const fmi2ValueReference z[], size_t nz, const fmi2Real du[],
                                                    fmi2Real dz[])
{
    (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz;
    return bg_unsupported(c, "fmi2GetDirectionalDerivative is not supported");
}

/* ---------------------------------------------------------------- Model Exchange */
FMI2_EXPORT fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }

FMI2_EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    (void)c;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }

FMI2_EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean no_set_prior,
                                                   fmi2Boolean *enter_event_mode, fmi2Boolean *terminate)
{
    (void)c; (void)no_set_prior;
    *enter_event_mode = fmi2False;
    *terminate = fmi2False;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time)
{
    bg_instance *c = (bg_instance *)comp;
    c->t = time;
    bg_invalidate(c);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx)
{
    bg_instance *c = (bg_instance *)comp;
    if (nx != BG_N_STATES) return bg_unsupported(c, "fmi2SetContinuousStates: wrong number of states");
    memcpy(c->x, x, sizeof(double) * nx);
    bg_invalidate(c);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real dx[], size_t nx)
{
    bg_instance *c = (bg_instance *)comp;
    if (nx != BG_N_STATES) return bg_unsupported(c, "fmi2GetDerivatives: wrong number of states");
    bg_derivatives(c);
    memcpy(dx, c->dx, sizeof(double) * nx);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz)
{
    (void)z;
    return nz == 0 ? fmi2OK : bg_unsupported(c, "this FMU has no event indicators");
}

FMI2_EXPORT fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx)
{
    bg_instance *c = (bg_instance *)comp;
    if (nx != BG_N_STATES) return bg_unsupported(c, "fmi2GetContinuousStates: wrong number of states");
    memcpy(x, c->x, sizeof(double) * nx);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real nominal[], size_t nx)
{
    size_t i;
    (void)c;
    for (i = 0; i < nx; i++) nominal[i] = 1.0;
    return fmi2OK;
}

/* ---------------------------------------------------------------- Co-Simulation */
FMI2_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                   const fmi2Integer order[], const fmi2Real v[])
{
    (void)vr; (void)order; (void)v;
    return nvr == 0 ? fmi2OK : bg_unsupported(c, "this FMU has no inputs");
}

FMI2_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], fmi2Real v[])
{
    (void)vr; (void)order; (void)v;
    return nvr == 0 ? fmi2OK : bg_unsupported(c, "fmi2GetRealOutputDerivatives is not supported");
}

FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior)
{
    bg_instance *c = (bg_instance *)comp;
    (void)no_set_prior;
    if (h < 0) return bg_unsupported(c, "fmi2DoStep: the communication step is negative");
    if (c->R && fabs(c->R->t - t) > 8 * DBL_EPSILON * fmax(1.0, fabs(t))) bg_restart(c); /* the master went
                                                                                       elsewhere in time */
    if (c->R) c->R->t = t; /* the master's clock, where it differs by round-off */
    if (!c->R) {
        int i;
        const double rtol = fmax(c->rtol, 100 * DBL_EPSILON); /* as scipy's smallest rtol */
        bg_atol_scale(c->M, c->work);
        for (i = 0; i < BG_N_STATES; i++) c->work[i] = BG_CS_SCALE_ATOL ? c->work[i] * c->atol : c->atol;
        c->R = bg_cs_new(c->M, t, c->x, t + h, rtol, c->work, c->max_step, c->cb.allocateMemory,
                         c->cb.freeMemory);
        if (!c->R) {
            bg_log(c, fmi2Error, "logStatusError", "out of memory");
            return fmi2Error;
        }
        if (!bg_cs_started(c->R)) {
            bg_restart(c);
            bg_log(c, fmi2Error, "logStatusError", "the integrator could not estimate the spectral radius at "
                                                   "the start: the rhs is not finite near the state");
            return fmi2Error;
        }
    }
    c->R->t_bound = t + h;
    while (c->R->t < c->R->t_bound) {
        if (bg_cs_step(c->R) != 0) {
            memcpy(c->x, c->R->y, sizeof(double) * BG_N_STATES);
            c->t = c->R->t;
            bg_restart(c);
            bg_invalidate(c);
            bg_log(c, fmi2Error, "logStatusError", "the integrator's step size fell below round-off");
            return fmi2Error;
        }
    }
    memcpy(c->x, c->R->y, sizeof(double) * BG_N_STATES);
    c->t = c->R->t;
    bg_invalidate(c);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { return bg_unsupported(c, "fmi2CancelStep: steps are synchronous"); }

FMI2_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v)
{ (void)s; (void)v; return bg_unsupported(c, "fmi2GetStatus: steps are synchronous"); }

FMI2_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *v)
{
    bg_instance *c = (bg_instance *)comp;
    if (s != fmi2LastSuccessfulTime) return bg_unsupported(comp, "fmi2GetRealStatus: only LastSuccessfulTime");
    *v = c->t;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v)
{ (void)s; (void)v; return bg_unsupported(c, "fmi2GetIntegerStatus is not supported"); }

FMI2_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *v)
{
    if (s != fmi2Terminated) return bg_unsupported(comp, "fmi2GetBooleanStatus: only Terminated");
    *v = fmi2False;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v)
{ (void)s; (void)v; return bg_unsupported(c, "fmi2GetStringStatus is not supported"); }
