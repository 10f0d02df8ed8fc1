/*
 * FMI 2.0 Model Exchange and Co-Simulation around one solardeploy model (generic part).
 *
 * The model-specific part is fmu_model.h, written by solardeploy from the model's manifest: sizes,
 * value-reference layout, the generated function names and their work-array sizes, the start
 * state and the default parameters. This file holds the FMI state machine (every call is checked
 * against the instance's state and refused with fmi2Error, never crashes), the variables'
 * get/set, the derivatives and outputs, get/set FMU state as copies of the instance, and
 * Co-Simulation steps with an adaptive Dormand-Prince 5(4) integrator (the method of
 * solardeploy's own integrator: same tableau, error norm and step control, the quaternion
 * projected back to unit length after each accepted step, the control torque held over the
 * communication step).
 *
 * Value references: states x (FMU_VR_X ..), their derivatives, the inputs tau_c[0..2], the outputs
 * (attitude error, hinge torques and loads, energies, momenta, friction-loop residual), then
 * every entry of p as a tunable parameter. No global state: everything lives in the instance.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_model.h"

#define N_OUT (12 + 5 * FMU_N_H)
#define VR_END (FMU_VR_P + FMU_N_P)

typedef enum { S_INSTANTIATED = 1, S_INIT = 2, S_EVENT = 4, S_CONT = 8, S_STEP = 16, S_TERMINATED = 32,
               S_ERROR = 64 } Mode;

struct SavedState;

typedef struct {
    fmi2CallbackFunctions cb;
    char name[128];
    struct SavedState *states;  /* the FMU states this instance handed out (fmi2GetFMUstate) */
    fmi2Type type;
    int logging;
    Mode mode;
    double t, x[FMU_N_X], p[FMU_N_P], tau[3], quat_ref[4];
    double dx[FMU_N_X], out[N_OUT];
    int fresh;       /* dx and out are those of (t, x, p, tau) */
    double h;        /* Co-Simulation: the integrator's next step size [s] */
    /* work arrays, sized for the largest of the generated functions */
    const casadi_real *arg[FMU_SZ_ARG];
    casadi_real *res[FMU_SZ_RES];
    casadi_int iw[FMU_SZ_IW];
    casadi_real w[FMU_SZ_W];
} Instance;

/* an FMU state: a copy of the instance, tagged, and on its instance's list so that fmi2SetFMUstate
   accepts only states it handed out (a foreign or short buffer is never read) */
#define FMU_STATE_MAGIC 0x53445354u /* "SDST" */
typedef struct SavedState {
    unsigned magic;
    size_t size;
    char structure[32];
    struct SavedState *next;
    Instance copy;
} SavedState;

static SavedState *own_state(const Instance *c, const void *state) {
    SavedState *s;
    for (s = c->states; s; s = s->next)
        if ((const void *)s == state) return s;
    return NULL;
}

static void log_message(Instance *c, fmi2Status status, const char *fmt, ...) {
    char text[512];
    va_list ap;
    if (!c || !c->cb.logger) return;
    if (status == fmi2OK && !c->logging) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    c->cb.logger(c->cb.componentEnvironment, c->name, status, status == fmi2OK ? "logAll" : "logError",
                 "%s", text);
}

/* refuse a call in the wrong state: fmi2Error and a message, the instance unchanged */
static int allowed(Instance *c, const char *call, int modes) {
    if (!c) return 0;
    if (!(c->mode & modes)) {
        log_message(c, fmi2Error, "%s is not allowed in the instance's current state (%d)", call, (int)c->mode);
        return 0;
    }
    return 1;
}

