/*
 * Closed-loop deployment integrator over the generated model functions (solardeploy runtime).
 *
 * Two methods with error control, and a switch between them (SdOptions.method):
 * - Dormand-Prince 5(4) (Hairer, Norsett, Wanner, "Solving ODEs I", dopri5) with its 4th-order
 *   dense output and FSAL: the method of the non-stiff phases;
 * - ROS34PW2, the 4-stage, 3rd-order, L-stable, stiffly accurate Rosenbrock-W method of Rang and
 *   Angermann (BIT 45, 2005) with its embedded 2nd-order solution: linearly implicit, so its step
 *   is not bound by the explicit stability limit of the latch-impact and latched/stick phases
 *   (real eigenvalues down to -4000 1/s). Being a W-method, its order holds for any matrix W in
 *   place of the Jacobian, so W (a forward-difference Jacobian of the state derivative, the
 *   quadratures left explicit) is reused over many steps and recomputed only after a rejected
 *   step or every SD_W_MAX_AGE accepted ones; the LU factors of I - h gamma W are formed per step.
 *   Cubic Hermite dense output (3rd order, as the method);
 * - auto (the default): DOPRI5 while it is not stiff; on Hairer's stiffness test (h |lambda|
 *   estimated from the last two stages above SD_STIFF_RATIO on SD_STIFF_COUNT accepted steps,
 *   reset by six non-stiff ones) it switches to ROS34PW2, and back when the W-method's step times
 *   the spectral radius of W (power iteration) stays below SD_BACK_RATIO, inside DOPRI5's
 *   stability interval (3.3 on the negative real axis), for SD_NONSTIFF_COUNT steps. Thresholds
 *   chosen by measurement on the default deployment (solardeploy bench, section simulation).
 * The quaternion is projected back to unit length after every accepted step, and the attitude
 * controller is evaluated inside the right-hand side (continuous) or held between sample instants
 * (zero-order hold; steps then end exactly on the instants). Quadratures integrated alongside the
 * state, with the same error control (the table of runtime/quadratures.py: friction work, latch
 * work, control work, integrals of |tau|_1, |tau|^2, |tau . omega|, |e|^2 and |e|^8). Per accepted
 * step it tracks the first latch crossing of each hinge (located on the dense output), whether
 * the hinge later falls back below its release angle, the peak attitude error per axis, the peak
 * radial load, axial load and bending moment per hinge, and the largest friction-loop residual.
 *
 * Compile together with a model's generated C; the model header is chosen with
 * -DSD_MODEL_HEADER='"<model>.h"'. No global state: everything lives in the caller's buffers,
 * on the stack and in one work block allocated and freed by each call, so concurrent calls are safe.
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
/* the largest relative friction-loop residual a right-hand side is taken with (the generated loop
 * reaches 1e-13 at the reference parameters and 4e-10 with mu_static three times theirs) */
#define SD_MAX_FRICTION_RESIDUAL 1e-6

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
    int method;          /* one of SD_METHOD_* */
} SdOptions;

enum { SD_METHOD_DOPRI5 = 0, SD_METHOD_ROSW = 1, SD_METHOD_AUTO = 2 };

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
    long steps_stiff;                /* accepted steps taken by ROS34PW2 */
    long jacobians;                  /* W matrices formed (n_x evaluations each) */
    long switches;                   /* method changes of the auto mode */
} SdSummary;

