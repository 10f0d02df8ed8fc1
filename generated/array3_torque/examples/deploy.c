/*
 * array3_torque: a deployment through the simulation core (generated example).
 *
 *   array3_torque_deploy [duration_s=40] [control=none|pd|fuzzy|fuzzy_smooth] [rtol=1e-6 (atol rtol/100)]
 *                  [method=auto|dopri5|ros34pw2]
 *
 * From the stowed state with the default parameters (array3_torque_parameters.h), adaptive
 * integration to 15 s and to the end; prints the hinge angles there, the first latch time of
 * every hinge, the peak hinge loads (refined between steps) and the peak attitude error.
 * Build: cmake -DARRAY3_TORQUE_EXAMPLES=ON, or `make examples`, or against the installed package:
 *   cc -std=c99 deploy.c $(pkg-config --cflags --libs array3_torque) -lm
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "array3_torque.h"
#include "array3_torque_parameters.h"
#include "array3_torque_sim.h"

static void print_angles(const array3_torque_sim *sim) {
    double t, x[ARRAY3_TORQUE_SIM_N_X];
    int k;
    array3_torque_sim_state(sim, &t, x);
    printf("t %.17g theta", t);
    for (k = 0; k < ARRAY3_TORQUE_SIM_N_HINGES; ++k) printf(" %.17g", x[ARRAY3_TORQUE_X_THETA + k]);
    printf("\n");
}

int main(int argc, char **argv) {
    const char *modes[] = {"none", "pd", "fuzzy", "fuzzy_smooth"};
    const int numbers[] = {ARRAY3_TORQUE_SIM_CONTROL_NONE, ARRAY3_TORQUE_SIM_CONTROL_PD, ARRAY3_TORQUE_SIM_CONTROL_FUZZY,
                           ARRAY3_TORQUE_SIM_CONTROL_FUZZY_SMOOTH};
    double duration = argc > 1 ? atof(argv[1]) : 40.0;
    const char *control = argc > 2 ? argv[2] : "none", *method = argc > 4 ? argv[4] : "auto";
    array3_torque_sim_options options;
    array3_torque_sim_summary s;
    array3_torque_sim *sim;
    char msg[256];
    int k, status;
    if (strcmp(array3_torque_structure_hash(), ARRAY3_TORQUE_STRUCTURE_HASH) != 0) {
        fprintf(stderr, "the linked library is not the model of these headers\n");
        return 2;
    }
    array3_torque_sim_options_default(&options);
    options.t_stop = duration;
    options.control_mode = -1;
    for (k = 0; k < 4; ++k) if (strcmp(control, modes[k]) == 0) options.control_mode = numbers[k];
    if (argc > 3) { options.rtol = atof(argv[3]); options.atol = 1e-2 * options.rtol; }
    options.method = strcmp(method, "dopri5") == 0 ? ARRAY3_TORQUE_SIM_METHOD_DOPRI5
                   : strcmp(method, "ros34pw2") == 0 ? ARRAY3_TORQUE_SIM_METHOD_ROS34PW2 : ARRAY3_TORQUE_SIM_METHOD_AUTO;
    status = array3_torque_sim_create(array3_torque_p_default, array3_torque_x_stowed, &options, &sim, msg, sizeof msg);
    if (status != ARRAY3_TORQUE_SIM_OK) { fprintf(stderr, "create: %s\n", msg); return 2; }
    if (duration > 15.0) {
        status = array3_torque_sim_advance(sim, 15.0);
        if (status == ARRAY3_TORQUE_SIM_OK) print_angles(sim);
    }
    if (status == ARRAY3_TORQUE_SIM_OK) status = array3_torque_sim_advance(sim, duration);
    if (status != ARRAY3_TORQUE_SIM_OK) {
        double t;
        array3_torque_sim_state(sim, &t, NULL);
        fprintf(stderr, "failed at t = %.9g s: %s\n", t, array3_torque_sim_message(sim));
        array3_torque_sim_free(sim);
        return 1;
    }
    print_angles(sim);
    array3_torque_sim_get_summary(sim, &s);
    printf("latch_time");
    for (k = 0; k < ARRAY3_TORQUE_SIM_N_HINGES; ++k) printf(" %.17g", s.latch_time[k]);
    printf("\npeak_radial");
    for (k = 0; k < ARRAY3_TORQUE_SIM_N_HINGES; ++k) printf(" %.17g", s.peak_radial[k]);
    printf("\npeak_axial");
    for (k = 0; k < ARRAY3_TORQUE_SIM_N_HINGES; ++k) printf(" %.17g", s.peak_axial[k]);
    printf("\npeak_bending");
    for (k = 0; k < ARRAY3_TORQUE_SIM_N_HINGES; ++k) printf(" %.17g", s.peak_bending[k]);
    printf("\npeak_error %.17g %.17g %.17g\n", s.peak_error[0], s.peak_error[1], s.peak_error[2]);
    printf("steps %ld rejected %ld evaluations %ld\n", s.steps, s.rejected, s.evaluations);
    array3_torque_sim_free(sim);
    return 0;
}
