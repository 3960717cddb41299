/* HelicalGearPair: 6-DOF bending-torsion-axial dynamics of a helical gear pair with
 * tooth friction (native model unit; the FMI glue is fmi2_glue.c).
 *
 * The C port of the library's numpy reference, gearmodel.dynamics (prepare,
 * static_equilibrium, advance, mesh_output_values): pinion and gear each with y (along
 * the transverse line of action), z (axial) and theta, on linear bearings, coupled by
 * the friction-modulated time-varying mesh stiffness k_e(phase, mu) of the gear set's
 * mesh table (resources/mesh_table.bin, verified against the SHA-256 compiled into
 * this FMU), on the drive flanks and, across the backlash, on the coast flanks (the
 * three-zone law of mesh_contact.h: drive for an approach d = g . q > e_0, free flight for
 * -j_bn - e_0,c <= d <= e_0, coast for d < -j_bn - e_0,c, with e_0, e_0,c the table's no-load
 * transmission errors of modified flanks (0 for perfect ones); the friction terms mu' F (fric_n, fric_l1,
 * fric_l2) of the flank in contact, mu' = mu tanh(theta1_dot / omega_f)). The integrator
 * is the library's third-order exponential Runge-Kutta scheme (Hochbruck & Ostermann
 * 2005; c = 0, 1/3, 2/3) in its fused form: the linear part of the contact state (bearings,
 * masses, and the state's mesh spring and damper: k0 and c_m on the drive flanks, none in
 * free flight, k0_coast and c_m on the coast flanks) is propagated exactly with matrix
 * exponentials (Van Loan's block form), each sub-step is one matrix-vector product on
 * [x_n, u_n, u_3, T1, T2, w2], and the nonlinearity is evaluated at the three stages from
 * four scalars. A sub-step whose stages or end change the contact state is redone on the
 * dyadic ladder h/2^l (mesh_contact.c, the library's located sub-step). docs/theory-dynamics.md
 * states the equations and the sign conventions; the numpy and the C steppers agree to
 * round-off (tests/test_fmu_native.py).
 *
 * Shafts (parameters k_shaft_in, d_shaft_in, k_shaft_out, d_shaft_out; all 0: none, and every
 * operation as without them): the input shaft drives the pinion with tau_in = k_in (phi_in -
 * theta1) + d_in (w_in - theta1_dot), the gear drives the output shaft with tau_out = k_out
 * (theta2 - phi_out) + d_out (theta2_dot - w_out). Their springs and dampers are in the linear
 * part of every contact state (so also in f_max and the internal step limit); their far ends,
 * the inputs phi_in, w_in, phi_out, w_out, are known at the time the host set them and move at
 * their speed, and enter as the effective constant inputs T1 + k_in phi_in(t) + d_in w_in and
 * T2 - k_out phi_out(t) - d_out w_out, affine in time and integrated exactly (an input a + b tau
 * over a step s adds g0 a + s g1 b, g1 = s phi_2(A s) B): the constant inputs' share of the
 * fused product of sub-step k is bias_0 + k dbias (one vector add per sub-step), and a ladder
 * piece takes them at its start with their slope (gearmodel.dynamics.advance with far_ends,
 * docs/theory-dynamics.md "Shafts carried by the gear pair"). The absolute angles enter as
 * k phi_in - k theta1 through the matrices, the same cancellation as the mesh approach g . q.
 * The age of the far-end inputs (the time since they were set; one for all four: a host sets
 * them together) is the state's x[12] (FAR_END_AGE), so that tau_in and tau_out, at the far
 * ends of that age, follow from the inputs and the state (FMU states stay consistent).
 *
 * References: the reference paper (shared/paper); A. Kahraman, J. Mech. Des. 116 (1994)
 * 706-712; M. Hochbruck, A. Ostermann, SIAM J. Numer. Anal. 43 (2005) 1069-1090;
 * C. Van Loan, IEEE Trans. Autom. Control 23 (1978) 395-404. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dense.h"
#include "fmu_config.h"   /* VR_<NAME>: value references from the contract */
#include "gear_table.h"
#include "mesh_contact.h"
#include "model.h"

/* The per-sub-step helpers are inlined into the stepper's loop. */
#if defined(__GNUC__)
#define HOT_INLINE static inline __attribute__((always_inline))
#else
#define HOT_INLINE static inline
#endif

enum { NX = 13, NU = 7, NBUF = 24, NOUT = 36, B_U = 13, B_U3 = 17, B_C = 21, B_Y = 24, B_S2 = 28, B_S3 = 32 };
/* The fused step as the sub-steps multiply it. Without a speed regulator (the FMU's
 * case) x[12], the regulator's integrator, stays constant and no other state depends on
 * it (its row and column of `step` are a unit vector), the inputs' column w2 is zero,
 * and theta1, theta1_dot of x_{n+1} (rows 26, 27) are copies of rows 2 and 8. What is
 * left: NCOL varying columns (x[0..11], then u_n and u_3 at C_U, C_U3) of the rows
 * STEP_ROWS, padded to NROW (six 256-bit vectors). Their positions in the product (and
 * in the sub-steps' work buffer): x[0..11] at 0..11, delta and delta_dot at R_DELTA,
 * the stages' linear parts at R_S2 and R_S3; theta1, theta1_dot are x[2], x[8]. */
enum { NMOV = 12, NCOL = 20, C_U = 12, C_U3 = 16, NROW = 24, NROW_USED = 22, R_DELTA = 12, R_S2 = 14, R_S3 = 18 };
static const int STEP_ROWS[NROW_USED] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 24, 25, 28, 29, 30, 31, 32, 33, 34, 35};
#define N_CACHE 4
#define PI 3.14159265358979323846
/* The state vector's x[12] is the library's speed-regulator integrator, which the FMU never
 * uses (its load is an input): with shafts it holds the age of the far-end inputs, the time
 * since the host set them (0 at initialization and whenever it sets phi_in, w_in, phi_out or
 * w_out; + dt per step), so that the outputs are a function of the inputs and the state. */
#define FAR_END_AGE 12

/* Library constants (gearmodel.dynamics.DynamicParameters defaults). */
static const double NOMINAL_SPEED = 31.56e3 / 1000.0;    /* PAPER_POWER / PAPER_TORQUE [rad/s] */
static const double FRICTION_SPEED_SCALE = 0.01;          /* omega_f [rad/s] */
static const double MU_LIMIT = 0.5;

typedef struct {
    double h;
    double step[NOUT * NBUF], init[NOUT * NBUF];
    /* The rows STEP_ROWS of `step`, transposed over the NCOL varying columns, for a
     * product over contiguous rows; and the same rows' columns of T1 and T2. */
    double step_t[NCOL * NROW];
    double bias_rows[2 * NROW];
    /* With shafts: the same rows' response to the slopes (b1, b2) of T1 and T2 over the
     * sub-step (slope_rows, NROW per slope), and that of the work buffer of x_k (init_slope,
     * the stages of the sub-step from x_k; its x and delta rows are 0). */
    double slope_rows[2 * NROW], init_slope[2 * NROW];
    /* The stages' 4x4 blocks, stored by columns (block_apply): h2t[4 i + j] = h2[j][i]. */
    double h2t[16], h31t[16], h32t[16];
} Propagator;

/* Everything one internal step h needs, formed on first use: the fused propagator of each
 * contact state (index state + 1) and the ladder pieces h/2^l of each state (allocated at
 * the first contact change). */
