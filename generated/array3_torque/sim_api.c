/*
 * The public calls of the simulation core (<model>_sim.h): create, advance (adaptive, with the
 * method switch), step_fixed (real time), run, inputs, state, outputs, summary, cancel, copy, free.
 *
 * Adaptive mode (options.method):
 * - dopri5: Dormand-Prince 5(4) alone;
 * - ros34pw2: the Rosenbrock-W method alone, W reused over up to SD_W_MAX_AGE accepted steps and
 *   formed anew after a rejected step;
 * - auto: DOPRI5 while it is not stiff; on Hairer's stiffness test (h |lambda| estimated from the
 *   last two stages above SD_STIFF_RATIO on SD_STIFF_COUNT accepted steps, reset by six non-stiff
 *   ones) it switches to ROS34PW2, and back when the W-method's step times the spectral radius of
 *   W (power iteration) stays below SD_BACK_RATIO, inside DOPRI5's stability interval (3.3 on the
 *   negative real axis), for SD_NONSTIFF_COUNT steps. Thresholds chosen by measurement on the
 *   default deployment (solardeploy bench, section simulation).
 * Steps end only on options.t_stop and on the control law's sample instants; advance(t_end)
 * takes the state at t_end from the last step's dense output, so the results do not depend on
 * how a run is cut into calls (simulate's output samples, an FMU's communication points). The
 * quaternion is projected back to unit length after every accepted step.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sim_core.h"

#define SD_W_MAX_AGE 40       /* accepted steps a W matrix is kept at most */
#define SD_STIFF_RATIO 3.0     /* DOPRI5 step counted stiff when h |lambda| exceeds this ... */
#define SD_STIFF_COUNT 5       /* ... on this many accepted steps (six non-stiff ones reset it) */
#define SD_BACK_RATIO 2.0      /* W-method step inside DOPRI5's stability (h rho(W) below this) ... */
#define SD_NONSTIFF_COUNT 10   /* ... on this many consecutive accepted steps: back to DOPRI5 */

static int advance_fixed(SD_SIM *c, double t_end);

static int bad_handle(const SD_SIM *c) {
    return !c || c->magic != SD_MAGIC || c->version != SD_CORE_VERSION
        || strncmp(c->structure, SD_STRUCTURE, sizeof c->structure) != 0;
}

/* the tag cleared by a store the compiler must keep (a plain one before free is a dead store that
   -O1 and above remove, and a freed handle would then still pass bad_handle) */
static void forget(SD_SIM *c) {
    *(volatile unsigned *)&c->magic = 0u;
}

static int refuse(SD_SIM *c, const char *fmt, double value) {
    snprintf(c->msg, sizeof c->msg, fmt, value);
    return SD_ST_BAD_ARGUMENT;
}

/* the run stops for good: status, message, and the time and state where it stood */
static int fail(SD_SIM *c, int status, const char *reason) {
    c->status = status;
    c->s.fail_t = c->t_int;
    c->t = c->t_int;
    memcpy(c->y_at_t, c->y, sizeof c->y);
    snprintf(c->msg, sizeof c->msg, "%s", reason);
    return status;
}

void SD_API(options_default)(SD_OPTIONS *o) {
    memset(o, 0, sizeof *o);
    o->rtol = 1e-6; o->atol = 1e-8; o->h_init = 1e-4; o->h_max = 0.05; o->h_min = 1e-12;
    o->t_stop = HUGE_VAL; o->sample_time = 0.0; o->max_steps = 5000000L; o->max_steps_per_call = 0;
    o->control_mode = 0; o->method = SD_METHOD_AUTO; o->energy_outputs = 1; o->error_control = 0;
}

static const char *check_options(const SD_OPTIONS *o, char *why, size_t n) {
    if (!(o->rtol > 0.0 && o->rtol <= 0.1)) snprintf(why, n, "options.rtol = %g: allowed (0, 0.1]", o->rtol);
    else if (!(o->atol > 0.0 && isfinite(o->atol))) snprintf(why, n, "options.atol = %g: must be > 0", o->atol);
    else if (!(o->h_min > 0.0 && o->h_min < o->h_max && isfinite(o->h_max)))
        snprintf(why, n, "options.h_min = %g, h_max = %g: need 0 < h_min < h_max", o->h_min, o->h_max);
    else if (!(o->h_init > 0.0 && isfinite(o->h_init))) snprintf(why, n, "options.h_init = %g: must be > 0", o->h_init);
    else if (!(o->t_stop > 0.0)) snprintf(why, n, "options.t_stop = %g: must be > 0", o->t_stop);
    else if (!(o->sample_time >= 0.0 && isfinite(o->sample_time)))
        snprintf(why, n, "options.sample_time = %g: must be >= 0", o->sample_time);
    else if (o->max_steps < 1) snprintf(why, n, "options.max_steps = %ld: must be >= 1", o->max_steps);
    else if (o->error_control != 0 && o->error_control != 1)
        snprintf(why, n, "options.error_control = %d: allowed 0 (every state) or 1 (not the rates)", o->error_control);
    else if (o->max_steps_per_call < 0)
        snprintf(why, n, "options.max_steps_per_call = %ld: must be >= 0 (0: no limit)", o->max_steps_per_call);
    else if (SD_FIXED_BASE && o->control_mode != 0)
        snprintf(why, n, "options.control_mode = %d: this model's bus is clamped (bus.fixed, a ground test): "
                 "allowed only 0 (no attitude control)", o->control_mode);
    else if (o->control_mode < 0 || o->control_mode >= SD_N_MODES)
        snprintf(why, n, "options.control_mode = %d: allowed 0 to %d", o->control_mode, SD_N_MODES - 1);
    else if (o->method < 0 || o->method >= SD_N_METHODS)  /* the methods: modeling/name_tables.py */
        snprintf(why, n, "options.method = %d: allowed " SD_METHOD_NAMES, o->method);
    else if (SD_METHOD_IS_FIXED(o->method) && !(o->fixed_step >= SD_FIXED_STEP_MIN && o->fixed_step <= SD_FIXED_STEP_MAX))
        snprintf(why, n, "options.fixed_step = %g s: the fixed methods (" SD_FIXED_METHOD_NAMES ") take a step "
                 "from %g s to %g s", o->fixed_step, SD_FIXED_STEP_MIN, SD_FIXED_STEP_MAX);
    else return NULL;
    return why;
}

