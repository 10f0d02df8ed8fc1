/*
 * FMI 2.0 Model Exchange and Co-Simulation around one solardeploy model (generic part).
 *
 * The FMU wraps the model's simulation core (<model>_sim.h, the same C that solardeploy simulate
 * and C programs step): Co-Simulation fmi2DoStep is <model>_sim_advance to the next communication
 * point (the core's adaptive method, auto by default, rtol from fmi2SetupExperiment's tolerance;
 * the state at a communication point comes from the dense output, so the FMU gives simulate's
 * numbers at the same settings), the outputs are the core's (peak-held loads since the previous
 * communication point included), and Model Exchange evaluates the core's right-hand side and
 * outputs at the environment's state. The continuous states are the model's and the quadratures
 * (the works and the control integrals), so that a Model Exchange importer integrates those too.
 * Model Exchange's event indicators are the core's latch and stop-contact indicators; at an event
 * fmi2NewDiscreteStates changes the latch states (engagement, overload) and logs the contacts; its
 * held peaks are the largest loads at the importer's completed integrator steps and events since
 * the start (sampled there, not refined between). fmu_model.h (written by solardeploy) holds the
 * sizes, the value-reference layout, the start state, the nominals and the default parameters.
 *
 * Every call is checked against the instance's state and refused with fmi2Error, never crashes.
 * A communication point must be finite and equal to the FMU's time; one fmi2DoStep does at most
 * dostep_max_steps accepted steps (an Integer parameter) and returns fmi2Discard where it stopped,
 * with fmi2LastSuccessfulTime. fmi2SetFMUstate accepts only states this instance handed out, and
 * checks their size, magic number and structure hash before reading them.
 * One global, guarded by a lock: the list of live instances, so that a call on a freed or foreign
 * pointer (fmi2FreeInstance twice, fmi2DoStep after it) is refused, never read; everything else
 * lives in the instance. Parameters set in Event, Continuous-Time or Step Mode reach the core
 * before the next step or evaluation, where the physical checks of p apply (entries set one at a
 * time may pass through invalid combinations): a refused p is fmi2Error naming the parameter.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(_WIN32)
#include <windows.h>
#else
#include <pthread.h>
#endif

#include "fmi2Functions.h"
#include "fmu_model.h"

#define N_OUT FMU_N_OUT
#define VR_END (FMU_VR_P + FMU_N_P)
#define VR_SAMPLE_TIME VR_END      /* the Real parameter control.sample_time, after p */
#define VR_FIXED_STEP (VR_END + 1)  /* the Real parameter fixed_step (s) of the fixed methods */
#define VR_INT_DOSTEP_MAX_STEPS 0 /* the Integer parameter dostep_max_steps */
#define VR_INT_CONTROL_MODE 1     /* the Integer parameter control_mode */
#define VR_INT_METHOD 2           /* the Integer parameter integration_method (Co-Simulation) */
#define VR_INT_ERROR_CONTROL 3    /* the Integer parameter error_control (Co-Simulation) */

typedef enum { S_INSTANTIATED = 1, S_INIT = 2, S_EVENT = 4, S_CONT = 8, S_STEP = 16, S_TERMINATED = 32,
               S_ERROR = 64 } Mode;

struct SavedState;

typedef struct Instance {
    fmi2CallbackFunctions cb;
    char name[128];
    struct SavedState *states;  /* the FMU states this instance handed out (fmi2GetFMUstate) */
    FMU_SIM *sim;               /* the simulation core's handle (after initialization) */
    fmi2Type type;
    int logging;
    Mode mode;
    double t, x[FMU_N_X], p[FMU_N_P], tau[3];
    double dx[FMU_N_X], out[FMU_SIM_N_OUT];
    int fresh;                  /* dx and out are those of (t, x, p, tau) */
    double held[3 * FMU_N_H];   /* Model Exchange: largest radial, axial, bending load at the importer's
                                   completed steps and events since the start (-1: none yet) */
    double rtol, t_stop;        /* from fmi2SetupExperiment (0, HUGE_VAL: not given) */
    long dostep_max_steps;
    int control_mode;           /* the law the FMU closes the loop with (0: none, the tau_c inputs alone) */
    double sample_time;         /* s, its zero-order hold (0: continuous) */
    int method;                 /* Co-Simulation: the core's method number (FMU_METHOD_NAMES) */
    double fixed_step;          /* s, the step of the fixed methods (rk4, frame) */
    int error_control;          /* Co-Simulation: the adaptive methods' error norm (FMU_ERROR_CONTROL_NAMES) */
    int p_pending;              /* p was set since the core last took it */
    struct Instance *next_live; /* the list of live instances */
} Instance;

