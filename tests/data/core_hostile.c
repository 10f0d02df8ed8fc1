/* Hostile calls of the C core's API (issue 46), built at the shipped -O2 (and under ASan without
 * the freed-handle part, -DNO_FREED_HANDLES: reading a freed handle is what ASan reports):
 * a handle freed twice and used after its free, sim_series with NULL pointers and a NaN parameter,
 * the step budget of the fixed methods, fixed steps outside the range. @MODEL@ is the model's name. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "@MODEL@_parameters.h"
#include "@MODEL@_sim.h"

static int failures = 0;

#ifndef NO_FREED_HANDLES
/* free wrapped (-Wl,--wrap=free) so that a freed block keeps its bytes, as an allocator may leave
 * them: only the core's own clearing of its tag can then tell a freed handle; a second free of
 * the same block is counted, not done */
static void *freed[64];
static int n_freed = 0, double_frees = 0;
void __wrap_free(void *p) {
    int i;
    if (!p) return;
    for (i = 0; i < n_freed; ++i)
        if (freed[i] == p) { ++double_frees; return; }
    if (n_freed < 64) freed[n_freed++] = p;
}
#endif

static void expect(int ok, const char *what) {
    printf("%s %s\n", ok ? "ok" : "FAILED", what);
    if (!ok) ++failures;
}

static @MODEL@_sim *created(int method, double fixed_step, long budget) {
    @MODEL@_sim_options o;
    @MODEL@_sim *sim = NULL;
    char msg[256];
    @MODEL@_sim_options_default(&o);
    o.method = method;
    o.fixed_step = fixed_step;
    o.max_steps_per_call = budget;
    if (@MODEL@_sim_create(@MODEL@_p_default, @MODEL@_x_stowed, &o, &sim, msg, sizeof msg)) return NULL;
    return sim;
}

int main(void) {
    double x[@UPPER@_SIM_N_X], p[@UPPER@_SIM_N_P], t = -1.0;
    double err[3], kinetic[1], potential[1], linear[3], angular[3], drive[@UPPER@_SIM_N_HINGES],
        cable[@UPPER@_SIM_N_HINGES], quat_ref[4] = {1.0, 0.0, 0.0, 0.0};
    char msg[256];
    int status, method;
    @MODEL@_sim_options o;
    @MODEL@_sim *sim;

#ifndef NO_FREED_HANDLES
    sim = created(@UPPER@_SIM_METHOD_AUTO, 0.0, 0);
    expect(sim != NULL, "create");
    @MODEL@_sim_free(sim);
    @MODEL@_sim_free(sim);  /* a second free: refused, not a double free */
    expect(double_frees == 0, "a handle freed twice is freed once");
    expect(@MODEL@_sim_advance(sim, 1.0) == @UPPER@_SIM_BAD_HANDLE, "advance on a freed handle: BAD_HANDLE");
    expect(@MODEL@_sim_state(sim, &t, x) == @UPPER@_SIM_BAD_HANDLE, "state of a freed handle: BAD_HANDLE");
#endif

    memcpy(x, @MODEL@_x_stowed, sizeof x);
    memcpy(p, @MODEL@_p_default, sizeof p);
    msg[0] = '\0';
    status = @MODEL@_sim_series(1, NULL, p, NULL, err, kinetic, potential, linear, angular, drive, cable, msg,
                                (int)sizeof msg);
    expect(status == @UPPER@_SIM_BAD_ARGUMENT && strstr(msg, "must not be NULL") != NULL, "series with NULL x");
    status = @MODEL@_sim_series(1, x, p, quat_ref, err, NULL, potential, linear, angular, drive, cable, msg,
                                (int)sizeof msg);
    expect(status == @UPPER@_SIM_BAD_ARGUMENT, "series with a NULL output");
    p[0] = NAN;
    status = @MODEL@_sim_series(1, x, p, quat_ref, err, kinetic, potential, linear, angular, drive, cable, msg,
                                (int)sizeof msg);
    expect(status == @UPPER@_SIM_BAD_ARGUMENT && strstr(msg, "must be finite") != NULL, "series with p[0] NaN");
    p[0] = @MODEL@_p_default[0];
    status = @MODEL@_sim_series(-1, x, p, quat_ref, err, kinetic, potential, linear, angular, drive, cable, msg,
                                (int)sizeof msg);
    expect(status == @UPPER@_SIM_BAD_ARGUMENT, "series with n < 0");
    status = @MODEL@_sim_series(1, x, p, quat_ref, err, kinetic, potential, linear, angular, drive, cable, msg,
                                (int)sizeof msg);
    expect(status == @UPPER@_SIM_OK && isfinite(kinetic[0]) && isfinite(potential[0]), "series of a good state");

    for (method = @UPPER@_SIM_METHOD_RK4; method <= @UPPER@_SIM_METHOD_FRAME; ++method) {
        sim = created(method, 1e-4, 1000);
        expect(sim != NULL, "create a fixed-step handle");
        if (!sim) continue;
        status = @MODEL@_sim_advance(sim, 1.0);
        @MODEL@_sim_state(sim, &t, x);
        printf("  method %d: status %d at t = %.9g: %s\n", method, status, t, @MODEL@_sim_message(sim));
        expect(status == @UPPER@_SIM_BUDGET && fabs(t - 0.1) < 1e-9, "advance(1 s) at 1e-4 s stops at the budget");
        status = @MODEL@_sim_advance(sim, 1.0);
        @MODEL@_sim_state(sim, &t, x);
        expect(status == @UPPER@_SIM_BUDGET && fabs(t - 0.2) < 1e-9, "and a further call goes on from there");
        @MODEL@_sim_free(sim);
    }

    @MODEL@_sim_options_default(&o);
    o.method = @UPPER@_SIM_METHOD_RK4;
    o.fixed_step = 1e-300;
    sim = NULL;
    status = @MODEL@_sim_create(@MODEL@_p_default, @MODEL@_x_stowed, &o, &sim, msg, sizeof msg);
    expect(status == @UPPER@_SIM_BAD_ARGUMENT && sim == NULL && strstr(msg, "options.fixed_step") != NULL,
           "a fixed step of 1e-300 s is refused by name");
    o.fixed_step = 10.0;
    status = @MODEL@_sim_create(@MODEL@_p_default, @MODEL@_x_stowed, &o, &sim, msg, sizeof msg);
    expect(status == @UPPER@_SIM_BAD_ARGUMENT && strstr(msg, "options.fixed_step") != NULL,
           "a fixed step of 10 s is refused by name");
    printf("%d failures\n", failures);
    return failures ? 1 : 0;
}
