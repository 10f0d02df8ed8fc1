/*
 * The right-hand side and the observers of the simulation core.
 *
 * The right-hand side is the model's forward_dynamics with the control torque (the law of the
 * control mode, from the table sim_tables.c writes from the control-mode registry, evaluated
 * continuously or held between sample instants, plus the external torque) and the quadratures
 * (QUADRATURES of codegen/sim_tables.py: friction, latch and control work, integrals of |tau|_1,
 * |tau|^2, |tau . omega|, |e|^2 and |e|^8). Per accepted step the observers track the first
 * latch crossing of each hinge (located on the dense output), whether it later falls back below
 * its release angle, the peak attitude error per axis, the peak radial load, axial load and
 * bending moment per hinge (local maxima of the step-end loads refined by golden-section search
 * on the dense output), the peaks held since the last output time, and the largest friction-loop
 * residual. An unconverged friction loop is never taken as converged: the stage is rejected.
 */
#include <math.h>
#include <string.h>

#include "sim_core.h"

void SD_PREFIX(normalise_quaternion)(double *y) {
#if SD_FIXED_BASE
    (void)y;  /* a clamped bus has no quaternion */
#else
    double qn = 0.0;
    int i;
    for (i = SD_X_QUAT; i < SD_X_QUAT + 4; ++i) qn += y[i] * y[i];
    qn = sqrt(qn);
    for (i = SD_X_QUAT; i < SD_X_QUAT + 4; ++i) y[i] /= qn;
#endif
}

int SD_PREFIX(attitude)(SD_SIM *c, const double *x, double *e) {
#if SD_FIXED_BASE
    (void)c; (void)x;
    e[0] = e[1] = e[2] = 0.0;  /* a clamped bus keeps its attitude */
    return 0;
#else
    c->arg[SD_ARG_ATTITUDE_ERROR_QUAT] = x + SD_X_QUAT; c->arg[SD_ARG_ATTITUDE_ERROR_QUAT_REF] = c->quat_ref;
    c->res[SD_RES_ATTITUDE_ERROR_E] = e;
    return SD_ATTITUDE_ERROR(c->arg, c->res, c->iw, c->w, 0);
#endif
}

/* the control law's torque (of the control mode, from the table of sim_tables.c) at the attitude
 * error e and the rates of x; 1 if it fails or is not finite */
int SD_PREFIX(law_torque)(SD_SIM *c, const double *x, const double *e, double *tau) {
    int i;
    sd_casadi_function law = SD_PREFIX(control_laws)[c->opt.control_mode];
    if (!law) { tau[0] = tau[1] = tau[2] = 0.0; return 0; }
    c->arg[SD_ARG_LAW_E] = e; c->arg[SD_ARG_LAW_E_DOT] = x + SD_X_OMEGA; c->arg[SD_ARG_LAW_P] = c->p;
    c->res[SD_RES_LAW_TAU_C] = tau;
    if (law(c->arg, c->res, c->iw, c->w, 0)) return 1;
    for (i = 0; i < 3; ++i) if (!isfinite(tau[i])) return 1;
    return 0;
}

/* the torque on the bus: the held or the law's, plus the external torque */
int SD_PREFIX(control_torque)(SD_SIM *c, const double *x, const double *e, double *tau) {
    int i;
    if (c->holding) memcpy(tau, c->tau_hold, 3 * sizeof(double));
    else if (SD_PREFIX(law_torque)(c, x, e, tau)) return 1;
    for (i = 0; i < 3; ++i) tau[i] += c->tau_ext[i];
    return 0;
}

/* x_dot alone (no quadratures) for the torque tau: the W matrix's differences */
int SD_PREFIX(dynamics)(SD_SIM *c, const double *x, const double *tau, double *x_dot) {
    double residual = 0.0;
    int i;
    c->arg[SD_ARG_FORWARD_DYNAMICS_X] = x; c->arg[SD_ARG_FORWARD_DYNAMICS_TAU_C] = tau;
    c->arg[SD_ARG_FORWARD_DYNAMICS_P] = c->p;
    for (i = 0; i < SD_N_RES_FORWARD_DYNAMICS; ++i) c->res[i] = NULL;
    c->res[SD_RES_FORWARD_DYNAMICS_X_DOT] = x_dot; c->res[SD_RES_FORWARD_DYNAMICS_FRICTION_RESIDUAL] = &residual;
    if (SD_FORWARD_DYNAMICS(c->arg, c->res, c->iw, c->w, 0)) return 1;
    c->s.evaluations++;
    if (!(residual <= SD_MAX_FRICTION_RESIDUAL)) { c->loop_unconverged = 1; c->unconverged_residual = residual; return 2; }
    for (i = 0; i < SD_NX; ++i) if (!isfinite(x_dot[i])) return 2;
    return 0;
}