/* ---------------------------------------------------------------- live instances */
static Instance *live_instances;
#if defined(_WIN32)
static SRWLOCK live_lock = SRWLOCK_INIT;
#define LIVE_LOCK() AcquireSRWLockExclusive(&live_lock)
#define LIVE_UNLOCK() ReleaseSRWLockExclusive(&live_lock)
#else
static pthread_mutex_t live_lock = PTHREAD_MUTEX_INITIALIZER;
#define LIVE_LOCK() pthread_mutex_lock(&live_lock)
#define LIVE_UNLOCK() pthread_mutex_unlock(&live_lock)
#endif

/* the instance ``comp`` if fmi2Instantiate made it and fmi2FreeInstance has not freed it, else NULL
   (the pointer is compared, never read) */
static Instance *live(const void *comp) {
    Instance *c;
    if (!comp) return NULL;
    LIVE_LOCK();
    for (c = live_instances; c && (const void *)c != comp; c = c->next_live) {}
    LIVE_UNLOCK();
    return c;
}

static void add_live(Instance *c) {
    LIVE_LOCK();
    c->next_live = live_instances;
    live_instances = c;
    LIVE_UNLOCK();
}

/* take ``c`` off the list; 0 when it was not on it (freed already, or never ours) */
static int remove_live(const void *comp) {
    Instance **link;
    int found = 0;
    LIVE_LOCK();
    for (link = &live_instances; *link; link = &(*link)->next_live)
        if ((const void *)*link == comp) {
            *link = (*link)->next_live;
            found = 1;
            break;
        }
    LIVE_UNLOCK();
    return found;
}

/* an FMU state: the instance's values and a copy of its core handle, tagged, and on its instance's
   list so that fmi2SetFMUstate accepts only states it handed out (a foreign or short buffer is
   never read) */
#define FMU_STATE_MAGIC 0x53445354u /* "SDST" */
typedef struct SavedState {
    unsigned magic;
    size_t size;
    char structure[32];
    struct SavedState *next;
    Instance copy;
    int has_sim;
    double sim[1];  /* FMU_SIM_SIZE() bytes follow (a double for alignment) */
} SavedState;

static size_t saved_size(void) { return sizeof(SavedState) + (size_t)FMU_SIM_SIZE(); }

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
static int core_options(Instance *c, FMU_SIM_OPTIONS *o) {
    FMU_SIM_OPTIONS_DEFAULT(o);
    if (c->rtol > 0.0) { o->rtol = c->rtol; o->atol = 1e-2 * c->rtol; }
    o->t_stop = c->t_stop;
    o->max_steps_per_call = c->type == fmi2CoSimulation ? c->dostep_max_steps : 0;
    o->control_mode = c->control_mode;  /* the tau_c inputs add to the law's torque */
    o->sample_time = c->control_mode ? c->sample_time : 0.0;
    if (c->type == fmi2CoSimulation) {
        o->method = c->method; o->fixed_step = c->fixed_step; o->error_control = c->error_control;
    }
    return 0;
}

/* the core's handle at the instance's (x, p, tau): created at the end of initialization */
static int make_sim(Instance *c) {
    FMU_SIM_OPTIONS o;
    char msg[256];
    int status;
    core_options(c, &o);
    if (c->sim) { FMU_SIM_FREE(c->sim); c->sim = NULL; }
    status = FMU_SIM_CREATE(c->p, c->x, &o, &c->sim, msg, sizeof msg);
    if (status == 0) status = FMU_SIM_SET_TORQUE(c->sim, c->tau);
    if (status != 0) {
        log_message(c, fmi2Error, "the simulation core refused the start: %s", c->sim ? FMU_SIM_MESSAGE(c->sim) : msg);
        return 1;
    }
    c->p_pending = 0;
    return 0;
}

/* the parameters set since the core last took them, checked (the physical checks of p): 1 and a
   message naming the parameter when the core refuses them (it keeps the ones it had) */
static int push_parameters(Instance *c, const char *call) {
    if (!c->sim || !c->p_pending) return 0;
    if (FMU_SIM_SET_PARAMETERS(c->sim, c->p) != 0) {
        log_message(c, fmi2Error, "%s: %s", call, FMU_SIM_MESSAGE(c->sim));
        return 1;
    }
    c->p_pending = 0;
    return 0;
}