/* the physical checks of p (the tables of sim_tables.c, from modeling/physical_checks.py): NULL, or
   why not, naming the entry, its value and what is allowed */
static const char *physical_problem(const double *p, char *why, size_t n) {
    int i, j, r, s;
    for (i = 0; i < SD_NP; ++i) {
        const int kind = SD_PREFIX(p_min_kind)[i];
        const double lo = SD_PREFIX(p_min)[i];
        if (!isfinite(p[i])) {
            snprintf(why, n, "parameter %s = %g: every parameter must be finite", SD_PREFIX(p_names)[i], p[i]);
            return why;
        }
        if (kind == 3 && p[i] == -1.0) continue;  /* a cable loop's stiffness: the rule's */
        if (kind == 4) {  /* a discrete state or a two-way choice */
            if (!(p[i] == 0.0 || p[i] == 1.0)) {
                snprintf(why, n, "parameter %s = %.15g: must be 0 or 1", SD_PREFIX(p_names)[i], p[i]);
                return why;
            }
            continue;
        }
        if ((kind == 2 && !(p[i] > lo)) || ((kind == 1 || kind == 3) && !(p[i] >= lo))) {
            snprintf(why, n, "parameter %s = %.15g: must be %s %g%s", SD_PREFIX(p_names)[i], p[i],
                     kind == 2 ? ">" : ">=", lo, kind == 3 ? " (or -1: the rule)" : "");
            return why;
        }
    }
    for (j = 0; j < SD_N_INERTIAS; ++j) {
        const int at = SD_PREFIX(p_inertias)[j];
        const double *m = p + at;
        double scale = 1e-300, d2, d3;
        for (i = 0; i < 9; ++i) scale = fmax(scale, fabs(m[i]));
        for (r = 0; r < 3; ++r)
            for (s = r + 1; s < 3; ++s)
                if (fabs(m[3 * r + s] - m[3 * s + r]) > 1e-12 * scale) {
                    snprintf(why, n, "parameter %s = %.15g: must equal %s = %.15g (%s is symmetric)",
                             SD_PREFIX(p_names)[at + 3 * r + s], m[3 * r + s], SD_PREFIX(p_names)[at + 3 * s + r],
                             m[3 * s + r], SD_PREFIX(p_inertia_names)[j]);
                    return why;
                }
        d2 = m[0] * m[4] - m[1] * m[3];
        d3 = m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6])
             + m[2] * (m[3] * m[7] - m[4] * m[6]);
        if (!(m[0] > 0.0 && d2 > 0.0 && d3 > 0.0)) {  /* Sylvester's criterion */
            snprintf(why, n, "parameter %s (from p[%d]): must be positive definite (an inertia)",
                     SD_PREFIX(p_inertia_names)[j], at);
            return why;
        }
    }
    for (j = 0; j < SD_N_ORDERED; ++j) {
        const int a = SD_PREFIX(p_ordered)[j][0], b = SD_PREFIX(p_ordered)[j][1], strict = SD_PREFIX(p_ordered)[j][2];
        if (strict ? !(p[a] < p[b]) : !(p[a] <= p[b])) {
            snprintf(why, n, "parameter %s = %.15g: must be %s %s = %.15g", SD_PREFIX(p_names)[a], p[a],
                     strict ? "<" : "<=", SD_PREFIX(p_names)[b], p[b]);
            return why;
        }
    }
    for (j = 0; j < SD_N_AXES; ++j) {
        const double *a = p + SD_PREFIX(p_axes)[j];
        const double norm = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
        if (!(fabs(norm - 1.0) <= 1e-9)) {
            snprintf(why, n, "parameter %s (a hinge axis) has length %.15g: must be a unit vector",
                     SD_PREFIX(p_names)[SD_PREFIX(p_axes)[j]], norm);
            return why;
        }
    }
    return NULL;
}

/* p, with the latch's discrete states kept when ``keep_states`` (after create they are the
 * handle's, changed only at events: a parameter change does not reset a pawl) */
static void set_parameters(SD_SIM *c, const double *p, int keep_states) {
    int k;
    double engaged[SD_NH], overloaded[SD_NH];
    memcpy(engaged, c->p + SD_P_ENGAGED, sizeof engaged);
    memcpy(overloaded, c->p + SD_P_OVERLOADED, sizeof overloaded);
    memcpy(c->p, p, sizeof c->p);
    if (keep_states) {
        memcpy(c->p + SD_P_ENGAGED, engaged, sizeof engaged);
        memcpy(c->p + SD_P_OVERLOADED, overloaded, sizeof overloaded);
    }
    for (k = 0; k < SD_NH; ++k) {
        c->latch_x3[k] = p[SD_P_DEPLOYED + k] + p[SD_P_X3];
        c->latch_x4[k] = p[SD_P_DEPLOYED + k] + p[SD_P_X4];
        c->stowed_x0[k] = p[SD_P_STOWED + k] + p[SD_P_STOWED_OFFSET];
        c->latch_on[k] = p[SD_P_DEPLOYED + k] + p[SD_P_LATCH_ON];
        c->latch_off[k] = p[SD_P_DEPLOYED + k] + p[SD_P_LATCH_OFF];
    }
}

/* integration (re)starts at (t, y): k1 = f(y), the step history forgotten */
static int start_at(SD_SIM *c) {
    c->t_int = c->t;
    c->have_prev = 0;
    c->im.age = -1;
    if (SD_PREFIX(rhs)(c, c->y, c->k1, c->wrench, NULL, NULL, NULL, &c->residual, NULL))
        return fail(c, SD_ST_FAILED, "non-finite derivative at the start state");
    return SD_ST_OK;
}