/* ---------------------------------------------------------------- the model */
static int evaluate(Instance *c, const double *x, double *dx, double *out) {
    double wrench[6 * FMU_N_H], tau_f[FMU_N_H], tau_l[FMU_N_H], residual, kin, pot;
    int k, i;
    c->arg[0] = x; c->arg[1] = c->tau; c->arg[2] = c->p;
    c->res[0] = dx; c->res[1] = wrench; c->res[2] = tau_f; c->res[3] = &residual; c->res[4] = tau_l;
    if (FMU_FORWARD_DYNAMICS(c->arg, c->res, c->iw, c->w, 0)) return 1;
    for (i = 0; i < FMU_N_X; ++i) if (!isfinite(dx[i])) return 1;
    if (!isfinite(residual)) return 1;
    if (!out) return 0;
    c->arg[0] = x + FMU_X_QUAT; c->arg[1] = c->quat_ref; c->res[0] = out;
    if (FMU_ATTITUDE_ERROR(c->arg, c->res, c->iw, c->w, 0)) return 1;
    for (k = 0; k < FMU_N_H; ++k) {
        const double *F = wrench + 6 * k, *M = wrench + 6 * k + 3, *a = c->p + FMU_P_AXES + 3 * k;
        double fa = F[0] * a[0] + F[1] * a[1] + F[2] * a[2], ma = M[0] * a[0] + M[1] * a[1] + M[2] * a[2];
        double fr2 = 0.0, mb2 = 0.0;
        for (i = 0; i < 3; ++i) {
            double fr = F[i] - fa * a[i], mb = M[i] - ma * a[i];
            fr2 += fr * fr; mb2 += mb * mb;
        }
        out[3 + k] = tau_f[k];
        out[3 + FMU_N_H + k] = tau_l[k];
        out[3 + 2 * FMU_N_H + k] = sqrt(fr2);
        out[3 + 3 * FMU_N_H + k] = fabs(fa);
        out[3 + 4 * FMU_N_H + k] = sqrt(mb2);
    }
    c->arg[0] = x; c->arg[1] = c->p; c->res[0] = &kin; c->res[1] = &pot;
    if (FMU_ENERGY(c->arg, c->res, c->iw, c->w, 0)) return 1;
    out[3 + 5 * FMU_N_H] = kin;
    out[4 + 5 * FMU_N_H] = pot;
    c->res[0] = out + 5 + 5 * FMU_N_H; c->res[1] = out + 8 + 5 * FMU_N_H;
    if (FMU_MOMENTUM(c->arg, c->res, c->iw, c->w, 0)) return 1;
    out[11 + 5 * FMU_N_H] = residual;
    return 0;
}

static int refresh(Instance *c) {
    if (c->fresh) return 0;
    if (evaluate(c, c->x, c->dx, c->out)) {
        log_message(c, fmi2Error, "non-finite derivatives or outputs at t = %.9g s", c->t);
        return 1;
    }
    c->fresh = 1;
    return 0;
}

/* ---------------------------------------------------------------- Dormand-Prince 5(4) */
static const double A21 = 0.2, A31 = 3.0 / 40.0, A32 = 9.0 / 40.0, A41 = 44.0 / 45.0,
    A42 = -56.0 / 15.0, A43 = 32.0 / 9.0, A51 = 19372.0 / 6561.0, A52 = -25360.0 / 2187.0,
    A53 = 64448.0 / 6561.0, A54 = -212.0 / 729.0, A61 = 9017.0 / 3168.0, A62 = -355.0 / 33.0,
    A63 = 46732.0 / 5247.0, A64 = 49.0 / 176.0, A65 = -5103.0 / 18656.0, A71 = 35.0 / 384.0,
    A73 = 500.0 / 1113.0, A74 = 125.0 / 192.0, A75 = -2187.0 / 6784.0, A76 = 11.0 / 84.0;
static const double E1 = 71.0 / 57600.0, E3 = -71.0 / 16695.0, E4 = 71.0 / 1920.0,
    E5 = -17253.0 / 339200.0, E6 = 22.0 / 525.0, E7 = -1.0 / 40.0;

