/*
 * array3_torque: the fixed-step (real-time) mode of the simulation core (generated example).
 *
 *   array3_torque_realtime [duration_s=40] [step_s=0.001] [control=none|pd|fuzzy|fuzzy_smooth] [method=frame|rk4]
 *
 * From the stowed state with the default parameters, one step per frame, bounded work and no
 * allocation after create: array3_torque_sim_step_frame (the default: one L-stable ROS34PW2 step, split
 * into at most ARRAY3_TORQUE_SIM_FRAME_SUBSTEPS substeps around a latch impact, which RK4 at a 1 ms frame
 * cannot resolve) or array3_torque_sim_step_fixed (RK4, four right-hand sides: the cheap method for the
 * smooth phases); reports the mean and worst-case wall time per step
 * against the step (the real-time budget), the 99th and 99.9th percentiles (the worst step of a
 * desktop machine is often an interrupt, not the model), the first latch times and the peak
 * radial loads.
 * Build: cmake -DARRAY3_TORQUE_EXAMPLES=ON, or `make examples`.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "array3_torque_parameters.h"
#include "array3_torque_sim.h"

static int by_value(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv) {
    const char *modes[] = {"none", "pd", "fuzzy", "fuzzy_smooth"};
    const int numbers[] = {ARRAY3_TORQUE_SIM_CONTROL_NONE, ARRAY3_TORQUE_SIM_CONTROL_PD, ARRAY3_TORQUE_SIM_CONTROL_FUZZY,
                           ARRAY3_TORQUE_SIM_CONTROL_FUZZY_SMOOTH};
    double duration = argc > 1 ? atof(argv[1]) : 40.0, dt = argc > 2 ? atof(argv[2]) : 1e-3;
    const char *control = argc > 3 ? argv[3] : "none", *method = argc > 4 ? argv[4] : "frame";
    int frame;
    double worst = 0.0, total = 0.0, t_worst = 0.0, *walls;
    long n, i;
    int k;
    array3_torque_sim_options options;
    array3_torque_sim_summary s;
    array3_torque_sim *sim;
    char msg[256];
    if (!(dt > 0.0) || !(duration > 0.0)) { fprintf(stderr, "duration and step must be > 0\n"); return 2; }
    frame = strcmp(method, "frame") == 0;
    if (!frame && strcmp(method, "rk4") != 0) { fprintf(stderr, "method %s: allowed frame, rk4\n", method); return 2; }
    array3_torque_sim_options_default(&options);
    options.control_mode = -1;
    for (k = 0; k < 4; ++k) if (strcmp(control, modes[k]) == 0) options.control_mode = numbers[k];
    if (array3_torque_sim_create(array3_torque_p_default, array3_torque_x_stowed, &options, &sim, msg, sizeof msg)
        != ARRAY3_TORQUE_SIM_OK) {
        fprintf(stderr, "create: %s\n", msg);
        return 2;
    }
    n = (long)(duration / dt + 0.5);
    walls = malloc((size_t)n * sizeof *walls);  /* before the loop: the steps allocate nothing */
    if (!walls) { fprintf(stderr, "out of memory\n"); return 2; }
    for (i = 0; i < n; ++i) {
        double t0 = now(), wall;
        int status = frame ? array3_torque_sim_step_frame(sim, dt) : array3_torque_sim_step_fixed(sim, dt);
        wall = now() - t0;
        if (status != ARRAY3_TORQUE_SIM_OK) {
            fprintf(stderr, "step %ld: %s\n", i, array3_torque_sim_message(sim));
            array3_torque_sim_free(sim);
            free(walls);
            return 1;
        }
        walls[i] = wall;
        total += wall;
        if (wall > worst) { worst = wall; t_worst = (double)(i + 1) * dt; }
    }
    array3_torque_sim_get_summary(sim, &s);
    qsort(walls, (size_t)n, sizeof *walls, by_value);
    /* the ratio to real time, said the right way round on either side of 1 */
    printf("method %s, substepped frames %ld\n", method, frame ? (long)s.steps_stiff : 0L);
    printf("steps %ld of %.6g s: mean %.3f us, worst %.3f us (at t = %.3f s) = %.4f of the step "
           "(%.3gx %s than real time at the worst step); p99 %.3f us, p99.9 %.3f us\n", n, dt,
           1e6 * total / (double)n, 1e6 * worst, t_worst, worst / dt, worst <= dt ? dt / worst : worst / dt,
           worst <= dt ? "faster" : "slower", 1e6 * walls[(n * 99) / 100], 1e6 * walls[(n * 999) / 1000]);
    free(walls);
    printf("latch_time");
    for (k = 0; k < ARRAY3_TORQUE_SIM_N_HINGES; ++k) printf(" %.9g", s.latch_time[k]);
    printf("\npeak_radial");
    for (k = 0; k < ARRAY3_TORQUE_SIM_N_HINGES; ++k) printf(" %.6g", s.peak_radial[k]);
    printf("\n");
    array3_torque_sim_free(sim);
    return 0;
}