int SD_API(create)(const double *p, const double *x0, const SD_OPTIONS *options, SD_SIM **out, char *msg,
                   int msg_len) {
    SD_SIM *c;
    char why[220];
    int i, k;
    double qn = 0.0;
    const char *problem = NULL;
    if (out) *out = NULL;
    if (!p || !x0 || !options || !out) problem = "p, x0, options and out must not be NULL";
    else problem = check_options(options, why, sizeof why);
    if (!problem) problem = physical_problem(p, why, sizeof why);
    for (i = 0; !problem && i < SD_NX; ++i)
        if (!isfinite(x0[i])) { snprintf(why, sizeof why, "x0[%d] = %g: every state must be finite", i, x0[i]); problem = why; }
#if SD_FIXED_BASE
    qn = 1.0;  /* no quaternion: the bus is clamped */
#else
    for (i = 0; !problem && i < 4; ++i) qn += x0[SD_X_QUAT + i] * x0[SD_X_QUAT + i];
#endif
    if (!problem && !(qn > 0.0)) problem = "x0: the attitude quaternion is zero";
    if (problem) {
        if (msg && msg_len > 0) snprintf(msg, (size_t)msg_len, "%s", problem);
        return SD_ST_BAD_ARGUMENT;
    }
    c = (SD_SIM *)calloc(1, sizeof *c);
    if (!c) {
        if (msg && msg_len > 0) snprintf(msg, (size_t)msg_len, "out of memory (%lu bytes)", (unsigned long)sizeof *c);
        return SD_ST_NO_MEMORY;
    }
    c->magic = SD_MAGIC;
    c->version = SD_CORE_VERSION;
    strncpy(c->structure, SD_STRUCTURE, sizeof c->structure - 1);
    c->opt = *options;
    set_parameters(c, p, 0);
#if SD_FIXED_BASE
    c->quat_ref[0] = 1.0;  /* unused: no attitude */
#else
    memcpy(c->quat_ref, x0 + SD_X_QUAT, sizeof c->quat_ref);
#endif
    memcpy(c->y, x0, SD_NX * sizeof(double));
    for (k = 0; k < SD_NH; ++k) { c->s.latch_time[k] = -1.0; c->s.min_margin[k] = INFINITY; }
    SD_PREFIX(init_latch_states)(c, c->y);
    c->h = c->opt.h_init;
    c->err_old = 1e-4;
    c->stiff = c->opt.method == SD_METHOD_ROS34PW2;
    c->next_sample = INFINITY;
    if (c->opt.sample_time > 0.0) {
        double e[3];
        if (SD_PREFIX(attitude)(c, c->y, e) || SD_PREFIX(law_torque)(c, c->y, e, c->tau_hold))
            fail(c, SD_ST_FAILED, "the controller returned a non-finite torque at the start state");
        c->holding = 1;
        c->sample_index = 1;
        c->next_sample = c->opt.sample_time;
    }
    if (c->status == SD_ST_OK && start_at(c) == SD_ST_OK) {
        SD_PREFIX(track_loads)(c, c->y, c->wrench);
        if (SD_PREFIX(sample)(c, c->y)) fail(c, SD_ST_FAILED, "non-finite output at the start state");
    }
    if (c->status != SD_ST_OK) {
        if (msg && msg_len > 0) snprintf(msg, (size_t)msg_len, "%s", c->msg);
        forget(c);
        free(c);
        return SD_ST_FAILED;
    }
    *out = c;
    return SD_ST_OK;
}

