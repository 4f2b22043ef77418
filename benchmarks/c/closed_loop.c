/*
 * Hand-written C version of quadeso.closed_loop.integrate (stride 0: end results only).
 *
 * Same computation, operation for operation, as src/quadeso/closed_loop.py, dynamics.py and
 * signals.py: plant (1)-(9), dynamic feedback linearization (10)-(12), state feedback (27)/(29),
 * linear ESO (17)-(18), sum-of-sines disturbance and reference, fixed-step classical RK4.
 * Floating-point expressions keep the evaluation order of the Python source so that, built with
 * -ffp-contract=off (no fused multiply-add, like numba with fastmath=False), the result agrees
 * with the compiled quadeso core to rounding (in practice bit for bit).
 *
 * The only liberties taken are ones that cannot change a result: no heap allocation, the
 * trigonometry of the Euler angles (thrust direction, its Jacobian and Hessian) is evaluated
 * once per right-hand side instead of once per use, and unused Hessian work is not skipped
 * (summing the same terms in the same order).
 *
 * Built by benchmarks/c_reference.py:  gcc -O3 -march=native -ffp-contract=off -shared -fPIC
 *
 * ---------------------------------------------------------------------------------------------
 * Interface (all arrays C-contiguous, row-major like the numpy fields they come from):
 *
 *   int64_t qe_integrate(const double *dp, const int64_t *ip,
 *                        int64_t *steps_done, double *z_out, double *max_err_out);
 *       Returns the status; writes steps_done, z_out[N_Z] (state at t = steps_done * dt) and
 *       max_err_out[4] (largest |R_j - y_j| over the grid points reached).
 *
 *   int64_t qe_layout(int64_t *out, int64_t n);
 *       Writes the layout and code constants below (QE_LAYOUT order) so that the Python side
 *       can check them against quadeso's own; returns how many it has.
 *
 * Double block dp (N_DP values), one scenario record of quadeso.closed_loop.SCENARIO_DTYPE:
 *   D_PLANT        plant[5]              true parameters (quadeso.params: m, Ixx, Iyy, Izz, g)
 *   D_MODEL        model[5]              parameters of the inner loop
 *   D_K            k[4][4]               SF gains
 *   D_G            g[4]                  SF feed-forward gains
 *   D_BETA         eso_beta[4][8]
 *   D_DIST_AMP     dist_amp[6][8]
 *   D_DIST_FREQ    dist_freq[6][8]
 *   D_DIST_PHASE   dist_phase[6][8]
 *   D_DIST_OFFSET  dist_offset[6]
 *   D_REF_AMP      ref_amp[4][8]
 *   D_REF_FREQ     ref_freq[4][8]
 *   D_REF_PHASE    ref_phase[4][8]
 *   D_REF_OFFSET   ref_offset[4]
 *   D_X0           x0[14]
 *   D_ESO0         eso0[4][8]
 *   D_DT           dt
 *   then the thresholds, passed in from Python (imported from quadeso):
 *   D_POSITION_LIMIT  closed_loop.POSITION_LIMIT
 *   D_RATE_LIMIT      closed_loop.RATE_LIMIT
 *   D_SING_THRUST     dynamics.SINGULAR_THRUST_FRACTION
 *   D_SING_COS        dynamics.SINGULAR_COS_ROLL
 *
 * Integer block ip (N_IP values):
 *   I_FEEDFORWARD, I_COMPENSATE[4], I_FEEDBACK, I_ENTRY, I_ESO_ORDER[4], I_N_STEPS
 * ---------------------------------------------------------------------------------------------
 */

#include <math.h>
#include <stdint.h>
#include <string.h>

/* Sizes: quadeso.states, quadeso.params, quadeso.signals, quadeso.closed_loop. */
#define N_STATES 14
#define N_AXES 4
#define N_DIST 6
#define N_PARAMS 5
#define MAX_TERMS 8
#define MAX_ESO_ORDER 8
#define Z_PLANT 0
#define Z_ESO N_STATES
#define Z_QUAD (Z_ESO + N_AXES * MAX_ESO_ORDER)
#define QUAD_IAE 0
#define QUAD_ISE 1
#define QUAD_ITAE 2
#define QUAD_EFFORT 3
#define N_Z (Z_QUAD + 4 * N_AXES)