static int refresh(Instance *c);

/* the core's output blocks of the loads and of their held peaks: radial, axial, bending */
static const int LOAD_BLOCK[3] = {FMU_SIM_OUT_RADIAL_LOAD, FMU_SIM_OUT_AXIAL_LOAD, FMU_SIM_OUT_BENDING_MOMENT};
static const int PEAK_BLOCK[3] = {FMU_SIM_OUT_RADIAL_LOAD_PEAK, FMU_SIM_OUT_AXIAL_LOAD_PEAK,
                                  FMU_SIM_OUT_BENDING_MOMENT_PEAK};

/* Model Exchange: the held peaks in the outputs' peak slots (the loads themselves until the first
 * completed step or event) */
static void show_held_peaks(Instance *c) {
    int b, k;
    for (b = 0; b < 3; ++b)
        for (k = 0; k < FMU_N_H; ++k) {
            const double held = c->held[b * FMU_N_H + k];
            c->out[PEAK_BLOCK[b] + k] = held >= 0.0 ? held : c->out[LOAD_BLOCK[b] + k];
        }
}

/* Model Exchange: the loads at the instance's (t, x) into the held peaks (a completed step, an event) */
static int hold_peaks(Instance *c) {
    int b, k;
    if (refresh(c)) return 1;
    for (b = 0; b < 3; ++b)
        for (k = 0; k < FMU_N_H; ++k) {
            double *held = &c->held[b * FMU_N_H + k];
            if (c->out[LOAD_BLOCK[b] + k] > *held) *held = c->out[LOAD_BLOCK[b] + k];
        }
    show_held_peaks(c);
    return 0;
}

/* Co-Simulation: the instance's time and states (the quadratures among them) from the core */
static void take_core_state(Instance *c) {
    FMU_SIM_STATE(c->sim, &c->t, c->x);
    FMU_SIM_OUTPUTS(c->sim, c->out);
    memcpy(c->x + FMU_N_XM, c->out + FMU_SIM_OUT_QUADRATURES, FMU_SIM_N_Q * sizeof(double));
}

/* a refresh's result as the status of the call that asked for it: 0 fmi2OK, 2 fmi2Discard (the
 * equations at the master's state failed, a smaller step may not), else fmi2Error */
static fmi2Status refresh_status(int refreshed) {
    return refreshed == 0 ? fmi2OK : refreshed == 2 ? fmi2Discard : fmi2Error;
}

/* Model Exchange: derivatives and outputs at (x, p, tau) by the core's right-hand side; 2 where the
 * equations fail at the master's state (logged with fmi2Discard), 1 for any other failure;
 * Co-Simulation: the outputs of the last communication point. In Initialization Mode (no core
 * yet) both at the start values as they stand, from a core made for that evaluation and freed
 * again, so that every variable is readable whenever FMI 2.0 allows fmi2GetReal. */
static int refresh(Instance *c) {
    int temporary = 0;
    if (c->fresh) return 0;
    if (!c->sim) {
        if (make_sim(c)) return 1;
        temporary = 1;
    }
    if (push_parameters(c, "the parameters")) return 1;
    if (c->type == fmi2ModelExchange || temporary) {
        if (FMU_SIM_SET_TORQUE(c->sim, c->tau) != 0) {
            log_message(c, fmi2Error, "the input torque at t = %.9g s: %s", c->t, FMU_SIM_MESSAGE(c->sim));
            if (temporary) { FMU_SIM_FREE(c->sim); c->sim = NULL; }
            return 1;
        }
        if (FMU_SIM_EVALUATE_WITH_QUADRATURES(c->sim, c->x, c->dx, c->out) != 0) {
            if (temporary) {
                log_message(c, fmi2Error, "the start values at t = %.9g s: %s", c->t, FMU_SIM_MESSAGE(c->sim));
                FMU_SIM_FREE(c->sim); c->sim = NULL;
                return 1;
            }
            /* the master's (trial) state: FMI 2.0 2.1.3 prescribes fmi2Discard, so that it retries
             * with a smaller step; the instance stays usable */
            log_message(c, fmi2Discard, "the model equations at t = %.9g s: %s", c->t, FMU_SIM_MESSAGE(c->sim));
            return 2;
        }
        if (c->type == fmi2ModelExchange) show_held_peaks(c);
    } else {
        FMU_SIM_OUTPUTS(c->sim, c->out);
    }
    if (temporary) { FMU_SIM_FREE(c->sim); c->sim = NULL; return 0; }  /* not fresh: the start values may change */
    c->fresh = 1;
    return 0;
}

