/*
 * Reference deployment of the 3-panel array with stick-slip hinge friction (stribeck law),
 * integrated with fixed-step classical RK4 using only the generated C (no CasADi, no solardeploy).
 *
 * Build (from this directory):
 *   gcc -std=c99 -O2 -Wall -Wextra -Werror -I../../generated/array3_stribeck \
 *       deploy_rk4.c ../../generated/array3_stribeck/array3_stribeck.c -o deploy_rk4 -lm
 * Run:   ./deploy_rk4 [t_end_s [step_s]]      (defaults: 15 s, 5e-4 s)
 * Starts from the stowed state (array3_stribeck_x_stowed) with no control torque (tau_c = 0).
 * Prints the final time, the final state x as "name value" lines (%.17g), the largest
 * friction-loop residual seen and, per hinge, whether it ended latched. Expected at 15 s with
 * the default p: every hinge latched ("latched 1 1 1 1"), residual below 1e-12.
 * Exits 3 when the linked library is not the model the header describes.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "array3_stribeck.h"
#include "array3_stribeck_parameters.h"

#define NX ARRAY3_STRIBECK_N_X
#define NH ARRAY3_STRIBECK_N_HINGES

/* work arrays sized by the generated header; the caller owns them (no global state) */
typedef struct {
    const casadi_real *arg[array3_stribeck_forward_dynamics_SZ_ARG];
    casadi_real *res[array3_stribeck_forward_dynamics_SZ_RES];
    casadi_int iw[array3_stribeck_forward_dynamics_SZ_IW + 1];
    casadi_real w[array3_stribeck_forward_dynamics_SZ_W + 1];
    double max_residual;
} Workspace;

static int derivative(Workspace *ws, const double *x, const double *tau_c, double *x_dot) {
    double residual = 0.0;
    ws->arg[0] = x;
    ws->arg[1] = tau_c;
    ws->arg[2] = array3_stribeck_p_default;
    ws->res[0] = x_dot;
    ws->res[1] = NULL;  /* wrench not needed here */
    ws->res[2] = NULL;  /* friction torques not needed */
    ws->res[3] = &residual;
    ws->res[4] = NULL;
    if (array3_stribeck_forward_dynamics(ws->arg, ws->res, ws->iw, ws->w, 0) != 0) return 1;
    if (residual > ws->max_residual) ws->max_residual = residual;
    return 0;
}

int main(int argc, char **argv) {
    const double t_end = argc > 1 ? atof(argv[1]) : 15.0;
    const double h = argc > 2 ? atof(argv[2]) : 5e-4;
    const double tau_c[3] = {0.0, 0.0, 0.0};
    double x[NX] = {0.0}, k1[NX], k2[NX], k3[NX], k4[NX], tmp[NX];
    Workspace ws = {.max_residual = 0.0};
    long n_steps, step;
    int i;

    if (!(t_end > 0.0) || !(h > 0.0)) {
        fprintf(stderr, "usage: %s [t_end_s > 0 [step_s > 0]]\n", argv[0]);
        return 2;
    }
    n_steps = (long)floor(t_end / h + 0.5);
    if (strcmp(array3_stribeck_structure_hash(), ARRAY3_STRIBECK_STRUCTURE_HASH) != 0) {
        fprintf(stderr, "the linked library is not the model of array3_stribeck_parameters.h\n");
        return 3;
    }
    for (i = 0; i < NX; ++i) x[i] = array3_stribeck_x_stowed[i];

    for (step = 0; step < n_steps; ++step) {
        if (derivative(&ws, x, tau_c, k1)) return 1;
        for (i = 0; i < NX; ++i) tmp[i] = x[i] + 0.5 * h * k1[i];
        if (derivative(&ws, tmp, tau_c, k2)) return 1;
        for (i = 0; i < NX; ++i) tmp[i] = x[i] + 0.5 * h * k2[i];
        if (derivative(&ws, tmp, tau_c, k3)) return 1;
        for (i = 0; i < NX; ++i) tmp[i] = x[i] + h * k3[i];
        if (derivative(&ws, tmp, tau_c, k4)) return 1;
        for (i = 0; i < NX; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        for (i = 0; i < NX; ++i) {
            if (!isfinite(x[i])) {
                fprintf(stderr, "non-finite state x[%d] at t = %.6f s\n", i, (step + 1) * h);
                return 1;
            }
        }
    }
    printf("t %.17g\n", n_steps * h);
    for (i = 0; i < NX; ++i) printf("%s %.17g\n", array3_stribeck_state_names[i], x[i]);
    printf("max_friction_residual %.3g\n", ws.max_residual);
    printf("latched");  /* above the angle where the latch releases (deployed + x1_offset) */
    for (i = 0; i < NH; ++i) {
        const double release = array3_stribeck_p_default[ARRAY3_STRIBECK_P_HINGES_DEPLOYED_ANGLE_0 + i]
            + array3_stribeck_p_default[ARRAY3_STRIBECK_P_LATCH_X1_OFFSET];
        printf(" %d", x[ARRAY3_STRIBECK_X_THETA + i] > release);
    }
    printf("\n");
    return 0;
}
