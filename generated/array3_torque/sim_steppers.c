/*
 * The steppers of the simulation core: one attempt of each method from (t_int, y, k1 = f(y)), and
 * the dense output of an accepted step. The coefficients of each method are written here once.
 *
 * - Dormand-Prince 5(4) (Hairer, Norsett, Wanner, "Solving ODEs I", dopri5) with its 4th-order
 *   dense output and FSAL: the method of the non-stiff phases;
 * - ROS34PW2, the 4-stage, 3rd-order, L-stable, stiffly accurate Rosenbrock-W method of Rang and
 *   Angermann (BIT 45, 2005) with its embedded 2nd-order solution: linearly implicit, so its step
 *   is not bound by the explicit stability limit of the latch-impact and latched/stick phases
 *   (real eigenvalues down to -4000 1/s). Being a W-method, its order holds for any matrix W in
 *   place of the Jacobian, so W (a forward-difference Jacobian of the state derivative, the
 *   quadratures left explicit) is reused over many steps; the LU factors of I - h gamma W are
 *   formed per step size. Cubic Hermite dense output (3rd order, as the method);
 * - the fixed-step method: the explicit tableau of sim_tables.c (FIXED_STEP_TABLEAU of
 *   codegen/sim_tables.py, from which the tuning graph is built too).
 */
#include <math.h>
#include <string.h>

#include "sim_core.h"

#if SD_FIXED_STAGES > 6
#error "the fixed-step tableau may have at most 6 stages (the handle's stage vectors)"
#endif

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

/* ROS34PW2 (Rang, Angermann 2005): stage states y + sum_j RA_ij k_j, stage matrices
 * (I - h RG W) k_i = h f(stage i) + h W sum_j RGAM_ij k_j, solution sum b_i k_i, embedded sum bh_i k_i. */
static const double RG = 0.435866521508459;
static const double RA[4][3] = {{0.0, 0.0, 0.0}, {0.87173304301691801, 0.0, 0.0},
                                {0.84457060015369423, -0.11299064236484185, 0.0}, {0.0, 0.0, 1.0}};
static const double RGAM[4][3] = {{0.0, 0.0, 0.0}, {-0.87173304301691801, 0.0, 0.0},
                                  {-0.90338057013044082, 0.054180672388095326, 0.0},
                                  {0.24212380706095346, -1.2232505839045147, 0.54526025533510214}};
static const double RB[4] = {0.24212380706095346, -1.2232505839045147, 1.5452602553351020, 0.435866521508459};
static const double RBH[4] = {0.37810903145819369, -0.096042292212423178, 0.5, 0.2179332607542295};

/* y(theta) of component i from the 5 continuous-extension vectors of a step */
double SD_PREFIX(dense)(const double *rc, int i, double th) {
    double th1 = 1.0 - th;
    return rc[i] + th * (rc[SD_NY + i] + th1 * (rc[2 * SD_NY + i] + th * (rc[3 * SD_NY + i] + th1 * rc[4 * SD_NY + i])));
}

/* the dense output of an accepted step from y to y1 over h: DOPRI5's 4th-order form from its
 * stages k[0..6] (k[6] = f(y1)), or the cubic Hermite form (hermite != 0: ROS34PW2 and the
 * fixed-step method; k[6] = f(y1)) */
void SD_PREFIX(dense_coefficients)(const double *y, const double *y1, const double *k1, const double *k[7],
                                   double h, int hermite, double *rc) {
    int i;
    for (i = 0; i < SD_NY; ++i) {
        double ydiff = y1[i] - y[i], bspl = h * k1[i] - ydiff;
        rc[i] = y[i]; rc[SD_NY + i] = ydiff; rc[2 * SD_NY + i] = bspl;
        rc[3 * SD_NY + i] = ydiff - h * k[6][i] - bspl;
        rc[4 * SD_NY + i] = hermite ? 0.0
            : h * (D1 * k1[i] + D3 * k[2][i] + D4 * k[3][i] + D5 * k[4][i] + D6 * k[5][i] + D7 * k[6][i]);
    }
}

