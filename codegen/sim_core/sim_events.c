/*
 * The latch's events (docs/model.md "Latch model", "Latch strength"): located on the dense output
 * of a step, logged in time order, and the two that change the dynamics applied at their instant.
 *
 * The discrete states live in p, where the generated functions read them: latch.engaged[k]
 * (latch.model pawl: 1 from the first time theta_k reaches x2, the STEP factor held at 1) and
 * latch.overloaded[k] (either model: 1 from the instant the restoring torque below x3 reaches
 * latch.hold_torque[k]; the latch torque below x3 is zero from then on). A step whose dense
 * output crosses such an event is not taken: the next attempt ends exactly on the event (as on a
 * sample instant), the state changes there and the integration restarts. The crossings of x2
 * (engagement; under the paper law also falling back below it and re-latching) end steps under
 * both models, so that their step sequences agree until the trajectories differ physically. The
 * stop contacts (x3 below, x4 above, the stowed stop) change nothing discontinuously (the stops
 * are continuous): they are logged where the dense output crosses their angle.
 *
 * Location: theta on the dense output at 9 points of the step (a crossing and back inside one
 * step is caught unless it lies between two of them), then bisection to 2^-50 of the step; the
 * restoring torque (the latch torque of the right-hand side) at the step's ends as the steppers
 * computed it, at its middle too while within half the hold torque, then bisection on the
 * right-hand side along the dense output.
 */
#include <math.h>
#include <string.h>

#include "sim_core.h"

#define N_PROBES 8      /* sub-intervals of a step searched for a sign change */
#define BISECTIONS 50
#define SIDE_BAND 1e-9      /* rad: beyond x2 by this at a step's start, a hinge has crossed it */
#define SAME_INSTANT 1e-12  /* of the step: crossings this close are one instant */
#define OVERLOAD_WATCH 0.5  /* a hinge this close to its hold torque is watched inside the step */

static int pawl(const SD_SIM *c) { return c->p[SD_P_LATCH_MODEL] == 0.0; }
static int engaged(const SD_SIM *c, int k) { return c->p[SD_P_ENGAGED + k] != 0.0; }
static int overloaded(const SD_SIM *c, int k) { return c->p[SD_P_OVERLOADED + k] != 0.0; }

/* theta_k at fraction s of the step: the dense output, or the straight line (rc == NULL) */
static double theta_at(const double *rc, const double *y0, const double *y1, int k, double s) {
    const int i = SD_X_THETA + k;
    return rc ? SD_PREFIX(dense)(rc, i, s) : y0[i] + s * (y1[i] - y0[i]);
}

/* the first s in (s_start, 1] where theta_k - level changes sign in the direction ``up`` (1: from
 * below to at-or-above, 0: from at-or-above to below), or -1 */
static double crossing(const double *rc, const double *y0, const double *y1, int k, double level, int up,
                       double s_start) {
    double s0 = s_start, g0 = theta_at(rc, y0, y1, k, s_start) - level;
    int j, it;
    for (j = 1; j <= N_PROBES; ++j) {
        const double s1 = s_start + (1.0 - s_start) * (double)j / N_PROBES, g1 = theta_at(rc, y0, y1, k, s1) - level;
        if (up ? (g0 < 0.0 && g1 >= 0.0) : (g0 >= 0.0 && g1 < 0.0)) {
            double lo = s0, hi = s1;
            for (it = 0; it < BISECTIONS; ++it) {
                const double mid = 0.5 * (lo + hi), g = theta_at(rc, y0, y1, k, mid) - level;
                if (up ? g >= 0.0 : g < 0.0) hi = mid; else lo = mid;
            }
            return hi;
        }
        s0 = s1; g0 = g1;
    }
    return -1.0;
}