/* Plant state indices: quadeso.states.S. */
#define S_X 0
#define S_VX 1
#define S_Y 2
#define S_VY 3
#define S_Z 4
#define S_VZ 5
#define S_ZETA 6
#define S_XI 7
#define S_PHI 8
#define S_DPHI 9
#define S_THETA 10
#define S_DTHETA 11
#define S_PSI 12
#define S_DPSI 13

/* Parameter indices: quadeso.params. */
#define P_MASS 0
#define P_IXX 1
#define P_IYY 2
#define P_IZZ 3
#define P_GRAVITY 4

/* Mode codes: quadeso.closed_loop.FEEDBACK_*, ENTRY_*. */
#define FEEDBACK_TRUE 0
#define FEEDBACK_NOMINAL 1
#define FEEDBACK_ESTIMATED 2
#define ENTRY_FORCE 0
#define ENTRY_LINEARIZED 1

/* Status codes: quadeso.dynamics.STATUS_*. */
#define STATUS_OK 0
#define STATUS_SINGULAR_THRUST 1
#define STATUS_SINGULAR_ROLL 2
#define STATUS_DIVERGED 3
#define STATUS_NONFINITE 4

/* Offsets of the double block. */
#define D_PLANT 0
#define D_MODEL (D_PLANT + N_PARAMS)
#define D_K (D_MODEL + N_PARAMS)
#define D_G (D_K + N_AXES * 4)
#define D_BETA (D_G + N_AXES)
#define D_DIST_AMP (D_BETA + N_AXES * MAX_ESO_ORDER)
#define D_DIST_FREQ (D_DIST_AMP + N_DIST * MAX_TERMS)
#define D_DIST_PHASE (D_DIST_FREQ + N_DIST * MAX_TERMS)
#define D_DIST_OFFSET (D_DIST_PHASE + N_DIST * MAX_TERMS)
#define D_REF_AMP (D_DIST_OFFSET + N_DIST)
#define D_REF_FREQ (D_REF_AMP + N_AXES * MAX_TERMS)
#define D_REF_PHASE (D_REF_FREQ + N_AXES * MAX_TERMS)
#define D_REF_OFFSET (D_REF_PHASE + N_AXES * MAX_TERMS)
#define D_X0 (D_REF_OFFSET + N_AXES)
#define D_ESO0 (D_X0 + N_STATES)
#define D_DT (D_ESO0 + N_AXES * MAX_ESO_ORDER)
#define D_POSITION_LIMIT (D_DT + 1)
#define D_RATE_LIMIT (D_POSITION_LIMIT + 1)
#define D_SING_THRUST (D_RATE_LIMIT + 1)
#define D_SING_COS (D_SING_THRUST + 1)
#define N_DP (D_SING_COS + 1)

/* Offsets of the integer block. */
#define I_FEEDFORWARD 0
#define I_COMPENSATE 1
#define I_FEEDBACK (I_COMPENSATE + N_AXES)
#define I_ENTRY (I_FEEDBACK + 1)
#define I_ESO_ORDER (I_ENTRY + 1)
#define I_N_STEPS (I_ESO_ORDER + N_AXES)
#define N_IP (I_N_STEPS + 1)

static const int RELATIVE_DEGREE[N_AXES] = {4, 4, 4, 2};
static const int OUTPUT_INDEX[N_AXES] = {S_X, S_Y, S_Z, S_PSI};

typedef struct {
    double plant[N_PARAMS], model[N_PARAMS];
    double k[N_AXES][4], g[N_AXES];
    double beta[N_AXES][MAX_ESO_ORDER];
    double dist_amp[N_DIST][MAX_TERMS], dist_freq[N_DIST][MAX_TERMS];
    double dist_phase[N_DIST][MAX_TERMS], dist_offset[N_DIST];
    double ref_amp[N_AXES][MAX_TERMS], ref_freq[N_AXES][MAX_TERMS];
    double ref_phase[N_AXES][MAX_TERMS], ref_offset[N_AXES];
    double x0[N_STATES], eso0[N_AXES][MAX_ESO_ORDER];
    double dt, position_limit, rate_limit, sing_thrust, sing_cos;
    int64_t feedforward, compensate[N_AXES], feedback, entry, eso_order[N_AXES], n_steps;
} scenario_t;

/* ---- signals.py ---------------------------------------------------------------------------- */

/* a ** e for an integer e >= 0, as numba computes it (binary exponentiation). */
static inline double int_power(double a, int64_t e)
{
    double r = 1.0;
    while (e != 0) {
        if (e & 1)
            r *= a;
        e >>= 1;
        a *= a;
    }
    return r;
}