/* y = [x; quadratures]: dy, and where asked the wrench (6 n_h), tau_f, tau_l, tau_c, residual, e */
int SD_PREFIX(rhs)(SD_SIM *c, const double *y, double *dy, double *wrench, double *tau_f_out,
                   double *tau_l_out, double *tau_c_out, double *residual_out, double *e_out) {
    int i;
    double tau[3], tau_f[SD_NH], tau_l[SD_NH], residual = 0.0, pf = 0.0, pl = 0.0, pc = 0.0, pd = 0.0, pr = 0.0;
    double e[3], e2;
    const double *theta_dot = y + SD_X_THETA_DOT;
#if !SD_FIXED_BASE
    const double *omega = y + SD_X_OMEGA;
#endif
    if (SD_PREFIX(attitude)(c, y, e) || SD_PREFIX(control_torque)(c, y, e, tau)) return 1;
    c->arg[SD_ARG_FORWARD_DYNAMICS_X] = y; c->arg[SD_ARG_FORWARD_DYNAMICS_TAU_C] = tau;
    c->arg[SD_ARG_FORWARD_DYNAMICS_P] = c->p;
    for (i = 0; i < SD_N_RES_FORWARD_DYNAMICS; ++i) c->res[i] = NULL;
    c->res[SD_RES_FORWARD_DYNAMICS_X_DOT] = dy; c->res[SD_RES_FORWARD_DYNAMICS_WRENCH] = wrench;
    c->res[SD_RES_FORWARD_DYNAMICS_TAU_FRICTION] = tau_f; c->res[SD_RES_FORWARD_DYNAMICS_FRICTION_RESIDUAL] = &residual;
    c->res[SD_RES_FORWARD_DYNAMICS_TAU_LATCH] = tau_l;
#ifdef SD_RES_FORWARD_DYNAMICS_DAMPING_POWER
    c->res[SD_RES_FORWARD_DYNAMICS_DAMPING_POWER] = &pd;  /* flexible panels: their dampers */
#endif
#ifdef SD_RES_FORWARD_DYNAMICS_RIG_POWER
    c->res[SD_RES_FORWARD_DYNAMICS_RIG_POWER] = &pr;  /* a clamped bus on its rig: the supports' friction */
#endif
    if (SD_FORWARD_DYNAMICS(c->arg, c->res, c->iw, c->w, 0)) return 1;
    c->s.evaluations++;
    if (!(residual <= SD_MAX_FRICTION_RESIDUAL)) { c->loop_unconverged = 1; c->unconverged_residual = residual; return 2; }
    for (i = 0; i < SD_NH; ++i) { pf += tau_f[i] * theta_dot[i]; pl += tau_l[i] * theta_dot[i]; }
    pf += pr;  /* the rig's supports (0 without): friction_work books every friction of the test */
#if !SD_FIXED_BASE
    pc = tau[0] * omega[0] + tau[1] * omega[1] + tau[2] * omega[2];
#endif
    e2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
    dy[SD_NX + SD_Q_FRICTION_WORK] = pf;
    dy[SD_NX + SD_Q_LATCH_WORK] = pl;
    dy[SD_NX + SD_Q_CONTROL_WORK] = pc;
    dy[SD_NX + SD_Q_CONTROL_ABS_INTEGRAL] = fabs(tau[0]) + fabs(tau[1]) + fabs(tau[2]);
    dy[SD_NX + SD_Q_CONTROL_SQUARE_INTEGRAL] = tau[0] * tau[0] + tau[1] * tau[1] + tau[2] * tau[2];
    dy[SD_NX + SD_Q_CONTROL_ABS_POWER_INTEGRAL] = fabs(pc);
    dy[SD_NX + SD_Q_ERROR_SQUARE_INTEGRAL] = e2;
    dy[SD_NX + SD_Q_ERROR_EIGHTH_POWER_INTEGRAL] = e2 * e2 * e2 * e2;
    dy[SD_NX + SD_Q_STRUCTURAL_DAMPING_WORK] = -pd;
    for (i = 0; i < SD_NH; ++i) dy[SD_NX + SD_Q_LATCH_IMPULSE + i] = tau_l[i];
    for (i = 0; i < SD_NY; ++i) if (!isfinite(dy[i])) return 2;
    if (tau_f_out) memcpy(tau_f_out, tau_f, sizeof tau_f);
    if (tau_l_out) memcpy(tau_l_out, tau_l, sizeof tau_l);
    if (tau_c_out) memcpy(tau_c_out, tau, sizeof tau);
    if (residual_out) *residual_out = residual;
    if (e_out) memcpy(e_out, e, sizeof e);
    return 0;
}