typedef struct {
    const SdOptions *opt;
    const double *p, *quat_ref, *axes;
    int mode;
    double tau_hold[3];
    int holding;
    long *evaluations;  /* the summary's count of right-hand sides */
    int loop_unconverged;  /* a friction-loop residual above SD_MAX_FRICTION_RESIDUAL was met */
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

/* the control torque for the attitude error e and the rates of x */
static int control_law(SdContext *c, const double *x, const double *e, double *tau) {
    int i;
    const double *omega = x + SD_X_OMEGA;
    if (c->mode == SD_MODE_NONE) { tau[0] = tau[1] = tau[2] = 0.0; return 0; }
    c->arg[0] = e; c->arg[1] = omega; c->arg[2] = c->p; c->res[0] = tau;
    if (c->mode == SD_MODE_PD) { if (pd_controller(c->arg, c->res, c->iw, c->w, 0)) return 1; }
    else if (c->mode == SD_MODE_FUZZY_SMOOTH) { if (controller_smooth(c->arg, c->res, c->iw, c->w, 0)) return 1; }
    else if (c->mode == SD_MODE_FUZZY) { if (controller(c->arg, c->res, c->iw, c->w, 0)) return 1; }
    else return 1;
    for (i = 0; i < 3; ++i) if (!isfinite(tau[i])) return 1;
    return 0;
}

static int control_torque(SdContext *c, const double *x, double *tau) {
    double e[3];
    if (c->mode == SD_MODE_NONE) { tau[0] = tau[1] = tau[2] = 0.0; return 0; }
    if (attitude(c, x, e)) return 1;
    return control_law(c, x, e, tau);
}

/* x_dot alone (no quadratures) for the control torque tau: the W matrix's differences */
static int dynamics(SdContext *c, const double *x, const double *tau, double *x_dot) {
    double residual = 0.0;
    int i;
    c->arg[0] = x; c->arg[1] = tau; c->arg[2] = c->p;
    c->res[0] = x_dot; c->res[1] = NULL; c->res[2] = NULL; c->res[3] = &residual; c->res[4] = NULL;
    if (forward_dynamics(c->arg, c->res, c->iw, c->w, 0)) return 1;
    (*c->evaluations)++;
    if (!(residual <= SD_MAX_FRICTION_RESIDUAL)) { c->loop_unconverged = 1; return 2; }
    for (i = 0; i < c->opt->n_x; ++i) if (!isfinite(x_dot[i])) return 2;
    return 0;
}

/* y = [x; quadratures]; fills dy, and optionally wrench (6 n_h), tau_f, tau_l, tau_c, residual */
static int rhs(SdContext *c, const double *y, double *dy, double *wrench, double *tau_f_out,
               double *tau_l_out, double *tau_c_out, double *residual_out) {
    int nx = c->opt->n_x, nh = c->opt->n_h, i;
    double tau[3], tau_f[SD_MAXH], tau_l[SD_MAXH], residual = 0.0, pf = 0.0, pl = 0.0, pc, a1, a2,
        e[3], e2;
    const double *omega = y + SD_X_OMEGA, *theta_dot = y + SD_X_THETA_DOT;
    if (attitude(c, y, e)) return 1;
    if (c->holding) memcpy(tau, c->tau_hold, sizeof tau);
    else if (control_law(c, y, e, tau)) return 1;
    c->arg[0] = y; c->arg[1] = tau; c->arg[2] = c->p;
    c->res[0] = dy; c->res[1] = wrench; c->res[2] = tau_f; c->res[3] = &residual; c->res[4] = tau_l;
    if (forward_dynamics(c->arg, c->res, c->iw, c->w, 0)) return 1;
    (*c->evaluations)++;
    /* an unconverged friction loop is never taken as converged: the stage is rejected */
    if (!(residual <= SD_MAX_FRICTION_RESIDUAL)) { c->loop_unconverged = 1; return 2; }
    for (i = 0; i < nh; ++i) { pf += tau_f[i] * theta_dot[i]; pl += tau_l[i] * theta_dot[i]; }
    pc = tau[0] * omega[0] + tau[1] * omega[1] + tau[2] * omega[2];
    a1 = fabs(tau[0]) + fabs(tau[1]) + fabs(tau[2]);
    a2 = tau[0] * tau[0] + tau[1] * tau[1] + tau[2] * tau[2];
    dy[nx + SD_Q_FRICTION_WORK] = pf; dy[nx + SD_Q_LATCH_WORK] = pl; dy[nx + SD_Q_CONTROL_WORK] = pc;
    dy[nx + SD_Q_CONTROL_ABS_INTEGRAL] = a1; dy[nx + SD_Q_CONTROL_SQUARE_INTEGRAL] = a2;
    dy[nx + SD_Q_CONTROL_ABS_POWER_INTEGRAL] = fabs(pc);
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

/* dense output: y(theta) from the 5 continuous-extension vectors */
static double dense(const double *r, int n, int i, double th) {
    double th1 = 1.0 - th;
    return r[i] + th * (r[n + i] + th1 * (r[2 * n + i] + th * (r[3 * n + i] + th1 * r[4 * n + i])));
}

/* the run's peak so far of load series k (hinge_loads' order) */
static double run_peak(const SdSummary *s, int nh, int k) {
    if (k < nh) return s->peak_radial[k];
    if (k < 2 * nh) return s->peak_axial[k - nh];
    return s->peak_bending[k - 2 * nh];
}

#define SD_PEAK_FRACTION 0.5   /* local maxima of the step-end loads above this part of the peak ... */
#define SD_PEAK_ITERATIONS 6   /* ... are refined by this many golden-section steps (8 evaluations) */

/* The loads on the dense output at time tau of the last two accepted steps (the earlier one over
 * [ta, ta + ha] with coefficients rca, the later over [tb, tb + hb] with rcb), taken into the
 * run's peaks and the held peaks like a step end's; load series k is returned in *value */
static int loads_on_dense(SdContext *c, const double *axes, int ny, double tau, double ta, double ha,
                          const double *rca, double tb, double hb, const double *rcb, double *yt,
                          double *work, SdSummary *s, double *hold, int k, double *value) {
    const int nh = c->opt->n_h;
    const double *rc = tau < tb ? rca : rcb;
    double th = tau < tb ? (tau - ta) / ha : (tau - tb) / hb, qn = 0.0, wrench[6 * SD_MAXH], loads[3 * SD_MAXH];
    int i;
    for (i = 0; i < ny; ++i) yt[i] = dense(rc, ny, i, th);
    for (i = SD_X_QUAT; i < SD_X_QUAT + 4; ++i) qn += yt[i] * yt[i];
    for (i = SD_X_QUAT; i < SD_X_QUAT + 4; ++i) yt[i] /= sqrt(qn);
    if (rhs(c, yt, work, wrench, NULL, NULL, NULL, NULL)) return 1;
    track_loads(c->opt, axes, wrench, s, hold);
    hinge_loads(nh, axes, wrench, loads);
    *value = loads[k];
    return 0;
}

/* The latch impacts last milliseconds and peak between step ends: where load series k of the
 * step ends has a local maximum at tb (the end of the earlier of the last two steps), a
 * golden-section search over [ta, tb + hb] on the dense output finds the peak between them (the
 * dense output is accurate to the tolerance: the refined peak is the trajectory's, not the step
 * spacing's). Every evaluated point enters the peaks, so a peak can only rise towards the true one. */
static int refine_peak(SdContext *c, const double *axes, int ny, int k, double ta, double ha,
                       const double *rca, double tb, double hb, const double *rcb, double *yt,
                       double *work, SdSummary *s, double *hold) {
    const double gr = 0.6180339887498949;
    double lo = ta, hi = tb + hb, x1 = hi - gr * (hi - lo), x2 = lo + gr * (hi - lo), f1, f2;
    int it;
    if (loads_on_dense(c, axes, ny, x1, ta, ha, rca, tb, hb, rcb, yt, work, s, hold, k, &f1) ||
        loads_on_dense(c, axes, ny, x2, ta, ha, rca, tb, hb, rcb, yt, work, s, hold, k, &f2)) return 1;
    for (it = 0; it < SD_PEAK_ITERATIONS; ++it) {
        if (f1 > f2) {
            hi = x2; x2 = x1; f2 = f1; x1 = hi - gr * (hi - lo);
            if (loads_on_dense(c, axes, ny, x1, ta, ha, rca, tb, hb, rcb, yt, work, s, hold, k, &f1)) return 1;
        } else {
            lo = x1; x1 = x2; f1 = f2; x2 = lo + gr * (hi - lo);
            if (loads_on_dense(c, axes, ny, x2, ta, ha, rca, tb, hb, rcb, yt, work, s, hold, k, &f2)) return 1;
        }
    }
    return 0;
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

/* ROS34PW2 (Rang, Angermann 2005): stage states y + sum_j RA_ij k_j, stage matrices
 * (I - h RG W) k_i = h f(stage i) + h W sum_j RGAM_ij k_j, solution sum b_i k_i, embedded sum bh_i k_i.
 * Checked to be of order 3 (embedded 2) for W = J, W = 0 and a perturbed W (tests). */
static const double RG = 0.435866521508459;
static const double RA[4][3] = {{0.0, 0.0, 0.0}, {0.87173304301691801, 0.0, 0.0},
                                {0.84457060015369423, -0.11299064236484185, 0.0}, {0.0, 0.0, 1.0}};
static const double RGAM[4][3] = {{0.0, 0.0, 0.0}, {-0.87173304301691801, 0.0, 0.0},
                                  {-0.90338057013044082, 0.054180672388095326, 0.0},
                                  {0.24212380706095346, -1.2232505839045147, 0.54526025533510214}};
static const double RB[4] = {0.24212380706095346, -1.2232505839045147, 1.5452602553351020, 0.435866521508459};
static const double RBH[4] = {0.37810903145819369, -0.096042292212423178, 0.5, 0.2179332607542295};

#define SD_W_MAX_AGE 40       /* accepted steps a W matrix is kept at most */
#define SD_STIFF_RATIO 3.0     /* DOPRI5 step counted stiff when h |lambda| exceeds this ... */
#define SD_STIFF_COUNT 5       /* ... on this many accepted steps (six non-stiff ones reset it) */
#define SD_BACK_RATIO 2.0      /* W-method step inside DOPRI5's stability (h rho(W) below this) ... */
#define SD_NONSTIFF_COUNT 10   /* ... on this many consecutive accepted steps: back to DOPRI5 */

/* the work block of one run: W, the LU factors of I - h gamma W, pivots, a stage vector */
typedef struct {
    double *w, *lu, *v, *fx;
    int *piv;
    int age;        /* accepted steps since W was formed; -1: no W */
    double radius;  /* spectral radius estimate of W, 1/s */
    double lu_h;    /* the step the LU factors are of; 0: none (W changed since) */
} SdImplicit;

/* LU with partial pivoting of the n x n row-major a in place; 1 if singular */
static int lu_factor(int n, double *a, int *piv) {
    int i, j, k;
    for (k = 0; k < n; ++k) {
        int p = k;
        double best = fabs(a[k * n + k]), inv;
        for (i = k + 1; i < n; ++i) if (fabs(a[i * n + k]) > best) { best = fabs(a[i * n + k]); p = i; }
        if (!(best > 0.0)) return 1;
        piv[k] = p;
        if (p != k) for (j = 0; j < n; ++j) { double tmp = a[k * n + j]; a[k * n + j] = a[p * n + j]; a[p * n + j] = tmp; }
        inv = 1.0 / a[k * n + k];
        for (i = k + 1; i < n; ++i) {
            double l = a[i * n + k] * inv;
            a[i * n + k] = l;
            if (l != 0.0) for (j = k + 1; j < n; ++j) a[i * n + j] -= l * a[k * n + j];
        }
    }
    return 0;
}

static void lu_solve(int n, const double *a, const int *piv, double *b) {
    int i, j;
    for (i = 0; i < n; ++i) { if (piv[i] != i) { double tmp = b[i]; b[i] = b[piv[i]]; b[piv[i]] = tmp; } }
    for (i = 0; i < n; ++i) { double s = b[i]; for (j = 0; j < i; ++j) s -= a[i * n + j] * b[j]; b[i] = s; }
    for (i = n - 1; i >= 0; --i) { double s = b[i]; for (j = i + 1; j < n; ++j) s -= a[i * n + j] * b[j]; b[i] = s / a[i * n + i]; }
}

/* W = d x_dot / d x at y by forward differences of the dynamics with the control torque held at
 * its value at y (the controller's own derivative is left out: it is not stiff, and a W-method
 * keeps its order for any W), and the power-iteration estimate of its spectral radius; 1 if a
 * state gives a non-finite derivative (both ways for a perturbed one) */
static int form_w(SdContext *c, SdImplicit *im, const double *y, int nx, double *ywork, double *fwork,
                  double *f0) {
    int i, j, it;
    double norm, tau[3];
    if (c->holding) memcpy(tau, c->tau_hold, sizeof tau);
    else if (control_torque(c, y, tau)) return 1;
    if (dynamics(c, y, tau, f0)) return 1;  /* at the projected y (the step's f(y) is not) */
    memcpy(ywork, y, nx * sizeof(double));
    for (j = 0; j < nx; ++j) {
        double d = 1.4901161193847656e-08 * fmax(fabs(y[j]), 1e-3);
        ywork[j] = y[j] + d;
        if (dynamics(c, ywork, tau, fwork)) {
            d = -d;
            ywork[j] = y[j] + d;
            if (dynamics(c, ywork, tau, fwork)) return 1;
        }
        d = ywork[j] - y[j];  /* the step actually represented */
        for (i = 0; i < nx; ++i) im->w[i * nx + j] = (fwork[i] - f0[i]) / d;
        ywork[j] = y[j];
    }
    /* power iteration from a fixed start vector (deterministic): |W^k v| growth */
    for (i = 0; i < nx; ++i) im->v[i] = 1.0 + 0.1 * (double)(i % 7);
    norm = 0.0;
    for (it = 0; it < 12; ++it) {
        double s = 0.0;
        for (i = 0; i < nx; ++i) {
            double acc = 0.0;
            for (j = 0; j < nx; ++j) acc += im->w[i * nx + j] * im->v[j];
            im->fx[i] = acc;
            s += acc * acc;
        }
        s = sqrt(s);
        if (!(s > 0.0) || !isfinite(s)) { norm = isfinite(s) ? 0.0 : INFINITY; break; }
        {
            double vn = 0.0;
            for (i = 0; i < nx; ++i) vn += im->v[i] * im->v[i];
            norm = s / sqrt(vn);
        }
        for (i = 0; i < nx; ++i) im->v[i] = im->fx[i] / s;
    }
    im->radius = norm;
    im->age = 0;
    im->lu_h = 0.0;
    return 0;
}

/* one DOPRI5 attempt from (y, k1 = f(y)) over h: y1, k2..k7 (k7 = f(y1), with wrench and residual),
 * the scaled error norm and Hairer's stiffness ratio h |lambda|; nonzero: a non-finite stage */
static int dopri_attempt(SdContext *c, const double *y, double *k[7], double h, int nx, int ny,
                         double *y1, double *yt, double *wrench, double *residual, double *err,
                         double *stiff_ratio) {
    const SdOptions *o = c->opt;
    double *k1 = k[0], *k2 = k[1], *k3 = k[2], *k4 = k[3], *k5 = k[4], *k6 = k[5], *k7 = k[6];
    double e2 = 0.0, num = 0.0, den = 0.0;
    int i;
    for (i = 0; i < ny; ++i) yt[i] = y[i] + h * A21 * k1[i];
    if (rhs(c, yt, k2, NULL, NULL, NULL, NULL, NULL)) return 1;
    for (i = 0; i < ny; ++i) yt[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
    if (rhs(c, yt, k3, NULL, NULL, NULL, NULL, NULL)) return 1;
    for (i = 0; i < ny; ++i) yt[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
    if (rhs(c, yt, k4, NULL, NULL, NULL, NULL, NULL)) return 1;
    for (i = 0; i < ny; ++i) yt[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
    if (rhs(c, yt, k5, NULL, NULL, NULL, NULL, NULL)) return 1;
    for (i = 0; i < ny; ++i)
        yt[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
    if (rhs(c, yt, k6, NULL, NULL, NULL, NULL, NULL)) return 1;
    for (i = 0; i < ny; ++i)
        y1[i] = y[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
    if (rhs(c, y1, k7, wrench, NULL, NULL, NULL, residual)) return 1;
    for (i = 0; i < ny; ++i) {
        double sc = o->atol + o->rtol * fmax(fabs(y[i]), fabs(y1[i]));
        double e = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]) / sc;
        e2 += e * e;
    }
    for (i = 0; i < nx; ++i) {  /* stages 6 and 7 share c = 1: |f(y1) - f(yt)| / |y1 - yt| ~ |lambda| */
        num += (k7[i] - k6[i]) * (k7[i] - k6[i]);
        den += (y1[i] - yt[i]) * (y1[i] - yt[i]);
    }
    *stiff_ratio = den > 0.0 ? h * sqrt(num / den) : 0.0;
    *err = sqrt(e2 / ny);
    if (!isfinite(*err)) *err = 1e10;
    return 0;
}

/* one ROS34PW2 attempt from (y, f0 = f(y)) over h with the current W: y1 and the scaled error
 * norm (stage increments in k[0..3], stage derivatives through fs); 1: a non-finite stage,
 * 2: I - h gamma W singular */
static int rosw_attempt(SdContext *c, SdImplicit *im, const double *y, const double *f0, double *k[4],
                        double h, int nx, int ny, double *y1, double *yt, double *fs, double *err) {
    const SdOptions *o = c->opt;
    double e2 = 0.0;
    int i, j, s;
    if (h != im->lu_h) {  /* the factors are kept while W and h are (h_max-bound steps) */
        for (i = 0; i < nx * nx; ++i) im->lu[i] = -h * RG * im->w[i];
        for (i = 0; i < nx; ++i) im->lu[i * nx + i] += 1.0;
        im->lu_h = 0.0;
        if (lu_factor(nx, im->lu, im->piv)) return 2;
        im->lu_h = h;
    }
    for (s = 0; s < 4; ++s) {
        const double *fstage = f0;
        if (s > 0) {
            for (i = 0; i < ny; ++i) {
                double acc = y[i];
                for (j = 0; j < s; ++j) acc += RA[s][j] * k[j][i];
                yt[i] = acc;
            }
            if (rhs(c, yt, fs, NULL, NULL, NULL, NULL, NULL)) return 1;
            fstage = fs;
        }
        /* gs = sum_j gamma_sj k_j (x part), then k_s = (I - h gamma W)^-1 h (f + W gs) */
        for (i = 0; i < nx; ++i) {
            double acc = 0.0;
            for (j = 0; j < s; ++j) acc += RGAM[s][j] * k[j][i];
            im->v[i] = acc;
        }
        for (i = 0; i < nx; ++i) {
            double acc = fstage[i];
            if (s > 0) for (j = 0; j < nx; ++j) acc += im->w[i * nx + j] * im->v[j];
            k[s][i] = h * acc;
        }
        lu_solve(nx, im->lu, im->piv, k[s]);
        for (i = nx; i < ny; ++i) k[s][i] = h * fstage[i];  /* quadratures: explicit (W block 0) */
    }
    for (i = 0; i < ny; ++i) {
        double sc, e;
        y1[i] = y[i] + RB[0] * k[0][i] + RB[1] * k[1][i] + RB[2] * k[2][i] + RB[3] * k[3][i];
        sc = o->atol + o->rtol * fmax(fabs(y[i]), fabs(y1[i]));
        e = ((RB[0] - RBH[0]) * k[0][i] + (RB[1] - RBH[1]) * k[1][i] + (RB[2] - RBH[2]) * k[2][i] +
             (RB[3] - RBH[3]) * k[3][i]) / sc;
        e2 += e * e;
    }
    *err = sqrt(e2 / ny);
    if (!isfinite(*err)) *err = 1e10;
    return 0;
}

static int run(const SdOptions *opt, SdImplicit *im, const double *x0, const double *p,
               const double *quat_ref, const double *axes, const double *latch_on,
               const double *latch_off, int n_out, const double *t_out, double *x_out,
               double *quad_out, double *tau_c_out, double *tau_f_out, double *tau_l_out,
               double *wrench_out, double *held_out, SdSummary *s, double *fail_x, char *msg,
               int msg_len) {
    const int nx = opt->n_x, nh = opt->n_h, ny = nx + SD_NQUAD;
    double y[SD_MAXY], y1[SD_MAXY], yt[SD_MAXY], k1[SD_MAXY], k2[SD_MAXY], k3[SD_MAXY],
        k4[SD_MAXY], k5[SD_MAXY], k6[SD_MAXY], k7[SD_MAXY], rc[5 * SD_MAXY], rc_prev[5 * SD_MAXY];
    double loads_prev2[3 * SD_MAXH], loads_prev[3 * SD_MAXH], loads_now[3 * SD_MAXH], t_prev = 0.0, h_prev = 0.0;
    int have_prev = 0;  /* the previous accepted step's dense output and both loads are kept */
    double *kd[7], *kr[4];
    double wrench[6 * SD_MAXH], hold[3 * SD_MAXH], t = 0.0, h, err_old = 1e-4, residual = 0.0;
    double next_sample = opt->sample_time > 0.0 ? 0.0 : INFINITY;
    long sample_index = 1;  /* next_sample = sample_index * sample_time, without summed round-off */
    int i, j = 0, k, status, last;
    int stiff = opt->method == SD_METHOD_ROSW;  /* the method of the next step: 0 DOPRI5, 1 ROS34PW2 */
    int stiff_count = 0, nonstiff_count = 0, rejected_in_row = 0;
    SdContext c;
    kd[0] = k1; kd[1] = k2; kd[2] = k3; kd[3] = k4; kd[4] = k5; kd[5] = k6; kd[6] = k7;
    kr[0] = k2; kr[1] = k3; kr[2] = k4; kr[3] = k5;
    memset(&c, 0, sizeof c);
    c.opt = opt; c.p = p; c.quat_ref = quat_ref; c.axes = axes; c.mode = opt->control_mode;
    c.evaluations = &s->evaluations;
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
        double err = 0.0, fac, h_eff, stiff_ratio = 0.0, t_step;
        if (opt->cancel && *opt->cancel) { fail(s, t, y, nx, fail_x, msg, msg_len, "cancelled"); return 3; }
        if (s->steps >= opt->max_steps) { fail(s, t, y, nx, fail_x, msg, msg_len, "maximum number of steps reached"); return 1; }
        h_eff = fmin(h, opt->h_max);
        last = 0;
        if (t + h_eff >= opt->t_end) { h_eff = opt->t_end - t; last = 1; }
        if (t + h_eff >= next_sample) { h_eff = next_sample - t; last = 2; }
        if (h_eff < opt->h_min) {
            fail(s, t, y, nx, fail_x, msg, msg_len, "step size fell below h_min (stiffness or a discontinuity)");
            return 1;
        }
        if (stiff && im->age < 0) {
            if (form_w(&c, im, y, nx, yt, k7, k6)) {
                fail(s, t, y, nx, fail_x, msg, msg_len, "non-finite derivative while forming the W matrix");
                return 1;
            }
            s->jacobians++;
        }
        if (stiff) {
            status = rosw_attempt(&c, im, y, k1, kr, h_eff, nx, ny, y1, yt, k6, &err);
            if (status == 2) { fail(s, t, y, nx, fail_x, msg, msg_len, "I - h gamma W is singular"); return 1; }
            if (!status && err <= 1.0) status = rhs(&c, y1, k7, wrench, NULL, NULL, NULL, &residual);  /* f(y1): the next k1 */
        } else {
            status = dopri_attempt(&c, y, kd, h_eff, nx, ny, y1, yt, wrench, &residual, &err, &stiff_ratio);
        }
        if (status) {  /* a non-finite stage: retry with a much smaller step */
            s->rejected++;
            h = 0.1 * h_eff;
            if (stiff && im->age > 0) im->age = -1;
            if (h < opt->h_min) {
                fail(s, t, y, nx, fail_x, msg, msg_len, c.loop_unconverged
                     ? "the friction loop did not converge (relative residual above 1e-6) even for tiny steps: "
                       "friction.mu_static, friction.mu_dynamic and friction.pin_radius set its contraction, "
                       "and these are outside what the generated loop solves"
                     : "non-finite derivative; step size fell below h_min");
                return 1;
            }
            continue;
        }
        if (err > 1.0) {  /* reject; a second rejection in a row with an aged W retries with a fresh one */
            s->rejected++;
            if (stiff && im->age > 0 && ++rejected_in_row >= 2) { im->age = -1; h = h_eff; continue; }
            h = h_eff * fmax(0.2, 0.9 * pow(err, stiff ? -1.0 / 3.0 : -0.2));
            continue;
        }
        rejected_in_row = 0;
        /* accept: dense output coefficients (DOPRI5's 4th-order form; Hermite cubic for ROS34PW2),
         * then outputs inside (t, t + h_eff] */
        for (i = 0; i < ny; ++i) {
            double ydiff = y1[i] - y[i], bspl = h_eff * k1[i] - ydiff;
            rc[i] = y[i]; rc[ny + i] = ydiff; rc[2 * ny + i] = bspl;
            rc[3 * ny + i] = ydiff - h_eff * k7[i] - bspl;
            rc[4 * ny + i] = stiff ? 0.0
                : h_eff * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i]);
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
        t_step = t;
        t = last == 1 ? opt->t_end : (last == 2 ? next_sample : t + h_eff);
        memcpy(y, y1, ny * sizeof(double));
        {   /* project the quaternion back to unit length */
            const double *q = y + SD_X_QUAT;
            double qn = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
            for (i = SD_X_QUAT; i < SD_X_QUAT + 4; ++i) y[i] /= qn;
        }
        s->steps++;
        c.loop_unconverged = 0;  /* the message of a later failure is about that failure */
        if (stiff) s->steps_stiff++;
        if (opt->progress_t) *opt->progress_t = t;
        hinge_loads(nh, axes, wrench, loads_now);
        if (have_prev == 2) {  /* a local maximum of a load at the previous step end: the peak between */
            for (k = 0; k < 3 * nh; ++k) {
                if (loads_prev[k] > loads_prev2[k] && loads_prev[k] >= loads_now[k] &&
                    loads_prev[k] >= SD_PEAK_FRACTION * run_peak(s, nh, k) &&
                    refine_peak(&c, axes, ny, k, t_prev, h_prev, rc_prev, t_prev + h_prev, h_eff, rc,
                                yt, k2, s, hold)) {
                    fail(s, t, y, nx, fail_x, msg, msg_len, "non-finite derivative while refining a load peak");
                    return 1;
                }
            }
        }
        track_loads(opt, axes, wrench, s, hold);
        memcpy(loads_prev2, loads_prev, sizeof loads_prev);
        memcpy(loads_prev, loads_now, sizeof loads_now);
        memcpy(rc_prev, rc, 5 * (size_t)ny * sizeof(double));
        t_prev = t_step; h_prev = h_eff;
        if (have_prev < 2) ++have_prev;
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
        if (stiff) {
            fac = 0.9 * pow(err, -0.7 / 3.0) * pow(err_old, 0.4 / 3.0);
            if (++im->age >= SD_W_MAX_AGE) im->age = -1;
        } else {
            fac = 0.9 * pow(err, -0.7 / 5.0) * pow(err_old, 0.4 / 5.0);  /* PI step control */
        }
        fac = fmin(5.0, fmax(0.2, fac));
        err_old = fmax(err, 1e-4);
        if (last != 2 || h_eff >= h) h = h_eff * fac;
        if (opt->method == SD_METHOD_AUTO) {  /* the switch (see the file's head) */
            if (!stiff) {
                if (stiff_ratio > SD_STIFF_RATIO) { nonstiff_count = 0; ++stiff_count; }
                else if (++nonstiff_count >= 6) stiff_count = 0;
                if (stiff_count >= SD_STIFF_COUNT) {
                    stiff = 1; stiff_count = nonstiff_count = 0; im->age = -1; s->switches++;
                }
            } else {
                if (h * im->radius < SD_BACK_RATIO) ++nonstiff_count; else nonstiff_count = 0;
                if (nonstiff_count >= SD_NONSTIFF_COUNT) {
                    stiff = 0; stiff_count = nonstiff_count = 0; s->switches++;
                }
            }
        }
    }
    return 0;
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
    const int nx = opt->n_x, nh = opt->n_h;
    SdImplicit im;
    void *block;
    int status;
    memset(s, 0, sizeof *s);
    if (nx > SD_MAXX || nh > SD_MAXH) { snprintf(msg, (size_t)msg_len, "model too large"); return 1; }
    if (opt->method != SD_METHOD_DOPRI5 && opt->method != SD_METHOD_ROSW && opt->method != SD_METHOD_AUTO) {
        snprintf(msg, (size_t)msg_len, "unknown integration method %d", opt->method);
        return 1;
    }
    {
        casadi_int sz_arg, sz_res, sz_iw, sz_w;
        forward_dynamics_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
        if (sz_arg > SD_SZ_ARG || sz_res > SD_SZ_RES || sz_iw > SD_SZ_IW || sz_w > SD_SZ_W) {
            snprintf(msg, (size_t)msg_len, "work arrays of forward_dynamics exceed the runtime's");
            return 1;
        }
    }
    block = malloc(sizeof(double) * (size_t)(2 * nx * nx + 2 * nx) + sizeof(int) * (size_t)nx);
    if (!block) { snprintf(msg, (size_t)msg_len, "out of memory for the W matrix (%d states)", nx); return 1; }
    im.w = (double *)block; im.lu = im.w + nx * nx; im.v = im.lu + nx * nx; im.fx = im.v + nx;
    im.piv = (int *)(im.fx + nx);
    im.age = -1; im.radius = 0.0;
    status = run(opt, &im, x0, p, quat_ref, axes, latch_on, latch_off, n_out, t_out, x_out, quad_out,
                 tau_c_out, tau_f_out, tau_l_out, wrench_out, held_out, s, fail_x, msg, msg_len);
    free(block);
    return status;
}

/*
 * The derived series of a trajectory in one C loop over its n samples (x: n x n_x, row-major):
 * the attitude error against quat_ref (err: n x 3, rotation vector, bus axes), the kinetic and
 * potential energy (J, n each), the linear and angular momentum (n x 3 each, N axes, the angular
 * about the system CoM) and the drive-spring and cable-loop torques (N m, n x n_h each), by the
 * model's attitude_error, energy, momentum and hinge_torques. Returns 0, or 1 with msg naming
 * the function and the sample where one fails.
 */
int sd_series(int n, int n_x, int n_h, const double *x, const double *p, const double *quat_ref,
              double *err, double *kinetic, double *potential, double *linear, double *angular,
              double *drive, double *cable_loop, char *msg, int msg_len) {
    SdContext c;
    int j;
    const char *name = "";
    if (n_x > SD_MAXX || n_h > SD_MAXH) { snprintf(msg, (size_t)msg_len, "model too large"); return 1; }
    for (j = 0; j < n; ++j) {
        const double *xj = x + (size_t)j * (size_t)n_x;
        c.quat_ref = quat_ref;
        if (attitude(&c, xj, err + 3 * (size_t)j)) { name = "attitude_error"; break; }
        c.arg[0] = xj; c.arg[1] = p;
        c.res[0] = kinetic + j; c.res[1] = potential + j;
        if (energy(c.arg, c.res, c.iw, c.w, 0)) { name = "energy"; break; }
        c.res[0] = linear + 3 * (size_t)j; c.res[1] = angular + 3 * (size_t)j;
        if (momentum(c.arg, c.res, c.iw, c.w, 0)) { name = "momentum"; break; }
        c.res[0] = drive + (size_t)j * (size_t)n_h; c.res[1] = cable_loop + (size_t)j * (size_t)n_h; c.res[2] = 0;
        if (hinge_torques(c.arg, c.res, c.iw, c.w, 0)) { name = "hinge_torques"; break; }
    }
    if (j < n) { snprintf(msg, (size_t)msg_len, "%s failed at sample %d", name, j); return 1; }
    return 0;
}
