/* A small FMI 2.0 master for the FMU's own sources, built with a memory checker (MemorySanitizer,
 * valgrind): every value the FMU returns or logs must be initialised.
 *
 *   fmu_master me T   Model Exchange to T s: an adaptive Bogacki-Shampine 3(2) integrator
 *                     (rtol 1e-6, atol 1e-6 times each state's nominal) that honours fmi2Discard
 *                     (the step is halved and retried), with the latch events handled after each
 *                     step, every output read, and one FMU state saved, restored and freed.
 *   fmu_master cs T   Co-Simulation to T s in 10 ms communication steps, every output read.
 *
 * In Model Exchange it also asks for the derivatives at a state far outside the bristles' steady
 * state (DISCARD_PROBE: every entry of x scaled by 1e3, where the friction loop of a load-dependent
 * law has no fixed point) and requires fmi2Discard or fmi2OK and an instance that stays usable.
 * Prints a checksum of the final state and outputs (which a second run must reproduce exactly) and
 * "<n> discards, 0 failures" at the end. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_model.h"

static int failures = 0, discards = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    char text[1024];
    va_list ap;
    (void)env; (void)name; (void)category;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap);
    va_end(ap);
    if (status >= fmi2Error) printf("log %d: %s\n", (int)status, text);
}

#define CHECK(call) do { fmi2Status got_ = (call); if (got_ != fmi2OK) { \
    printf("FAIL line %d: %s gave %d\n", __LINE__, #call, (int)got_); ++failures; return 1; } } while (0)

/* every output and derivative variable, folded into a checksum of their bits */
static double read_all(fmi2Component c) {
    static fmi2ValueReference vr[FMU_VR_P];
    static fmi2Real value[FMU_VR_P];
    double sum = 0.0;
    unsigned i;
    for (i = 0; i < FMU_VR_P; ++i) vr[i] = i;
    if (fmi2GetReal(c, vr, FMU_VR_P, value) != fmi2OK) { puts("FAIL: fmi2GetReal of every variable"); ++failures; }
    for (i = 0; i < FMU_VR_P; ++i) sum += value[i] * (double)(i + 1);
    return sum;
}

/* derivatives at (t, x): 0 OK, 1 discard, 2 error */
static int derivatives(fmi2Component c, double t, const double *x, double *dx) {
    fmi2Status s;
    if (fmi2SetTime(c, t) != fmi2OK || fmi2SetContinuousStates(c, x, FMU_N_X) != fmi2OK) return 2;
    s = fmi2GetDerivatives(c, dx, FMU_N_X);
    if (s == fmi2Discard) { ++discards; return 1; }
    return s == fmi2OK ? 0 : 2;
}

static int event_iteration(fmi2Component c) {
    fmi2EventInfo info;
    do {
        CHECK(fmi2NewDiscreteStates(c, &info));
        if (info.terminateSimulation) { puts("FAIL: the FMU asked to terminate"); ++failures; return 1; }
    } while (info.newDiscreteStatesNeeded);
    return 0;
}