/* one accepted step of the adaptive mode from t_int (attempts until one passes) */
static int step_adaptive(SD_SIM *c) {
    const double *kp[7];
    int i;
    for (i = 0; i < 7; ++i) kp[i] = c->k[i];
    if (c->event_pending) {  /* the event the last step ended on: the latch's state changes now */
        SD_PREFIX(apply_events)(c, c->next_event);
        c->event_pending = 0;
        c->next_event = HUGE_VAL;
        c->im.age = -1;
        if (SD_PREFIX(rhs)(c, c->y, c->k1, c->wrench, NULL, NULL, NULL, &c->residual, NULL))
            return fail(c, SD_ST_FAILED, "non-finite derivative after a latch event");
    }
    for (;;) {
        double err = 0.0, fac, h_eff, stiff_ratio = 0.0, t = c->t_int, e[3];
        int last = 0, status;
        if (c->cancel) return fail(c, SD_ST_CANCELLED, "cancelled");
        if (c->s.steps >= c->opt.max_steps) return fail(c, SD_ST_FAILED, "maximum number of steps reached");
        h_eff = fmin(c->h, c->opt.h_max);
        if (t + h_eff >= c->opt.t_stop) { h_eff = c->opt.t_stop - t; last = 1; }
        if (t + h_eff >= c->next_sample) { h_eff = c->next_sample - t; last = 2; }
        if (t + h_eff >= c->next_event) { h_eff = c->next_event - t; last = 3; }  /* a located event */
        if (h_eff < c->opt.h_min)
            return fail(c, SD_ST_FAILED, "step size fell below h_min (stiffness or a discontinuity)");
        if (c->stiff && c->im.age < 0 && SD_PREFIX(form_w)(c))
            return fail(c, SD_ST_FAILED, "non-finite derivative while forming the W matrix");
        if (c->stiff) {
            status = SD_PREFIX(rosw_attempt)(c, h_eff, &err);
            if (status == 2) return fail(c, SD_ST_FAILED, "I - h gamma W is singular");
            if (!status && err <= 1.0)  /* f(y1): the next k1 */
                status = SD_PREFIX(rhs)(c, c->y1, c->k[6], c->wrench, NULL, c->tau_latch_end, NULL, &c->residual,
                                        NULL);
        } else {
            status = SD_PREFIX(dopri_attempt)(c, h_eff, &err, &stiff_ratio);
        }
        if (status) {  /* a non-finite stage: retry with a much smaller step */
            c->s.rejected++;
            c->h = 0.1 * h_eff;
            if (c->stiff && c->im.age > 0) c->im.age = -1;
            if (c->h < c->opt.h_min)
                return fail(c, SD_ST_FAILED, c->loop_unconverged
                    ? "the friction loop did not converge (relative residual above 1e-6) even for tiny steps: "
                      "friction.mu_static, friction.mu_dynamic and friction.pin_radius set its contraction, "
                      "and these are outside what the generated loop solves"
                    : "non-finite derivative; step size fell below h_min");
            continue;
        }
        if (err > 1.0) {  /* reject; a second rejection in a row with an aged W retries with a fresh one */
            c->s.rejected++;
            if (c->stiff && c->im.age > 0 && ++c->rejected_in_row >= 2) { c->im.age = -1; c->h = h_eff; continue; }
            c->h = h_eff * fmax(0.2, 0.9 * pow(err, c->stiff ? -1.0 / 3.0 : -0.2));
            continue;
        }
        c->rejected_in_row = 0;
        SD_PREFIX(dense_coefficients)(c->y, c->y1, c->k1, kp, h_eff, c->stiff, c->rc_try);
        if (last != 3) {  /* an event inside the step: the next attempt ends on it instead */
            double s;
            int hinge, kind;
            if (SD_PREFIX(find_event)(c, c->rc_try, c->y, c->y1, 1, &s, &hinge, &kind)) {
                c->event_hinge = hinge; c->event_kind = kind;
                if (s * h_eff > 4.0 * c->opt.h_min) {
                    c->next_event = t + s * h_eff;
                    c->h = h_eff;  /* not a rejection: the same step, cut at the event */
                    continue;
                }
                /* at the step's start (within rounding): it happens here, and the step is redone */
                SD_PREFIX(apply_events)(c, t);
                c->im.age = -1;
                if (SD_PREFIX(rhs)(c, c->y, c->k1, c->wrench, NULL, NULL, NULL, &c->residual, NULL))
                    return fail(c, SD_ST_FAILED, "non-finite derivative after a latch event");
                continue;
            }
        }
        /* accept: the previous step's dense output kept for the peak refinement, this step's formed */
        memcpy(c->rc_prev, c->rc, sizeof c->rc);
        memcpy(c->rc, c->rc_try, sizeof c->rc);
        c->t_prev = c->t_last; c->h_prev = c->h_last;
        c->t_last = t; c->h_last = h_eff;
        SD_PREFIX(latch_crossings)(c, c->y, c->y1, t, h_eff, 1);
        SD_PREFIX(log_contacts)(c, c->rc, c->y, c->y1, t, h_eff);
        memcpy(c->tau_latch_start, c->tau_latch_end, sizeof c->tau_latch_start);
        c->t_int = last == 1 ? c->opt.t_stop : (last == 2 ? c->next_sample : last == 3 ? c->next_event : t + h_eff);
        memcpy(c->y, c->y1, sizeof c->y);
        SD_PREFIX(normalise_quaternion)(c->y);
        c->s.steps++;
        c->loop_unconverged = 0;  /* the message of a later failure is about that failure */
        if (c->stiff) c->s.steps_stiff++;
        c->progress_t = c->t_int;
        if (SD_PREFIX(refine_peaks)(c)) return fail(c, SD_ST_FAILED, "non-finite derivative while refining a load peak");
        if (c->residual > c->s.peak_friction_residual) c->s.peak_friction_residual = c->residual;
        if (SD_PREFIX(attitude)(c, c->y, e) == 0)
            for (i = 0; i < 3; ++i) if (fabs(e[i]) > c->s.peak_error[i]) c->s.peak_error[i] = fabs(e[i]);
        memcpy(c->tau_hold_step, c->tau_hold, sizeof c->tau_hold);
        if (last == 3) c->event_pending = 1;  /* the state changes when the next step starts */
        if (last == 2) {  /* sample instant: new held torque, restart the FSAL derivative */
            if (SD_PREFIX(attitude)(c, c->y, e) || SD_PREFIX(law_torque)(c, c->y, e, c->tau_hold))
                return fail(c, SD_ST_FAILED, "the controller returned a non-finite torque");
            c->next_sample = (double)(++c->sample_index) * c->opt.sample_time;
            if (SD_PREFIX(rhs)(c, c->y, c->k[6], NULL, NULL, NULL, NULL, NULL, NULL))
                return fail(c, SD_ST_FAILED, "non-finite derivative");
        }
        memcpy(c->k1, c->k[6], sizeof c->k1);
        if (c->stiff) {
            fac = 0.9 * pow(err, -0.7 / 3.0) * pow(c->err_old, 0.4 / 3.0);
            if (++c->im.age >= SD_W_MAX_AGE) c->im.age = -1;
        } else {
            fac = 0.9 * pow(err, -0.7 / 5.0) * pow(c->err_old, 0.4 / 5.0);  /* PI step control */
        }
        fac = fmin(5.0, fmax(0.2, fac));
        c->err_old = fmax(err, 1e-4);
        if (last != 2 || h_eff >= c->h) c->h = h_eff * fac;
        if (c->opt.method == SD_METHOD_AUTO) {  /* the switch (see the file's head) */
            if (!c->stiff) {
                if (stiff_ratio > SD_STIFF_RATIO) { c->nonstiff_count = 0; ++c->stiff_count; }
                else if (++c->nonstiff_count >= 6) c->stiff_count = 0;
                if (c->stiff_count >= SD_STIFF_COUNT) {
                    c->stiff = 1; c->stiff_count = c->nonstiff_count = 0; c->im.age = -1; c->s.switches++;
                }
            } else {
                if (c->h * c->im.radius < SD_BACK_RATIO) ++c->nonstiff_count; else c->nonstiff_count = 0;
                if (c->nonstiff_count >= SD_NONSTIFF_COUNT) {
                    c->stiff = 0; c->stiff_count = c->nonstiff_count = 0; c->s.switches++;
                }
            }
        }
        return SD_ST_OK;
    }
}