/* eval_sines: order-th derivative of each of n channels at t.  As in signals.py, the n-th
   derivative of sin(w t + p) is w^n times sin, cos, -sin, -cos of (w t + p) for n mod 4 = 0..3
   (each call evaluates its own sine or cosine; quadeso shares them between orders and terms). */
static inline void eval_sines(int n, const double amp[][MAX_TERMS], const double freq[][MAX_TERMS],
                              const double phase[][MAX_TERMS], const double *offset, double t,
                              int order, double *out)
{
    const int quadrant = order % 4;
    const double sign = quadrant < 2 ? 1.0 : -1.0;
    const int use_cos = quadrant % 2 == 1;
    for (int c = 0; c < n; c++) {
        double acc = order == 0 ? offset[c] : 0.0;
        for (int k = 0; k < MAX_TERMS; k++) {
            const double a = amp[c][k];
            if (a != 0.0) {
                const double w = freq[c][k];
                const double arg = w * t + phase[c][k];
                const double base = use_cos ? cos(arg) : sin(arg);
                acc += a * int_power(w, order) * (sign * base);
            }
        }
        out[c] = acc;
    }
}

/* ---- dynamics.py --------------------------------------------------------------------------- */

typedef struct {
    double r3[3];
    double jac[3][3];
    double hess[3][3][3];
} trig_t;

/* thrust_direction(phi, theta, psi) */
static inline void thrust_direction(double phi, double theta, double psi, trig_t *tr)
{
    const double sf = sin(phi), cf = cos(phi);
    const double st = sin(theta), ct = cos(theta);
    const double sp = sin(psi), cp = cos(psi);
    const double alpha = cf * st * cp + sf * sp;
    const double beta = cf * st * sp - sf * cp;
    const double gamma = cf * ct;
    tr->r3[0] = alpha;
    tr->r3[1] = beta;
    tr->r3[2] = gamma;
    tr->jac[0][0] = -sf * st * cp + cf * sp;
    tr->jac[1][0] = -sf * st * sp - cf * cp;
    tr->jac[2][0] = -sf * ct;
    tr->jac[0][1] = cf * ct * cp;
    tr->jac[1][1] = cf * ct * sp;
    tr->jac[2][1] = -cf * st;
    tr->jac[0][2] = -beta;
    tr->jac[1][2] = alpha;
    tr->jac[2][2] = 0.0;
    double (*h)[3][3] = tr->hess;
    h[0][0][0] = -alpha;
    h[0][1][1] = -cf * st * cp;
    h[0][2][2] = -alpha;
    h[0][0][1] = -sf * ct * cp;
    h[0][0][2] = sf * st * sp + cf * cp;
    h[0][1][2] = -cf * ct * sp;
    h[1][0][0] = -beta;
    h[1][1][1] = -cf * st * sp;
    h[1][2][2] = -beta;
    h[1][0][1] = -sf * ct * sp;
    h[1][0][2] = -sf * st * cp + cf * sp;
    h[1][1][2] = cf * ct * cp;
    h[2][0][0] = -gamma;
    h[2][1][1] = -gamma;
    h[2][2][2] = 0.0;
    h[2][0][1] = sf * st;
    h[2][0][2] = 0.0;
    h[2][1][2] = 0.0;
    for (int a = 0; a < 3; a++) {
        h[a][1][0] = h[a][0][1];
        h[a][2][0] = h[a][0][2];
        h[a][2][1] = h[a][1][2];
    }
}

/* euler_drift(rates, p) */
static inline void euler_drift(const double *rates, const double *p, double *out)
{
    const double ix = p[P_IXX], iy = p[P_IYY], iz = p[P_IZZ];
    out[0] = rates[1] * rates[2] * (iy - iz) / ix;
    out[1] = rates[0] * rates[2] * (iz - ix) / iy;
    out[2] = rates[0] * rates[1] * (ix - iy) / iz;
}