typedef struct {
    double h;
    int have[3];
    Propagator fused[3];
    ContactPiece *ladder;   /* [3][CONTACT_LADDER_LEVELS + 1], NULL until needed */
    unsigned char ladder_have[3][CONTACT_LADDER_LEVELS + 1];
} StepCache;

struct Model {
    ModelAllocator alloc;
    GearTable t;   /* the mesh table */
    /* prepared for one parameter set */
    double mu_par, c_mesh, kb, cbr, J1, J2, m1, m2, omega1;
    double cb, sb, pitch, k0, f_max, h_max, ph0;
    double backlash, j_bn, coast_offset, k0c;   /* j_wt, j_bn [m], phi_c0, mean coast stiffness */
    double k_in, d_in, k_out, d_out;   /* the shafts: stiffness and damping, input and output */
    int shaft_in, shaft_out, shaft;     /* which shafts are present (any k or d nonzero) */
    int uniform;
    int pow2;   /* uniform with a power-of-two number of phases */
    double g[6], mass[6], k_lin[36], c_lin[36];
    double *kv, *kd, *nv, *nd, *av, *ad, *bv, *bd;   /* rows at mu and their forward differences */
    double *seg;   /* the same, interleaved per phase interval (one cache line per lookup) */
    double *ckv, *ckd, *cnv, *cnd, *cav, *cad, *cbv, *cbd, *seg_coast;   /* the coast rows, likewise */
    double *ev, *ed, *cev, *ced, *seg_e0, *seg_e0c;   /* the no-load errors of both flanks, likewise */
    ContactLaw law;   /* the mesh law of these parameters (pointers into the rows above) */
    StepCache cache[N_CACHE];
    int n_cached, next_slot;
    double last_dt, last_h;   /* the last communication step and its snapped sub-step */
    long last_n;
};

size_t model_n_states(void) { return NX; }

Model *model_new(const char *resource_dir, const ModelAllocator *alloc, char *msg, size_t msg_len) {
    Model *m = (Model *)alloc->calloc_fn(1, sizeof(Model));
    if (m == NULL) {
        snprintf(msg, msg_len, "out of memory");
        return NULL;
    }
    m->alloc = *alloc;
    if (gear_table_read(resource_dir, alloc, &m->t, msg, msg_len) != 0) {
        model_free(m);
        return NULL;
    }
    m->kv = (double *)alloc->calloc_fn(40 * (size_t)m->t.n_phase, sizeof(double));
    if (m->kv == NULL) {
        snprintf(msg, msg_len, "out of memory");
        model_free(m);
        return NULL;
    }
    m->kd = m->kv + m->t.n_phase; m->nv = m->kd + m->t.n_phase; m->nd = m->nv + m->t.n_phase;
    m->av = m->nd + m->t.n_phase; m->ad = m->av + m->t.n_phase; m->bv = m->ad + m->t.n_phase; m->bd = m->bv + m->t.n_phase;
    m->seg = m->bd + m->t.n_phase;
    m->ckv = m->seg + 8 * (size_t)m->t.n_phase; m->ckd = m->ckv + m->t.n_phase; m->cnv = m->ckd + m->t.n_phase;
    m->cnd = m->cnv + m->t.n_phase; m->cav = m->cnd + m->t.n_phase; m->cad = m->cav + m->t.n_phase;
    m->cbv = m->cad + m->t.n_phase; m->cbd = m->cbv + m->t.n_phase;
    m->seg_coast = m->cbd + m->t.n_phase;
    m->ev = m->seg_coast + 8 * (size_t)m->t.n_phase; m->ed = m->ev + m->t.n_phase; m->cev = m->ed + m->t.n_phase;
    m->ced = m->cev + m->t.n_phase; m->seg_e0 = m->ced + m->t.n_phase; m->seg_e0c = m->seg_e0 + 2 * (size_t)m->t.n_phase;
    return m;
}

void model_free(Model *m) {
    int i;
    if (m == NULL) return;
    for (i = 0; i < N_CACHE; i++)
        if (m->cache[i].ladder != NULL) m->alloc.free_fn(m->cache[i].ladder);
    gear_table_free(&m->t, &m->alloc);
    if (m->kv != NULL) m->alloc.free_fn(m->kv);
    m->alloc.free_fn(m);
}

/* ------------------------------------------------------------------ prepare */
/* One row of `a` at mu (MeshTable.row with mu_weights), and its periodic forward differences. */
static void row_at_mu(const Model *m, const double *a, double *v, double *dv) {
    int i = 0, j, n = m->t.n_phase;
    double w = 0.0;
    if (m->t.n_mu > 1) {
        while (i + 1 < m->t.n_mu && m->t.mu[i + 1] <= m->mu_par) i++;   /* searchsorted(side=right) - 1 */
        if (i > m->t.n_mu - 2) i = m->t.n_mu - 2;
        w = (m->mu_par - m->t.mu[i]) / (m->t.mu[i + 1] - m->t.mu[i]);
        for (j = 0; j < n; j++) v[j] = (1.0 - w) * a[i * n + j] + w * a[(i + 1) * n + j];
    } else {
        for (j = 0; j < n; j++) v[j] = a[j];
    }
    for (j = 0; j < n; j++) dv[j] = (j + 1 < n ? v[j + 1] : v[0]) - v[j];
}