/* |F_r|, |F_a|, |M_b| of every hinge from the wrenches: loads[k], loads[n_h + k], loads[2 n_h + k] */
void SD_PREFIX(hinge_loads)(SD_SIM *c, const double *wrench, double *loads) {
    /* the exported hinge_loads: the one load split (modeling/loads.py split_wrench) */
    c->arg[SD_ARG_HINGE_LOADS_WRENCH] = wrench; c->arg[SD_ARG_HINGE_LOADS_P] = c->p;
    c->res[SD_RES_HINGE_LOADS_RADIAL] = loads; c->res[SD_RES_HINGE_LOADS_AXIAL] = loads + SD_NH;
    c->res[SD_RES_HINGE_LOADS_BENDING] = loads + 2 * SD_NH;
    (void)SD_HINGE_LOADS(c->arg, c->res, c->iw, c->w, 0);  /* plain arithmetic: it cannot fail */
}

#ifdef SD_PANEL_LOADS
/* the panel series at the state y with hinge wrenches ``wrench`` (SD_N_PANEL_LOADS values) */
static void panel_loads(SD_SIM *c, const double *y, const double *wrench, double *values) {
    c->arg[SD_ARG_PANEL_LOADS_X] = y; c->arg[SD_ARG_PANEL_LOADS_WRENCH] = wrench;
    c->arg[SD_ARG_PANEL_LOADS_P] = c->p;
    c->res[SD_RES_PANEL_LOADS_BENDING_MOMENT] = values;
    c->res[SD_RES_PANEL_LOADS_TORSION_MOMENT] = values + SD_N_PANEL_SECTIONS;
    c->res[SD_RES_PANEL_LOADS_TIP_DEFLECTION] = values + 2 * SD_N_PANEL_SECTIONS;
    c->res[SD_RES_PANEL_LOADS_TIP_TWIST] = values + 2 * SD_N_PANEL_SECTIONS + SD_N_PANELS;
    (void)SD_PANEL_LOADS(c->arg, c->res, c->iw, c->w, 0);  /* plain arithmetic: it cannot fail */
}

/* the panel series at y into the peaks held since the last output */
static void hold_panel_loads(SD_SIM *c, const double *y, const double *wrench) {
    double values[SD_N_PANEL_LOADS];
    int k;
    panel_loads(c, y, wrench, values);
    for (k = 0; k < SD_N_PANEL_LOADS; ++k)
        if (fabs(values[k]) > c->hold[3 * SD_NH + k]) c->hold[3 * SD_NH + k] = fabs(values[k]);
}
#endif

/* loads at a point y of the trajectory (its hinge wrenches ``wrench``) into the run's peaks and
 * the peaks held since the last output */
void SD_PREFIX(track_loads)(SD_SIM *c, const double *y, const double *wrench) {
    int k;
    double loads[3 * SD_NH];
#ifdef SD_PANEL_LOADS
    hold_panel_loads(c, y, wrench);
#else
    (void)y;
#endif
    SD_PREFIX(hinge_loads)(c, wrench, loads);
    for (k = 0; k < SD_NH; ++k) {
        if (loads[k] > c->s.peak_radial[k]) c->s.peak_radial[k] = loads[k];
        if (loads[SD_NH + k] > c->s.peak_axial[k]) c->s.peak_axial[k] = loads[SD_NH + k];
        if (loads[2 * SD_NH + k] > c->s.peak_bending[k]) c->s.peak_bending[k] = loads[2 * SD_NH + k];
    }
    for (k = 0; k < 3 * SD_NH; ++k) if (loads[k] > c->hold[k]) c->hold[k] = loads[k];
}

/* the run's peak so far of load series k (hinge_loads' order) */
static double run_peak(const SD_SIM *c, int k) {
    if (k < SD_NH) return c->s.peak_radial[k];
    if (k < 2 * SD_NH) return c->s.peak_axial[k - SD_NH];
    return c->s.peak_bending[k - 2 * SD_NH];
}

#define SD_PEAK_FRACTION 0.5   /* local maxima of the step-end loads above this part of the peak ... */
#define SD_PEAK_ITERATIONS 6   /* ... are refined by this many golden-section steps (8 evaluations) */

