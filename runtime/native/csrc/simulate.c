/*
 * Closed-loop deployment integrator over the generated model functions (solardeploy runtime).
 *
 * Dormand-Prince 5(4) with error control (Hairer, Norsett, Wanner, "Solving ODEs I", dopri5),
 * its 4th-order dense output for the requested output times, FSAL, the quaternion projected back
 * to unit length after every accepted step, and the attitude controller evaluated inside the
 * right-hand side (continuous) or held between sample instants (zero-order hold; steps then end
 * exactly on the instants). Quadratures integrated alongside the state, with the same error
 * control (the table of runtime/quadratures.py: friction work, latch work, control work, integrals
 * of |tau|_1, |tau|^2, |tau . omega|, |e|^2 and |e|^8). Per accepted step it tracks the first latch crossing of each hinge (located on
 * the dense output), whether the hinge later falls back below its release angle, the peak
 * attitude error per axis, the peak radial load, axial load and bending moment per hinge, and the
 * largest friction-loop residual.
 *
 * Compile together with a model's generated C; the model header is chosen with
 * -DSD_MODEL_HEADER='"<model>.h"'. No global state: everything lives in the caller's buffers
 * and on the stack, so concurrent calls are safe.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include SD_MODEL_HEADER

/* SD_MAXH (hinges), SD_NQUAD, SD_Q_* (quadrature columns), SD_X_* (state offsets) and SD_MODE_* (control modes) come
 * from sd_model_tables.h, written by the runtime from the model's manifest and its quadrature table */
#define SD_MAXX 256
#define SD_MAXY (SD_MAXX + SD_NQUAD)

typedef struct {
    double t_end, rtol, atol, h_init, h_max, h_min;
    double sample_time;  /* 0: continuous control, >0: zero-order hold */
    long max_steps;
    int control_mode;    /* one of SD_MODE_* */
    int n_x, n_h;
    /* the caller's live view of a run (either may be NULL): the integrator stops with status 3 at the
     * next step once *cancel is nonzero, and stores the time of each accepted step in *progress_t */
    volatile const int *cancel;
    volatile double *progress_t;
} SdOptions;

typedef struct {
    long steps, rejected, evaluations;
    double latch_time[SD_MAXH];      /* first crossing of latch_on, -1 if never */
    double min_margin[SD_MAXH];      /* min over t > latch_time of theta - latch_off */
    double peak_error[3];            /* rad, max |e_i| */
    double peak_radial[SD_MAXH];     /* N, max |F_r| */
    double peak_axial[SD_MAXH];      /* N, max |F_a| */
    double peak_bending[SD_MAXH];    /* N m, max |M_b| */
    double peak_friction_residual;
    double fail_t;
} SdSummary;

typedef struct {
    const SdOptions *opt;
    const double *p, *quat_ref, *axes;
    int mode;
    double tau_hold[3];
    int holding;
    long evaluations;
    /* work arrays of the generated functions */
    const casadi_real *arg[SD_SZ_ARG];  /* sized in sd_model_tables.h: the largest of the functions */
    casadi_real *res[SD_SZ_RES];
    casadi_int iw[SD_SZ_IW];
    casadi_real w[SD_SZ_W];
} SdContext;

static int attitude(SdContext *c, const double *x, double *e) {
    c->arg[0] = x + SD_X_QUAT; c->arg[1] = c->quat_ref; c->res[0] = e;
    return attitude_error(c->arg, c->res, c->iw, c->w, 0);
}

