/*
 * Reference deployment of the 3-panel array with stick-slip hinge friction (stribeck law),
 * integrated with fixed-step classical RK4 using only the generated C (no CasADi, no solardeploy).
 *
 * Build (from this directory):
 *   gcc -std=c99 -O2 -Wall -Wextra -Werror -I../../generated/array3_stribeck \
 *       deploy_rk4.c ../../generated/array3_stribeck/array3_stribeck.c -o deploy_rk4 -lm
 * Run:   ./deploy_rk4 [t_end_s [step_s]]      (defaults: 15 s, 5e-4 s)
 * Prints the final time and state x, one "index value" pair per line (%.17g), then the
 * largest friction-loop residual seen. No control torque (tau_c = 0).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "array3_stribeck.h"
#include "array3_stribeck_parameters.h"

#define NX ARRAY3_STRIBECK_N_X
#define NH ARRAY3_STRIBECK_N_HINGES

/* work arrays sized by the generated header; the caller owns them (no global state) */
typedef struct {
    const casadi_real *arg[forward_dynamics_SZ_ARG];
    casadi_real *res[forward_dynamics_SZ_RES];
    casadi_int iw[forward_dynamics_SZ_IW + 1];
    casadi_real w[forward_dynamics_SZ_W + 1];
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
    if (forward_dynamics(ws->arg, ws->res, ws->iw, ws->w, 0) != 0) return 1;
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
    x[ARRAY3_STRIBECK_X_QUAT] = 1.0; /* unit quaternion (w, x, y, z): bus axes = inertial axes */
    for (i = 0; i < NH; ++i) x[ARRAY3_STRIBECK_X_THETA + i] = array3_stribeck_initial_angles[i];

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
    for (i = 0; i < NX; ++i) printf("%d %.17g\n", i, x[i]);
    printf("max_friction_residual %.3g\n", ws.max_residual);
    return 0;
}