/* load series k on the dense output of the last two steps at time tau, tracked like a step end's */
static int loads_on_dense(SD_SIM *c, double tau, int k, double *value) {
    const double *rc = tau < c->t_last ? c->rc_prev : c->rc;
    double th = tau < c->t_last ? (tau - c->t_prev) / c->h_prev : (tau - c->t_last) / c->h_last;
    double wrench[6 * SD_NH], loads[3 * SD_NH];
    int i;
    for (i = 0; i < SD_NY; ++i) c->yt[i] = SD_PREFIX(dense)(rc, i, th);
    SD_PREFIX(normalise_quaternion)(c->yt);
    if (SD_PREFIX(rhs)(c, c->yt, c->k[5], wrench, NULL, NULL, NULL, NULL, NULL)) return 1;
    SD_PREFIX(track_loads)(c, c->yt, wrench);
    SD_PREFIX(hinge_loads)(c, wrench, loads);
    *value = loads[k];
    return 0;
}

/* The latch impacts last milliseconds and peak between step ends: where load series k of the
 * step ends has a local maximum at t_last (the end of the earlier of the last two steps), a
 * golden-section search over both steps on the dense output finds the peak between them (the
 * dense output is accurate to the tolerance: the refined peak is the trajectory's, not the step
 * spacing's). Every evaluated point enters the peaks, so a peak can only rise towards the true one. */
static int refine_peak(SD_SIM *c, int k) {
    const double gr = 0.6180339887498949;
    double lo = c->t_prev, hi = c->t_last + c->h_last, x1 = hi - gr * (hi - lo), x2 = lo + gr * (hi - lo), f1, f2;
    int it;
    if (loads_on_dense(c, x1, k, &f1) || loads_on_dense(c, x2, k, &f2)) return 1;
    for (it = 0; it < SD_PEAK_ITERATIONS; ++it) {
        if (f1 > f2) {
            hi = x2; x2 = x1; f2 = f1; x1 = hi - gr * (hi - lo);
            if (loads_on_dense(c, x1, k, &f1)) return 1;
        } else {
            lo = x1; x1 = x2; f1 = f2; x2 = lo + gr * (hi - lo);
            if (loads_on_dense(c, x2, k, &f2)) return 1;
        }
    }
    return 0;
}

/* after an accepted step (its end loads from c->wrench): refine the local maxima at the previous
 * step end, then track this step end's loads; shifts the kept loads */
int SD_PREFIX(refine_peaks)(SD_SIM *c) {
    double loads_now[3 * SD_NH];
    int k;
    SD_PREFIX(hinge_loads)(c, c->wrench, loads_now);
    if (c->have_prev == 2) {
        for (k = 0; k < 3 * SD_NH; ++k) {
            if (c->loads_prev[k] > c->loads_prev2[k] && c->loads_prev[k] >= loads_now[k] &&
                c->loads_prev[k] >= SD_PEAK_FRACTION * run_peak(c, k) && refine_peak(c, k)) return 1;
        }
    }
    SD_PREFIX(track_loads)(c, c->y, c->wrench);
    memcpy(c->loads_prev2, c->loads_prev, sizeof c->loads_prev);
    memcpy(c->loads_prev, loads_now, sizeof loads_now);
    if (c->have_prev < 2) ++c->have_prev;
    return 0;
}

/* first latch crossings in the step from y0 (t0) to y1 (t0 + h): by bisection on the dense
 * output of c->rc (dense != 0) or on the straight line between the ends; then the margins */
void SD_PREFIX(latch_crossings)(SD_SIM *c, const double *y0, const double *y1, double t0, double h, int dense) {
    int k;
    for (k = 0; k < SD_NH; ++k) {
        int idx = SD_X_THETA + k;
        if (c->s.latch_time[k] < 0.0 && y1[idx] >= c->latch_on[k]) {
            double lo = 0.0, hi = 1.0;
            int it;
            if (y0[idx] < c->latch_on[k]) {
                if (dense) {
                    for (it = 0; it < 60; ++it) {
                        double mid = 0.5 * (lo + hi);
                        if (SD_PREFIX(dense)(c->rc, idx, mid) >= c->latch_on[k]) hi = mid; else lo = mid;
                    }
                } else {
                    hi = (c->latch_on[k] - y0[idx]) / (y1[idx] - y0[idx]);
                }
            }
            c->s.latch_time[k] = t0 + hi * h;
        }
        if (c->s.latch_time[k] >= 0.0 && y1[idx] - c->latch_off[k] < c->s.min_margin[k])
            c->s.min_margin[k] = y1[idx] - c->latch_off[k];
    }
}

