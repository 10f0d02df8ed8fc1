/* The simulation core allocates nothing after create: malloc, calloc, realloc and free are wrapped
 * (-Wl,--wrap=...) and counted around advance and step_fixed calls. @MODEL@ is the model's name. */
#include <stdio.h>
#include <stdlib.h>

#include "@MODEL@_parameters.h"
#include "@MODEL@_sim.h"

static long calls = 0;
void *__real_malloc(size_t n);
void *__real_calloc(size_t n, size_t m);
void *__real_realloc(void *p, size_t n);
void __real_free(void *p);
void *__wrap_malloc(size_t n) { ++calls; return __real_malloc(n); }
void *__wrap_calloc(size_t n, size_t m) { ++calls; return __real_calloc(n, m); }
void *__wrap_realloc(void *p, size_t n) { ++calls; return __real_realloc(p, n); }
void __wrap_free(void *p) { ++calls; __real_free(p); }

int main(void) {
    @MODEL@_sim_options o;
    @MODEL@_sim *sim;
    double out[@UPPER@_SIM_N_OUTPUTS], t, x[@UPPER@_SIM_N_X];
    char msg[256];
    long before, i;
    int status = 0;
    @MODEL@_sim_options_default(&o);
    o.control_mode = @UPPER@_SIM_CONTROL_FUZZY;
    if (@MODEL@_sim_create(@MODEL@_p_default, @MODEL@_x_stowed, &o, &sim, msg, sizeof msg)) { puts(msg); return 2; }
    before = calls;
    for (i = 0; i < 12000 && !status; ++i) status = @MODEL@_sim_step_fixed(sim, 1e-3);  /* 12 s: through the latch impacts */
    if (!status) status = @MODEL@_sim_outputs(sim, out) || @MODEL@_sim_state(sim, &t, x);
    for (i = 1; i <= 100 && !status; ++i) status = @MODEL@_sim_advance(sim, 12.0 + 0.05 * (double)i);
    before = calls - before;  /* counted before printf, which may allocate its buffer */
    printf("status %d allocations %ld t %.6f\n", status, before, t);
    @MODEL@_sim_free(sim);
    return status ? 1 : (before == 0 ? 0 : 3);
}