static int model_exchange(double t_end) {
    static const double nominal_start[FMU_N_X] = FMU_NOMINALS;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("me", fmi2ModelExchange, FMU_GUID, "", &cb, fmi2False, fmi2False);
    double x[FMU_N_X], x_try[FMU_N_X], x3[FMU_N_X], k1[FMU_N_X], k2[FMU_N_X], k3[FMU_N_X], k4[FMU_N_X];
    double z[FMU_N_Z], z_new[FMU_N_Z], nominal[FMU_N_X], probe[FMU_N_X], probe_dx[FMU_N_X];
    double t = 0.0, h = 1e-4, checksum = 0.0, t_saved = 0.0;
    fmi2Boolean enter_event = fmi2False, terminate = fmi2False;
    fmi2FMUstate saved = NULL;
    long steps = 0, rejected = 0;
    int i, fsal = 0, r;
    if (!c) { puts("FAIL: instantiate"); return 1; }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, t_end));
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));
    if (event_iteration(c)) return 1;
    CHECK(fmi2EnterContinuousTimeMode(c));
    CHECK(fmi2GetContinuousStates(c, x, FMU_N_X));
    CHECK(fmi2GetNominalsOfContinuousStates(c, nominal, FMU_N_X));
    for (i = 0; i < FMU_N_X; ++i)
        if (nominal[i] != nominal_start[i]) { printf("FAIL: nominal %d\n", i); ++failures; }
    CHECK(fmi2GetEventIndicators(c, z, FMU_N_Z));
    /* the discard probe: far outside the model's domain, then back */
    for (i = 0; i < FMU_N_X; ++i) probe[i] = x[i] * 1e3 + 1e-3;
    r = derivatives(c, 0.0, probe, probe_dx);
    if (r == 2) { puts("FAIL: the probe state gave fmi2Error, not fmi2Discard"); ++failures; }
    if (derivatives(c, t, x, k1) != 0) { puts("FAIL: the derivatives after the probe"); ++failures; return 1; }
    fsal = 1;
    while (t < t_end && !terminate) {
        const double step = fmin(h, t_end - t);
        double err = 0.0;
        /* Bogacki-Shampine 3(2), first same as last */
        if (!fsal && (r = derivatives(c, t, x, k1)) != 0) { printf("FAIL: derivatives at t = %g\n", t); ++failures; return 1; }
        for (i = 0; i < FMU_N_X; ++i) x_try[i] = x[i] + 0.5 * step * k1[i];
        if ((r = derivatives(c, t + 0.5 * step, x_try, k2)) == 0) {
            for (i = 0; i < FMU_N_X; ++i) x_try[i] = x[i] + 0.75 * step * k2[i];
            if ((r = derivatives(c, t + 0.75 * step, x_try, k3)) == 0) {
                for (i = 0; i < FMU_N_X; ++i) x3[i] = x[i] + step * (2.0 / 9 * k1[i] + 1.0 / 3 * k2[i] + 4.0 / 9 * k3[i]);
                if ((r = derivatives(c, t + step, x3, k4)) == 0)
                    for (i = 0; i < FMU_N_X; ++i) {
                        const double e = step * (-5.0 / 72 * k1[i] + 1.0 / 12 * k2[i] + 1.0 / 9 * k3[i] - 1.0 / 8 * k4[i]);
                        const double w = 1e-6 * (fabs(x3[i]) + nominal[i]);
                        if (fabs(e) / w > err) err = fabs(e) / w;
                    }
            }
        }
        if (r == 2) { printf("FAIL: fmi2Error at t = %.9g\n", t); ++failures; return 1; }
        if (r == 1 || err > 1.0) {  /* discarded or too inaccurate: a smaller step from (t, x) */
            h = r == 1 ? 0.5 * step : step * fmax(0.2, 0.9 * pow(err, -1.0 / 3));
            ++rejected;
            fsal = 0;
            if (h < 1e-12) { printf("FAIL: the step fell below 1e-12 s at t = %.9g\n", t); ++failures; return 1; }
            continue;
        }
        t += step;
        memcpy(x, x3, sizeof x);
        memcpy(k1, k4, sizeof k1);
        fsal = 1;
        ++steps;
        h = step * fmin(5.0, 0.9 * pow(fmax(err, 1e-10), -1.0 / 3));
        CHECK(fmi2CompletedIntegratorStep(c, fmi2True, &enter_event, &terminate));
        CHECK(fmi2GetEventIndicators(c, z_new, FMU_N_Z));
        for (i = 0; i < FMU_N_Z; ++i) if ((z[i] > 0.0) != (z_new[i] > 0.0)) enter_event = fmi2True;
        if (enter_event) {
            CHECK(fmi2EnterEventMode(c));
            if (event_iteration(c)) return 1;
            CHECK(fmi2EnterContinuousTimeMode(c));
            CHECK(fmi2GetContinuousStates(c, x, FMU_N_X));
            CHECK(fmi2GetEventIndicators(c, z_new, FMU_N_Z));
            fsal = 0;
        }
        memcpy(z, z_new, sizeof z);
        if (steps % 97 == 0) checksum += read_all(c) * 1e-9;
        if (steps == 1000) { CHECK(fmi2GetFMUstate(c, &saved)); t_saved = t; }
        if (steps == 2000) {  /* back to the saved state, and on from there: the same steps again */
            CHECK(fmi2SetFMUstate(c, saved));
            CHECK(fmi2FreeFMUstate(c, &saved));
            CHECK(fmi2SetFMUstate(c, NULL) == fmi2Error ? fmi2OK : fmi2Error);
            CHECK(fmi2GetContinuousStates(c, x, FMU_N_X));
            CHECK(fmi2GetEventIndicators(c, z, FMU_N_Z));
            t = t_saved;
            fsal = 0;
        }
    }
    for (i = 0; i < FMU_N_X; ++i) checksum += x[i] * (double)(i + 1);
    checksum += read_all(c);
    printf("model exchange to %g s: %ld steps, %ld rejected, checksum %.17g\n", t, steps, rejected, checksum);
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    return 0;
}

static int co_simulation(double t_end) {
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("cs", fmi2CoSimulation, FMU_GUID, "", &cb, fmi2False, fmi2False);
    double t = 0.0, checksum = 0.0;
    long n = 0;
    if (!c) { puts("FAIL: instantiate"); return 1; }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, t_end));
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));
    while (t < t_end - 1e-12) {
        CHECK(fmi2DoStep(c, t, 0.01, fmi2True));
        t = (double)(++n) * 0.01;
        checksum += read_all(c) * 1e-9;
    }
    checksum += read_all(c);
    printf("co-simulation to %g s: checksum %.17g\n", t, checksum);
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    return 0;
}

int main(int argc, char **argv) {
    double t_end;
    if (argc != 3 || (strcmp(argv[1], "me") && strcmp(argv[1], "cs"))) {
        puts("usage: fmu_master me|cs T");
        return 2;
    }
    t_end = atof(argv[2]);
    if (strcmp(argv[1], "me") == 0) model_exchange(t_end);
    else co_simulation(t_end);
    printf("%d discards, %d failures\n", discards, failures);
    return failures ? 1 : 0;
}