/* the right-hand side at y with every output of it into c->out (wrench, torques, residual, e) */
int SD_PREFIX(rhs_outputs)(SD_SIM *c, const double *y, double *dy) {
    double *out = c->out;
    return SD_PREFIX(rhs)(c, y, dy, out + SD_OUT_WRENCH, out + SD_OUT_TAU_FRICTION, out + SD_OUT_TAU_LATCH,
                          out + SD_OUT_TAU_C, out + SD_OUT_FRICTION_RESIDUAL, out + SD_OUT_E);
}

/* the outputs at the state y (the current time's) whose right-hand side outputs rhs_outputs put
 * in c->out: loads, held peaks (reported and reset), energies, momenta, quadratures; c->y_at_t */
int SD_PREFIX(finish_sample)(SD_SIM *c, const double *y) {
    double *out = c->out, loads[3 * SD_NH], kin, pot;
    int k;
    memcpy(c->y_at_t, y, sizeof c->y_at_t);
    SD_PREFIX(hinge_loads)(c, out + SD_OUT_WRENCH, loads);
    for (k = 0; k < SD_NH; ++k) {
        out[SD_OUT_RADIAL_LOAD + k] = loads[k];
        out[SD_OUT_AXIAL_LOAD + k] = loads[SD_NH + k];
        out[SD_OUT_BENDING_MOMENT + k] = loads[2 * SD_NH + k];
    }
    for (k = 0; k < 3 * SD_NH; ++k) if (loads[k] > c->hold[k]) c->hold[k] = loads[k];
    for (k = 0; k < SD_NH; ++k) {
        out[SD_OUT_RADIAL_LOAD_PEAK + k] = c->hold[k];
        out[SD_OUT_AXIAL_LOAD_PEAK + k] = c->hold[SD_NH + k];
        out[SD_OUT_BENDING_MOMENT_PEAK + k] = c->hold[2 * SD_NH + k];
    }
#ifdef SD_PANEL_LOADS
    panel_loads(c, y, out + SD_OUT_WRENCH, out + SD_OUT_PANEL_BENDING_MOMENT);
    for (k = 0; k < SD_N_PANEL_LOADS; ++k) {
        const double v = fabs(out[SD_OUT_PANEL_BENDING_MOMENT + k]);
        if (v > c->hold[3 * SD_NH + k]) c->hold[3 * SD_NH + k] = v;
        out[SD_OUT_PANEL_BENDING_MOMENT_PEAK + k] = c->hold[3 * SD_NH + k];
    }
#endif
    for (k = 0; k < SD_N_HOLD; ++k) c->hold[k] = 0.0;
    if (c->opt.energy_outputs) {
        c->arg[SD_ARG_ENERGY_X] = y; c->arg[SD_ARG_ENERGY_P] = c->p;
        c->res[SD_RES_ENERGY_KINETIC] = &kin; c->res[SD_RES_ENERGY_POTENTIAL] = &pot;
        if (SD_ENERGY(c->arg, c->res, c->iw, c->w, 0)) return 1;
        out[SD_OUT_KINETIC_ENERGY] = kin;
        out[SD_OUT_POTENTIAL_ENERGY] = pot;
        c->arg[SD_ARG_MOMENTUM_X] = y; c->arg[SD_ARG_MOMENTUM_P] = c->p;
        c->res[SD_RES_MOMENTUM_LINEAR] = out + SD_OUT_LINEAR_MOMENTUM;
        c->res[SD_RES_MOMENTUM_ANGULAR] = out + SD_OUT_ANGULAR_MOMENTUM;
        if (SD_MOMENTUM(c->arg, c->res, c->iw, c->w, 0)) return 1;
    }
    memcpy(out + SD_OUT_QUADRATURES, y + SD_NX, SD_NQ * sizeof(double));
    memcpy(out + SD_OUT_LATCH_TIME, c->s.latch_time, SD_NH * sizeof(double));
    for (k = 0; k < SD_NH; ++k) out[SD_OUT_LATCH_ENGAGED + k] = SD_PREFIX(latch_engaged)(c, y, k);
    return 0;
}

/* the outputs at the state y: rhs_outputs, then finish_sample */
int SD_PREFIX(sample)(SD_SIM *c, const double *y) {
    double dy[SD_NY];
    return SD_PREFIX(rhs_outputs)(c, y, dy) || SD_PREFIX(finish_sample)(c, y);
}