/* the latch torques at the state of fraction s of the step (the right-hand side's) */
static int latch_torques(SD_SIM *c, const double *rc, const double *y1, double s, double *tau_l) {
    int i;
    if (rc == NULL || s >= 1.0) memcpy(c->yt, y1, sizeof c->yt);
    else for (i = 0; i < SD_NY; ++i) c->yt[i] = SD_PREFIX(dense)(rc, i, s);
    return SD_PREFIX(rhs)(c, c->yt, c->k[5], NULL, NULL, tau_l, NULL, NULL, NULL);
}

/* the first overload in the step (restoring torque reaching the hold torque), as a fraction of the
 * step, or -1. The torques at the step's start and end are the steppers' (no evaluation); only a
 * hinge within OVERLOAD_WATCH of its hold torque at either end costs an evaluation at the middle,
 * and one that reaches it a bisection on the right-hand side along the dense output */
static double first_overload(SD_SIM *c, const double *rc, const double *y1, int *hinge) {
    double tau_mid[SD_NH], lo, hi, best = -1.0;
    int k, it, mid_done = 0;
    for (k = 0; k < SD_NH; ++k) {
        const double hold = c->p[SD_P_HOLD + k];
        if (overloaded(c, k) || (pawl(c) && !engaged(c, k))) continue;
        if (c->tau_latch_end[k] >= hold) { lo = 0.0; hi = 1.0; }
        else if (fmax(c->tau_latch_start[k], c->tau_latch_end[k]) >= OVERLOAD_WATCH * hold) {
            if (!mid_done && latch_torques(c, rc, y1, 0.5, tau_mid)) return -1.0;
            mid_done = 1;
            if (tau_mid[k] < hold) continue;
            lo = 0.0; hi = 0.5;
        } else continue;
        for (it = 0; it < BISECTIONS; ++it) {
            double tau[SD_NH];
            const double mid = 0.5 * (lo + hi);
            if (latch_torques(c, rc, y1, mid, tau)) break;
            if (tau[k] >= hold) hi = mid; else lo = mid;
        }
        if (best < 0.0 || hi < best) { best = hi; *hinge = k; }
    }
    return best;
}

int SD_PREFIX(find_event)(SD_SIM *c, const double *rc, const double *y0, const double *y1, int x2_events,
                          double *s, int *hinge, int *kind) {
    double best = -1.0, at[SD_NH];
    int k, which = -1, what = -1, kinds[SD_NH];
    for (k = 0; k < SD_NH; ++k) {
        /* the side of x2 the hinge is on is the handle's (set at the events), not the sign of
         * theta at the step's start, which at a landing may lie a rounding error across x2 */
        at[k] = -1.0;
        kinds[k] = -1;
        if (!x2_events || (pawl(c) && engaged(c, k))) continue;
        {
            /* a hinge already across x2 at the step's start (the landing of another hinge's event a
             * rounding error after its own crossing: a mirror pair of wings) crosses at the start;
             * the paper law's side changes need SIDE_BAND beyond x2, so that a landing a rounding
             * error short of x2 does not flip its side back */
            const double g0 = y0[SD_X_THETA + k] - c->latch_on[k], band = pawl(c) ? 0.0 : SIDE_BAND;
            if (!c->above_x2[k] ? g0 >= band : g0 < -band) at[k] = 0.0;
            else at[k] = crossing(rc, y0, y1, k, c->latch_on[k], !c->above_x2[k], 0.0);
        }
        kinds[k] = c->above_x2[k] ? SD_EV_FELL_BACK : c->engaged_once[k] ? SD_EV_RELATCHED : SD_EV_ENGAGED;
        if (at[k] >= 0.0 && (best < 0.0 || at[k] < best)) { best = at[k]; which = k; what = kinds[k]; }
    }
    {
        int k_over = -1;
        const double over = first_overload(c, rc, y1, &k_over);
        if (over >= 0.0 && (best < 0.0 || over < best)) {
            best = over; which = k_over; what = SD_EV_OVERLOADED;
            for (k = 0; k < SD_NH; ++k) at[k] = -1.0;
            at[k_over] = over; kinds[k_over] = SD_EV_OVERLOADED;
        }
    }
    if (best < 0.0) return 0;
    for (k = 0; k < SD_NH; ++k)  /* every hinge crossing at that same instant changes with it */
        c->event_set[k] = (signed char)(at[k] >= 0.0 && at[k] - best <= SAME_INSTANT ? kinds[k] : -1);
    *s = best; *hinge = which; *kind = what;
    return 1;
}

