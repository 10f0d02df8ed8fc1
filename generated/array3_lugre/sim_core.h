/*
 * The simulation core's handle and the functions its files share (internal; users include
 * <model>_sim.h). The same file in every generated tree: everything model-specific comes from
 * sim_tables.h (sizes, state offsets, parameter positions, function names, the control-law table).
 *
 * Files: sim_steppers.c (DOPRI5, ROS34PW2 and the fixed-step tableau: attempts and dense output),
 * sim_observers.c (right-hand side with the control law and quadratures, hinge loads, latch
 * crossings, peak hold with refinement, the outputs), sim_api.c (the public calls).
 */
#ifndef SD_SIM_CORE_H
#define SD_SIM_CORE_H

#include "sim_tables.h"

#define SD_MAGIC 0x53444d43u /* "SDMC" */
/* the largest relative friction-loop residual a right-hand side is taken with (the generated loop
 * reaches 1e-13 at the reference parameters and 4e-10 with mu_static three times theirs) */
#define SD_MAX_FRICTION_RESIDUAL 1e-6

/* the W matrix of ROS34PW2: W, the LU factors of I - h gamma W, pivots, work vectors */
/* flexible panels (SD_PANEL_LOADS defined by their models' tables): the panel series the core
 * outputs and holds the peaks of, [bending (sections); torsion (sections); tip deflection (panels);
 * tip twist (panels)] */
#ifdef SD_PANEL_LOADS
#define SD_N_PANEL_LOADS (2 * SD_N_PANEL_SECTIONS + 2 * SD_N_PANELS)
#else
#define SD_N_PANEL_LOADS 0
#endif
#define SD_N_HOLD (3 * SD_NH + SD_N_PANEL_LOADS)

typedef struct {
    double w[SD_NX * SD_NX], lu[SD_NX * SD_NX], v[SD_NX], fx[SD_NX];
    int piv[SD_NX];
    int age;        /* accepted steps since W was formed; -1: no W */
    double radius;  /* spectral radius estimate of W, 1/s */
    double lu_h;    /* the step the LU factors are of; 0: none (W changed since) */
} SdImplicit;

/* one located event (the log of <model>_sim_events) */
typedef struct {
    double t;
    int hinge, kind;
} SdEvent;

struct SD_SIM {
    unsigned magic;
    int version;
    char structure[20];
    SD_OPTIONS opt;
    double p[SD_NP], quat_ref[4], latch_on[SD_NH], latch_off[SD_NH];
    /* the latch: its stop angles (x3, x4, the stowed stop) and its discrete states, which live in
     * p (latch.engaged[k], latch.overloaded[k]: the generated functions read them there) and change
     * only at located events (sim_events.c) */
    double latch_x3[SD_NH], latch_x4[SD_NH], stowed_x0[SD_NH];
    unsigned char engaged_once[SD_NH];  /* the hinge has reached x2 at least once */
    unsigned char above_x2[SD_NH];      /* the side of x2 it is on (changed at its crossings) */
    unsigned char contact[SD_NH];       /* bits: 1 below x3, 2 above x4, 4 below the stowed stop */
    int frame_hot;                      /* method frame: frames still substepped after a contact change */
    double next_event;                  /* the located event the next step ends on (HUGE_VAL: none) */
    int event_hinge, event_kind;
    signed char event_set[SD_NH];       /* per hinge the kind of the located event(s) at next_event, or -1:
                                         * hinges that cross at the same instant (a mirror pair of wings)
                                         * change together */
    int event_pending;                  /* a step ended on it: applied when the next step starts, so that
                                         * outputs inside the step before it see the state before it */
    SdEvent events[SD_MAX_EVENTS];
    int n_events;
    /* the latch torques at the last attempt's end (from its last right-hand side) and at the last
     * accepted step's end: the overload watch needs no evaluation of its own far from the hold torque */
    double tau_latch_end[SD_NH], tau_latch_start[SD_NH];
    double tau_ext[3];            /* external torque on the bus, N m, bus axes */
    double tau_hold[3];           /* the sampled law's torque (sample_time > 0) */
    double tau_hold_step[3];      /* the one held over the last accepted step (its dense output's) */
    int holding;
    double next_sample;
    long sample_index;            /* next_sample = sample_index * sample_time, without summed round-off */
    /* integration: y (state and quadratures) at t_int, the end of the last accepted step */
    double t, t_int, h, err_old;
    double y[SD_NY], k1[SD_NY];   /* k1 = f(y) */
    int stiff, stiff_count, nonstiff_count, rejected_in_row;
    /* the last two accepted steps' dense output: [t_prev, t_prev + h_prev] (rc_prev) and
     * [t_last, t_last + h_last] (rc) */
    double rc[5 * SD_NY], rc_prev[5 * SD_NY], rc_try[5 * SD_NY], t_last, h_last, t_prev, h_prev;
    int have_prev;                /* 0, 1 or 2 steps of loads kept */
    double loads_prev2[3 * SD_NH], loads_prev[3 * SD_NH];
    double hold[SD_N_HOLD];       /* peaks since the last output time (hinge loads, then panel series) */
    double wrench[6 * SD_NH], residual;
    SdImplicit im;
    /* stage vectors */
    double k[7][SD_NY], y1[SD_NY], yt[SD_NY];
    /* the sample at t: state, quadratures and outputs */
    double y_at_t[SD_NY], out[SD_NOUT];
    SD_SUMMARY s;
    int status;                   /* SD_ST_OK, or failed / cancelled: the handle only reports */
    volatile int cancel;
    volatile double progress_t;
    int loop_unconverged;         /* a friction-loop residual above SD_MAX_FRICTION_RESIDUAL was met */
    double unconverged_residual;  /* the last such residual (relative, 1) */
    char msg[256];
    /* work arrays of the generated functions */
    const casadi_real *arg[SD_SZ_ARG];
    casadi_real *res[SD_SZ_RES];
    casadi_int iw[SD_SZ_IW];
    casadi_real w[SD_SZ_W];
};