/* the scaled RMS error over the first SD_NY_ERROR components of y (sim_tables.h): the state and the
 * scalar quadratures; not the per-hinge latch impulses, which feed nothing back, nor on rigid panels
 * the structural damping work, identically zero there (so that a rigid model steps as it did before
 * either quadrature existed). options.error_control 1 leaves out the rates too (x's
 * [SD_RATES_START, SD_RATES_STOP)): the error is controlled on the positions, the friction law's
 * internal states and the quadratures, as ADAMS' GSTIFF/I3 controls the displacements */
static double error_norm(const SD_SIM *c, const double *y, const double *y1, const double *e_raw) {
    double e2 = 0.0, err;
    int i, n = 0;
    const int skip_rates = c->opt.error_control == 1;
    for (i = 0; i < SD_NY_ERROR; ++i) {
        double sc, e;
        if (skip_rates && i >= SD_RATES_START && i < SD_RATES_STOP) continue;
        sc = c->opt.atol + c->opt.rtol * fmax(fabs(y[i]), fabs(y1[i]));
        e = e_raw[i] / sc;
        e2 += e * e;
        ++n;
    }
    err = sqrt(e2 / n);
    return isfinite(err) ? err : 1e10;
}

/* one DOPRI5 attempt over h: y1, k[1..6] (k[6] = f(y1), with the wrench and residual), the scaled
 * error norm and Hairer's stiffness ratio h |lambda|; nonzero: a non-finite stage */
