/* Hostile calls into the FMU (built from its sources, e.g. with -fsanitize=address,undefined):
 * every call must return the stated status and touch no memory it does not own.
 * P_PANEL_MASS0 and P_LATCH_X1 (given with -D): positions in p of panel.mass[0] and latch.x1_offset. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_model.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category; (void)message;
}

static int failures = 0;
#define EXPECT(call, want) do { fmi2Status got_ = (call); if (got_ != (want)) { \
    printf("FAIL line %d: %s gave %d, expected %d\n", __LINE__, #call, (int)got_, (int)(want)); ++failures; } } while (0)

static fmi2Component started(const fmi2CallbackFunctions *cb, const char *name) {
    fmi2Component c = fmi2Instantiate(name, fmi2CoSimulation, FMU_GUID, "", cb, fmi2False, fmi2False);
    if (!c) { puts("instantiate failed"); exit(2); }
    EXPECT(fmi2SetupExperiment(c, fmi2True, 1e-6, 0.0, fmi2False, 0.0), fmi2OK);
    EXPECT(fmi2EnterInitializationMode(c), fmi2OK);
    EXPECT(fmi2ExitInitializationMode(c), fmi2OK);
    return c;
}

int main(void) {
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component a, b;
    fmi2FMUstate own = NULL, foreign = NULL;
    fmi2ValueReference vr = FMU_VR_X, bad_vr = 1000000u, int_vr = 0;
    fmi2Real value = 0.0, nan_value = NAN;
    fmi2Integer budget = 1000;
    void *shortbuf = calloc(1, 16);
    char *copied;
    size_t i;
    a = started(&cb, "a");
    b = started(&cb, "b");
    EXPECT(fmi2DoStep(a, NAN, 0.01, fmi2True), fmi2Error);              /* non-finite point */
    EXPECT(fmi2DoStep(a, 0.0, NAN, fmi2True), fmi2Error);
    EXPECT(fmi2DoStep(a, 0.0, INFINITY, fmi2True), fmi2Error);
    EXPECT(fmi2DoStep(a, 0.0, -0.01, fmi2True), fmi2Error);             /* backwards */
    EXPECT(fmi2DoStep(a, 0.0, 0.5, fmi2True), fmi2OK);
    EXPECT(fmi2DoStep(a, 0.2, 0.1, fmi2True), fmi2Error);               /* out of order */
    EXPECT(fmi2GetReal(a, &bad_vr, 1, &value), fmi2Error);
    EXPECT(fmi2SetReal(a, &vr, 1, &nan_value), fmi2Error);
    EXPECT(fmi2SetFMUstate(a, shortbuf), fmi2Error);                   /* short, foreign buffer */
    EXPECT(fmi2GetFMUstate(b, &foreign), fmi2OK);
    EXPECT(fmi2SetFMUstate(a, foreign), fmi2Error);                    /* another instance's */
    EXPECT(fmi2GetFMUstate(a, &own), fmi2OK);
    copied = malloc(4096);                                             /* a copy of its first bytes */
    memcpy(copied, own, 64);
    memset(copied + 64, 0xff, 4096 - 64);
    EXPECT(fmi2SetFMUstate(a, copied), fmi2Error);
    EXPECT(fmi2DoStep(a, 0.5, 0.5, fmi2True), fmi2OK);
    EXPECT(fmi2SetFMUstate(a, own), fmi2OK);                           /* its own is taken */
    EXPECT(fmi2DoStep(a, 0.5, 0.5, fmi2True), fmi2OK);
    EXPECT(fmi2FreeFMUstate(a, &foreign), fmi2Error);                  /* not a's */
    EXPECT(fmi2FreeFMUstate(b, &foreign), fmi2OK);
    EXPECT(fmi2FreeFMUstate(a, &own), fmi2OK);
    fmi2FreeInstance(b);
    /* bounded work: a step budget, then a DoStep of 1e9 s */
    b = fmi2Instantiate("c", fmi2CoSimulation, FMU_GUID, "", &cb, fmi2False, fmi2False);
    EXPECT(fmi2SetInteger(b, &int_vr, 1, &budget), fmi2OK);
    EXPECT(fmi2SetupExperiment(b, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
    EXPECT(fmi2EnterInitializationMode(b), fmi2OK);
    EXPECT(fmi2ExitInitializationMode(b), fmi2OK);
    EXPECT(fmi2DoStep(b, 0.0, 1e9, fmi2True), fmi2Discard);
    EXPECT(fmi2GetRealStatus(b, fmi2LastSuccessfulTime, &value), fmi2OK);
    if (!(value > 0.0 && value < 1e9)) { printf("FAIL: last successful time %g\n", value); ++failures; }
    EXPECT(fmi2DoStep(b, value, 0.01, fmi2True), fmi2OK);              /* it goes on from there */
    for (i = 0; i < 3; ++i) EXPECT(fmi2DoStep(b, value + 0.01 * (double)(i + 1), 0.01, fmi2True), fmi2OK);
    fmi2FreeInstance(b);
    /* the physical checks of p: at the end of initialization, and before each step */
    b = fmi2Instantiate("d", fmi2CoSimulation, FMU_GUID, "", &cb, fmi2False, fmi2False);
    vr = FMU_VR_P + P_PANEL_MASS0;
    value = -1.0;                                                      /* a negative panel mass */
    EXPECT(fmi2SetReal(b, &vr, 1, &value), fmi2OK);
    EXPECT(fmi2SetupExperiment(b, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
    EXPECT(fmi2EnterInitializationMode(b), fmi2OK);
    EXPECT(fmi2ExitInitializationMode(b), fmi2Error);
    fmi2FreeInstance(b);
    b = started(&cb, "e");
    EXPECT(fmi2DoStep(b, 0.0, 0.1, fmi2True), fmi2OK);
    vr = FMU_VR_P + P_LATCH_X1;
    value = 0.0;                                                       /* x1 >= x2 for a moment */
    EXPECT(fmi2SetReal(b, &vr, 1, &value), fmi2OK);
    value = -0.02;                                                     /* ordered again */
    EXPECT(fmi2SetReal(b, &vr, 1, &value), fmi2OK);
    EXPECT(fmi2DoStep(b, 0.1, 0.1, fmi2True), fmi2OK);
    vr = FMU_VR_P + P_PANEL_MASS0;
    value = -3.0;
    EXPECT(fmi2SetReal(b, &vr, 1, &value), fmi2OK);
    EXPECT(fmi2DoStep(b, 0.2, 0.1, fmi2True), fmi2Error);              /* refused, naming it in the log */
    value = 12.0;
    EXPECT(fmi2SetReal(b, &vr, 1, &value), fmi2OK);
    EXPECT(fmi2DoStep(b, 0.2, 0.1, fmi2True), fmi2OK);                 /* a physical p: it goes on */
    fmi2FreeInstance(b);
    EXPECT(fmi2Terminate(a), fmi2OK);
    EXPECT(fmi2DoStep(a, 1.0, 0.1, fmi2True), fmi2Error);              /* after terminate */
    fmi2FreeInstance(a);
    /* stale and foreign pointers: refused or ignored, never read */
    fmi2FreeInstance(a);                                               /* freed twice */
    EXPECT(fmi2DoStep(a, 1.0, 0.1, fmi2True), fmi2Error);              /* after free */
    EXPECT(fmi2GetReal(a, &vr, 1, &value), fmi2Error);
    EXPECT(fmi2SetReal(a, &vr, 1, &value), fmi2Error);
    EXPECT(fmi2Terminate(a), fmi2Error);
    EXPECT(fmi2Reset(a), fmi2Error);
    EXPECT(fmi2DoStep(shortbuf, 0.0, 0.1, fmi2True), fmi2Error);       /* not an instance at all */
    fmi2FreeInstance(shortbuf);
    free(shortbuf);
    free(copied);
    printf("%d failures\n", failures);
    return failures ? 1 : 0;
}
