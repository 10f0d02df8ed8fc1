/*
 * @MODEL@: a deployment through the simulation core (generated example).
 *
 *   @MODEL@_deploy [duration_s=40] [control=none|pd|fuzzy|fuzzy_smooth] [rtol=1e-6 (atol rtol/100)]
 *                  [method=auto|dopri5|ros34pw2]
 *
 * From the stowed state with the default parameters (@MODEL@_parameters.h), adaptive
 * integration to 15 s and to the end; prints the hinge angles there, the first latch time of
 * every hinge, the peak hinge loads (refined between steps) and the peak attitude error.
 * Build: cmake -D@UPPER@_EXAMPLES=ON, or `make examples`, or against the installed package:
 *   cc -std=c99 deploy.c $(pkg-config --cflags --libs @MODEL@) -lm
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "@MODEL@.h"
#include "@MODEL@_parameters.h"
#include "@MODEL@_sim.h"

static void print_angles(const @MODEL@_sim *sim) {
    double t, x[@UPPER@_SIM_N_X];
    int k;
    @MODEL@_sim_state(sim, &t, x);
    printf("t %.17g theta", t);
    for (k = 0; k < @UPPER@_SIM_N_HINGES; ++k) printf(" %.17g", x[@UPPER@_X_THETA + k]);
    printf("\n");
}

int main(int argc, char **argv) {
    const char *modes[] = {"none", "pd", "fuzzy", "fuzzy_smooth"};
    const int numbers[] = {@UPPER@_SIM_CONTROL_NONE, @UPPER@_SIM_CONTROL_PD, @UPPER@_SIM_CONTROL_FUZZY,
                           @UPPER@_SIM_CONTROL_FUZZY_SMOOTH};
    double duration = argc > 1 ? atof(argv[1]) : 40.0;
    const char *control = argc > 2 ? argv[2] : "none", *method = argc > 4 ? argv[4] : "auto";
    @MODEL@_sim_options options;
    @MODEL@_sim_summary s;
    @MODEL@_sim *sim;
    char msg[256];
    int k, status;
    if (strcmp(@MODEL@_structure_hash(), @UPPER@_STRUCTURE_HASH) != 0) {
        fprintf(stderr, "the linked library is not the model of these headers\n");
        return 2;
    }
    @MODEL@_sim_options_default(&options);
    options.t_stop = duration;
    options.control_mode = -1;
    for (k = 0; k < 4; ++k) if (strcmp(control, modes[k]) == 0) options.control_mode = numbers[k];
    if (argc > 3) { options.rtol = atof(argv[3]); options.atol = 1e-2 * options.rtol; }
    options.method = strcmp(method, "dopri5") == 0 ? @UPPER@_SIM_METHOD_DOPRI5
                   : strcmp(method, "ros34pw2") == 0 ? @UPPER@_SIM_METHOD_ROS34PW2 : @UPPER@_SIM_METHOD_AUTO;
    status = @MODEL@_sim_create(@MODEL@_p_default, @MODEL@_x_stowed, &options, &sim, msg, sizeof msg);
    if (status != @UPPER@_SIM_OK) { fprintf(stderr, "create: %s\n", msg); return 2; }
    if (duration > 15.0) {
        status = @MODEL@_sim_advance(sim, 15.0);
        if (status == @UPPER@_SIM_OK) print_angles(sim);
    }
    if (status == @UPPER@_SIM_OK) status = @MODEL@_sim_advance(sim, duration);
    if (status != @UPPER@_SIM_OK) {
        double t;
        @MODEL@_sim_state(sim, &t, NULL);
        fprintf(stderr, "failed at t = %.9g s: %s\n", t, @MODEL@_sim_message(sim));
        @MODEL@_sim_free(sim);
        return 1;
    }
    print_angles(sim);
    @MODEL@_sim_get_summary(sim, &s);
    printf("latch_time");
    for (k = 0; k < @UPPER@_SIM_N_HINGES; ++k) printf(" %.17g", s.latch_time[k]);
    printf("\npeak_radial");
    for (k = 0; k < @UPPER@_SIM_N_HINGES; ++k) printf(" %.17g", s.peak_radial[k]);
    printf("\npeak_axial");
    for (k = 0; k < @UPPER@_SIM_N_HINGES; ++k) printf(" %.17g", s.peak_axial[k]);
    printf("\npeak_bending");
    for (k = 0; k < @UPPER@_SIM_N_HINGES; ++k) printf(" %.17g", s.peak_bending[k]);
    printf("\npeak_error %.17g %.17g %.17g\n", s.peak_error[0], s.peak_error[1], s.peak_error[2]);
    printf("steps %ld rejected %ld evaluations %ld\n", s.steps, s.rejected, s.evaluations);
    @MODEL@_sim_free(sim);
    return 0;
}