int model_prepare(Model *m, const double *values, char *msg, size_t msg_len) {
    double kk[36], t_mesh, lam, alpha_wt, p_w;
    int i, j, n = m->t.n_phase, modified = 0;
    m->mu_par = values[VR_MU];
    if (m->mu_par > m->t.mu[m->t.n_mu - 1] || m->mu_par > MU_LIMIT) {
        snprintf(msg, msg_len, "parameter mu=%.17g is outside the mesh table's range [0, %.17g]", m->mu_par,
                 m->t.mu[m->t.n_mu - 1] < MU_LIMIT ? m->t.mu[m->t.n_mu - 1] : MU_LIMIT);
        return 1;
    }
    m->c_mesh = values[VR_C_MESH];
    m->kb = values[VR_K_BEARING];
    m->cbr = values[VR_C_BEARING];
    m->m1 = values[VR_M1];
    m->m2 = values[VR_M2];
    m->J1 = values[VR_J1];
    m->J2 = values[VR_J2];
    /* the nominal speed of the internal step limit: |omega1_start| (backward running too) */
    m->omega1 = values[VR_OMEGA1_START] != 0 ? fabs(values[VR_OMEGA1_START]) : NOMINAL_SPEED;
    m->backlash = values[VR_BACKLASH];
    m->k_in = values[VR_K_SHAFT_IN];
    m->d_in = values[VR_D_SHAFT_IN];
    m->k_out = values[VR_K_SHAFT_OUT];
    m->d_out = values[VR_D_SHAFT_OUT];
    m->shaft_in = m->k_in != 0.0 || m->d_in != 0.0;
    m->shaft_out = m->k_out != 0.0 || m->d_out != 0.0;
    m->shaft = m->shaft_in || m->shaft_out;
    m->cb = cos(m->t.beta_b);
    m->sb = sin(m->t.beta_b);
    m->pitch = 2.0 * PI / m->t.z1;
    row_at_mu(m, m->t.k, m->kv, m->kd);
    row_at_mu(m, m->t.fn, m->nv, m->nd);
    row_at_mu(m, m->t.fl1, m->av, m->ad);
    row_at_mu(m, m->t.fl2, m->bv, m->bd);
    for (j = 0; j < n; j++) {
        double *sg = m->seg + 8 * j;
        sg[0] = m->kv[j]; sg[1] = m->kd[j]; sg[2] = m->nv[j]; sg[3] = m->nd[j];
        sg[4] = m->av[j]; sg[5] = m->ad[j]; sg[6] = m->bv[j]; sg[7] = m->bd[j];
    }
    row_at_mu(m, m->t.kc, m->ckv, m->ckd);
    row_at_mu(m, m->t.fnc, m->cnv, m->cnd);
    row_at_mu(m, m->t.fl1c, m->cav, m->cad);
    row_at_mu(m, m->t.fl2c, m->cbv, m->cbd);
    for (j = 0; j < n; j++) {
        double *sg = m->seg_coast + 8 * j;
        sg[0] = m->ckv[j]; sg[1] = m->ckd[j]; sg[2] = m->cnv[j]; sg[3] = m->cnd[j];
        sg[4] = m->cav[j]; sg[5] = m->cad[j]; sg[6] = m->cbv[j]; sg[7] = m->cbd[j];
    }
    row_at_mu(m, m->t.e0, m->ev, m->ed);
    row_at_mu(m, m->t.e0c, m->cev, m->ced);
    for (j = 0; j < n; j++) {
        m->seg_e0[2 * j] = m->ev[j]; m->seg_e0[2 * j + 1] = m->ed[j];
        m->seg_e0c[2 * j] = m->cev[j]; m->seg_e0c[2 * j + 1] = m->ced[j];
        if (m->ev[j] != 0.0 || m->cev[j] != 0.0) modified = 1;
    }
    m->k0 = 0.0;
    for (j = 0; j < n; j++) m->k0 += m->kv[j];
    m->k0 /= n;
    m->k0c = 0.0;
    for (j = 0; j < n; j++) m->k0c += m->ckv[j];
    m->k0c /= n;
    /* The normal backlash j_bn = j_wt cos(alpha_wt) cos(beta_b) (ISO/TR 10064-2) and the coast
     * phase offset of a pinion thinned by half of j_wt, p_w the circular pitch on the operating
     * pitch circle (gearmodel.dynamics.prepare). */
    alpha_wt = atan2(m->t.path_length, m->t.rb1 + m->t.rb2);
    m->j_bn = m->backlash * cos(alpha_wt) * m->cb;
    p_w = 2.0 * PI * m->t.rb1 / cos(alpha_wt) / m->t.z1;
    m->coast_offset = contact_mod1(m->t.coast_phase0 - 0.5 * m->backlash / p_w);
    m->g[0] = m->cb; m->g[1] = m->sb; m->g[2] = m->t.rb1 * m->cb; m->g[3] = -m->cb; m->g[4] = -m->sb;
    m->g[5] = -m->t.rb2 * m->cb;
    m->mass[0] = m->mass[1] = m->m1; m->mass[2] = m->J1; m->mass[3] = m->mass[4] = m->m2; m->mass[5] = m->J2;
    for (i = 0; i < 6; i++)
        for (j = 0; j < 6; j++) {
            double diag_k = (i == j && i != 2 && i != 5) ? m->kb : 0.0;
            double diag_c = (i == j && i != 2 && i != 5) ? m->cbr : 0.0;
            m->k_lin[i * 6 + j] = diag_k + m->k0 * (m->g[i] * m->g[j]);
            m->c_lin[i * 6 + j] = diag_c + m->c_mesh * (m->g[i] * m->g[j]);
        }
    if (m->shaft) {   /* the shafts' springs and dampers on the pinion's and the gear's rotation */
        m->k_lin[2 * 6 + 2] += m->k_in;
        m->c_lin[2 * 6 + 2] += m->d_in;
        m->k_lin[5 * 6 + 5] += m->k_out;
        m->c_lin[5 * 6 + 5] += m->d_out;
    }
    for (i = 0; i < 6; i++)
        for (j = 0; j < 6; j++) kk[i * 6 + j] = m->k_lin[i * 6 + j] / sqrt(m->mass[i] * m->mass[j]);
    lam = dense_sym_max_eigenvalue(6, kk);
    m->f_max = sqrt(lam > 0.0 ? lam : 0.0) / (2.0 * PI);
    t_mesh = m->pitch / m->omega1;
    m->h_max = 2.0 * t_mesh / m->t.n_computed;   /* the computed grid's resolution (as the library) */
    if (1.0 / (2.0 * PI * m->f_max) < m->h_max) m->h_max = 1.0 / (2.0 * PI * m->f_max);
    m->ph0 = m->t.phase[0];
    m->uniform = 1;
    for (j = 0; j < n; j++)
        if (fabs(m->t.phase[j] - (m->t.phase[0] + (double)j / n)) > 1e-12) m->uniform = 0;
    m->pow2 = m->uniform && (n & (n - 1)) == 0;
    m->law.n = n;
    m->law.uniform = m->uniform;
    m->law.pow2 = m->pow2;
    m->law.ph0 = m->ph0;
    m->law.phase = m->t.phase;
    m->law.seg = m->seg;
    m->law.seg_coast = m->seg_coast;
    m->law.seg_e0 = modified ? m->seg_e0 : NULL;   /* perfect flanks: nothing to subtract */
    m->law.seg_e0_coast = modified ? m->seg_e0c : NULL;
    m->law.c_mesh = m->c_mesh;
    m->law.j_bn = m->j_bn;
    m->law.coast_offset = m->coast_offset;
    m->law.mu = m->mu_par;
    m->law.inv_pitch = 1.0 / m->pitch;
    m->law.inv_friction_speed = 1.0 / FRICTION_SPEED_SCALE;
    m->law.k0[CONTACT_COAST + 1] = m->k0c;
    m->law.k0[CONTACT_FREE + 1] = 0.0;
    m->law.k0[CONTACT_DRIVE + 1] = m->k0;
    m->law.cm[CONTACT_COAST + 1] = m->c_mesh;
    m->law.cm[CONTACT_FREE + 1] = 0.0;
    m->law.cm[CONTACT_DRIVE + 1] = m->c_mesh;
    for (j = 0; j < 6; j++) m->law.g[j] = m->g[j];
    for (i = 0; i < N_CACHE; i++) {   /* the cached steps belong to the former parameters */
        memset(m->cache[i].have, 0, sizeof m->cache[i].have);
        memset(m->cache[i].ladder_have, 0, sizeof m->cache[i].ladder_have);
    }
    m->n_cached = m->next_slot = 0;
    m->last_dt = m->last_h = 0.0;
    m->last_n = 0;
    return 0;
}

/* ------------------------------------------------------------------ propagator */
/* (A, B) of the linear part in contact state `state`: bearings plus the state's mesh spring
 * k0_s g g^T and damper c_s g g^T (gearmodel.dynamics.PreparedModel.k_lin_of). */