static int control_torque(SdContext *c, const double *x, double *tau) {
    int i;
    double e[3];
    const double *omega = x + SD_X_OMEGA;
    if (c->mode == SD_MODE_NONE) { tau[0] = tau[1] = tau[2] = 0.0; return 0; }
    if (attitude(c, x, e)) return 1;
    c->arg[0] = e; c->arg[1] = omega; c->arg[2] = c->p; c->res[0] = tau;
    if (c->mode == SD_MODE_PD) { if (pd_controller(c->arg, c->res, c->iw, c->w, 0)) return 1; }
    else if (c->mode == SD_MODE_FUZZY_SMOOTH) { if (controller_smooth(c->arg, c->res, c->iw, c->w, 0)) return 1; }
    else if (c->mode == SD_MODE_FUZZY) { if (controller(c->arg, c->res, c->iw, c->w, 0)) return 1; }
    else return 1;
    for (i = 0; i < 3; ++i) if (!isfinite(tau[i])) return 1;
    return 0;
}

/* y = [x; quadratures]; fills dy, and optionally wrench (6 n_h), tau_f, tau_l, tau_c, residual */
static int rhs(SdContext *c, const double *y, double *dy, double *wrench, double *tau_f_out,
               double *tau_l_out, double *tau_c_out, double *residual_out) {
    int nx = c->opt->n_x, nh = c->opt->n_h, i;
    double tau[3], tau_f[SD_MAXH], tau_l[SD_MAXH], residual = 0.0, pf = 0.0, pl = 0.0, pc, a1, a2,
        e[3], e2;
    const double *omega = y + SD_X_OMEGA, *theta_dot = y + SD_X_THETA_DOT;
    if (c->holding) memcpy(tau, c->tau_hold, sizeof tau);
    else if (control_torque(c, y, tau)) return 1;
    c->arg[0] = y; c->arg[1] = tau; c->arg[2] = c->p;
    c->res[0] = dy; c->res[1] = wrench; c->res[2] = tau_f; c->res[3] = &residual; c->res[4] = tau_l;
    if (forward_dynamics(c->arg, c->res, c->iw, c->w, 0)) return 1;
    c->evaluations++;
    if (!isfinite(residual)) return 2;  /* an unconverged friction loop is never taken as converged */
    for (i = 0; i < nh; ++i) { pf += tau_f[i] * theta_dot[i]; pl += tau_l[i] * theta_dot[i]; }
    pc = tau[0] * omega[0] + tau[1] * omega[1] + tau[2] * omega[2];
    a1 = fabs(tau[0]) + fabs(tau[1]) + fabs(tau[2]);
    a2 = tau[0] * tau[0] + tau[1] * tau[1] + tau[2] * tau[2];
    dy[nx + SD_Q_FRICTION_WORK] = pf; dy[nx + SD_Q_LATCH_WORK] = pl; dy[nx + SD_Q_CONTROL_WORK] = pc;
    dy[nx + SD_Q_CONTROL_ABS_INTEGRAL] = a1; dy[nx + SD_Q_CONTROL_SQUARE_INTEGRAL] = a2;
    dy[nx + SD_Q_CONTROL_ABS_POWER_INTEGRAL] = fabs(pc);
    if (attitude(c, y, e)) return 1;
    e2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
    dy[nx + SD_Q_ERROR_SQUARE_INTEGRAL] = e2; dy[nx + SD_Q_ERROR_EIGHTH_POWER_INTEGRAL] = e2 * e2 * e2 * e2;
    for (i = 0; i < nx + SD_NQUAD; ++i) if (!isfinite(dy[i])) return 2;
    if (tau_f_out) memcpy(tau_f_out, tau_f, nh * sizeof(double));
    if (tau_l_out) memcpy(tau_l_out, tau_l, nh * sizeof(double));
    if (tau_c_out) memcpy(tau_c_out, tau, sizeof tau);
    if (residual_out) *residual_out = residual;
    return 0;
}