/* the located events of c->event_set, at time t, hinge by hinge */
void SD_PREFIX(apply_events)(SD_SIM *c, double t) {
    int k;
    for (k = 0; k < SD_NH; ++k)
        if (c->event_set[k] >= 0) SD_PREFIX(apply_event)(c, t, k, c->event_set[k]);
}

static void log_event(SD_SIM *c, double t, int hinge, int kind) {
    if (c->n_events < SD_MAX_EVENTS) {
        c->events[c->n_events].t = t;
        c->events[c->n_events].hinge = hinge;
        c->events[c->n_events].kind = kind;
        ++c->n_events;
    }
    ++c->s.events;
}

void SD_PREFIX(apply_event)(SD_SIM *c, double t, int hinge, int kind) {
    if (kind == SD_EV_ENGAGED || kind == SD_EV_RELATCHED) {
        if (pawl(c)) c->p[SD_P_ENGAGED + hinge] = 1.0;
        if (!c->engaged_once[hinge]) {
            c->contact[hinge] &= (unsigned char)~1u;  /* at x2: not below x3 */
            c->s.latch_time[hinge] = t;               /* the located engagement is the latch time */
        }
        c->engaged_once[hinge] = 1;
        c->above_x2[hinge] = 1;
    } else if (kind == SD_EV_FELL_BACK) {
        c->above_x2[hinge] = 0;
    } else if (kind == SD_EV_OVERLOADED) {
        c->p[SD_P_OVERLOADED + hinge] = 1.0;
        c->s.overload_time[hinge] = t;
    }
    log_event(c, t, hinge, kind);
}

/* the fixed-step mode's crossings of x2 in the step, applied at its end: located inside it (the
 * log's times), the pawl set where theta ends at or past x2 (the law is continuous there: STEP is
 * 1 at x2, so the state may change at the step's end; what the tuning graph does), in time order */
void SD_PREFIX(step_end_crossings)(SD_SIM *c, const double *rc, const double *y0, const double *y1, double t0,
                                   double h) {
    double at[SD_NH];
    int kinds[SD_NH], k, j;
    for (k = 0; k < SD_NH; ++k) {
        at[k] = -1.0;
        if (pawl(c) && engaged(c, k)) continue;
        if (pawl(c) && y1[SD_X_THETA + k] < c->latch_on[k]) continue;  /* the pawl: where the step ends */
        {
            /* a hinge already across x2 at the step's start (the landing of another hinge's event a
             * rounding error after its own crossing: a mirror pair of wings) crosses at the start;
             * the paper law's side changes need SIDE_BAND beyond x2, so that a landing a rounding
             * error short of x2 does not flip its side back */
            const double g0 = y0[SD_X_THETA + k] - c->latch_on[k], band = pawl(c) ? 0.0 : SIDE_BAND;
            if (!c->above_x2[k] ? g0 >= band : g0 < -band) at[k] = 0.0;
            else at[k] = crossing(rc, y0, y1, k, c->latch_on[k], !c->above_x2[k], 0.0);
        }
        if (pawl(c) && at[k] < 0.0) at[k] = 1.0;  /* past x2 at the end, no sign change seen: at the end */
        kinds[k] = c->above_x2[k] ? SD_EV_FELL_BACK : c->engaged_once[k] ? SD_EV_RELATCHED : SD_EV_ENGAGED;
    }
    for (;;) {
        int first = -1;
        for (j = 0; j < SD_NH; ++j) if (at[j] >= 0.0 && (first < 0 || at[j] < at[first])) first = j;
        if (first < 0) break;
        SD_PREFIX(apply_event)(c, t0 + at[first] * h, first, kinds[first]);
        at[first] = -1.0;
    }
}