static int usable(SD_SIM *c) {
    if (bad_handle(c)) return SD_ST_BAD_HANDLE;
    return c->status;
}

int SD_API(advance)(SD_SIM *c, double t_end) {
    long steps_call = 0;
    int status = usable(c), i;
    if (status) return status;
    c->msg[0] = '\0';
    if (!(t_end >= c->t) || !isfinite(t_end)) return refuse(c, "advance: t_end = %.17g s must be finite and not before the current time", t_end);
    if (t_end > c->opt.t_stop) return refuse(c, "advance: t_end = %.17g s is past options.t_stop", t_end);
    if (SD_METHOD_IS_FIXED(c->opt.method)) {
        if ((status = advance_fixed(c, t_end)) != SD_ST_OK) return status;
    }
    while (c->t_int < t_end) {
        if (c->opt.max_steps_per_call > 0 && steps_call >= c->opt.max_steps_per_call) {
            c->t = c->t_int;
            if (SD_PREFIX(sample)(c, c->y)) return fail(c, SD_ST_FAILED, "non-finite derivative at an output time");
            snprintf(c->msg, sizeof c->msg, "%ld steps (options.max_steps_per_call) reached t = %.9g s of the "
                     "requested %.9g s", c->opt.max_steps_per_call, c->t, t_end);
            return SD_ST_BUDGET;
        }
        status = step_adaptive(c);
        if (status) return status;
        ++steps_call;
    }
    if (t_end == c->t_int || c->s.steps == 0 || c->have_prev == 0) {
        memcpy(c->yt, c->y, sizeof c->y);
    } else {
        double th = (t_end - c->t_last) / c->h_last;
        if (th < 0.0) return refuse(c, "advance: t_end = %.17g s lies before the last step", t_end);
        for (i = 0; i < SD_NY; ++i) c->yt[i] = SD_PREFIX(dense)(c->rc, i, th);
        SD_PREFIX(normalise_quaternion)(c->yt);
    }
    if (t_end < c->t_int && c->holding) {  /* inside the last step: the torque held over it */
        double now[3];
        memcpy(now, c->tau_hold, sizeof now);
        memcpy(c->tau_hold, c->tau_hold_step, sizeof now);
        status = SD_PREFIX(sample)(c, c->yt);
        memcpy(c->tau_hold, now, sizeof now);
    } else {
        status = SD_PREFIX(sample)(c, c->yt);
    }
    if (status) {
        c->t_int = t_end;
        memcpy(c->y, c->yt, sizeof c->y);
        return fail(c, SD_ST_FAILED, "non-finite derivative at an output time");
    }
    c->t = t_end;
    return SD_ST_OK;
}

int SD_API(run)(SD_SIM *c, int n_out, const double *t_out, double *x_out, double *out) {
    int j, status = usable(c);
    if (status) return status;
    if (n_out < 0 || (n_out > 0 && !t_out)) return refuse(c, "run: n_out = %g with no times", (double)n_out);
    for (j = 0; j < n_out; ++j) {
        status = SD_API(advance)(c, t_out[j]);
        if (status) return status;
        if (x_out) memcpy(x_out + (size_t)j * SD_NX, c->y_at_t, SD_NX * sizeof(double));
        if (out) memcpy(out + (size_t)j * SD_NOUT, c->out, sizeof c->out);
    }
    return SD_ST_OK;
}

/* the integration restarts at the current time and state (after an input or parameter change,
 * or a fixed step after adaptive ones) */
static int restart(SD_SIM *c) {
    memcpy(c->y, c->y_at_t, sizeof c->y);
    return start_at(c);
}

/* the checks of a fixed step and the sampled law's instant at its start; SD_ST_OK to go on */
static int fixed_begin(SD_SIM *c, double dt, const char *call) {
    int status = usable(c);
    double e[3];
    if (status) return status;
    c->msg[0] = '\0';
    if (!(dt > 0.0) || !isfinite(dt)) {
        snprintf(c->msg, sizeof c->msg, "%s: dt = %.17g s must be finite and > 0", call, dt);
        return SD_ST_BAD_ARGUMENT;
    }
    if (c->t + dt > c->opt.t_stop * (1.0 + 1e-15)) {
        snprintf(c->msg, sizeof c->msg, "%s: dt = %.17g s passes options.t_stop", call, dt);
        return SD_ST_BAD_ARGUMENT;
    }
    if (c->cancel) return fail(c, SD_ST_CANCELLED, "cancelled");
    if (c->s.steps >= c->opt.max_steps) return fail(c, SD_ST_FAILED, "maximum number of steps reached");
    if (c->t_int != c->t && (status = restart(c)) != SD_ST_OK) return status;
    if (c->holding && c->t >= c->next_sample * (1.0 - 1e-12)) {  /* a sample instant passed */
        if (SD_PREFIX(attitude)(c, c->y, e) || SD_PREFIX(law_torque)(c, c->y, e, c->tau_hold))
            return fail(c, SD_ST_FAILED, "the controller returned a non-finite torque");
        while (c->next_sample <= c->t * (1.0 + 1e-12)) c->next_sample = (double)(++c->sample_index) * c->opt.sample_time;
        if (SD_PREFIX(rhs)(c, c->y, c->k1, NULL, NULL, NULL, NULL, NULL, NULL)) return fail(c, SD_ST_FAILED, "non-finite derivative");
    }
    return SD_ST_OK;
}

/* exactly dt from the current state with RK4 (frame 0) or one ROS34PW2 step (frame 1), split where
 * an overload or a latch crossing lies inside it (in at most N_HINGES + 1 pieces: the latch torque
 * changes there); the crossings of x2 are located inside it and the contacts logged */
