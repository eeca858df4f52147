/* The benchmark's yardstick: a fixed workload in compiled code, a fixed-step
 * RK4 integration of the raw closed loop of the paper's case 1 on the planar
 * benchmark (studies/benchmark/yardstick.py compiles it with
 * `cc -O2 -shared -fPIC` and calls it through ctypes).
 *
 * The model is the closed form of models/planar_reference.py. With the
 * absolute angles phi_0 = q0, phi_1 = q0 + q1, phi_2 = q0 + q1 + q2 and
 * phi_3 = phi_2 + qt (the target), each body COM relative to the system COM is
 * rho_i = sum_a c[i][a] e(phi_a), e(phi) = [cos phi, sin phi], so with
 * G[a][b] = sum_i m_i c[i][a] c[i][b] and w_a = d phi_a / dq,
 *
 *   M*(q)_kl  = sum_ab G_ab cos(phi_a - phi_b) w_a[k] w_b[l] + sum_i I_i w_i w_i'
 *   (C* v)_k  = sum_ab G_ab sin(phi_a - phi_b) (w_b . v)^2 w_a[k]
 *
 * (Lagrange's equations of T = 1/2 sum_ab G_ab cos(phi_a - phi_b) phi_a' phi_b').
 *
 * The controller is the robust law (30): the PD-like law (17) on the nominal
 * model plus the compensation -M* deltahat of the observer (27), sgn evaluated
 * directly. The state is [q, v, vhat, deltahat, |q_e|, |v|, t |q_e|, t |v|
 * integrals] (24 numbers), the disturbance d_i = A_i cos(w_i t) + o_i.
 */
#include <math.h>
#include <string.h>

/* Parameters in the order of models.parameters.PlanarFreeFlyerParameters:
 * m0 m1 m2 mt I0 I1 I2 It b0 a1 b1 a2 b2 a3 qt. */
enum { M0, M1, M2, MT, I0, I1, I2, IT, B0, A1, B1, A2, B2, A3, QT, NPARAMS };

typedef struct {
    double G[4][4];
    double inertia[4];
    double qt;
} Model;

/* w_a = d phi_a / dq: the target's angle moves with link 2. */
static const double W[4][3] = {{1, 0, 0}, {1, 1, 0}, {1, 1, 1}, {1, 1, 1}};

static void ModelFromParameters(const double *p, Model *model) {
    const double mass[4] = {p[M0], p[M1], p[M2], p[MT]};
    /* COM of body i relative to the base COM: own[i][a] e(phi_a). */
    double own[4][4] = {{0}};
    own[1][0] = p[B0];
    own[1][1] = p[A1];
    own[2][0] = p[B0];
    own[2][1] = p[A1] + p[B1];
    own[2][2] = p[A2];
    own[3][0] = p[B0];
    own[3][1] = p[A1] + p[B1];
    own[3][2] = p[A2] + p[B2];
    own[3][3] = p[A3];
    double total = mass[0] + mass[1] + mass[2] + mass[3];
    double com[4] = {0};
    for (int j = 0; j < 4; ++j)
        for (int a = 0; a < 4; ++a) com[a] += mass[j] / total * own[j][a];
    double c[4][4];
    for (int i = 0; i < 4; ++i)
        for (int a = 0; a < 4; ++a) c[i][a] = own[i][a] - com[a];
    for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b) {
            double g = 0;
            for (int i = 0; i < 4; ++i) g += mass[i] * c[i][a] * c[i][b];
            model->G[a][b] = g;
        }
    model->inertia[0] = p[I0];
    model->inertia[1] = p[I1];
    model->inertia[2] = p[I2];
    model->inertia[3] = p[IT];
    model->qt = p[QT];
}

static void MassAndBias(const Model *model, const double *q, const double *v,
                        double M[3][3], double bias[3]) {
    double phi[4] = {q[0], q[0] + q[1], q[0] + q[1] + q[2], 0};
    phi[3] = phi[2] + model->qt;
    double rate[4] = {v[0], v[0] + v[1], v[0] + v[1] + v[2], 0};
    rate[3] = rate[2];
    double cs[4][4], sn[4][4];
    for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b) {
            cs[a][b] = cos(phi[a] - phi[b]);
            sn[a][b] = sin(phi[a] - phi[b]);
        }
    memset(M, 0, 9 * sizeof(double));
    memset(bias, 0, 3 * sizeof(double));
    for (int a = 0; a < 4; ++a) {
        double f = 0;
        for (int b = 0; b < 4; ++b) {
            double g = model->G[a][b] * cs[a][b];
            for (int k = 0; k < 3; ++k)
                for (int l = 0; l < 3; ++l) M[k][l] += g * W[a][k] * W[b][l];
            f += model->G[a][b] * sn[a][b] * rate[b] * rate[b];
        }
        for (int k = 0; k < 3; ++k) bias[k] += f * W[a][k];
        for (int k = 0; k < 3; ++k)
            for (int l = 0; l < 3; ++l)
                M[k][l] += model->inertia[a] * W[a][k] * W[a][l];
    }
}

/* x = A^-1 b for a symmetric positive definite 3x3 A (Cholesky). */
static void Solve3(double A[3][3], const double *b, double *x) {
    double L00 = sqrt(A[0][0]);
    double L10 = A[1][0] / L00, L20 = A[2][0] / L00;
    double L11 = sqrt(A[1][1] - L10 * L10);
    double L21 = (A[2][1] - L20 * L10) / L11;
    double L22 = sqrt(A[2][2] - L20 * L20 - L21 * L21);
    double y0 = b[0] / L00;
    double y1 = (b[1] - L10 * y0) / L11;
    double y2 = (b[2] - L20 * y0 - L21 * y1) / L22;
    x[2] = y2 / L22;
    x[1] = (y1 - L21 * x[2]) / L11;
    x[0] = (y0 - L10 * x[1] - L20 * x[2]) / L00;
}