int SD_PREFIX(dopri_attempt)(SD_SIM *c, double h, double *err, double *stiff_ratio) {
    const double *y = c->y, *k1 = c->k1;
    double *k2 = c->k[1], *k3 = c->k[2], *k4 = c->k[3], *k5 = c->k[4], *k6 = c->k[5], *k7 = c->k[6];
    double *yt = c->yt, *y1 = c->y1, num = 0.0, den = 0.0;
    int i;
    for (i = 0; i < SD_NY; ++i) yt[i] = y[i] + h * A21 * k1[i];
    if (SD_PREFIX(rhs)(c, yt, k2, NULL, NULL, NULL, NULL, NULL, NULL)) return 1;
    for (i = 0; i < SD_NY; ++i) yt[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
    if (SD_PREFIX(rhs)(c, yt, k3, NULL, NULL, NULL, NULL, NULL, NULL)) return 1;
    for (i = 0; i < SD_NY; ++i) yt[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
    if (SD_PREFIX(rhs)(c, yt, k4, NULL, NULL, NULL, NULL, NULL, NULL)) return 1;
    for (i = 0; i < SD_NY; ++i) yt[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
    if (SD_PREFIX(rhs)(c, yt, k5, NULL, NULL, NULL, NULL, NULL, NULL)) return 1;
    for (i = 0; i < SD_NY; ++i)
        yt[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
    if (SD_PREFIX(rhs)(c, yt, k6, NULL, NULL, NULL, NULL, NULL, NULL)) return 1;
    for (i = 0; i < SD_NY; ++i)
        y1[i] = y[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
    if (SD_PREFIX(rhs)(c, y1, k7, c->wrench, NULL, c->tau_latch_end, NULL, &c->residual, NULL)) return 1;
    {
        double e_raw[SD_NY];
        for (i = 0; i < SD_NY; ++i)
            e_raw[i] = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
        *err = error_norm(c, y, y1, e_raw);
    }
    for (i = 0; i < SD_NX; ++i) {  /* stages 6 and 7 share c = 1: |f(y1) - f(yt)| / |y1 - yt| ~ |lambda| */
        num += (k7[i] - k6[i]) * (k7[i] - k6[i]);
        den += (y1[i] - yt[i]) * (y1[i] - yt[i]);
    }
    *stiff_ratio = den > 0.0 ? h * sqrt(num / den) : 0.0;
    return 0;
}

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
int SD_PREFIX(form_w)(SD_SIM *c) {
    SdImplicit *im = &c->im;
    const double *y = c->y;
    double *ywork = c->yt, *fwork = c->k[6], *f0 = c->k[5];
    int i, j, it;
    double norm, tau[3], e[3];
    if (SD_PREFIX(attitude)(c, y, e) || SD_PREFIX(control_torque)(c, y, e, tau)) return 1;
    if (SD_PREFIX(dynamics)(c, y, tau, f0)) return 1;  /* at the projected y (the step's f(y) is not) */
    memcpy(ywork, y, SD_NX * sizeof(double));
    for (j = 0; j < SD_NX; ++j) {
        double d = 1.4901161193847656e-08 * fmax(fabs(y[j]), 1e-3);
        ywork[j] = y[j] + d;
        if (SD_PREFIX(dynamics)(c, ywork, tau, fwork)) {
            d = -d;
            ywork[j] = y[j] + d;
            if (SD_PREFIX(dynamics)(c, ywork, tau, fwork)) return 1;
        }
        d = ywork[j] - y[j];  /* the step actually represented */
        for (i = 0; i < SD_NX; ++i) im->w[i * SD_NX + j] = (fwork[i] - f0[i]) / d;
        ywork[j] = y[j];
    }
    /* power iteration from a fixed start vector (deterministic): |W^k v| growth */
    for (i = 0; i < SD_NX; ++i) im->v[i] = 1.0 + 0.1 * (double)(i % 7);
    norm = 0.0;
    for (it = 0; it < 12; ++it) {
        double s = 0.0, vn = 0.0;
        for (i = 0; i < SD_NX; ++i) {
            double acc = 0.0;
            for (j = 0; j < SD_NX; ++j) acc += im->w[i * SD_NX + j] * im->v[j];
            im->fx[i] = acc;
            s += acc * acc;
        }
        s = sqrt(s);
        if (!(s > 0.0) || !isfinite(s)) { norm = isfinite(s) ? 0.0 : INFINITY; break; }
        for (i = 0; i < SD_NX; ++i) vn += im->v[i] * im->v[i];
        norm = s / sqrt(vn);
        for (i = 0; i < SD_NX; ++i) im->v[i] = im->fx[i] / s;
    }
    im->radius = norm;
    im->age = 0;
    im->lu_h = 0.0;
    c->s.jacobians++;
    return 0;
}

/* one ROS34PW2 attempt over h with the current W: y1 and the scaled error norm (stage increments
 * in k[1..4], stage derivatives in k[5]); 1: a non-finite stage, 2: I - h gamma W singular */
int SD_PREFIX(rosw_attempt)(SD_SIM *c, double h, double *err) {
    SdImplicit *im = &c->im;
    const double *y = c->y;
    double *kr[4], *yt = c->yt, *fs = c->k[5], *y1 = c->y1, e_raw[SD_NY];
    int i, j, s;
    kr[0] = c->k[1]; kr[1] = c->k[2]; kr[2] = c->k[3]; kr[3] = c->k[4];
    if (h != im->lu_h) {  /* the factors are kept while W and h are (h_max-bound steps) */
        for (i = 0; i < SD_NX * SD_NX; ++i) im->lu[i] = -h * RG * im->w[i];
        for (i = 0; i < SD_NX; ++i) im->lu[i * SD_NX + i] += 1.0;
        im->lu_h = 0.0;
        if (lu_factor(SD_NX, im->lu, im->piv)) return 2;
        im->lu_h = h;
    }
    for (s = 0; s < 4; ++s) {
        const double *fstage = c->k1;
        if (s > 0) {
            for (i = 0; i < SD_NY; ++i) {
                double acc = y[i];
                for (j = 0; j < s; ++j) acc += RA[s][j] * kr[j][i];
                yt[i] = acc;
            }
            if (SD_PREFIX(rhs)(c, yt, fs, NULL, NULL, NULL, NULL, NULL, NULL)) return 1;
            fstage = fs;
        }
        /* gs = sum_j gamma_sj k_j (x part), then k_s = (I - h gamma W)^-1 h (f + W gs) */
        for (i = 0; i < SD_NX; ++i) {
            double acc = 0.0;
            for (j = 0; j < s; ++j) acc += RGAM[s][j] * kr[j][i];
            im->v[i] = acc;
        }
        for (i = 0; i < SD_NX; ++i) {
            double acc = fstage[i];
            if (s > 0) for (j = 0; j < SD_NX; ++j) acc += im->w[i * SD_NX + j] * im->v[j];
            kr[s][i] = h * acc;
        }
        lu_solve(SD_NX, im->lu, im->piv, kr[s]);
        for (i = SD_NX; i < SD_NY; ++i) kr[s][i] = h * fstage[i];  /* quadratures: explicit (W block 0) */
    }
    for (i = 0; i < SD_NY; ++i) {
        y1[i] = y[i] + RB[0] * kr[0][i] + RB[1] * kr[1][i] + RB[2] * kr[2][i] + RB[3] * kr[3][i];
        e_raw[i] = (RB[0] - RBH[0]) * kr[0][i] + (RB[1] - RBH[1]) * kr[1][i] + (RB[2] - RBH[2]) * kr[2][i] +
                   (RB[3] - RBH[3]) * kr[3][i];
    }
    *err = error_norm(c, y, y1, e_raw);
    return 0;
}

/* one step of the fixed-step tableau over h: y1 (quaternion projected) and k[6] = f(y1), whose
 * outputs (wrench, torques, residual, e) are in c->out and c->wrench;
 * stages in k[0..SD_FIXED_STAGES-1] (k[0] = k1); nonzero: a non-finite stage */
int SD_PREFIX(fixed_attempt)(SD_SIM *c, double h) {
    const double *y = c->y;
    int i, j, s;
    memcpy(c->k[0], c->k1, sizeof c->k1);
    for (s = 1; s < SD_FIXED_STAGES; ++s) {
        for (i = 0; i < SD_NY; ++i) {
            double acc = 0.0;
            for (j = 0; j < s; ++j) acc += SD_PREFIX(fixed_a)[s][j] * c->k[j][i];
            c->yt[i] = y[i] + h * acc;
        }
        if (SD_PREFIX(rhs)(c, c->yt, c->k[s], NULL, NULL, NULL, NULL, NULL, NULL)) return 1;
    }
    for (i = 0; i < SD_NY; ++i) {
        double acc = 0.0;
        for (s = 0; s < SD_FIXED_STAGES; ++s) acc += SD_PREFIX(fixed_b)[s] * c->k[s][i];
        c->y1[i] = y[i] + h * acc;
    }
    SD_PREFIX(normalise_quaternion)(c->y1);  /* as the tuning graph does, before f(y1) */
    if (SD_PREFIX(rhs_outputs)(c, c->y1, c->k[6])) return 1;  /* f(y1) with the step end's outputs */
    memcpy(c->wrench, c->out + SD_OUT_WRENCH, sizeof c->wrench);
    memcpy(c->tau_latch_end, c->out + SD_OUT_TAU_LATCH, sizeof c->tau_latch_end);
    c->residual = c->out[SD_OUT_FRICTION_RESIDUAL];
    return 0;
}

/* one ROS34PW2 step over h with the current W (method frame): y1 (quaternion projected) and k[6] =
 * f(y1) with the step end's outputs, as fixed_attempt leaves them (so the step's Hermite dense
 * output and its events are found the same way); 1: a non-finite stage, 2: a singular I - h gamma W */
int SD_PREFIX(frame_attempt)(SD_SIM *c, double h) {
    double err;
    int status = SD_PREFIX(rosw_attempt)(c, h, &err);
    if (status) return status;
    SD_PREFIX(normalise_quaternion)(c->y1);
    if (SD_PREFIX(rhs_outputs)(c, c->y1, c->k[6])) return 1;
    memcpy(c->wrench, c->out + SD_OUT_WRENCH, sizeof c->wrench);
    memcpy(c->tau_latch_end, c->out + SD_OUT_TAU_LATCH, sizeof c->tau_latch_end);
    c->residual = c->out[SD_OUT_FRICTION_RESIDUAL];
    return 0;
}