static int fixed_pieces(SD_SIM *c, double dt, int frame) {
    const double t0 = c->t_int;
    double done = 0.0;
    int pieces = 0, i;
    for (;;) {
        const double h = dt - done;
        const double *kp[7];
        double s;
        int hinge, kind, split;
        if ((frame ? SD_PREFIX(frame_attempt)(c, h) : SD_PREFIX(fixed_attempt)(c, h)) != 0)
            return fail(c, SD_ST_FAILED, "non-finite derivative in a fixed step (the step may be too long for the "
                        "stiffness)");
        for (i = 0; i < 7; ++i) kp[i] = c->k[i];
        SD_PREFIX(dense_coefficients)(c->y, c->y1, c->k1, kp, h, 1, c->rc_try);
        split = pieces < SD_NH + 1
                && SD_PREFIX(find_event)(c, c->rc_try, c->y, c->y1, 0, &s, &hinge, &kind) && s < 1.0;
        if (split && (frame ? SD_PREFIX(frame_attempt)(c, s * h) : SD_PREFIX(fixed_attempt)(c, s * h)) != 0)
            return fail(c, SD_ST_FAILED, "non-finite derivative in a fixed step up to a latch event");
        SD_PREFIX(latch_crossings)(c, c->y, c->y1, t0 + done, split ? s * h : h, 0);
        SD_PREFIX(log_contacts)(c, NULL, c->y, c->y1, t0 + done, split ? s * h : h);
        SD_PREFIX(step_end_crossings)(c, split ? NULL : c->rc_try, c->y, c->y1, t0 + done, split ? s * h : h);
        memcpy(c->tau_latch_start, c->tau_latch_end, sizeof c->tau_latch_start);
        memcpy(c->y, c->y1, sizeof c->y);
        memcpy(c->k1, c->k[6], sizeof c->k1);
        if (!split) break;
        done += s * h;
        ++pieces;
        SD_PREFIX(apply_events)(c, t0 + done);
        if (SD_PREFIX(rhs)(c, c->y, c->k1, NULL, NULL, NULL, NULL, NULL, NULL))
            return fail(c, SD_ST_FAILED, "non-finite derivative after a latch event");
        SD_PREFIX(track_loads)(c, c->y, c->wrench);
    }
    SD_PREFIX(track_loads)(c, c->y, c->wrench);
    c->t_int = c->t = t0 + dt;
    return SD_ST_OK;
}

/* the bookkeeping of a finished fixed step: counts, peaks of the residual and the attitude error */
static void fixed_end(SD_SIM *c) {
    int i;
    c->have_prev = 0;  /* no peak refinement: the work of a step is bounded */
    c->s.steps++;
    c->progress_t = c->t;
    if (c->residual > c->s.peak_friction_residual) c->s.peak_friction_residual = c->residual;
    for (i = 0; i < 3; ++i) if (fabs(c->out[SD_OUT_E + i]) > c->s.peak_error[i]) c->s.peak_error[i] = fabs(c->out[SD_OUT_E + i]);
}

/* method frame: whether the frame from the current state needs its substeps: a hinge whose angle,
 * moved by up to twice its rate times dt either way, reaches a level where something happens (x2
 * while its crossing matters, x3 once engaged, x4, the stowed stop), or a contact that began or
 * ended in the last frames (the impact's load peak follows the contact's start) */
static int frame_substeps(const SD_SIM *c, double dt) {
    int k, b;
    if (c->frame_hot > 0) return SD_FRAME_SUBSTEPS;
    for (k = 0; k < SD_NH; ++k) {
        const double th = c->y[SD_X_THETA + k], reach = 2.0 * fabs(c->y[SD_X_THETA_DOT + k]) * dt;
        const double level[4] = {c->latch_on[k], c->latch_x3[k], c->latch_x4[k], c->stowed_x0[k]};
        for (b = 0; b < 4; ++b) {
            if (b == 0 && c->p[SD_P_LATCH_MODEL] == 0.0 && c->p[SD_P_ENGAGED + k] != 0.0) continue;
            if (b == 1 && !c->engaged_once[k]) continue;
            if (fabs(th - level[b]) <= reach) return SD_FRAME_SUBSTEPS;
        }
    }
    return 1;
}

/* one frame of dt with the frame method, without the output sample (advance's and step_frame's) */
static int frame_core(SD_SIM *c, double dt) {
    unsigned char before[SD_NH];
    const double t0 = c->t;
    int n = frame_substeps(c, dt), j, status, changed = 0, k;
    memcpy(before, c->contact, sizeof before);
    if ((n > 1 || c->im.age < 0 || c->im.age >= SD_FRAME_W_AGE) && SD_PREFIX(form_w)(c))
        return fail(c, SD_ST_FAILED, "non-finite derivative while forming W (frame method)");
    for (j = 0; j < n; ++j) {
        const double h = j + 1 < n ? dt / n : dt - (c->t - t0);  /* the frame ends exactly at t0 + dt */
        if ((status = fixed_pieces(c, h, 1)) != SD_ST_OK) return status;
    }
    c->t_int = c->t = t0 + dt;
    ++c->im.age;
    for (k = 0; k < SD_NH; ++k) changed |= before[k] != c->contact[k];
    c->frame_hot = changed ? 2 : (c->frame_hot > 0 ? c->frame_hot - 1 : 0);
    if (n > 1) c->s.steps_stiff++;  /* substepped frames, counted (summary.steps_stiff) */
    fixed_end(c);
    return SD_ST_OK;
}

int SD_API(step_fixed)(SD_SIM *c, double dt) {
    int status = fixed_begin(c, dt, "step_fixed");
    if (status) return status;
    if ((status = fixed_pieces(c, dt, 0)) != SD_ST_OK) return status;
    fixed_end(c);
    SD_PREFIX(finish_sample)(c, c->y);
    return SD_ST_OK;
}