static void system_matrices(const Model *m, int state, double *a, double *b) {
    const double wn[6] = {m->cb, m->sb, 0.0, -m->cb, -m->sb, 0.0};
    const double k0s = m->law.k0[state + 1], cms = m->law.cm[state + 1];
    /* the shafts' stiffness and damping on theta1 and theta2, in every contact state */
    const double ks[6] = {0.0, 0.0, m->k_in, 0.0, 0.0, m->k_out}, ds[6] = {0.0, 0.0, m->d_in, 0.0, 0.0, m->d_out};
    int i, j;
    memset(a, 0, sizeof(double) * NX * NX);
    memset(b, 0, sizeof(double) * NX * NU);
    for (i = 0; i < 6; i++) {
        double minv = 1.0 / m->mass[i];
        a[i * NX + 6 + i] = 1.0;
        for (j = 0; j < 6; j++) {
            double diag_k = (i == j && i != 2 && i != 5) ? m->kb : 0.0;
            double diag_c = (i == j && i != 2 && i != 5) ? m->cbr : 0.0;
            double kij = diag_k + k0s * (m->g[i] * m->g[j]), cij = diag_c + cms * (m->g[i] * m->g[j]);
            if (m->shaft && i == j) {   /* (without shafts not even + 0.0: the same bits as ever) */
                kij += ks[i];
                cij += ds[i];
            }
            a[(6 + i) * NX + j] = -kij * minv;
            a[(6 + i) * NX + 6 + j] = -cij * minv;
        }
        b[(6 + i) * NU + 0] = -m->g[i] * minv;
        b[(6 + i) * NU + 1] = wn[i] * minv;   /* friction force along the tooth normal, w_n */
    }
    b[8 * NU + 2] = -1.0 / m->mass[2];
    b[11 * NU + 3] = 1.0 / m->mass[5];
    b[8 * NU + 4] = 1.0 / m->mass[2];
    b[11 * NU + 5] = -1.0 / m->mass[5];
}

/* C (4 x 13): (delta, delta_dot, theta1, theta1_dot) = C x. */
static void output_matrix(const Model *m, double *c) {
    int j;
    memset(c, 0, sizeof(double) * 4 * NX);
    for (j = 0; j < 6; j++) {
        c[0 * NX + j] = m->g[j];
        c[1 * NX + 6 + j] = m->g[j];
    }
    c[2 * NX + 2] = 1.0;
    c[3 * NX + 8] = 1.0;
}

/* The fused step matrix for x_{n+1} = rows @ buffer (gearmodel.dynamics._fused_step). */
static void fused_outputs(const double *rows, const double *c, const double *phi_s2, const double *gc2,
                          const double *phi_s3, const double *gc3, double *out) {
    double t[NX * NBUF], t4[4 * NBUF];
    int i;
    memset(out, 0, sizeof(double) * NOUT * NBUF);
    memcpy(out, rows, sizeof(double) * NX * NBUF);
    for (i = 0; i < 3; i++) out[(B_C + i) * NBUF + B_C + i] = 1.0;
    dense_matmul(4, NX, NBUF, c, rows, t4);
    memcpy(out + B_Y * NBUF, t4, sizeof t4);
    dense_matmul(NX, NX, NBUF, phi_s2, rows, t);
    for (i = 0; i < NX * NBUF; i++) t[i] += gc2[i];
    dense_matmul(4, NX, NBUF, c, t, t4);
    memcpy(out + B_S2 * NBUF, t4, sizeof t4);
    dense_matmul(NX, NX, NBUF, phi_s3, rows, t);
    for (i = 0; i < NX * NBUF; i++) t[i] += gc3[i];
    dense_matmul(4, NX, NBUF, c, t, t4);
    memcpy(out + B_S3 * NBUF, t4, sizeof t4);
}

/* The fused step's response to the slopes b (T1, T2) of the constant inputs (NOUT x 2, like
 * fused_outputs for two more buffer columns): rows 0..12 rs (x_{n+1}), C rs, and the stages'
 * linear parts C (phi_s2 rs + v2), C (phi_s3 rs + v3), v2 and v3 their own shares (13 x 2). */
static void slope_outputs(const double *c, const double *phi_s2, const double *phi_s3, const double *rs,
                          const double *v2, const double *v3, double *out) {
    double t[NX * 2], t2[4 * 2];
    int i;
    memset(out, 0, sizeof(double) * NOUT * 2);
    memcpy(out, rs, sizeof(double) * NX * 2);
    dense_matmul(4, NX, 2, c, rs, t2);
    memcpy(out + B_Y * 2, t2, sizeof t2);
    dense_matmul(NX, NX, 2, phi_s2, rs, t);
    for (i = 0; i < NX * 2; i++) t[i] += v2[i];
    dense_matmul(4, NX, 2, c, t, t2);
    memcpy(out + B_S2 * 2, t2, sizeof t2);
    dense_matmul(NX, NX, 2, phi_s3, rs, t);
    for (i = 0; i < NX * 2; i++) t[i] += v3[i];
    dense_matmul(4, NX, 2, c, t, t2);
    memcpy(out + B_S3 * 2, t2, sizeof t2);
}

/* The arrays of one propagator's computation (make_propagator). */
typedef struct {
    double a[NX * NX], b[NX * NU], dsc[NX];
    double phi[NX * NX], g0[NX * NU], g1[NX * NU], phi_s2[NX * NX], g0_s2[NX * NU], phi_s3[NX * NX];
    double g0_s3[NX * NU], g1_s3[NX * NU], g1_s2[NX * NU];
    double c[4 * NX], r[NX * NBUF], ident[NX * NBUF], gc2[NX * NBUF], gc3[NX * NBUF];
    double rs[NX * 2], v2[NX * 2], v3[NX * 2], zero[NX * 2], slope_step[NOUT * 2], slope_init[NOUT * 2];
    double work[DENSE_EXPRK3_WORK(NX, NU)];
} PropagatorScratch;

/* g1_s2 = (h/3) phi_2(A h/3) B, the stage at h/3's response to a ramp input (only with shafts:
 * without, the propagator is the same as ever): the balancing of dense_exprk3 (the same
 * scales), one two-level block exponential at h/3, unscaled. In the caller's workspace
 * (DENSE_EXPRK3_WORK(NX, NU) doubles, after dense_exprk3 is done with it). */
static int stage2_phi2(const double *a, const double *b, const double *dsc, double h, double *work, double *g1_s2) {
    double *as = work, *bs = as + NX * NX, *ssc = bs + NX * NU, *e = ssc + NU, *e0 = e + NX * NX, *e1 = e0 + NX * NU;
    double *phi_work = e1 + NX * NU;
    int i, j;
    dense_balance(NX, NU, a, b, dsc, h, as, bs, ssc);
    if (dense_phi_blocks(NX, NU, as, bs, h / 3.0, 2, phi_work, e, e0, e1)) return 1;
    for (i = 0; i < NX; i++)
        for (j = 0; j < NU; j++) g1_s2[i * NU + j] = e1[i * NU + j] * (dsc[i] / ssc[j]);
    return 0;
}

/* The fused propagator `p` and/or the ladder piece `piece` (either may be NULL) of step h in
 * contact state `state` (gearmodel.dynamics.propagator._make_propagator), in scratch s. */