/* the stop contacts that begin or end inside the step (each crossing of x3, x4 and the stowed
 * stop angle, in time order per hinge) */
void SD_PREFIX(log_contacts)(SD_SIM *c, const double *rc, const double *y0, const double *y1, double t0, double h) {
    int k, b;
    for (k = 0; k < SD_NH; ++k) {
        const double level[3] = {c->latch_x3[k], c->latch_x4[k], c->stowed_x0[k]};
        const int begins[3] = {SD_EV_LATCH_STOP_BEGINS, SD_EV_OVERTRAVEL_STOP_BEGINS, SD_EV_STOWED_STOP_BEGINS};
        double from[3] = {0.0, 0.0, 0.0};
        for (;;) {  /* the next crossing of any of the three, until none is left in the step */
            int first = -1;
            double at_first = 2.0;
            for (b = 0; b < 3; ++b) {
                /* bits 1 (below x3) and 4 (below the stowed stop) are entered going down, 2 (above x4) going
                 * up; the latch stop only once the hinge has engaged (before, STEP holds its torque at 0) */
                const int bit = 1 << b, inside = (c->contact[k] & bit) != 0;
                if (b == 0 && !c->engaged_once[k]) continue;
                const double s = crossing(rc, y0, y1, k, level[b], b == 1 ? !inside : inside, from[b]);
                if (s >= 0.0 && s < at_first) { at_first = s; first = b; }
            }
            if (first < 0) break;
            log_event(c, t0 + at_first * h, k, begins[first] + ((c->contact[k] & (1 << first)) ? 1 : 0));
            c->contact[k] ^= (unsigned char)(1 << first);
            from[first] = at_first;
        }
    }
}

/* the contact bits of the start state (no event: the run begins in them) */
void SD_PREFIX(init_latch_states)(SD_SIM *c, const double *y) {
    int k;
    for (k = 0; k < SD_NH; ++k) {
        const double th = y[SD_X_THETA + k];
        c->contact[k] = (unsigned char)((th < c->latch_x3[k] && c->p[SD_P_ENGAGED + k] != 0.0 ? 1 : 0)
                                        | (th > c->latch_x4[k] ? 2 : 0) | (th < c->stowed_x0[k] ? 4 : 0));
        c->engaged_once[k] = (unsigned char)(c->p[SD_P_ENGAGED + k] != 0.0);
        c->above_x2[k] = (unsigned char)(th >= c->latch_on[k]);
        c->s.overload_time[k] = -1.0;
    }
    c->next_event = HUGE_VAL;
    for (k = 0; k < SD_NH; ++k)  /* a pawl that starts at or past x2 has dropped in: at t = 0 */
        if (pawl(c) && !engaged(c, k) && c->above_x2[k]) SD_PREFIX(apply_event)(c, c->t, k, SD_EV_ENGAGED);
}

/* 1 while the hinge's latch holds at the state y (the output latch_engaged) */
double SD_PREFIX(latch_engaged)(const SD_SIM *c, const double *y, int k) {
    if (overloaded(c, k)) return 0.0;
    if (pawl(c)) return engaged(c, k) ? 1.0 : 0.0;
    return c->engaged_once[k] && y[SD_X_THETA + k] >= c->latch_on[k] ? 1.0 : 0.0;
}

int SD_API(events)(const SD_SIM *c, int first, int n, double *t, int *hinge, int *kind) {
    int j;
    if (!c || c->magic != SD_MAGIC || c->version != SD_CORE_VERSION) return -1;
    if (first < 0 || n < 0) return -2;
    for (j = 0; j < n && first + j < c->n_events; ++j) {
        if (t) t[j] = c->events[first + j].t;
        if (hinge) hinge[j] = c->events[first + j].hinge;
        if (kind) kind[j] = c->events[first + j].kind;
    }
    return c->n_events;
}

/* the contact bit b (0: below x3, 1: above x4, 2: below the stowed stop) of hinge k at theta: the
 * latch stop only once the hinge has engaged (before, STEP holds its torque at 0) */