/* sim_observers.c */
int SD_PREFIX(attitude)(SD_SIM *c, const double *x, double *e);
int SD_PREFIX(law_torque)(SD_SIM *c, const double *x, const double *e, double *tau);
int SD_PREFIX(control_torque)(SD_SIM *c, const double *x, const double *e, double *tau);
int SD_PREFIX(dynamics)(SD_SIM *c, const double *x, const double *tau, double *x_dot);
int SD_PREFIX(rhs)(SD_SIM *c, const double *y, double *dy, double *wrench, double *tau_f, double *tau_l,
                   double *tau_c, double *residual, double *e_out);
void SD_PREFIX(hinge_loads)(SD_SIM *c, const double *wrench, double *loads);
void SD_PREFIX(track_loads)(SD_SIM *c, const double *y, const double *wrench);
int SD_PREFIX(refine_peaks)(SD_SIM *c);
void SD_PREFIX(latch_crossings)(SD_SIM *c, const double *y0, const double *y1, double t0, double h, int dense);
int SD_PREFIX(rhs_outputs)(SD_SIM *c, const double *y, double *dy);
int SD_PREFIX(finish_sample)(SD_SIM *c, const double *y);
int SD_PREFIX(sample)(SD_SIM *c, const double *y);
void SD_PREFIX(normalise_quaternion)(double *y);

/* sim_events.c */
int SD_PREFIX(find_event)(SD_SIM *c, const double *rc, const double *y0, const double *y1, int x2_events,
                          double *s, int *hinge, int *kind);
void SD_PREFIX(step_end_crossings)(SD_SIM *c, const double *rc, const double *y0, const double *y1, double t0,
                                   double h);
void SD_PREFIX(apply_event)(SD_SIM *c, double t, int hinge, int kind);
void SD_PREFIX(apply_events)(SD_SIM *c, double t);
void SD_PREFIX(log_contacts)(SD_SIM *c, const double *rc, const double *y0, const double *y1, double t0, double h);
void SD_PREFIX(init_latch_states)(SD_SIM *c, const double *y);
double SD_PREFIX(latch_engaged)(const SD_SIM *c, const double *y, int k);

/* sim_steppers.c */
double SD_PREFIX(dense)(const double *rc, int i, double theta);
void SD_PREFIX(dense_coefficients)(const double *y, const double *y1, const double *k1, const double *k[7],
                                   double h, int hermite, double *rc);
int SD_PREFIX(dopri_attempt)(SD_SIM *c, double h, double *err, double *stiff_ratio);
int SD_PREFIX(rosw_attempt)(SD_SIM *c, double h, double *err);
int SD_PREFIX(form_w)(SD_SIM *c);
int SD_PREFIX(fixed_attempt)(SD_SIM *c, double h);
int SD_PREFIX(frame_attempt)(SD_SIM *c, double h);

#endif