/* Co-Simulation: the state derivative at the current communication point (the right-hand side at
 * the core's state; its run unchanged), for a master that reads der(...) */
static int cosimulation_derivatives(Instance *c) {
    if (!c->sim) return refresh(c);  /* Initialization Mode: refresh evaluated them */
    if (FMU_SIM_EVALUATE_WITH_QUADRATURES(c->sim, c->x, c->dx, NULL) != 0) {
        log_message(c, fmi2Error, "non-finite derivatives at t = %.9g s: %s", c->t, FMU_SIM_MESSAGE(c->sim));
        return 1;
    }
    return 0;
}

/* ---------------------------------------------------------------- common functions */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    Instance *c = live(comp);
    (void)n; (void)categories;
    if (!c) return fmi2Error;
    c->logging = on ? 1 : 0;
    return fmi2OK;
}

static void reset(Instance *c) {
    static const double x0[FMU_N_X] = FMU_X_START, p0[FMU_N_P] = FMU_P_START;
    int i;
    memcpy(c->x, x0, sizeof c->x);
    memcpy(c->p, p0, sizeof c->p);
    memset(c->tau, 0, sizeof c->tau);
    if (c->sim) { FMU_SIM_FREE(c->sim); c->sim = NULL; }
    c->t = 0.0; c->fresh = 0;
    for (i = 0; i < 3 * FMU_N_H; ++i) c->held[i] = -1.0;
    c->rtol = 0.0; c->t_stop = HUGE_VAL;
    c->dostep_max_steps = FMU_DOSTEP_MAX_STEPS;
    c->control_mode = 0;
    c->sample_time = FMU_SAMPLE_TIME_START;
    c->method = FMU_METHOD_DEFAULT;
    c->fixed_step = 0.0;
    c->error_control = 0;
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
    add_live(c);
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!remove_live(comp)) return;  /* freed already, or not an instance of this FMU: not touched */
    while (c->states) {  /* the FMU states it handed out and the environment did not free */
        SavedState *next = c->states->next;
        c->cb.freeMemory(c->states);
        c->states = next;
    }
    if (c->sim) FMU_SIM_FREE(c->sim);
    c->cb.freeMemory(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *c = live(comp);
    if (!allowed(c, "fmi2SetupExperiment", S_INSTANTIATED)) return fmi2Error;
    if (startTime != 0.0) {  /* the core's time starts at 0 (its sample instants are multiples of T) */
        log_message(c, fmi2Error, "fmi2SetupExperiment: start time %g: this FMU starts at 0 s", startTime);
        return fmi2Error;
    }
    if (toleranceDefined && !(tolerance >= 1e-13 && tolerance <= 0.1)) {
        log_message(c, fmi2Error, "fmi2SetupExperiment: tolerance %g: allowed 1e-13 to 0.1", tolerance);
        return fmi2Error;
    }
    if (stopTimeDefined && !(stopTime > startTime && isfinite(stopTime))) {
        log_message(c, fmi2Error, "fmi2SetupExperiment: stop time %g must be finite and after the start", stopTime);
        return fmi2Error;
    }
    c->t = startTime;
    c->rtol = toleranceDefined ? tolerance : 0.0;
    c->t_stop = stopTimeDefined ? stopTime : HUGE_VAL;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = live(comp);
    if (!allowed(c, "fmi2EnterInitializationMode", S_INSTANTIATED)) return fmi2Error;
    c->mode = S_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = live(comp);
    if (!allowed(c, "fmi2ExitInitializationMode", S_INIT)) return fmi2Error;
    if (c->type == fmi2ModelExchange && c->control_mode && c->sample_time > 0.0) {
        log_message(c, fmi2Error, "control_mode = %d with control.sample_time = %g s: a sampled law needs time "
                    "events, which this Model Exchange FMU does not signal; use Co-Simulation, or "
                    "control.sample_time = 0 (continuous)", c->control_mode, c->sample_time);
        return fmi2Error;
    }
    if (make_sim(c)) return fmi2Error;
    c->fresh = 0;
    if (c->type == fmi2ModelExchange ? hold_peaks(c) : refresh(c)) return fmi2Error;
    if (c->type == fmi2CoSimulation) take_core_state(c);
    c->mode = c->type == fmi2ModelExchange ? S_EVENT : S_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = live(comp);
    if (!allowed(c, "fmi2Terminate", S_EVENT | S_CONT | S_STEP | S_ERROR)) return fmi2Error;
    c->mode = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = live(comp);
    if (!c) return fmi2Error;
    reset(c);
    return fmi2OK;
}