static int propagator_into(const Model *m, double h, int state, Propagator *p, ContactPiece *piece,
                           PropagatorScratch *s) {
    double *a = s->a, *b = s->b, *dsc = s->dsc;
    double *phi = s->phi, *g0 = s->g0, *g1 = s->g1, *phi_s2 = s->phi_s2, *g0_s2 = s->g0_s2, *phi_s3 = s->phi_s3;
    double *g0_s3 = s->g0_s3, *g1_s3 = s->g1_s3, *g1_s2 = m->shaft ? s->g1_s2 : NULL;
    const DenseExpRK3 blocks = {phi, g0, g1, phi_s2, g0_s2, phi_s3, g0_s3, g1_s3};
    double *c = s->c, *r = s->r, *ident = s->ident, *gc2 = s->gc2, *gc3 = s->gc3, *work = s->work, om;
    int i, j, k;
    system_matrices(m, state, a, b);
    om = 2.0 * PI * (m->f_max > 1.0 ? m->f_max : 1.0);
    for (i = 0; i < NX; i++) dsc[i] = (i >= 6 && i < 12) ? om : 1.0;
    if (dense_exprk3(NX, NU, a, b, dsc, h, work, &blocks)) return 1;
    if (g1_s2 != NULL && stage2_phi2(a, b, dsc, h, work, g1_s2)) return 1;
    if (piece != NULL)
        contact_piece_init(piece, state, NU, phi, g0, g1, phi_s2, g0_s2, phi_s3, g0_s3, g1_s3, g1_s2, h);
    if (p == NULL) return 0;
    output_matrix(m, c);
    memset(r, 0, sizeof s->r);
    memset(ident, 0, sizeof s->ident);
    memset(gc2, 0, sizeof s->gc2);
    memset(gc3, 0, sizeof s->gc3);
    for (i = 0; i < NX; i++) {
        for (j = 0; j < NX; j++) r[i * NBUF + j] = phi[i * NX + j];
        for (j = 0; j < 4; j++) {
            r[i * NBUF + B_U + j] = g0[i * NU + j] - 1.5 * g1[i * NU + j];
            r[i * NBUF + B_U3 + j] = 1.5 * g1[i * NU + j];
        }
        for (j = 0; j < 3; j++) {
            r[i * NBUF + B_C + j] = g0[i * NU + 4 + j];
            gc2[i * NBUF + B_C + j] = g0_s2[i * NU + 4 + j];
            gc3[i * NBUF + B_C + j] = g0_s3[i * NU + 4 + j];
        }
        ident[i * NBUF + i] = 1.0;
    }
    fused_outputs(r, c, phi_s2, gc2, phi_s3, gc3, p->step);
    fused_outputs(ident, c, phi_s2, gc2, phi_s3, gc3, p->init);
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) {
            double s2 = 0.0, s31 = 0.0, s32 = 0.0;
            for (k = 0; k < NX; k++) {
                s2 += c[i * NX + k] * g0_s2[k * NU + j];
                s31 += c[i * NX + k] * (g0_s3[k * NU + j] - 2.0 * g1_s3[k * NU + j]);
                s32 += c[i * NX + k] * (2.0 * g1_s3[k * NU + j]);
            }
            p->h2t[j * 4 + i] = s2;
            p->h31t[j * 4 + i] = s31;
            p->h32t[j * 4 + i] = s32;
        }
    memset(p->step_t, 0, sizeof p->step_t);
    memset(p->bias_rows, 0, sizeof p->bias_rows);
    for (i = 0; i < NROW_USED; i++) {
        const double *row = p->step + STEP_ROWS[i] * NBUF;
        for (j = 0; j < NMOV; j++) p->step_t[j * NROW + i] = row[j];
        for (j = 0; j < 2 * 4; j++) p->step_t[(C_U + j) * NROW + i] = row[B_U + j];
        for (j = 0; j < 2; j++) p->bias_rows[j * NROW + i] = row[B_C + j];
    }
    memset(p->slope_rows, 0, sizeof p->slope_rows);
    memset(p->init_slope, 0, sizeof p->init_slope);
    if (g1_s2 != NULL) {
        /* T_c(t_n + tau) = a_n + b tau over the sub-step from x_n: x_{n+1} gains h g1_c b, and
         * the next sub-step's stages, whose inputs start at a_{n+1} = a_n + h b, gain
         * C (phi_s2 h g1_c b + g0_s2,c h b + (h/3) g1_s2,c b) and C (phi_s3 h g1_c b +
         * g0_s3,c h b + (2h/3) g1_s3,c b) (an input a + b tau over a step s adds g0 a + s g1 b:
         * int_0^s exp(A (s - tau)) tau dtau = s^2 phi_2(A s)). The stages of the sub-step from
         * x_k itself (init) gain (h/3) g1_s2,c b and (2h/3) g1_s3,c b. */
        for (i = 0; i < NX; i++)
            for (j = 0; j < 2; j++) {
                s->rs[i * 2 + j] = h * g1[i * NU + 4 + j];
                s->v2[i * 2 + j] = h * g0_s2[i * NU + 4 + j] + (h / 3.0) * g1_s2[i * NU + 4 + j];
                s->v3[i * 2 + j] = h * g0_s3[i * NU + 4 + j] + (2.0 * h / 3.0) * g1_s3[i * NU + 4 + j];
                s->zero[i * 2 + j] = 0.0;
            }
        slope_outputs(c, phi_s2, phi_s3, s->rs, s->v2, s->v3, s->slope_step);
        for (i = 0; i < NX; i++)
            for (j = 0; j < 2; j++) {
                s->v2[i * 2 + j] = (h / 3.0) * g1_s2[i * NU + 4 + j];
                s->v3[i * 2 + j] = (2.0 * h / 3.0) * g1_s3[i * NU + 4 + j];
            }
        slope_outputs(c, phi_s2, phi_s3, s->zero, s->v2, s->v3, s->slope_init);
        for (i = 0; i < NROW_USED; i++)
            for (j = 0; j < 2; j++) {
                p->slope_rows[j * NROW + i] = s->slope_step[STEP_ROWS[i] * 2 + j];
                p->init_slope[j * NROW + i] = s->slope_init[STEP_ROWS[i] * 2 + j];
            }
    }
    p->h = h;
    return 0;
}

/* propagator_into with its ~77 kB of arrays on the heap: fmi2ExitInitializationMode and
 * fmi2DoStep form propagators, and an importer may call them on a worker thread with a small
 * stack (tests/native/host.c --stack-kib). */
static int make_propagator(const Model *m, double h, int state, Propagator *p, ContactPiece *piece) {
    PropagatorScratch *s = (PropagatorScratch *)m->alloc.calloc_fn(1, sizeof *s);
    int bad;
    if (s == NULL) return 1;
    bad = propagator_into(m, h, state, p, piece, s);
    m->alloc.free_fn(s);
    return bad;
}

/* h rounded to 12 significant digits, as gearmodel.dynamics.internal_step does: importers'
 * communication steps that differ in their last bits take the same internal step (both
 * conversions are correctly rounded, so C and Python agree bit for bit). */
static double snap12(double h) {
    char text[64];
    snprintf(text, sizeof text, "%.11e", h);
    return strtod(text, NULL);
}

/* The cache of sub-step h: a cached one, or a cleared slot. */
static StepCache *step_cache(Model *m, double h) {
    int i;
    StepCache *c;
    for (i = 0; i < m->n_cached; i++)
        if (m->cache[i].h == h) return &m->cache[i];
    c = &m->cache[m->next_slot];
    c->h = h;
    memset(c->have, 0, sizeof c->have);
    memset(c->ladder_have, 0, sizeof c->ladder_have);
    if (m->n_cached < N_CACHE) m->n_cached++;
    m->next_slot = (m->next_slot + 1) % N_CACHE;
    return c;
}