/* integrate x over [t, t_end] with the torque held; 0 on success */
static int integrate(Instance *c, double t_end) {
    double k1[FMU_N_X], k2[FMU_N_X], k3[FMU_N_X], k4[FMU_N_X], k5[FMU_N_X], k6[FMU_N_X], k7[FMU_N_X];
    double yt[FMU_N_X], y1[FMU_N_X];
    double t = c->t, h = c->h > 0.0 ? c->h : FMU_H_INIT, err_old = 1e-4;
    long steps = 0;
    int i;
    if (evaluate(c, c->x, k1, NULL)) return 1;
    while (t < t_end) {
        double h_eff = fmin(h, FMU_H_MAX), err = 0.0, fac, qn;
        int last = 0, bad;
        if (t + h_eff >= t_end) { h_eff = t_end - t; last = 1; }
        if (h_eff < FMU_H_MIN || steps >= FMU_MAX_STEPS) {
            log_message(c, fmi2Error, "step size collapsed (%.3g s) at t = %.9g s", h_eff, t);
            return 1;
        }
        if (++steps > FMU_DOSTEP_MAX_STEPS) {  /* the work of one call is bounded: stop where we are */
            c->t = t;
            c->h = h;
            c->fresh = 0;
            log_message(c, fmi2Discard, "fmi2DoStep: %d steps reached t = %.9g s of the requested %.9g s; "
                        "the step was cut there (call fmi2DoStep with shorter communication steps)",
                        FMU_DOSTEP_MAX_STEPS, t, t_end);
            return 2;
        }
        for (i = 0; i < FMU_N_X; ++i) yt[i] = c->x[i] + h_eff * A21 * k1[i];
        bad = evaluate(c, yt, k2, NULL);
        for (i = 0; !bad && i < FMU_N_X; ++i) yt[i] = c->x[i] + h_eff * (A31 * k1[i] + A32 * k2[i]);
        bad = bad || evaluate(c, yt, k3, NULL);
        for (i = 0; !bad && i < FMU_N_X; ++i) yt[i] = c->x[i] + h_eff * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
        bad = bad || evaluate(c, yt, k4, NULL);
        for (i = 0; !bad && i < FMU_N_X; ++i)
            yt[i] = c->x[i] + h_eff * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
        bad = bad || evaluate(c, yt, k5, NULL);
        for (i = 0; !bad && i < FMU_N_X; ++i)
            yt[i] = c->x[i] + h_eff * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
        bad = bad || evaluate(c, yt, k6, NULL);
        for (i = 0; !bad && i < FMU_N_X; ++i)
            y1[i] = c->x[i] + h_eff * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
        bad = bad || evaluate(c, y1, k7, NULL);
        if (bad) { h = 0.1 * h_eff; continue; }  /* a non-finite stage: a much smaller step */
        for (i = 0; i < FMU_N_X; ++i) {
            double sc = FMU_ATOL + FMU_RTOL * fmax(fabs(c->x[i]), fabs(y1[i]));
            double e = h_eff * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]) / sc;
            err += e * e;
        }
        err = sqrt(err / FMU_N_X);
        if (!isfinite(err)) err = 1e10;
        if (err > 1.0) { h = h_eff * fmax(0.2, 0.9 * pow(err, -0.2)); continue; }
        t = last ? t_end : t + h_eff;
        qn = sqrt(y1[FMU_X_QUAT] * y1[FMU_X_QUAT] + y1[FMU_X_QUAT + 1] * y1[FMU_X_QUAT + 1]
                  + y1[FMU_X_QUAT + 2] * y1[FMU_X_QUAT + 2] + y1[FMU_X_QUAT + 3] * y1[FMU_X_QUAT + 3]);
        for (i = 0; i < 4; ++i) y1[FMU_X_QUAT + i] /= qn;
        memcpy(c->x, y1, sizeof c->x);
        memcpy(k1, k7, sizeof k1);  /* FSAL, as solardeploy's integrator does */
        fac = 0.9 * pow(err, -0.7 / 5.0) * pow(err_old, 0.4 / 5.0);  /* PI step control */
        fac = fmin(5.0, fmax(0.2, fac));
        err_old = fmax(err, 1e-4);
        if (!last || h_eff >= h) h = h_eff * fac;
    }
    c->t = t_end;
    c->h = h;
    c->fresh = 0;
    return 0;
}

/* ---------------------------------------------------------------- common functions */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    Instance *c = (Instance *)comp;
    (void)n; (void)categories;
    if (!c) return fmi2Error;
    c->logging = on ? 1 : 0;
    return fmi2OK;
}