int SD_API(step_frame)(SD_SIM *c, double dt) {
    int status = fixed_begin(c, dt, "step_frame");
    if (status) return status;
    if ((status = frame_core(c, dt)) != SD_ST_OK) return status;
    SD_PREFIX(finish_sample)(c, c->y);
    return SD_ST_OK;
}

/* advance with a fixed method (options.method rk4 or frame): steps of options.fixed_step, the last
 * one shortened to land on t_end (a remainder below 1e-9 of a step is rounding: t_end is reached) */
static int advance_fixed(SD_SIM *c, double t_end) {
    const double h = c->opt.fixed_step;
    long steps_call = 0;
    int status;
    while (c->t_int < t_end) {
        double dt = t_end - c->t_int;
        if (dt <= 1e-9 * h) { c->t_int = c->t = t_end; break; }
        if (dt > h) dt = h;
        if (c->opt.max_steps_per_call > 0 && steps_call >= c->opt.max_steps_per_call) {  /* as the adaptive */
            c->t = c->t_int;
            snprintf(c->msg, sizeof c->msg, "%ld fixed steps (options.max_steps_per_call) reached t = %.9g s of "
                     "the requested %.9g s", c->opt.max_steps_per_call, c->t, t_end);
            return SD_ST_BUDGET;
        }
        ++steps_call;
        if ((status = fixed_begin(c, dt, "advance")) != SD_ST_OK) return status;
        if (c->opt.method == SD_METHOD_FRAME) status = frame_core(c, dt);
        else if ((status = fixed_pieces(c, dt, 0)) == SD_ST_OK) fixed_end(c);
        if (status) return status;
    }
    return SD_ST_OK;
}

int SD_API(set_torque)(SD_SIM *c, const double *tau) {
    int status = usable(c), i;
    if (status) return status;
    if (!tau) return refuse(c, "set_torque: tau is NULL%.0g", 0.0);
    for (i = 0; i < 3; ++i) if (!isfinite(tau[i])) return refuse(c, "set_torque: %g is not a finite torque", tau[i]);
    if (SD_FIXED_BASE && (tau[0] != 0.0 || tau[1] != 0.0 || tau[2] != 0.0))
        return refuse(c, "set_torque: the bus is clamped (bus.fixed): no torque acts on it (got %g ...)", tau[0]);
    if (tau[0] == c->tau_ext[0] && tau[1] == c->tau_ext[1] && tau[2] == c->tau_ext[2]) return SD_ST_OK;
    memcpy(c->tau_ext, tau, sizeof c->tau_ext);
    if ((status = restart(c)) != SD_ST_OK) return status;
    if (SD_PREFIX(sample)(c, c->y)) return fail(c, SD_ST_FAILED, "non-finite output after a torque change");
    return SD_ST_OK;
}

int SD_API(set_parameters)(SD_SIM *c, const double *p) {
    char why[220];
    int status = usable(c);
    if (status) return status;
    if (!p) return refuse(c, "set_parameters: p is NULL%.0g", 0.0);
    if (physical_problem(p, why, sizeof why)) {
        snprintf(c->msg, sizeof c->msg, "set_parameters: %s", why);
        return SD_ST_BAD_ARGUMENT;
    }
    set_parameters(c, p, 1);
    if ((status = restart(c)) != SD_ST_OK) return status;
    if (SD_PREFIX(sample)(c, c->y)) return fail(c, SD_ST_FAILED, "non-finite output after a parameter change");
    return SD_ST_OK;
}

/* the right-hand side and the outputs at y = [x; quadratures], the handle's run unchanged; a
 * failure names its cause: the friction loop left unconverged at this state (with its residual),
 * or the first non-finite entry of the derivative (by name) or of the outputs */
static int evaluate_y(SD_SIM *c, const double *y, double *y_dot, int n_dot, double *out) {
    double dy[SD_NY], saved_out[SD_NOUT], saved_hold[SD_N_HOLD], saved_y[SD_NY];
    int status, i, saved_unconverged = c->loop_unconverged;
    memcpy(saved_out, c->out, sizeof saved_out);
    memcpy(saved_hold, c->hold, sizeof saved_hold);
    memcpy(saved_y, c->y_at_t, sizeof saved_y);
    c->loop_unconverged = 0;
    for (i = 0; i < SD_NY; ++i) dy[i] = 0.0;
    status = SD_PREFIX(rhs_outputs)(c, y, dy) || SD_PREFIX(finish_sample)(c, y);
    if (!status) {
        if (y_dot) memcpy(y_dot, dy, (size_t)n_dot * sizeof(double));
        if (out) memcpy(out, c->out, sizeof c->out);
    } else if (c->loop_unconverged) {
        snprintf(c->msg, sizeof c->msg, "the friction loop did not converge at the given state (relative residual "
                 "%.3g above %g); an integrator's trial state: retry with a smaller step", c->unconverged_residual,
                 SD_MAX_FRICTION_RESIDUAL);
    } else {
        for (i = 0; i < SD_NY && isfinite(dy[i]); ++i) {}
        if (i < SD_NY) snprintf(c->msg, sizeof c->msg, "non-finite derivative of %s (%g) at the given state",
                                SD_PREFIX(y_names)[i], dy[i]);
        else snprintf(c->msg, sizeof c->msg, "non-finite output at the given state (the derivative is finite)");
    }
    memcpy(c->out, saved_out, sizeof saved_out);
    memcpy(c->hold, saved_hold, sizeof saved_hold);
    memcpy(c->y_at_t, saved_y, sizeof saved_y);
    c->loop_unconverged = saved_unconverged;
    return status ? SD_ST_FAILED : SD_ST_OK;
}