/* |F_r|, |F_a|, |M_b| of every hinge from the wrenches: loads[k], loads[n_h + k], loads[2 n_h + k] */
static void hinge_loads(int nh, const double *axes, const double *wrench, double *loads) {
    int k, i;
    for (k = 0; k < nh; ++k) {
        const double *a = axes + 3 * k, *F = wrench + 6 * k, *M = wrench + 6 * k + 3;
        double fa = F[0] * a[0] + F[1] * a[1] + F[2] * a[2];
        double ma = M[0] * a[0] + M[1] * a[1] + M[2] * a[2];
        double fr2 = 0.0, mb2 = 0.0;
        for (i = 0; i < 3; ++i) {
            double fr = F[i] - fa * a[i], mb = M[i] - ma * a[i];
            fr2 += fr * fr; mb2 += mb * mb;
        }
        loads[k] = sqrt(fr2); loads[nh + k] = fabs(fa); loads[2 * nh + k] = sqrt(mb2);
    }
}

/* an accepted step's loads into the run's peaks and the peaks held since the last output sample */
static void track_loads(const SdOptions *o, const double *axes, const double *wrench, SdSummary *s,
                        double *hold) {
    int k, nh = o->n_h;
    double loads[3 * SD_MAXH];
    hinge_loads(nh, axes, wrench, loads);
    for (k = 0; k < nh; ++k) {
        if (loads[k] > s->peak_radial[k]) s->peak_radial[k] = loads[k];
        if (loads[nh + k] > s->peak_axial[k]) s->peak_axial[k] = loads[nh + k];
        if (loads[2 * nh + k] > s->peak_bending[k]) s->peak_bending[k] = loads[2 * nh + k];
    }
    for (k = 0; k < 3 * nh; ++k) if (loads[k] > hold[k]) hold[k] = loads[k];
}

/* output sample j: the peaks held since the previous sample (and the sample's own loads), then reset */
static void emit_held_loads(int nh, const double *axes, const double *wrench_j, double *hold, double *row) {
    int k;
    double loads[3 * SD_MAXH];
    hinge_loads(nh, axes, wrench_j, loads);
    for (k = 0; k < 3 * nh; ++k) { row[k] = loads[k] > hold[k] ? loads[k] : hold[k]; hold[k] = 0.0; }
}

static const double A21 = 0.2, A31 = 3.0 / 40.0, A32 = 9.0 / 40.0, A41 = 44.0 / 45.0,
    A42 = -56.0 / 15.0, A43 = 32.0 / 9.0, A51 = 19372.0 / 6561.0, A52 = -25360.0 / 2187.0,
    A53 = 64448.0 / 6561.0, A54 = -212.0 / 729.0, A61 = 9017.0 / 3168.0, A62 = -355.0 / 33.0,
    A63 = 46732.0 / 5247.0, A64 = 49.0 / 176.0, A65 = -5103.0 / 18656.0, A71 = 35.0 / 384.0,
    A73 = 500.0 / 1113.0, A74 = 125.0 / 192.0, A75 = -2187.0 / 6784.0, A76 = 11.0 / 84.0;
static const double E1 = 71.0 / 57600.0, E3 = -71.0 / 16695.0, E4 = 71.0 / 1920.0,
    E5 = -17253.0 / 339200.0, E6 = 22.0 / 525.0, E7 = -1.0 / 40.0;
static const double D1 = -12715105075.0 / 11282082432.0, D3 = 87487479700.0 / 32700410799.0,
    D4 = -10690763975.0 / 1880347072.0, D5 = 701980252875.0 / 199316789632.0,
    D6 = -1453857185.0 / 822651844.0, D7 = 69997945.0 / 29380423.0;

static void fail(SdSummary *s, double t, const double *y, int n, double *fail_x, char *msg,
                 int msg_len, const char *reason) {
    s->fail_t = t;
    memcpy(fail_x, y, n * sizeof(double));
    snprintf(msg, (size_t)msg_len, "%s", reason);
}

/* dense output: y(theta) from the 5 continuous-extension vectors */
static double dense(const double *r, int n, int i, double th) {
    double th1 = 1.0 - th;
    return r[i] + th * (r[n + i] + th1 * (r[2 * n + i] + th * (r[3 * n + i] + th1 * r[4 * n + i])));
}