static void reset(Instance *c) {
    static const double x0[FMU_N_X] = FMU_X_START, p0[FMU_N_P] = FMU_P_START;
    memcpy(c->x, x0, sizeof c->x);
    memcpy(c->p, p0, sizeof c->p);
    memset(c->tau, 0, sizeof c->tau);
    c->t = 0.0; c->h = 0.0; c->fresh = 0;
    c->mode = S_INSTANTIATED;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *c;
    (void)fmuResourceLocation; (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    if (!fmuGUID || strcmp(fmuGUID, FMU_GUID) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logError",
                              "GUID %s is not this FMU's (%s)", fmuGUID ? fmuGUID : "(null)", FMU_GUID);
        return NULL;
    }
    c = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    if (!c) return NULL;
    memset(c, 0, sizeof *c);
    c->cb = *functions;
    snprintf(c->name, sizeof c->name, "%s", instanceName ? instanceName : "");
    c->type = fmuType;
    c->logging = loggingOn ? 1 : 0;
    reset(c);
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return;
    while (c->states) {  /* the FMU states it handed out and the environment did not free */
        SavedState *next = c->states->next;
        c->cb.freeMemory(c->states);
        c->states = next;
    }
    c->cb.freeMemory(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *c = (Instance *)comp;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!allowed(c, "fmi2SetupExperiment", S_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime)) {
        log_message(c, fmi2Error, "fmi2SetupExperiment: start time %g is not finite", startTime);
        return fmi2Error;
    }
    c->t = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!allowed(c, "fmi2EnterInitializationMode", S_INSTANTIATED)) return fmi2Error;
    c->mode = S_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    double qn;
    int i;
    if (!allowed(c, "fmi2ExitInitializationMode", S_INIT)) return fmi2Error;
    qn = sqrt(c->x[FMU_X_QUAT] * c->x[FMU_X_QUAT] + c->x[FMU_X_QUAT + 1] * c->x[FMU_X_QUAT + 1]
              + c->x[FMU_X_QUAT + 2] * c->x[FMU_X_QUAT + 2] + c->x[FMU_X_QUAT + 3] * c->x[FMU_X_QUAT + 3]);
    if (!(qn > 0.0) || !isfinite(qn)) {
        log_message(c, fmi2Error, "the start attitude quaternion has norm %.3g", qn);
        return fmi2Error;
    }
    for (i = 0; i < 4; ++i) c->quat_ref[i] = c->x[FMU_X_QUAT + i] / qn;  /* attitude error reference */
    c->fresh = 0;
    if (refresh(c)) return fmi2Error;
    c->mode = c->type == fmi2ModelExchange ? S_EVENT : S_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!allowed(c, "fmi2Terminate", S_EVENT | S_CONT | S_STEP | S_ERROR)) return fmi2Error;
    c->mode = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    reset(c);
    return fmi2OK;
}

/* ---------------------------------------------------------------- variables */
#define READABLE (S_INIT | S_EVENT | S_CONT | S_STEP | S_TERMINATED | S_ERROR)

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    if (!allowed(c, "fmi2GetReal", READABLE)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    for (i = 0; i < nvr; ++i) /* all or nothing: a non-finite value is refused before any is set */
        if (!isfinite(value[i])) {
            log_message(c, fmi2Error, "fmi2SetReal: value reference %u: %g is not finite (every state, "
                        "input and parameter must be)", (unsigned)vr[i], value[i]);
            return fmi2Error;
        }
    for (i = 0; i < nvr; ++i) {
        unsigned r = vr[i];
        if (r >= VR_END) { log_message(c, fmi2Error, "fmi2GetReal: unknown value reference %u", r); return fmi2Error; }
        if (r >= FMU_VR_DX && r < FMU_VR_P && refresh(c)) return fmi2Error;
        if (r < FMU_VR_DX) value[i] = c->x[r - FMU_VR_X];
        else if (r < FMU_VR_TAU) value[i] = c->dx[r - FMU_VR_DX];
        else if (r < FMU_VR_OUT) value[i] = c->tau[r - FMU_VR_TAU];
        else if (r < FMU_VR_P) value[i] = c->out[r - FMU_VR_OUT];
        else value[i] = c->p[r - FMU_VR_P];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    if (!allowed(c, "fmi2SetReal", S_INSTANTIATED | S_INIT | S_EVENT | S_CONT | S_STEP)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    for (i = 0; i < nvr; ++i) /* all or nothing: a non-finite value is refused before any is set */
        if (!isfinite(value[i])) {
            log_message(c, fmi2Error, "fmi2SetReal: value reference %u: %g is not finite (every state, "
                        "input and parameter must be)", (unsigned)vr[i], value[i]);
            return fmi2Error;
        }
    for (i = 0; i < nvr; ++i) {
        unsigned r = vr[i];
        int start_only = c->mode & (S_INSTANTIATED | S_INIT);
        if (r < FMU_VR_DX && start_only) c->x[r - FMU_VR_X] = value[i];
        else if (r >= FMU_VR_TAU && r < FMU_VR_OUT) c->tau[r - FMU_VR_TAU] = value[i];
        else if (r >= FMU_VR_P && r < VR_END && (start_only || (c->mode & (S_EVENT | S_STEP))))
            c->p[r - FMU_VR_P] = value[i];
        else {
            log_message(c, fmi2Error, "fmi2SetReal: value reference %u cannot be set now", r);
            return fmi2Error;
        }
    }
    c->fresh = 0;
    return fmi2OK;
}

static fmi2Status no_variables(Instance *c, const char *call, size_t nvr) {
    if (!allowed(c, call, READABLE | S_INSTANTIATED)) return fmi2Error;
    if (nvr) { log_message(c, fmi2Error, "%s: this FMU has no such variables", call); return fmi2Error; }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)vr; (void)value; return no_variables((Instance *)c, "fmi2GetInteger", nvr);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr; (void)value; return no_variables((Instance *)c, "fmi2GetBoolean", nvr);
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr; (void)value; return no_variables((Instance *)c, "fmi2GetString", nvr);
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)vr; (void)value; return no_variables((Instance *)c, "fmi2SetInteger", nvr);
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr; (void)value; return no_variables((Instance *)c, "fmi2SetBoolean", nvr);
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr; (void)value; return no_variables((Instance *)c, "fmi2SetString", nvr);
}

