/*
 * A minimal FMI 2.0 Co-Simulation master in C (solardeploy bench, section fmu): loads an FMU's
 * binary, runs it from 0 to stop_time at fixed communication steps, reading the given outputs
 * at every point as a master records them, and prints the wall time of the loop (instantiation
 * excluded) and the last values.
 *
 *   cosim_master BINARY GUID STOP_TIME STEP TOLERANCE VR [VR ...]
 */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)category;
    if (status != fmi2OK) fprintf(stderr, "%s: %s\n", name, message);
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

#define LOAD(type, name) type name = (type)dlsym(lib, #name); if (!name) { fprintf(stderr, "no %s\n", #name); return 2; }

int main(int argc, char **argv) {
    void *lib;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    double stop, step, tol, t0, wall, t = 0.0, *values;
    fmi2ValueReference *vr;
    int n, i;
    long k, steps;
    if (argc < 7) { fprintf(stderr, "usage: cosim_master BINARY GUID STOP STEP TOL VR...\n"); return 2; }
    stop = atof(argv[3]); step = atof(argv[4]); tol = atof(argv[5]);
    n = argc - 6;
    vr = malloc((size_t)n * sizeof *vr);
    values = malloc((size_t)n * sizeof *values);
    for (i = 0; i < n; ++i) vr[i] = (fmi2ValueReference)atol(argv[6 + i]);
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    {
        LOAD(fmi2InstantiateTYPE *, fmi2Instantiate)
        LOAD(fmi2SetupExperimentTYPE *, fmi2SetupExperiment)
        LOAD(fmi2EnterInitializationModeTYPE *, fmi2EnterInitializationMode)
        LOAD(fmi2ExitInitializationModeTYPE *, fmi2ExitInitializationMode)
        LOAD(fmi2DoStepTYPE *, fmi2DoStep)
        LOAD(fmi2GetRealTYPE *, fmi2GetReal)
        LOAD(fmi2TerminateTYPE *, fmi2Terminate)
        LOAD(fmi2FreeInstanceTYPE *, fmi2FreeInstance)
        c = fmi2Instantiate("master", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
        if (!c) return 2;
        if (fmi2SetupExperiment(c, fmi2True, tol, 0.0, fmi2True, stop) != fmi2OK ||
            fmi2EnterInitializationMode(c) != fmi2OK || fmi2ExitInitializationMode(c) != fmi2OK) return 2;
        steps = (long)(stop / step + 0.5);
        t0 = now();
        for (k = 0; k < steps; ++k) {
            if (fmi2DoStep(c, t, step, fmi2True) != fmi2OK) { fprintf(stderr, "doStep at %g\n", t); return 1; }
            t = (double)(k + 1) * step;
            if (fmi2GetReal(c, vr, (size_t)n, values) != fmi2OK) return 1;
        }
        wall = now() - t0;
        printf("wall %.9f steps %ld", wall, steps);
        for (i = 0; i < n; ++i) printf(" %.17g", values[i]);
        printf("\n");
        fmi2Terminate(c);
        fmi2FreeInstance(c);
    }
    free(vr);
    free(values);
    return 0;
}