/*
 * Returns 0 on success, 1 on failure, 3 when cancelled through opt->cancel (message, fail_t and
 * fail_x filled for 1 and 3; the summary holds what was tracked up to then).
 * Outputs at t_out[j] (increasing, within [0, t_end]): x_out (n_out x n_x), quad_out
 * (n_out x SD_NQUAD), tau_c_out (n_out x 3), tau_f_out, tau_l_out (n_out x n_h), wrench_out
 * (n_out x 6 n_h), held_out (n_out x 3 n_h: per hinge |F_r|, then |F_a|, then |M_b|, each the
 * largest over the accepted steps since the previous output sample and the sample itself, so
 * that impacts shorter than the output spacing are not lost between samples).
 */
int sd_simulate(const SdOptions *opt, const double *x0, const double *p, const double *quat_ref,
                const double *axes, const double *latch_on, const double *latch_off, int n_out,
                const double *t_out, double *x_out, double *quad_out, double *tau_c_out,
                double *tau_f_out, double *tau_l_out, double *wrench_out, double *held_out, SdSummary *s,
                double *fail_x, char *msg, int msg_len) {
    const int nx = opt->n_x, nh = opt->n_h, ny = nx + SD_NQUAD;
    double y[SD_MAXY], y1[SD_MAXY], yt[SD_MAXY], k1[SD_MAXY], k2[SD_MAXY], k3[SD_MAXY],
        k4[SD_MAXY], k5[SD_MAXY], k6[SD_MAXY], k7[SD_MAXY], rc[5 * SD_MAXY];
    double wrench[6 * SD_MAXH], hold[3 * SD_MAXH], t = 0.0, h, err_old = 1e-4, residual = 0.0;
    double next_sample = opt->sample_time > 0.0 ? 0.0 : INFINITY;
    long sample_index = 1;  /* next_sample = sample_index * sample_time, without summed round-off */
    int i, j = 0, k, status, last;
    SdContext c;
    memset(&c, 0, sizeof c);
    memset(s, 0, sizeof *s);
    c.opt = opt; c.p = p; c.quat_ref = quat_ref; c.axes = axes; c.mode = opt->control_mode;
    if (nx > SD_MAXX || nh > SD_MAXH) { snprintf(msg, (size_t)msg_len, "model too large"); return 1; }
    {
        casadi_int sz_arg, sz_res, sz_iw, sz_w;
        forward_dynamics_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
        if (sz_arg > SD_SZ_ARG || sz_res > SD_SZ_RES || sz_iw > SD_SZ_IW || sz_w > SD_SZ_W) {
            snprintf(msg, (size_t)msg_len, "work arrays of forward_dynamics exceed the runtime's");
            return 1;
        }
    }
    for (k = 0; k < nh; ++k) { s->latch_time[k] = -1.0; s->min_margin[k] = INFINITY; }
    memcpy(y, x0, nx * sizeof(double));
    for (i = nx; i < ny; ++i) y[i] = 0.0;
    if (opt->sample_time > 0.0) {
        if (control_torque(&c, y, c.tau_hold)) { fail(s, t, y, nx, fail_x, msg, msg_len,
                                                      "controller returned a non-finite torque"); return 1; }
        c.holding = 1;
        next_sample = opt->sample_time;
    }
    status = rhs(&c, y, k1, wrench, NULL, NULL, NULL, &residual);
    if (status) { fail(s, t, y, nx, fail_x, msg, msg_len, "non-finite derivative at the initial state"); return 1; }
    for (k = 0; k < 3 * nh; ++k) hold[k] = 0.0;
    track_loads(opt, axes, wrench, s, hold);
    h = opt->h_init;
    while (j < n_out && t_out[j] <= t) {  /* outputs at t = 0 */
        double tc[3];
        if (rhs(&c, y, yt, wrench_out + (size_t)j * 6 * nh, tau_f_out + (size_t)j * nh,
                tau_l_out + (size_t)j * nh, tc, NULL)) { fail(s, t, y, nx, fail_x, msg, msg_len, "non-finite output"); return 1; }
        memcpy(x_out + (size_t)j * nx, y, nx * sizeof(double));
        memcpy(quad_out + (size_t)j * SD_NQUAD, y + nx, SD_NQUAD * sizeof(double));
        memcpy(tau_c_out + (size_t)j * 3, tc, sizeof tc);
        emit_held_loads(nh, axes, wrench_out + (size_t)j * 6 * nh, hold, held_out + (size_t)j * 3 * nh);
        ++j;
    }
    while (t < opt->t_end) {
        double err = 0.0, fac, h_eff;
        if (opt->cancel && *opt->cancel) { fail(s, t, y, nx, fail_x, msg, msg_len, "cancelled"); s->evaluations = c.evaluations; return 3; }
        if (s->steps >= opt->max_steps) { fail(s, t, y, nx, fail_x, msg, msg_len, "maximum number of steps reached"); return 1; }
        h_eff = fmin(h, opt->h_max);
        last = 0;
        if (t + h_eff >= opt->t_end) { h_eff = opt->t_end - t; last = 1; }
        if (t + h_eff >= next_sample) { h_eff = next_sample - t; last = 2; }
        if (h_eff < opt->h_min) {
            fail(s, t, y, nx, fail_x, msg, msg_len, "step size fell below h_min (stiffness or a discontinuity)");
            return 1;
        }
        for (i = 0; i < ny; ++i) yt[i] = y[i] + h_eff * A21 * k1[i];
        status = rhs(&c, yt, k2, NULL, NULL, NULL, NULL, NULL);
        for (i = 0; !status && i < ny; ++i) yt[i] = y[i] + h_eff * (A31 * k1[i] + A32 * k2[i]);
        if (!status) status = rhs(&c, yt, k3, NULL, NULL, NULL, NULL, NULL);
        for (i = 0; !status && i < ny; ++i) yt[i] = y[i] + h_eff * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
        if (!status) status = rhs(&c, yt, k4, NULL, NULL, NULL, NULL, NULL);
        for (i = 0; !status && i < ny; ++i)
            yt[i] = y[i] + h_eff * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
        if (!status) status = rhs(&c, yt, k5, NULL, NULL, NULL, NULL, NULL);
        for (i = 0; !status && i < ny; ++i)
            yt[i] = y[i] + h_eff * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
        if (!status) status = rhs(&c, yt, k6, NULL, NULL, NULL, NULL, NULL);
        for (i = 0; !status && i < ny; ++i)
            y1[i] = y[i] + h_eff * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
        if (!status) status = rhs(&c, y1, k7, wrench, NULL, NULL, NULL, &residual);
        if (status) {  /* a non-finite stage: retry with a much smaller step */
            s->rejected++;
            h = 0.1 * h_eff;
            if (h < opt->h_min) { fail(s, t, y, nx, fail_x, msg, msg_len, "non-finite derivative; step size fell below h_min"); return 1; }
            continue;
        }
        for (i = 0; i < ny; ++i) {
            double sc = opt->atol + opt->rtol * fmax(fabs(y[i]), fabs(y1[i]));
            double e = h_eff * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]) / sc;
            err += e * e;
        }
        err = sqrt(err / ny);
        if (!isfinite(err)) err = 1e10;
        if (err > 1.0) {  /* reject */
            s->rejected++;
            h = h_eff * fmax(0.2, 0.9 * pow(err, -0.2));
            continue;
        }
        /* accept: dense output coefficients, then outputs inside (t, t + h_eff] */
        for (i = 0; i < ny; ++i) {
            double ydiff = y1[i] - y[i], bspl = h_eff * k1[i] - ydiff;
            rc[i] = y[i]; rc[ny + i] = ydiff; rc[2 * ny + i] = bspl;
            rc[3 * ny + i] = ydiff - h_eff * k7[i] - bspl;
            rc[4 * ny + i] = h_eff * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i]);
        }
        /* latch crossings on the dense output (bisection on the interpolant) */
        for (k = 0; k < nh; ++k) {
            int idx = SD_X_THETA + k;
            if (s->latch_time[k] < 0.0 && y1[idx] >= latch_on[k]) {
                double lo = 0.0, hi = 1.0;
                int it;
                if (y[idx] < latch_on[k]) {
                    for (it = 0; it < 60; ++it) {
                        double mid = 0.5 * (lo + hi);
                        if (dense(rc, ny, idx, mid) >= latch_on[k]) hi = mid; else lo = mid;
                    }
                }
                s->latch_time[k] = t + hi * h_eff;
            }
            if (s->latch_time[k] >= 0.0 && y1[idx] - latch_off[k] < s->min_margin[k])
                s->min_margin[k] = y1[idx] - latch_off[k];
        }
        while (j < n_out && t_out[j] <= t + h_eff) {
            double th = (t_out[j] - t) / h_eff, tc[3], qn = 0.0;
            for (i = 0; i < ny; ++i) yt[i] = dense(rc, ny, i, th);
            for (i = SD_X_QUAT; i < SD_X_QUAT + 4; ++i) qn += yt[i] * yt[i];
            for (i = SD_X_QUAT; i < SD_X_QUAT + 4; ++i) yt[i] /= sqrt(qn);
            if (rhs(&c, yt, k2, wrench_out + (size_t)j * 6 * nh, tau_f_out + (size_t)j * nh,
                    tau_l_out + (size_t)j * nh, tc, NULL)) {
                fail(s, t_out[j], yt, nx, fail_x, msg, msg_len, "non-finite derivative at an output time"); return 1;
            }
            memcpy(x_out + (size_t)j * nx, yt, nx * sizeof(double));
            memcpy(quad_out + (size_t)j * SD_NQUAD, yt + nx, SD_NQUAD * sizeof(double));
            memcpy(tau_c_out + (size_t)j * 3, tc, sizeof tc);
            emit_held_loads(nh, axes, wrench_out + (size_t)j * 6 * nh, hold, held_out + (size_t)j * 3 * nh);
            ++j;
        }
        t = last == 1 ? opt->t_end : (last == 2 ? next_sample : t + h_eff);
        memcpy(y, y1, ny * sizeof(double));
        {   /* project the quaternion back to unit length */
            const double *q = y + SD_X_QUAT;
            double qn = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
            for (i = SD_X_QUAT; i < SD_X_QUAT + 4; ++i) y[i] /= qn;
        }
        s->steps++;
        if (opt->progress_t) *opt->progress_t = t;
        track_loads(opt, axes, wrench, s, hold);
        if (residual > s->peak_friction_residual) s->peak_friction_residual = residual;
        {
            double e[3];
            c.arg[0] = y + SD_X_QUAT; c.arg[1] = quat_ref; c.res[0] = e;
            attitude_error(c.arg, c.res, c.iw, c.w, 0);
            for (i = 0; i < 3; ++i) if (fabs(e[i]) > s->peak_error[i]) s->peak_error[i] = fabs(e[i]);
        }
        if (last == 2) {  /* sample instant: new held torque, restart the FSAL derivative */
            if (control_torque(&c, y, c.tau_hold)) { fail(s, t, y, nx, fail_x, msg, msg_len, "controller returned a non-finite torque"); return 1; }
            next_sample = (double)(++sample_index) * opt->sample_time;
            if (rhs(&c, y, k7, NULL, NULL, NULL, NULL, NULL)) { fail(s, t, y, nx, fail_x, msg, msg_len, "non-finite derivative"); return 1; }
        }
        memcpy(k1, k7, ny * sizeof(double));
        fac = 0.9 * pow(err, -0.7 / 5.0) * pow(err_old, 0.4 / 5.0);  /* PI step control */
        fac = fmin(5.0, fmax(0.2, fac));
        err_old = fmax(err, 1e-4);
        if (last != 2 || h_eff >= h) h = h_eff * fac;
    }
    s->evaluations = c.evaluations;
    return 0;
}