int SD_API(evaluate)(SD_SIM *c, const double *x, double *x_dot, double *out) {
    double y[SD_NY];
    int status = usable(c), i;
    if (status) return status;
    if (!x) return refuse(c, "evaluate: x is NULL%.0g", 0.0);
    for (i = 0; i < SD_NX; ++i) if (!isfinite(x[i])) return refuse(c, "evaluate: x has the non-finite entry %g", x[i]);
    memcpy(y, x, SD_NX * sizeof(double));
    memset(y + SD_NX, 0, SD_NQ * sizeof(double));
    return evaluate_y(c, y, x_dot, SD_NX, out);
}

int SD_API(evaluate_with_quadratures)(SD_SIM *c, const double *y, double *y_dot, double *out) {
    int status = usable(c), i;
    if (status) return status;
    if (!y) return refuse(c, "evaluate_with_quadratures: y is NULL%.0g", 0.0);
    for (i = 0; i < SD_NY; ++i)
        if (!isfinite(y[i])) return refuse(c, "evaluate_with_quadratures: y has the non-finite entry %g", y[i]);
    return evaluate_y(c, y, y_dot, SD_NY, out);
}

int SD_API(state)(const SD_SIM *c, double *t, double *x) {
    if (bad_handle(c)) return SD_ST_BAD_HANDLE;
    if (t) *t = c->t;
    if (x) memcpy(x, c->y_at_t, SD_NX * sizeof(double));
    return SD_ST_OK;
}

int SD_API(outputs)(const SD_SIM *c, double *out) {
    if (bad_handle(c)) return SD_ST_BAD_HANDLE;
    if (out) memcpy(out, c->out, sizeof c->out);
    return SD_ST_OK;
}

int SD_API(get_summary)(const SD_SIM *c, SD_SUMMARY *s) {
    if (bad_handle(c)) return SD_ST_BAD_HANDLE;
    if (s) *s = c->s;
    return SD_ST_OK;
}

void SD_API(cancel)(SD_SIM *c) {
    if (!bad_handle(c)) c->cancel = 1;
}

const char *SD_API(message)(const SD_SIM *c) {
    return bad_handle(c) ? "not a handle of this model" : c->msg;
}

double SD_API(progress)(const SD_SIM *c) {
    return bad_handle(c) ? -1.0 : c->progress_t;
}

unsigned long SD_API(size)(void) { return (unsigned long)sizeof(SD_SIM); }

int SD_API(copy)(SD_SIM *to, const SD_SIM *from) {
    if (bad_handle(to) || bad_handle(from)) return SD_ST_BAD_HANDLE;
    if (to != from) memcpy(to, from, sizeof *to);
    to->cancel = 0;
    return SD_ST_OK;
}

void SD_API(free)(SD_SIM *c) {
    if (bad_handle(c)) return;
    forget(c);
    free(c);
}

int SD_API(series)(int n, const double *x, const double *p, const double *quat_ref, double *err, double *kinetic,
                   double *potential, double *linear, double *angular, double *drive, double *cable_loop,
                   char *msg, int msg_len) {
    const casadi_real *arg[SD_SZ_ARG];
    casadi_real *res[SD_SZ_RES];
    casadi_int iw[SD_SZ_IW];
    casadi_real w[SD_SZ_W];
    int i, j;
    const char *name = "", *problem = NULL;
    char why[220];
    if (n < 0) problem = "n must be >= 0";
    else if (!x || !p || !err || !kinetic || !potential || !linear || !angular || !drive || !cable_loop
             || (!SD_FIXED_BASE && !quat_ref))
        problem = "x, p, quat_ref and every output array must not be NULL";
    else problem = physical_problem(p, why, sizeof why);
    if (problem) {
        if (msg && msg_len > 0) snprintf(msg, (size_t)msg_len, "%s", problem);
        return SD_ST_BAD_ARGUMENT;
    }
    for (j = 0; j < n; ++j) {
        const double *xj = x + (size_t)j * SD_NX;
#if SD_FIXED_BASE
        (void)quat_ref;
        err[3 * (size_t)j] = err[3 * (size_t)j + 1] = err[3 * (size_t)j + 2] = 0.0;  /* a clamped bus */
#else
        arg[SD_ARG_ATTITUDE_ERROR_QUAT] = xj + SD_X_QUAT; arg[SD_ARG_ATTITUDE_ERROR_QUAT_REF] = quat_ref;
        res[SD_RES_ATTITUDE_ERROR_E] = err + 3 * (size_t)j;
        if (SD_ATTITUDE_ERROR(arg, res, iw, w, 0)) { name = "attitude_error"; break; }
#endif
        arg[SD_ARG_ENERGY_X] = xj; arg[SD_ARG_ENERGY_P] = p;
        res[SD_RES_ENERGY_KINETIC] = kinetic + j; res[SD_RES_ENERGY_POTENTIAL] = potential + j;
        if (SD_ENERGY(arg, res, iw, w, 0)) { name = "energy"; break; }
        arg[SD_ARG_MOMENTUM_X] = xj; arg[SD_ARG_MOMENTUM_P] = p;
        res[SD_RES_MOMENTUM_LINEAR] = linear + 3 * (size_t)j; res[SD_RES_MOMENTUM_ANGULAR] = angular + 3 * (size_t)j;
        if (SD_MOMENTUM(arg, res, iw, w, 0)) { name = "momentum"; break; }
        arg[SD_ARG_HINGE_TORQUES_X] = xj; arg[SD_ARG_HINGE_TORQUES_P] = p;
        for (i = 0; i < SD_N_RES_HINGE_TORQUES; ++i) res[i] = NULL;
        res[SD_RES_HINGE_TORQUES_DRIVE] = drive + (size_t)j * SD_NH;
        res[SD_RES_HINGE_TORQUES_CABLE_LOOP] = cable_loop + (size_t)j * SD_NH;
        if (SD_HINGE_TORQUES(arg, res, iw, w, 0)) { name = "hinge_torques"; break; }
    }
    if (j < n) {
        if (msg && msg_len > 0) snprintf(msg, (size_t)msg_len, "%s failed at sample %d", name, j);
        return SD_ST_FAILED;
    }
    return SD_ST_OK;
}