/* ---------------------------------------------------------------- variables */
#define READABLE (S_INIT | S_EVENT | S_CONT | S_STEP | S_TERMINATED | S_ERROR)

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    static const int out_index[FMU_N_OUT] = FMU_OUT_INDEX;
    Instance *c = live(comp);
    size_t i;
    int dx_done = 0, refreshed;
    if (!allowed(c, "fmi2GetReal", READABLE)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        unsigned r = vr[i];
        if (r == VR_SAMPLE_TIME) { value[i] = c->sample_time; continue; }
        if (r == VR_FIXED_STEP) { value[i] = c->fixed_step; continue; }
        if (r >= VR_END) { log_message(c, fmi2Error, "fmi2GetReal: unknown value reference %u", r); return fmi2Error; }
        if (r >= FMU_VR_DX && r < FMU_VR_P && (refreshed = refresh(c)) != 0) return refresh_status(refreshed);
        if (r >= FMU_VR_DX && r < FMU_VR_TAU && c->type == fmi2CoSimulation && !dx_done) {
            if (cosimulation_derivatives(c)) return fmi2Error;  /* once per call */
            dx_done = 1;
        }
        if (r < FMU_VR_DX) value[i] = c->x[r - FMU_VR_X];
        else if (r < FMU_VR_TAU) value[i] = c->dx[r - FMU_VR_DX];
        else if (r < FMU_VR_OUT) value[i] = c->tau[r - FMU_VR_TAU];
        else if (r < FMU_VR_P) value[i] = c->out[out_index[r - FMU_VR_OUT]];
        else value[i] = c->p[r - FMU_VR_P];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *c = live(comp);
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
        if (r == VR_FIXED_STEP && start_only && value[i] >= 0.0) c->fixed_step = value[i];
        else if (r == VR_FIXED_STEP) {
            log_message(c, fmi2Error, "fmi2SetReal: fixed_step = %g: must be >= 0 s, set before "
                        "fmi2ExitInitializationMode", value[i]);
            return fmi2Error;
        }
        else if (r == VR_SAMPLE_TIME && start_only && value[i] >= 0.0) c->sample_time = value[i];
        else if (r == VR_SAMPLE_TIME) {
            log_message(c, fmi2Error, "fmi2SetReal: control.sample_time = %g: must be >= 0 s, set before "
                        "fmi2ExitInitializationMode", value[i]);
            return fmi2Error;
        }
        else if (r < FMU_VR_X + FMU_N_XM && start_only) c->x[r - FMU_VR_X] = value[i];
        else if (r >= FMU_VR_TAU && r < FMU_VR_OUT) c->tau[r - FMU_VR_TAU] = value[i];
        else if (r >= FMU_VR_P && r < VR_END && (start_only || (c->mode & (S_EVENT | S_STEP))))
            c->p[r - FMU_VR_P] = value[i];
        else {
            log_message(c, fmi2Error, "fmi2SetReal: value reference %u cannot be set now", r);
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; ++i)
        if (vr[i] >= FMU_VR_P && vr[i] < VR_END) c->p_pending = 1;  /* the core takes them before it goes on */
    if (c->sim && (c->mode & S_STEP) && FMU_SIM_SET_TORQUE(c->sim, c->tau) != 0) {
        log_message(c, fmi2Error, "fmi2SetReal: %s", FMU_SIM_MESSAGE(c->sim));
        return fmi2Error;
    }
    c->fresh = 0;
    return fmi2OK;
}