/* plant_derivative(x, u_bar, force, torque, p) */
static inline void plant_derivative(const double *x, const trig_t *tr, const double *u_bar,
                                    const double *force, const double *torque, const double *p,
                                    double *dx)
{
    const double m = p[P_MASS];
    const double *r3 = tr->r3;
    const double rates[3] = {x[S_DPHI], x[S_DTHETA], x[S_DPSI]};
    double acc[3];
    euler_drift(rates, p, acc);
    const double zeta = x[S_ZETA];
    dx[S_X] = x[S_VX];
    dx[S_VX] = (r3[0] * zeta + force[0]) / m;
    dx[S_Y] = x[S_VY];
    dx[S_VY] = (r3[1] * zeta + force[1]) / m;
    dx[S_Z] = x[S_VZ];
    dx[S_VZ] = -p[P_GRAVITY] + (r3[2] * zeta + force[2]) / m;
    dx[S_ZETA] = x[S_XI];
    dx[S_XI] = u_bar[0];
    dx[S_PHI] = x[S_DPHI];
    dx[S_DPHI] = acc[0] + (u_bar[1] + torque[0]) / p[P_IXX];
    dx[S_THETA] = x[S_DTHETA];
    dx[S_DTHETA] = acc[1] + (u_bar[2] + torque[1]) / p[P_IYY];
    dx[S_PSI] = x[S_DPSI];
    dx[S_DPSI] = acc[2] + (u_bar[3] + torque[2]) / p[P_IZZ];
}

/* decoupling(x, p): Delta (4x4) and b (4) */
static inline void decoupling(const double *x, const trig_t *tr, const double *p,
                              double delta[4][4], double *b)
{
    const double m = p[P_MASS];
    const double inertia[3] = {p[P_IXX], p[P_IYY], p[P_IZZ]};
    const double rates[3] = {x[S_DPHI], x[S_DTHETA], x[S_DPSI]};
    double drift[3];
    euler_drift(rates, p, drift);
    const double zeta = x[S_ZETA], xi = x[S_XI];
    memset(delta, 0, 16 * sizeof(double));
    for (int a = 0; a < 3; a++) {
        delta[a][0] = tr->r3[a] / m;
        double a_dot = 0.0;
        double a_ddot = 0.0;
        for (int i = 0; i < 3; i++) {
            delta[a][1 + i] = zeta * tr->jac[a][i] / (m * inertia[i]);
            a_dot += tr->jac[a][i] * rates[i];
            a_ddot += tr->jac[a][i] * drift[i];
            for (int j = 0; j < 3; j++)
                a_ddot += tr->hess[a][i][j] * rates[i] * rates[j];
        }
        b[a] = (zeta * a_ddot + 2.0 * a_dot * xi) / m;
    }
    delta[3][3] = 1.0 / p[P_IZZ];
    b[3] = drift[2];
}

/* linearizing_input(x, v, p) */
static inline void linearizing_input(const double *x, const trig_t *tr, const double *v,
                                     const double *p, double *u)
{
    double delta[4][4], b[4], rhs[3];
    decoupling(x, tr, p, delta, b);
    u[3] = p[P_IZZ] * (v[3] - b[3]);
    for (int a = 0; a < 3; a++)
        rhs[a] = v[a] - b[a] - delta[a][3] * u[3];
    for (int k = 0; k < 3; k++) {
        const double norm2 = delta[0][k] * delta[0][k] + delta[1][k] * delta[1][k]
                             + delta[2][k] * delta[2][k];
        u[k] = (delta[0][k] * rhs[0] + delta[1][k] * rhs[1] + delta[2][k] * rhs[2]) / norm2;
    }
}

/* singularity(x, p) */
static inline int singularity(const double *x, const double *p, const scenario_t *sc)
{
    if (fabs(x[S_ZETA]) < sc->sing_thrust * p[P_MASS] * p[P_GRAVITY])
        return STATUS_SINGULAR_THRUST;
    if (fabs(cos(x[S_PHI])) < sc->sing_cos)
        return STATUS_SINGULAR_ROLL;
    return STATUS_OK;
}

/* translational_derivatives(x, force, force_dot, p): w[3][4] */
static inline void translational_derivatives(const double *x, const trig_t *tr,
                                             const double *force, const double *force_dot,
                                             const double *p, double w[][4])
{
    const double m = p[P_MASS];
    const double rates[3] = {x[S_DPHI], x[S_DTHETA], x[S_DPSI]};
    const double zeta = x[S_ZETA], xi = x[S_XI];
    for (int a = 0; a < 3; a++) {
        const double a_dot = tr->jac[a][0] * rates[0] + tr->jac[a][1] * rates[1]
                             + tr->jac[a][2] * rates[2];
        w[a][0] = x[2 * a];
        w[a][1] = x[2 * a + 1];
        w[a][2] = (tr->r3[a] * zeta + force[a]) / m;
        w[a][3] = (a_dot * zeta + tr->r3[a] * xi + force_dot[a]) / m;
    }
    w[2][2] -= p[P_GRAVITY];
}