/* The fused propagator of contact state `state` for the cache's step (formed on first use). */
static const Propagator *propagator(const Model *m, StepCache *c, int state) {
    if (!c->have[state + 1]) {
        if (make_propagator(m, c->h, state, &c->fused[state + 1], NULL) != 0) return NULL;
        c->have[state + 1] = 1;
    }
    return &c->fused[state + 1];
}

/* The ladder of one step for contact_located_substep: pieces h / 2^level formed on first use. */
typedef struct {
    Model *m;
    StepCache *cache;
} LadderContext;

static const ContactPiece *ladder_piece(void *ctx, int state, int level) {
    LadderContext *lc = (LadderContext *)ctx;
    StepCache *c = lc->cache;
    ContactPiece *piece;
    if (state < CONTACT_COAST || state > CONTACT_DRIVE || level < 0 || level > CONTACT_LADDER_LEVELS) return NULL;
    if (c->ladder == NULL) {
        c->ladder = (ContactPiece *)lc->m->alloc.calloc_fn(3 * (CONTACT_LADDER_LEVELS + 1), sizeof(ContactPiece));
        if (c->ladder == NULL) return NULL;
    }
    piece = &c->ladder[(state + 1) * (CONTACT_LADDER_LEVELS + 1) + level];
    if (!c->ladder_have[state + 1][level]) {
        if (make_propagator(lc->m, c->h / (double)(1L << level), state, NULL, piece) != 0) return NULL;
        c->ladder_have[state + 1][level] = 1;
    }
    return piece;
}

/* ------------------------------------------------------------------ mesh law */
/* The varying inputs of the exponential integrator: (r, mu' F fric_n, mu' F fric_l1,
 * mu' F fric_l2), r = F - k0_s delta - c_s delta_dot over the linear part (k0s, cms) of the
 * contact state (gearmodel.dynamics.make_mesh_inputs); returns F, whose sign is the state. */
HOT_INLINE double mesh_inputs(const Model *m, double k0s, double cms, double delta, double ddot, double th, double thd,
                              double ip, double *u) {
    double f = contact_force(&m->law, delta, ddot, th * ip, m->mu_par * contact_tanh(thd * (1.0 / FRICTION_SPEED_SCALE)),
                             u + 1);
    u[0] = f - k0s * delta - cms * ddot;
    return f;
}

/* ------------------------------------------------------------------ stepping */
int model_check_inputs(const Model *m, const double *values, char *msg, size_t msg_len) {
    (void)m; (void)values; (void)msg; (void)msg_len;
    return 0;   /* |T1|, |T2| limits are the contract ranges, checked by the glue */
}

const char *model_input_warning(const Model *m, const double *values) {
    (void)m; (void)values;
    return NULL;   /* T1 and T2 of either sign are valid: the coast flanks carry T1 < 0 */
}

static double periodic_interp(const Model *m, const double *row, double ph) {
    int i;
    double w;
    contact_lookup(&m->law, ph, &i, &w);   /* ph in [0, 1): same bracket as numpy.interp(period=1) */
    return row[i] + w * ((i + 1 < m->t.n_phase ? row[i + 1] : row[0]) - row[i]);
}

int model_initial_state(Model *m, const double *values, double *x, char *msg, size_t msg_len) {
    double T1 = values[VR_T1], omega1 = values[VR_OMEGA1_START], sigma, mu, fl1, f, k, fn, e0, delta, fb;
    double y1, z1, y2, z2, ph;
    int coast;
    (void)msg; (void)msg_len;
    /* gearmodel.dynamics.static_equilibrium with far ends: the pinion carries T1 and the input
     * shaft's torque at the far ends' start values (theta1 = 0, the twist the host set); the
     * gear balances as without shafts */
    if (m->shaft) T1 = (T1 + m->k_in * (values[VR_PHI_IN] - 0.0)) + m->d_in * (values[VR_W_IN] - omega1);
    coast = T1 < 0.0;   /* the flank T1 loads: the coast rows at the coast phase for T1 < 0 */
    ph = coast ? contact_mod1(m->coast_offset - 0.0 / m->pitch) : 0.0;
    sigma = tanh(omega1 / FRICTION_SPEED_SCALE);
    mu = m->mu_par * sigma;
    fl1 = periodic_interp(m, coast ? m->cav : m->av, ph);
    f = T1 / (m->t.rb1 * m->cb + mu * fl1);
    k = periodic_interp(m, coast ? m->ckv : m->kv, ph);
    fn = periodic_interp(m, coast ? m->cnv : m->nv, ph);
    /* gearmodel.dynamics.static_equilibrium: delta = e + (F + c_m e_dot) / k + e_0 on the drive
     * flank, - e_0,c - j_bn on the coast flank */
    e0 = coast ? -periodic_interp(m, m->cev, ph) : periodic_interp(m, m->ev, ph);
    delta = 0.0 + (f + m->c_mesh * 0.0) / k + e0 - (coast ? m->j_bn : 0.0);
    fb = f * (1.0 - sigma * m->mu_par * fn);
    y1 = -fb * m->cb / m->kb;
    z1 = -fb * m->sb / m->kb;
    y2 = -y1;
    z2 = -z1;
    memset(x, 0, sizeof(double) * NX);
    x[0] = y1; x[1] = z1; x[2] = 0.0; x[3] = y2; x[4] = z2;
    x[5] = (m->cb * (y1 - y2) + m->sb * (z1 - z2) + m->cb * m->t.rb1 * 0.0 - delta) / (m->cb * m->t.rb2);
    x[8] = omega1;
    x[11] = omega1 * m->t.rb1 / m->t.rb2;
    return 0;
}

/* acc = bias + the share of the state columns x[0..11] of the fused step (M transposed,
 * NROW per column). Known at the start of a sub-step, so the processor computes it while
 * the three mesh evaluations run: it is off the sub-step's critical path. */
HOT_INLINE void state_share(const double *restrict M, const double *restrict bias, const double *restrict x,
                            double *restrict acc) {
    double a1[NROW];
    const double *first0 = M, *first1 = M + 7 * NROW;
    int i, j;
    /* the first column of each partial sum initialises it (no zeroing pass, same rounding) */
    for (i = 0; i < NROW; i++) {
        acc[i] = bias[i] + first0[i] * x[0];
        a1[i] = first1[i] * x[7];
    }
    for (j = 1; j < 5; j++) {   /* two partial sums: columns 0..6 and 7..11 */
        const double *c0 = M + j * NROW, *c1 = M + (j + 7) * NROW;
        const double v0 = x[j], v1 = x[j + 7];
        for (i = 0; i < NROW; i++) {
            acc[i] += c0[i] * v0;
            a1[i] += c1[i] * v1;
        }
    }
    for (i = 0; i < NROW; i++) acc[i] = ((acc[i] + M[5 * NROW + i] * x[5]) + M[6 * NROW + i] * x[6]) + a1[i];
}

/* acc += the share of four input columns starting at column j0. */
HOT_INLINE void input_share(const double *restrict M, int j0, const double *restrict u, double *restrict acc) {
    const double *c0 = M + j0 * NROW, *c1 = c0 + NROW, *c2 = c1 + NROW, *c3 = c2 + NROW;
    int i;
    for (i = 0; i < NROW; i++) acc[i] += (c0[i] * u[0] + c1[i] * u[1]) + (c2[i] * u[2] + c3[i] * u[3]);
}