static double Sgn(double x) { return (x > 0) - (x < 0); }
static double Sig(double x, double a) { return copysign(pow(fabs(x), a), x); }

typedef struct {
    Model nominal, actual;
    double k1, k2, h1, h2, a1, a2, b1, b2; /* (17) */
    double mu1, mu2, gamma;                /* (27) */
    double amplitude[3], frequency[3], offset[3];
    double q_d[3];
} Loop;

enum { NSTATES = 24 };

static void Rates(const Loop *loop, double t, const double *x, double *xdot) {
    const double *q = x, *v = x + 3, *vhat = x + 6, *dhat = x + 9;
    double Mn[3][3], Cn[3], Ma[3][3], Ca[3];
    MassAndBias(&loop->nominal, q, v, Mn, Cn);
    MassAndBias(&loop->actual, q, v, Ma, Ca);
    double q_e[3], u[3], tau_c[3], rhs[3], vdot[3], drift[3];
    for (int i = 0; i < 3; ++i) {
        q_e[i] = q[i] - loop->q_d[i];
        u[i] = -(loop->k1 * Sig(q_e[i], loop->a1) + loop->k2 * Sig(v[i], loop->a2) +
                 loop->h1 * Sig(q_e[i], loop->b1) + loop->h2 * Sig(v[i], loop->b2));
    }
    /* (30): tau_c = M* (u - deltahat) + C* v. */
    for (int k = 0; k < 3; ++k) {
        tau_c[k] = Cn[k];
        for (int l = 0; l < 3; ++l) tau_c[k] += Mn[k][l] * (u[l] - dhat[l]);
    }
    /* The plant: M v' + C v = tau_c + d. */
    for (int k = 0; k < 3; ++k)
        rhs[k] = tau_c[k] + loop->amplitude[k] * cos(loop->frequency[k] * t) +
                 loop->offset[k] - Ca[k];
    Solve3(Ma, rhs, vdot);
    /* The observer (27) takes tau_c as its input: M*^-1 (tau_c - C* v). */
    for (int k = 0; k < 3; ++k) rhs[k] = tau_c[k] - Cn[k];
    Solve3(Mn, rhs, drift);
    const double g = loop->gamma;
    for (int i = 0; i < 3; ++i) {
        double e = vhat[i] - v[i];
        xdot[i] = v[i];
        xdot[3 + i] = vdot[i];
        xdot[6 + i] = drift[i] + dhat[i] -
                      loop->mu1 * (Sig(e, 0.5) + g * Sig(e, 1.5));
        xdot[9 + i] = -loop->mu2 * (0.5 * Sgn(e) + 2 * g * e + 1.5 * g * g * Sig(e, 2.0));
        xdot[12 + i] = fabs(q_e[i]);
        xdot[15 + i] = fabs(v[i]);
        xdot[18 + i] = t * fabs(q_e[i]);
        xdot[21 + i] = t * fabs(v[i]);
    }
}

/* M*(q) (row-major, 9 numbers) and C*(q, v) v of the model with `parameters`. */
void yardstick_mass_and_bias(const double *parameters, const double *q,
                             const double *v, double *M, double *bias) {
    Model model;
    double m[3][3];
    ModelFromParameters(parameters, &model);
    MassAndBias(&model, q, v, m, bias);
    memcpy(M, m, sizeof m);
}

/* `steps` RK4 steps of size h from x (24 numbers, overwritten with the final
 * state). nominal, actual: NPARAMS parameters each; gains: k1 k2 h1 h2 a1 a2
 * b1 b2 mu1 mu2 gamma; disturbance: 3 amplitudes, 3 frequencies, 3 offsets;
 * q_d: 3 numbers. Returns the number of right-hand-side evaluations. */
long yardstick_integrate(const double *nominal, const double *actual,
                         const double *gains, const double *disturbance,
                         const double *q_d, double h, long steps, double *x) {
    Loop loop;
    ModelFromParameters(nominal, &loop.nominal);
    ModelFromParameters(actual, &loop.actual);
    loop.k1 = gains[0];
    loop.k2 = gains[1];
    loop.h1 = gains[2];
    loop.h2 = gains[3];
    loop.a1 = gains[4];
    loop.a2 = gains[5];
    loop.b1 = gains[6];
    loop.b2 = gains[7];
    loop.mu1 = gains[8];
    loop.mu2 = gains[9];
    loop.gamma = gains[10];
    for (int i = 0; i < 3; ++i) {
        loop.amplitude[i] = disturbance[i];
        loop.frequency[i] = disturbance[3 + i];
        loop.offset[i] = disturbance[6 + i];
        loop.q_d[i] = q_d[i];
    }
    double k1[NSTATES], k2[NSTATES], k3[NSTATES], k4[NSTATES], y[NSTATES];
    for (long s = 0; s < steps; ++s) {
        double t = s * h;
        Rates(&loop, t, x, k1);
        for (int j = 0; j < NSTATES; ++j) y[j] = x[j] + 0.5 * h * k1[j];
        Rates(&loop, t + 0.5 * h, y, k2);
        for (int j = 0; j < NSTATES; ++j) y[j] = x[j] + 0.5 * h * k2[j];
        Rates(&loop, t + 0.5 * h, y, k3);
        for (int j = 0; j < NSTATES; ++j) y[j] = x[j] + h * k3[j];
        Rates(&loop, t + h, y, k4);
        for (int j = 0; j < NSTATES; ++j)
            x[j] += h / 6.0 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j]);
    }
    return 4 * steps;
}