/* ---- closed_loop.py ------------------------------------------------------------------------ */

/* control_law(t, z, sc) restricted to what closed_loop_rhs uses. */
static inline int control_law(double t, const double *z, const scenario_t *sc, const trig_t *tr,
                              double *v, double *u_bar, double *force, double *torque,
                              double ref[N_AXES][5])
{
    const double *x = z + Z_PLANT;
    const double *model = sc->model;
    const int64_t entry = sc->entry;
    static const double zero3[3] = {0.0, 0.0, 0.0};
    double dist[N_DIST];
    eval_sines(N_DIST, sc->dist_amp, sc->dist_freq, sc->dist_phase, sc->dist_offset, t, 0, dist);
    force[0] = force[1] = force[2] = 0.0;
    torque[0] = dist[3];
    torque[1] = dist[4];
    torque[2] = dist[5];
    if (entry == ENTRY_FORCE) {
        force[0] = dist[0];
        force[1] = dist[1];
        force[2] = dist[2];
    } else {
        torque[2] = 0.0;
    }
    const int64_t ff = sc->feedforward;
    memset(ref, 0, N_AXES * 5 * sizeof(double));
    {
        double col[N_AXES];
        const int max_order = ff ? 4 : 0;
        for (int kk = 0; kk <= max_order; kk++) {
            eval_sines(N_AXES, sc->ref_amp, sc->ref_freq, sc->ref_phase, sc->ref_offset, t, kk,
                       col);
            for (int j = 0; j < N_AXES; j++)
                ref[j][kk] = col[j];
        }
    }

    double wq[3][4];
    if (sc->feedback == FEEDBACK_TRUE) {
        if (entry == ENTRY_FORCE) {
            double dist_dot[N_DIST];
            eval_sines(N_DIST, sc->dist_amp, sc->dist_freq, sc->dist_phase, sc->dist_offset, t,
                       1, dist_dot);
            translational_derivatives(x, tr, force, dist_dot, sc->plant, wq);
        } else {
            translational_derivatives(x, tr, zero3, zero3, sc->plant, wq);
        }
    } else {
        translational_derivatives(x, tr, zero3, zero3, model, wq);
    }
    double w[N_AXES][4] = {{0.0}};
    for (int a = 0; a < 3; a++)
        for (int i = 0; i < 4; i++)
            w[a][i] = wq[a][i];
    w[3][0] = x[S_PSI];
    w[3][1] = x[S_DPSI];
    if (sc->feedback == FEEDBACK_ESTIMATED) {
        for (int j = 0; j < N_AXES; j++)
            if (sc->eso_order[j] > 0)
                for (int i = 0; i < RELATIVE_DEGREE[j]; i++)
                    w[j][i] = z[Z_ESO + j * MAX_ESO_ORDER + i];
    }

    for (int j = 0; j < N_AXES; j++) {
        const int r = RELATIVE_DEGREE[j];
        double vj = sc->g[j] * ref[j][0];
        for (int i = 0; i < r; i++)
            vj -= sc->k[j][i] * w[j][i];
        if (ff) {
            vj += ref[j][r];
            for (int i = 1; i < r; i++)
                vj += sc->k[j][i] * ref[j][i];
        }
        if (sc->compensate[j])
            vj -= z[Z_ESO + j * MAX_ESO_ORDER + r];
        v[j] = vj;
    }

    const int status = singularity(x, model, sc);
    if (status != STATUS_OK) {
        u_bar[0] = u_bar[1] = u_bar[2] = u_bar[3] = 0.0;
        return status;
    }
    double v_in[N_AXES] = {v[0], v[1], v[2], v[3]};
    if (entry == ENTRY_LINEARIZED) {
        v_in[0] += dist[0];
        v_in[1] += dist[1];
        v_in[2] += dist[2];
        v_in[3] += dist[5];
    }
    linearizing_input(x, tr, v_in, model, u_bar);
    return STATUS_OK;
}