/* ---------------------------------------------------------------- FMU state: copies of the instance */
fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Instance *c = (Instance *)comp;
    SavedState *saved;
    if (!allowed(c, "fmi2GetFMUstate", READABLE | S_INSTANTIATED) || !state) return fmi2Error;
    if (*state) {  /* overwrite a state of ours; anything else is refused unread */
        saved = own_state(c, *state);
        if (!saved) {
            log_message(c, fmi2Error, "fmi2GetFMUstate: the state to overwrite was not made by this instance");
            return fmi2Error;
        }
    } else {
        saved = (SavedState *)c->cb.allocateMemory(1, sizeof(SavedState));
        if (!saved) return fmi2Error;
        saved->next = c->states;
        c->states = saved;
    }
    saved->magic = FMU_STATE_MAGIC;
    saved->size = sizeof *saved;
    strncpy(saved->structure, FMU_STRUCTURE_HASH, sizeof saved->structure - 1);
    saved->structure[sizeof saved->structure - 1] = '\0';
    memcpy(&saved->copy, c, sizeof saved->copy);
    saved->copy.states = NULL;
    *state = saved;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
    Instance *c = (Instance *)comp;
    SavedState *saved;
    fmi2CallbackFunctions cb;
    SavedState *states;
    char name[sizeof c->name];
    if (!allowed(c, "fmi2SetFMUstate", READABLE | S_INSTANTIATED) || !state) return fmi2Error;
    saved = own_state(c, state);
    if (!saved || saved->magic != FMU_STATE_MAGIC || saved->size != sizeof *saved
        || strcmp(saved->structure, FMU_STRUCTURE_HASH) != 0) {
        log_message(c, fmi2Error, "fmi2SetFMUstate: not a state of this instance (made by fmi2GetFMUstate of "
                    "model %s); nothing was read from it", FMU_STRUCTURE_HASH);
        return fmi2Error;
    }
    cb = c->cb;
    states = c->states;
    memcpy(name, c->name, sizeof name);
    memcpy(c, &saved->copy, sizeof *c);
    c->cb = cb;  /* the instance keeps its own environment and its list of states */
    c->states = states;
    memcpy(c->name, name, sizeof name);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Instance *c = (Instance *)comp;
    SavedState **link;
    if (!c || !state) return fmi2Error;
    if (!*state) return fmi2OK;
    for (link = &c->states; *link; link = &(*link)->next)
        if ((void *)*link == *state) {
            SavedState *gone = *link;
            *link = gone->next;
            c->cb.freeMemory(gone);
            *state = NULL;
            return fmi2OK;
        }
    log_message(c, fmi2Error, "fmi2FreeFMUstate: not a state of this instance");
    return fmi2Error;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) {
    (void)s; (void)size;
    log_message((Instance *)c, fmi2Error, "serializing FMU states is not supported");
    return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size) {
    (void)s; (void)b; (void)size;
    log_message((Instance *)c, fmi2Error, "serializing FMU states is not supported");
    return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s) {
    (void)s; (void)b; (void)size;
    log_message((Instance *)c, fmi2Error, "serializing FMU states is not supported");
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference k[], size_t nk, const fmi2Real dk[],
                                        fmi2Real du[]) {
    (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du;
    log_message((Instance *)c, fmi2Error, "directional derivatives are not provided");
    return fmi2Error;
}

/* ---------------------------------------------------------------- Model Exchange */
fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!allowed(c, "fmi2EnterEventMode", S_EVENT | S_CONT)) return fmi2Error;
    c->mode = S_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    Instance *c = (Instance *)comp;
    if (!allowed(c, "fmi2NewDiscreteStates", S_EVENT) || !info) return fmi2Error;
    memset(info, 0, sizeof *info);  /* no discrete states, no time events */
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!allowed(c, "fmi2EnterContinuousTimeMode", S_EVENT)) return fmi2Error;
    c->mode = S_CONT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetPrior, fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    Instance *c = (Instance *)comp;
    (void)noSetPrior;
    if (!allowed(c, "fmi2CompletedIntegratorStep", S_CONT)) return fmi2Error;
    if (enterEventMode) *enterEventMode = fmi2False;
    if (terminateSimulation) *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    Instance *c = (Instance *)comp;
    if (!allowed(c, "fmi2SetTime", S_EVENT | S_CONT)) return fmi2Error;
    if (!isfinite(time)) {
        log_message(c, fmi2Error, "fmi2SetTime: %g is not a finite time", time);
        return fmi2Error;
    }
    c->t = time;
    c->fresh = 0;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    Instance *c = (Instance *)comp;
    size_t i;
    if (!allowed(c, "fmi2SetContinuousStates", S_CONT) || nx != FMU_N_X || !x) return fmi2Error;
    for (i = 0; i < nx; ++i)
        if (!isfinite(x[i])) {
            log_message(c, fmi2Error, "fmi2SetContinuousStates: x[%u] = %g is not finite", (unsigned)i, x[i]);
            return fmi2Error;
        }
    memcpy(c->x, x, sizeof c->x);
    c->fresh = 0;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real derivatives[], size_t nx) {
    Instance *c = (Instance *)comp;
    if (!allowed(c, "fmi2GetDerivatives", S_INIT | S_EVENT | S_CONT | S_TERMINATED) || nx != FMU_N_X
        || !derivatives) return fmi2Error;
    if (refresh(c)) return fmi2Error;
    memcpy(derivatives, c->dx, sizeof c->dx);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real indicators[], size_t ni) {
    Instance *c = (Instance *)comp;
    (void)indicators;
    if (!allowed(c, "fmi2GetEventIndicators", S_INIT | S_EVENT | S_CONT | S_TERMINATED) || ni != 0)
        return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    Instance *c = (Instance *)comp;
    if (!allowed(c, "fmi2GetContinuousStates", S_INIT | S_EVENT | S_CONT | S_TERMINATED) || nx != FMU_N_X
        || !x) return fmi2Error;
    memcpy(x, c->x, sizeof c->x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real nominals[], size_t nx) {
    Instance *c = (Instance *)comp;
    size_t i;
    if (!allowed(c, "fmi2GetNominalsOfContinuousStates", READABLE | S_INSTANTIATED) || nx != FMU_N_X
        || !nominals) return fmi2Error;
    for (i = 0; i < nx; ++i) nominals[i] = 1.0;
    return fmi2OK;
}

/* ---------------------------------------------------------------- Co-Simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    log_message((Instance *)c, fmi2Error, "input derivatives are not supported (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    log_message((Instance *)c, fmi2Error, "output derivatives are not provided (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *c = (Instance *)comp;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(c, "fmi2DoStep", S_STEP)) return fmi2Error;
    if (!isfinite(currentCommunicationPoint) || !isfinite(communicationStepSize) || !(communicationStepSize > 0.0)
        || fabs(currentCommunicationPoint - c->t) > 1e-9 * fmax(1.0, fabs(c->t))) {
        log_message(c, fmi2Error, "fmi2DoStep from %.9g s by %.9g s: the FMU is at %.9g s and steps must be "
                    "finite and > 0",
                    currentCommunicationPoint, communicationStepSize, c->t);
        return fmi2Error;
    }
    switch (integrate(c, currentCommunicationPoint + communicationStepSize)) {
    case 0: return fmi2OK;
    case 2: return fmi2Discard;  /* cut at the step budget; fmi2GetRealStatus gives the time reached */
    default: c->mode = S_ERROR; return fmi2Error;
    }
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    log_message((Instance *)c, fmi2Error, "fmi2DoStep never runs asynchronously: nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    log_message((Instance *)c, fmi2Discard, "fmi2GetStatus: fmi2DoStep is always synchronous");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Instance *c = (Instance *)comp;
    if (!c || !value) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) { *value = c->t; return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *c = (Instance *)comp;
    if (!c || !value) return fmi2Error;
    if (s == fmi2Terminated) { *value = c->mode == S_TERMINATED; return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