static int in_contact(const SD_SIM *c, int k, int b, double theta) {
    if (b == 0) return c->engaged_once[k] && theta < c->latch_x3[k];
    return b == 1 ? theta > c->latch_x4[k] : theta < c->stowed_x0[k];
}

/* Model Exchange (the importer integrates): the SD_N_INDICATORS (5 per hinge) event indicators at
 * the state x, whose outputs out the core's evaluate gave (tau_latch among them). Per hinge k, at
 * g[5 k ...]: theta_k - x2_k while its x2 crossing can still change something (the pawl: until it
 * engages; the paper law: always), else 1; restoring torque - hold_torque while the pawl can fail,
 * else -1; then the stop contacts, where the right-hand side has a kink: theta_k - x3_k (once
 * engaged, else 1), x4_k - theta_k and theta_k - x0_k (the stowed stop) */
int SD_API(latch_indicators)(const SD_SIM *c, const double *x, const double *out, double *g) {
    int k;
    if (!c || c->magic != SD_MAGIC || c->version != SD_CORE_VERSION || !x || !out || !g) return SD_ST_BAD_ARGUMENT;
    for (k = 0; k < SD_NH; ++k) {
        const double th = x[SD_X_THETA + k];
        const int can_fail = !overloaded(c, k) && (pawl(c) ? engaged(c, k) : 1);
        double *gk = g + SD_INDICATORS_PER_HINGE * k;
        gk[0] = pawl(c) && engaged(c, k) ? 1.0 : th - c->latch_on[k];
        gk[1] = can_fail ? out[SD_OUT_TAU_LATCH + k] - c->p[SD_P_HOLD + k] : -1.0;
        gk[2] = c->engaged_once[k] ? th - c->latch_x3[k] : 1.0;
        gk[3] = c->latch_x4[k] - th;
        gk[4] = th - c->stowed_x0[k];
    }
    return SD_ST_OK;
}

/* Model Exchange: at an event of the importer's at time t and state x (outputs out), the latch
 * states that changed: engagement (or, paper law, fall-back and re-latch) where theta_k is past
 * x2 on the other side of the handle's, overload where the restoring torque reached the hold
 * torque; and the stop contacts that began or ended (logged; the right-hand side is continuous
 * there). Returns how many latch states changed (the right-hand side changed with them) */
int SD_API(latch_update)(SD_SIM *c, double t, const double *x, const double *out) {
    static const int begins[3] = {SD_EV_LATCH_STOP_BEGINS, SD_EV_OVERTRAVEL_STOP_BEGINS, SD_EV_STOWED_STOP_BEGINS};
    int k, b, changed = 0;
    if (!c || c->magic != SD_MAGIC || c->version != SD_CORE_VERSION || !x || !out) return -1;
    for (k = 0; k < SD_NH; ++k) {
        const double th = x[SD_X_THETA + k];
        if (!(pawl(c) && engaged(c, k))) {
            if (!c->above_x2[k] && th >= c->latch_on[k]) {
                SD_PREFIX(apply_event)(c, t, k, c->engaged_once[k] ? SD_EV_RELATCHED : SD_EV_ENGAGED);
                ++changed;
            } else if (c->above_x2[k] && th < c->latch_on[k] && !pawl(c)) {
                SD_PREFIX(apply_event)(c, t, k, SD_EV_FELL_BACK);
                ++changed;
            }
        }
        if (!overloaded(c, k) && (pawl(c) ? engaged(c, k) : 1) && out[SD_OUT_TAU_LATCH + k] >= c->p[SD_P_HOLD + k]) {
            SD_PREFIX(apply_event)(c, t, k, SD_EV_OVERLOADED);
            ++changed;
        }
        for (b = 0; b < 3; ++b) {
            const int bit = 1 << b, inside = (c->contact[k] & bit) != 0;
            if (in_contact(c, k, b, th) != inside) {
                log_event(c, t, k, begins[b] + (inside ? 1 : 0));
                c->contact[k] ^= (unsigned char)bit;
            }
        }
    }
    return changed;
}