/* closed_loop_rhs(t, z, sc) */
static int closed_loop_rhs(double t, const double *z, const scenario_t *sc, double *dz)
{
    const double *x = z + Z_PLANT;
    trig_t tr; /* depends on the angles only: shared by all uses at this (t, z) */
    thrust_direction(x[S_PHI], x[S_THETA], x[S_PSI], &tr);
    double v[N_AXES], u_bar[4], force[3], torque[3], ref[N_AXES][5];
    memset(dz, 0, N_Z * sizeof(double));
    const int status = control_law(t, z, sc, &tr, v, u_bar, force, torque, ref);
    if (status != STATUS_OK)
        return status;
    plant_derivative(x, &tr, u_bar, force, torque, sc->plant, dz + Z_PLANT);

    for (int j = 0; j < N_AXES; j++) {
        const double y = x[OUTPUT_INDEX[j]];
        const int64_t n = sc->eso_order[j];
        if (n > 0) {
            const int base = Z_ESO + j * MAX_ESO_ORDER;
            const double innov = z[base] - y;
            for (int64_t i = 0; i < n - 1; i++)
                dz[base + i] = z[base + i + 1] - sc->beta[j][i] * innov;
            dz[base + n - 1] = -sc->beta[j][n - 1] * innov;
            dz[base + RELATIVE_DEGREE[j] - 1] += v[j];
        }
        const double e = ref[j][0] - y;
        dz[Z_QUAD + QUAD_IAE * N_AXES + j] = fabs(e);
        dz[Z_QUAD + QUAD_ISE * N_AXES + j] = e * e;
        dz[Z_QUAD + QUAD_ITAE * N_AXES + j] = t * fabs(e);
        dz[Z_QUAD + QUAD_EFFORT * N_AXES + j] = v[j] * v[j];
    }
    return STATUS_OK;
}

/* divergence(z) */
static inline int divergence(const double *z, const scenario_t *sc)
{
    for (int i = 0; i < N_Z; i++)
        if (!isfinite(z[i]))
            return STATUS_NONFINITE;
    static const int pos[3] = {S_X, S_Y, S_Z};
    static const int rat[3] = {S_DPHI, S_DTHETA, S_DPSI};
    for (int i = 0; i < 3; i++)
        if (fabs(z[Z_PLANT + pos[i]]) > sc->position_limit)
            return STATUS_DIVERGED;
    for (int i = 0; i < 3; i++)
        if (fabs(z[Z_PLANT + rat[i]]) > sc->rate_limit)
            return STATUS_DIVERGED;
    return STATUS_OK;
}

static void unpack(const double *dp, const int64_t *ip, scenario_t *sc)
{
    memcpy(sc->plant, dp + D_PLANT, sizeof sc->plant);
    memcpy(sc->model, dp + D_MODEL, sizeof sc->model);
    memcpy(sc->k, dp + D_K, sizeof sc->k);
    memcpy(sc->g, dp + D_G, sizeof sc->g);
    memcpy(sc->beta, dp + D_BETA, sizeof sc->beta);
    memcpy(sc->dist_amp, dp + D_DIST_AMP, sizeof sc->dist_amp);
    memcpy(sc->dist_freq, dp + D_DIST_FREQ, sizeof sc->dist_freq);
    memcpy(sc->dist_phase, dp + D_DIST_PHASE, sizeof sc->dist_phase);
    memcpy(sc->dist_offset, dp + D_DIST_OFFSET, sizeof sc->dist_offset);
    memcpy(sc->ref_amp, dp + D_REF_AMP, sizeof sc->ref_amp);
    memcpy(sc->ref_freq, dp + D_REF_FREQ, sizeof sc->ref_freq);
    memcpy(sc->ref_phase, dp + D_REF_PHASE, sizeof sc->ref_phase);
    memcpy(sc->ref_offset, dp + D_REF_OFFSET, sizeof sc->ref_offset);
    memcpy(sc->x0, dp + D_X0, sizeof sc->x0);
    memcpy(sc->eso0, dp + D_ESO0, sizeof sc->eso0);
    sc->dt = dp[D_DT];
    sc->position_limit = dp[D_POSITION_LIMIT];
    sc->rate_limit = dp[D_RATE_LIMIT];
    sc->sing_thrust = dp[D_SING_THRUST];
    sc->sing_cos = dp[D_SING_COS];
    sc->feedforward = ip[I_FEEDFORWARD];
    for (int j = 0; j < N_AXES; j++) {
        sc->compensate[j] = ip[I_COMPENSATE + j];
        int64_t n = ip[I_ESO_ORDER + j];
        sc->eso_order[j] = n < 0 ? 0 : (n > MAX_ESO_ORDER ? MAX_ESO_ORDER : n);
    }
    sc->feedback = ip[I_FEEDBACK];
    sc->entry = ip[I_ENTRY];
    sc->n_steps = ip[I_N_STEPS];
}