/* z = base + A u for a stage's 4x4 block A stored by columns (at[4 i + j] = A[j][i]),
 * summed from the left as the numpy stepper writes it. */
HOT_INLINE void block_apply(const double *restrict base, const double *restrict at, const double *restrict u,
                            double *restrict z) {
    double t[4];
    int j;
    for (j = 0; j < 4; j++) t[j] = base[j] + at[j] * u[0];
    for (j = 0; j < 4; j++) t[j] += at[4 + j] * u[1];
    for (j = 0; j < 4; j++) t[j] += at[8 + j] * u[2];
    for (j = 0; j < 4; j++) z[j] = t[j] + at[12 + j] * u[3];
}

/* The sub-steps of one communication step in one contact state on the work buffer `cur`
 * (x_0's rows of the product, layout at NROW), until n are done or the state changes; the
 * rows of the last state reached into `cur`, and the number of sub-steps done returned.
 * *event: 0 all done and x_n still in `state`; 1 a stage of the sub-step from the returned
 * state changed state; 2 the returned state is in another state (*seen) than the sub-step
 * into it, whose start is in `prev` (x[0..11]). One sub-step: the product of x_n's
 * state columns, the mesh at x_n, the stage at t + h/3 and its mesh, the stage at
 * t + 2h/3 and its mesh; the inputs at x_n and at the last stage complete the product.
 * Built for each instruction set of DENSE_HOT_CLONES (dense.h), the same bits on each. */
HOT_INLINE long substeps_body(const Model *m, const Propagator *p, int state, long n, double *bias,
                              const double *dbias, double *cur, double *prev, int *event, int *seen) {
    const double *M = p->step_t, ip = 1.0 / m->pitch;
    const double k0s = m->law.k0[state + 1], cms = m->law.cm[state + 1];
    double other[NROW], *nxt = other, *tmp, *first = cur, r[4], u2[4], u3[4], z2[4], t3[4], z3[4], f, f2, f3;
    long s;
    int i;
    *event = 0;
    for (s = 0;; s++) {
        /* the inputs at x_n, and the check that x_n is in the state of the sub-step into it */
        f = mesh_inputs(m, k0s, cms, cur[R_DELTA], cur[R_DELTA + 1], cur[2], cur[8], ip, r);
        if (contact_state_of(f) != state) {
            *event = 2;
            *seen = contact_state_of(f);
            memcpy(prev, s > 0 ? nxt : cur, sizeof(double) * NMOV);   /* x_{n-1} */
            break;
        }
        if (s == n) break;
        state_share(M, bias, cur, nxt);
        input_share(M, C_U, r, nxt);
        block_apply(cur + R_S2, p->h2t, r, z2);                                  /* at t + h/3 */
        f2 = mesh_inputs(m, k0s, cms, z2[0], z2[1], z2[2], z2[3], ip, u2);
        block_apply(cur + R_S3, p->h31t, r, t3);                                 /* at t + 2h/3 */
        block_apply(t3, p->h32t, u2, z3);
        f3 = mesh_inputs(m, k0s, cms, z3[0], z3[1], z3[2], z3[3], ip, u3);
        if ((contact_state_of(f2) != state) | (contact_state_of(f3) != state)) {
            *event = 1;   /* a stage is in another contact state: located from x_n (in cur) */
            break;
        }
        input_share(M, C_U3, u3, nxt);
        tmp = cur;
        cur = nxt;
        nxt = tmp;
        if (dbias != NULL)   /* shafts: the next sub-step's constant inputs, a_{n+1} = a_n + h b */
            for (i = 0; i < NROW; i++) bias[i] += dbias[i];
    }
    if (cur != first) memcpy(first, cur, sizeof other);
    return s;
}

/* substeps_body for constant inputs (bias: their share of every product) and, with shafts,
 * for T1, T2 affine in time (the bias of sub-step k is bias_0 + k dbias, one vector add per
 * sub-step; bias is advanced in place). Two functions, so that the shaftless loop has no
 * test in it. */
DENSE_HOT_CLONES
static long substeps(const Model *m, const Propagator *p, int state, long n, double *bias, double *cur, double *prev,
                     int *event, int *seen) {
    return substeps_body(m, p, state, n, bias, NULL, cur, prev, event, seen);
}

DENSE_HOT_CLONES
static long substeps_sloped(const Model *m, const Propagator *p, int state, long n, double *bias, const double *dbias,
                            double *cur, double *prev, int *event, int *seen) {
    return substeps_body(m, p, state, n, bias, dbias, cur, prev, event, seen);
}

/* The far ends at the age a of their inputs (the time since they were set, x[FAR_END_AGE]):
 * phi + w a, as the host knows them, moving at their speed. */
static double far_angle(double phi, double w, double age) { return phi + w * age; }