static fmi2Status no_variables(Instance *c, const char *call, size_t nvr) {
    if (!allowed(c, call, READABLE | S_INSTANTIATED)) return fmi2Error;
    if (nvr) { log_message(c, fmi2Error, "%s: this FMU has no such variables", call); return fmi2Error; }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Instance *c = live(comp);
    size_t i;
    if (!allowed(c, "fmi2GetInteger", READABLE | S_INSTANTIATED)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        if (vr[i] == VR_INT_DOSTEP_MAX_STEPS) value[i] = (fmi2Integer)c->dostep_max_steps;
        else if (vr[i] == VR_INT_CONTROL_MODE) value[i] = (fmi2Integer)c->control_mode;
        else if (vr[i] == VR_INT_METHOD) value[i] = (fmi2Integer)c->method;
        else if (vr[i] == VR_INT_ERROR_CONTROL) value[i] = (fmi2Integer)c->error_control;
        else {
            log_message(c, fmi2Error, "fmi2GetInteger: unknown value reference %u", (unsigned)vr[i]);
            return fmi2Error;
        }
    }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr; (void)value; return no_variables(live(c), "fmi2GetBoolean", nvr);
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr; (void)value; return no_variables(live(c), "fmi2GetString", nvr);
}
fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Instance *c = live(comp);
    size_t i;
    if (!allowed(c, "fmi2SetInteger", S_INSTANTIATED | S_INIT)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    static const int modes[] = FMU_CONTROL_MODES;
    for (i = 0; i < nvr; ++i) {
        size_t j;
        int known = 0;
        for (j = 0; j < sizeof modes / sizeof modes[0]; ++j) known |= value[i] == modes[j];
        if (vr[i] == VR_INT_CONTROL_MODE && !known) {
            log_message(c, fmi2Error, "fmi2SetInteger: control_mode = %d: allowed %s", (int)value[i],
                        FMU_CONTROL_MODE_NAMES);
            return fmi2Error;
        }
        if (vr[i] == VR_INT_METHOD) {
            if (value[i] < 0 || value[i] >= FMU_N_METHODS) {
                log_message(c, fmi2Error, "fmi2SetInteger: integration_method = %d: allowed %s", (int)value[i],
                            FMU_METHOD_NAMES);
                return fmi2Error;
            }
            continue;
        }
        if (vr[i] == VR_INT_ERROR_CONTROL) {
            if (value[i] < 0 || value[i] >= FMU_N_ERROR_CONTROLS) {
                log_message(c, fmi2Error, "fmi2SetInteger: error_control = %d: allowed %s", (int)value[i],
                            FMU_ERROR_CONTROL_NAMES);
                return fmi2Error;
            }
            continue;
        }
        if ((vr[i] != VR_INT_DOSTEP_MAX_STEPS && vr[i] != VR_INT_CONTROL_MODE)
            || (vr[i] == VR_INT_DOSTEP_MAX_STEPS && value[i] < 1)) {
            log_message(c, fmi2Error, "fmi2SetInteger: value reference %u = %d: dostep_max_steps (0) takes >= 1, "
                        "control_mode (1) one of %s", (unsigned)vr[i], (int)value[i], FMU_CONTROL_MODE_NAMES);
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; ++i) {
        if (vr[i] == VR_INT_DOSTEP_MAX_STEPS) c->dostep_max_steps = value[i];
        else if (vr[i] == VR_INT_METHOD) c->method = (int)value[i];
        else if (vr[i] == VR_INT_ERROR_CONTROL) c->error_control = (int)value[i];
        else c->control_mode = (int)value[i];
    }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr; (void)value; return no_variables(live(c), "fmi2SetBoolean", nvr);
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr; (void)value; return no_variables(live(c), "fmi2SetString", nvr);
}

/* ---------------------------------------------------------------- FMU state: copies of the instance */
fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Instance *c = live(comp);
    SavedState *saved;
    if (!allowed(c, "fmi2GetFMUstate", READABLE | S_INSTANTIATED) || !state) return fmi2Error;
    if (*state) {  /* overwrite a state of ours; anything else is refused unread */
        saved = own_state(c, *state);
        if (!saved) {
            log_message(c, fmi2Error, "fmi2GetFMUstate: the state to overwrite was not made by this instance");
            return fmi2Error;
        }
    } else {
        saved = (SavedState *)c->cb.allocateMemory(1, saved_size());
        if (!saved) return fmi2Error;
        saved->next = c->states;
        c->states = saved;
    }
    saved->magic = FMU_STATE_MAGIC;
    saved->size = saved_size();
    strncpy(saved->structure, FMU_STRUCTURE_HASH, sizeof saved->structure - 1);
    saved->structure[sizeof saved->structure - 1] = '\0';
    memcpy(&saved->copy, c, sizeof saved->copy);
    saved->copy.states = NULL;
    saved->copy.sim = NULL;
    saved->has_sim = c->sim != NULL;
    if (c->sim) memcpy(saved->sim, c->sim, (size_t)FMU_SIM_SIZE());
    *state = saved;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
    Instance *c = live(comp);
    SavedState *saved;
    fmi2CallbackFunctions cb;
    SavedState *states;
    FMU_SIM *sim;
    Instance *next_live;
    char name[sizeof c->name];
    if (!allowed(c, "fmi2SetFMUstate", READABLE | S_INSTANTIATED) || !state) return fmi2Error;
    saved = own_state(c, state);  /* only then is it read: a foreign or short buffer never is */
    if (!saved || saved->magic != FMU_STATE_MAGIC || saved->size != saved_size()
        || strcmp(saved->structure, FMU_STRUCTURE_HASH) != 0) {
        log_message(c, fmi2Error, "fmi2SetFMUstate: not a state of this instance (made by fmi2GetFMUstate of "
                    "model %s); nothing was read from it", FMU_STRUCTURE_HASH);
        return fmi2Error;
    }
    if (saved->has_sim && !c->sim && make_sim(c)) return fmi2Error;
    if (saved->has_sim && FMU_SIM_COPY(c->sim, (const FMU_SIM *)(const void *)saved->sim) != 0) {
        log_message(c, fmi2Error, "fmi2SetFMUstate: the saved simulation state is not this model's");
        return fmi2Error;
    }
    cb = c->cb;
    states = c->states;
    sim = c->sim;
    next_live = c->next_live;
    memcpy(name, c->name, sizeof name);
    memcpy(c, &saved->copy, sizeof *c);
    c->cb = cb;  /* the instance keeps its own environment, its list of states and its handle */
    c->states = states;
    c->next_live = next_live;
    memcpy(c->name, name, sizeof name);
    if (!saved->has_sim && sim) { FMU_SIM_FREE(sim); sim = NULL; }
    c->sim = sim;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Instance *c = live(comp);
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
    log_message(live(c), fmi2Error, "serializing FMU states is not supported");
    return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size) {
    (void)s; (void)b; (void)size;
    log_message(live(c), fmi2Error, "serializing FMU states is not supported");
    return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s) {
    (void)s; (void)b; (void)size;
    log_message(live(c), fmi2Error, "serializing FMU states is not supported");
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference k[], size_t nk, const fmi2Real dk[],
                                        fmi2Real du[]) {
    (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du;
    log_message(live(c), fmi2Error, "directional derivatives are not provided");
    return fmi2Error;
}

/* ---------------------------------------------------------------- Model Exchange */
fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    Instance *c = live(comp);
    if (!allowed(c, "fmi2EnterEventMode", S_EVENT | S_CONT)) return fmi2Error;
    c->mode = S_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    Instance *c = live(comp);
    int changed;
    if (!allowed(c, "fmi2NewDiscreteStates", S_EVENT) || !info) return fmi2Error;
    memset(info, 0, sizeof *info);  /* no time events; the continuous states keep their values */
    if (!c->sim) return fmi2OK;
    if (refresh(c)) return fmi2Error;
    /* the latch's discrete states at this event (engagement, overload): the right-hand side changes */
    changed = FMU_SIM_LATCH_UPDATE(c->sim, c->t, c->x, c->out);
    if (changed < 0) return fmi2Error;
    if (changed) c->fresh = 0;
    return hold_peaks(c) ? fmi2Error : fmi2OK;  /* the loads after the change too */
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    Instance *c = live(comp);
    if (!allowed(c, "fmi2EnterContinuousTimeMode", S_EVENT)) return fmi2Error;
    c->mode = S_CONT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetPrior, fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    Instance *c = live(comp);
    (void)noSetPrior;
    if (!allowed(c, "fmi2CompletedIntegratorStep", S_CONT)) return fmi2Error;
    if (enterEventMode) *enterEventMode = fmi2False;
    if (terminateSimulation) *terminateSimulation = fmi2False;
    return hold_peaks(c) ? fmi2Error : fmi2OK;  /* the step's end into the held peaks */
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    Instance *c = live(comp);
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
    Instance *c = live(comp);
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
    Instance *c = live(comp);
    int refreshed;
    if (!allowed(c, "fmi2GetDerivatives", S_INIT | S_EVENT | S_CONT | S_TERMINATED) || nx != FMU_N_X
        || !derivatives) return fmi2Error;
    if ((refreshed = refresh(c)) != 0) return refresh_status(refreshed);
    memcpy(derivatives, c->dx, sizeof c->dx);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real indicators[], size_t ni) {
    Instance *c = live(comp);
    int temporary = 0, status;
    if (!allowed(c, "fmi2GetEventIndicators", S_INIT | S_EVENT | S_CONT | S_TERMINATED) || ni != FMU_N_Z
        || !indicators) return fmi2Error;
    if (!c->sim) {  /* Initialization Mode: the start values', from a core made for it and freed */
        if (make_sim(c)) return fmi2Error;
        temporary = 1;
        c->fresh = 0;
    }
    status = refresh(c);
    if (!status && FMU_SIM_LATCH_INDICATORS(c->sim, c->x, c->out, indicators) != 0) status = 1;
    if (temporary) { FMU_SIM_FREE(c->sim); c->sim = NULL; c->fresh = 0; }
    return refresh_status(status);
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    Instance *c = live(comp);
    if (!allowed(c, "fmi2GetContinuousStates", S_INIT | S_EVENT | S_CONT | S_TERMINATED) || nx != FMU_N_X
        || !x) return fmi2Error;
    memcpy(x, c->x, sizeof c->x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real nominals[], size_t nx) {
    static const double nominal[FMU_N_X] = FMU_NOMINALS;  /* the layout's magnitudes (modelDescription's) */
    Instance *c = live(comp);
    size_t i;
    if (!allowed(c, "fmi2GetNominalsOfContinuousStates", READABLE | S_INSTANTIATED) || nx != FMU_N_X
        || !nominals) return fmi2Error;
    for (i = 0; i < nx; ++i) nominals[i] = nominal[i];
    return fmi2OK;
}

/* ---------------------------------------------------------------- Co-Simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    log_message(live(c), fmi2Error, "input derivatives are not supported (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    log_message(live(c), fmi2Error, "output derivatives are not provided (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *c = live(comp);
    double t_end;
    int status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(c, "fmi2DoStep", S_STEP)) return fmi2Error;
    t_end = currentCommunicationPoint + communicationStepSize;
    if (!isfinite(currentCommunicationPoint) || !isfinite(communicationStepSize) || !(communicationStepSize > 0.0)
        || !isfinite(t_end) || fabs(currentCommunicationPoint - c->t) > 1e-9 * fmax(1.0, fabs(c->t))) {
        log_message(c, fmi2Error, "fmi2DoStep from %.9g s by %.9g s: the FMU is at %.9g s, and the communication "
                    "point must be that time and the step finite and > 0", currentCommunicationPoint,
                    communicationStepSize, c->t);
        return fmi2Error;
    }
    if (t_end > c->t_stop) {
        if (t_end > c->t_stop + 1e-9 * fmax(1.0, c->t_stop)) {
            log_message(c, fmi2Error, "fmi2DoStep to %.9g s: past the stop time %.9g s of fmi2SetupExperiment",
                        t_end, c->t_stop);
            return fmi2Error;
        }
        t_end = c->t_stop;  /* the last step's end, up to round-off */
    }
    if (push_parameters(c, "fmi2DoStep")) return fmi2Error;
    c->fresh = 0;
    status = FMU_SIM_ADVANCE(c->sim, t_end);
    take_core_state(c);
    if (status == FMU_SIM_ST_OK) return fmi2OK;
    if (status == FMU_SIM_ST_BUDGET) {  /* cut at the step budget; fmi2GetRealStatus gives the time reached */
        log_message(c, fmi2Discard, "fmi2DoStep: %s; the step was cut there (raise the Integer parameter "
                    "dostep_max_steps or call fmi2DoStep with shorter communication steps)", FMU_SIM_MESSAGE(c->sim));
        return fmi2Discard;
    }
    log_message(c, fmi2Error, "fmi2DoStep: %s (at t = %.9g s)", FMU_SIM_MESSAGE(c->sim), c->t);
    c->mode = S_ERROR;
    return fmi2Error;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    log_message(live(c), fmi2Error, "fmi2DoStep never runs asynchronously: nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    log_message(live(c), fmi2Discard, "fmi2GetStatus: fmi2DoStep is always synchronous");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Instance *c = live(comp);
    if (!c || !value) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) { *value = c->t; return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *c = live(comp);
    if (!c || !value) return fmi2Error;
    if (s == fmi2Terminated) { *value = c->mode == S_TERMINATED; return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