/* integrate(sc, 0, empty, empty): returns status; steps_done, z_out[N_Z], max_err_out[4]. */
int64_t qe_integrate(const double *dp, const int64_t *ip, int64_t *steps_done, double *z_out,
                     double *max_err_out)
{
    scenario_t sc;
    unpack(dp, ip, &sc);
    const double dt = sc.dt;
    const int64_t n_steps = sc.n_steps;
    const double half = 0.5 * dt;
    const double sixth = dt / 6.0;
    double z[N_Z], zs[N_Z], z_new[N_Z];
    double k1[N_Z], k2[N_Z], k3[N_Z], k4[N_Z];
    double max_err[N_AXES] = {0.0, 0.0, 0.0, 0.0};
    memset(z, 0, sizeof z);
    memcpy(z + Z_PLANT, sc.x0, sizeof sc.x0);
    memcpy(z + Z_ESO, sc.eso0, sizeof sc.eso0);

    int status = STATUS_OK;
    int64_t n;
    for (n = 0; n <= n_steps; n++) {
        const double t = (double)n * dt;
        status = closed_loop_rhs(t, z, &sc, k1);
        if (status != STATUS_OK)
            break;
        for (int j = 0; j < N_AXES; j++) {
            const double e = k1[Z_QUAD + QUAD_IAE * N_AXES + j];
            if (e > max_err[j])
                max_err[j] = e;
        }
        if (n == n_steps)
            break;
        for (int i = 0; i < N_Z; i++)
            zs[i] = z[i] + half * k1[i];
        status = closed_loop_rhs(t + half, zs, &sc, k2);
        if (status != STATUS_OK)
            break;
        for (int i = 0; i < N_Z; i++)
            zs[i] = z[i] + half * k2[i];
        status = closed_loop_rhs(t + half, zs, &sc, k3);
        if (status != STATUS_OK)
            break;
        for (int i = 0; i < N_Z; i++)
            zs[i] = z[i] + dt * k3[i];
        status = closed_loop_rhs(t + dt, zs, &sc, k4);
        if (status != STATUS_OK)
            break;
        for (int i = 0; i < N_Z; i++)
            z_new[i] = z[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        status = divergence(z_new, &sc);
        if (status != STATUS_OK)
            break;
        memcpy(z, z_new, sizeof z);
    }
    if (n > n_steps) /* n_steps < 0: the loop never ran, and Python reports n_steps */
        n = n_steps;
    *steps_done = n;
    memcpy(z_out, z, sizeof z);
    memcpy(max_err_out, max_err, sizeof max_err);
    return status;
}

/* Layout constants, in this order, for the Python side to check against quadeso. */
int64_t qe_layout(int64_t *out, int64_t n)
{
    const int64_t values[] = {
        N_DP, N_IP, N_Z, N_STATES, N_AXES, N_DIST, N_PARAMS, MAX_TERMS, MAX_ESO_ORDER,
        Z_PLANT, Z_ESO, Z_QUAD,
        D_PLANT, D_MODEL, D_K, D_G, D_BETA, D_DIST_AMP, D_DIST_FREQ, D_DIST_PHASE,
        D_DIST_OFFSET, D_REF_AMP, D_REF_FREQ, D_REF_PHASE, D_REF_OFFSET, D_X0, D_ESO0, D_DT,
        D_POSITION_LIMIT, D_RATE_LIMIT, D_SING_THRUST, D_SING_COS,
        I_FEEDFORWARD, I_COMPENSATE, I_FEEDBACK, I_ENTRY, I_ESO_ORDER, I_N_STEPS,
        FEEDBACK_TRUE, FEEDBACK_NOMINAL, FEEDBACK_ESTIMATED, ENTRY_FORCE, ENTRY_LINEARIZED,
        STATUS_OK, STATUS_SINGULAR_THRUST, STATUS_SINGULAR_ROLL, STATUS_DIVERGED,
        STATUS_NONFINITE,
    };
    const int64_t count = (int64_t)(sizeof values / sizeof values[0]);
    for (int64_t i = 0; i < count && i < n; i++)
        out[i] = values[i];
    return count;
}