int model_step(Model *m, const double *values, double t, double dt, const double *x_in, double *x_out, char *msg,
               size_t msg_len) {
    double lim = m->h_max, q, h;
    double bias[NROW], dbias[NROW], work[NROW], x[NX], prev[NMOV], c[CONTACT_NC], c0[2], slope[CONTACT_NS];
    double c_k[CONTACT_NC];
    const Propagator *p;
    StepCache *cache;
    LadderContext lc;
    long n, k = 0;
    int i, j, event, seen = 0, forced = 0, state;
    (void)t;
    if (values[VR_MAX_INTERNAL_STEP] < lim) lim = values[VR_MAX_INTERNAL_STEP];
    q = dt / lim * (1.0 - 1e-12);
    if (!(q <= (double)MODEL_MAX_SUBSTEPS)) {
        snprintf(msg, msg_len, "the step of %.17g s needs more than %ld internal steps of at most %.6g s; take "
                 "shorter communication steps or a larger max_internal_step", dt, MODEL_MAX_SUBSTEPS, lim);
        return 1;
    }
    n = (long)ceil(q);
    if (n < 1) n = 1;
    if (dt == m->last_dt && n == m->last_n) {   /* the usual case: the same step again */
        h = m->last_h;
    } else {
        h = snap12(dt / (double)n);
        m->last_dt = dt;
        m->last_n = n;
        m->last_h = h;
    }
    cache = step_cache(m, h);
    lc.m = m;
    lc.cache = cache;
    c[0] = values[VR_T1];
    c[1] = values[VR_T2];
    c[2] = 0.0;   /* no speed regulator: omega2_ref unused */
    if (m->shaft) {
        /* The far ends over the step, phi_in(t_n + tau) = phi_in,n + w_in tau (phi_in,n at the
         * inputs' age), enter as the effective constant inputs of the linear part (its K, C carry
         * the shafts): T1_eff = T1 + k_in phi_in(t) + d_in w_in, T2_eff = T2 - k_out phi_out(t) -
         * d_out w_out, affine in time with the slopes b = (k_in w_in, -k_out w_out). */
        const double age = x_in[FAR_END_AGE], w_in = values[VR_W_IN], w_out = values[VR_W_OUT];
        c[0] = (c[0] + m->k_in * far_angle(values[VR_PHI_IN], w_in, age)) + m->d_in * w_in;
        c[1] = (c[1] - m->k_out * far_angle(values[VR_PHI_OUT], w_out, age)) - m->d_out * w_out;
        slope[0] = m->k_in * w_in;
        slope[1] = -(m->k_out * w_out);
    }
    c0[0] = c[0];
    c0[1] = c[1];
    memcpy(x, x_in, sizeof x);
    /* gearmodel.dynamics.advance: the sub-steps in the contact state of x_k, each state change
     * located from the start of the sub-step it happens in; then the new state's sub-steps. */
    for (;;) {
        state = forced ? seen : contact_state_at(&m->law, x);
        forced = 0;
        p = propagator(m, cache, state);
        if (p == NULL) {
            snprintf(msg, msg_len, "the propagator for the internal step %.17g s could not be computed", h);
            return 1;
        }
        if (m->shaft) {   /* the constant inputs at the start of sub-step k, t_n + k h */
            const double tk = (double)k * h;
            c[0] = c0[0] + tk * slope[0];
            c[1] = c0[1] + tk * slope[1];
        }
        /* The work buffer of x_k: init @ [x_k, 0, 0, T1, T2, 0] at the rows STEP_ROWS. Rows
         * 0..11 of init are unit rows (x_k itself); the output rows' sums skip the buffer's
         * zero entries (the same sums). */
        memset(work, 0, sizeof work);
        memcpy(work, x, sizeof(double) * NMOV);
        for (i = NMOV; i < NROW_USED; i++) {
            const double *row = p->init + STEP_ROWS[i] * NBUF;
            double acc = 0.0;
            for (j = 0; j < NX; j++) acc += row[j] * x[j];
            work[i] = (acc + row[B_C] * c[0]) + row[B_C + 1] * c[1];
            if (m->shaft) work[i] += p->init_slope[i] * slope[0] + p->init_slope[NROW + i] * slope[1];
        }
        /* The constant inputs' share of every product, once per run of sub-steps. */
        for (i = 0; i < NROW; i++) bias[i] = p->bias_rows[i] * c[0] + p->bias_rows[NROW + i] * c[1];
        if (m->shaft)
            for (i = 0; i < NROW; i++) {
                bias[i] += p->slope_rows[i] * slope[0] + p->slope_rows[NROW + i] * slope[1];
                dbias[i] = p->bias_rows[i] * (h * slope[0]) + p->bias_rows[NROW + i] * (h * slope[1]);
            }
        {
            long done = m->shaft ? substeps_sloped(m, p, state, n - k, bias, dbias, work, prev, &event, &seen)
                                 : substeps(m, p, state, n - k, bias, work, prev, &event, &seen);
            k += done;
            memcpy(x, work, sizeof(double) * NMOV);
            if (event == 0) break;
            if (event == 2 && done == 0) {
                /* x_k's classification and the stepper's check of it disagree (a force within
                 * round-off of zero): continue in the state the check saw */
                forced = 1;
                continue;
            }
        }
        if (event == 2) memcpy(x, prev, sizeof prev);   /* redo the sub-step into x_k from x_{k-1} */
        else k++;                                      /* the sub-step from x_k */
        memcpy(c_k, c, sizeof c_k);
        if (m->shaft) {   /* the constant inputs at the start of that sub-step, t_n + (k - 1) h */
            const double tk = (double)(k - 1) * h;
            c_k[0] = c0[0] + tk * slope[0];
            c_k[1] = c0[1] + tk * slope[1];
        }
        if (contact_located_substep(&m->law, ladder_piece, &lc, c_k, m->shaft ? slope : NULL, h, x, NULL) != 0) {
            snprintf(msg, msg_len, "the propagators of the contact-change ladder for the internal step %.17g s could "
                     "not be computed", h);
            return 1;
        }
    }
    memcpy(x_out, x, sizeof(double) * NMOV);
    /* x[12] is the age of the far-end inputs with shafts (they are held over the step), else
     * the library's regulator integrator, constant without a regulator */
    x_out[FAR_END_AGE] = m->shaft ? x_in[FAR_END_AGE] + dt : x_in[FAR_END_AGE];
    return 0;
}

/* gearmodel.dynamics.mesh_output_values: F (signed), the DTE, k of the flank in contact (in
 * free flight of the nearer one), the friction power -Q_fric . qdot and the contact state. */
void model_outputs(const Model *m, const double *values, const double *s, double *out) {
    int i, ic;
    double w, wc, k, f, d, ddot, mu, e0, q[3], pos = s[2] / m->pitch;
    (void)values;
    d = m->cb * (s[0] - s[3]) + m->sb * (s[1] - s[4]) + m->cb * (m->t.rb1 * s[2] - m->t.rb2 * s[5]);
    ddot = m->cb * (s[6] - s[9]) + m->sb * (s[7] - s[10]) + m->cb * (m->t.rb1 * s[8] - m->t.rb2 * s[11]);
    mu = m->mu_par * contact_tanh(s[8] / FRICTION_SPEED_SCALE);
    f = contact_force(&m->law, d, ddot, pos, mu, q);
    contact_lookup(&m->law, pos, &i, &w);   /* flank_stiffness: the flank whose contact point is nearer */
    contact_lookup(&m->law, m->coast_offset - pos, &ic, &wc);
    e0 = m->ev[i] + w * m->ed[i];
    if (d - e0 > -0.5 * (m->j_bn + e0 + (m->cev[ic] + wc * m->ced[ic])))
        k = m->kv[i] + w * m->kd[i];
    else
        k = m->ckv[ic] + wc * m->ckd[ic];
    out[VR_Y1] = s[0]; out[VR_Z1] = s[1]; out[VR_THETA1] = s[2];
    out[VR_Y2] = s[3]; out[VR_Z2] = s[4]; out[VR_THETA2] = s[5];
    out[VR_OMEGA1] = s[8]; out[VR_OMEGA2] = s[11];
    out[VR_Y1_DOT] = s[6]; out[VR_Z1_DOT] = s[7]; out[VR_Y2_DOT] = s[9]; out[VR_Z2_DOT] = s[10];
    out[VR_F_MESH] = f;
    out[VR_DTE] = d;
    out[VR_K_MESH] = k;
    out[VR_FRICTION_POWER] = q[1] * s[8] - q[2] * s[11] - q[0] * (m->cb * (s[6] - s[9]) + m->sb * (s[7] - s[10]));
    out[VR_CONTACT_STATE] = (double)contact_state_of(f);
    /* gearmodel.dynamics.shaft_torques with the far ends at their inputs' age: the input
     * shaft's torque on the pinion and the torque the gear delivers to the output shaft */
    out[VR_TAU_IN] = m->shaft_in ? m->k_in * (far_angle(values[VR_PHI_IN], values[VR_W_IN], s[FAR_END_AGE]) - s[2])
                                       + m->d_in * (values[VR_W_IN] - s[8])
                                 : 0.0;
    out[VR_TAU_OUT] = m->shaft_out
                          ? m->k_out * (s[5] - far_angle(values[VR_PHI_OUT], values[VR_W_OUT], s[FAR_END_AGE]))
                                + m->d_out * (s[11] - values[VR_W_OUT])
                          : 0.0;
}

/* Setting any far-end input restarts their common age (the host knows the far ends now); without shafts
 * x[12] is left alone. */
void model_inputs_set(const Model *m, const unsigned int *vr, size_t nvr, double *state) {
    size_t i;
    if (!m->shaft) return;
    for (i = 0; i < nvr; i++)
        if (vr[i] == VR_PHI_IN || vr[i] == VR_W_IN || vr[i] == VR_PHI_OUT || vr[i] == VR_W_OUT) state[FAR_END_AGE] = 0.0;
}
