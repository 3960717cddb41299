/* The mesh law with backlash and both flanks, and the sub-step through a change of contact
 * state, for the HelicalGearPair model unit (helical_gear_pair.c).
 *
 * The C port of gearmodel.dynamics.mesh_law (mesh_law_scalar) and of the stepper's
 * located sub-step (gearmodel.dynamics.stepper._located_substep), in the same order of
 * operations. With d = delta - e the approach along the tooth normal (here e = 0: the FMU
 * has no tooth error), j_bn the normal backlash (ISO/TR 10064-2: j_bn = j_wt cos
 * alpha_wt cos beta_b) and e_0(phi), e_0,c(phi_c) the table's no-load transmission errors
 * of the modified flanks (0 for perfect flanks):
 *
 *     drive flank   d > e_0:                   F = k_e(phi) (d - e_0) + c_m d_dot,            F := 0 if F < 0
 *     free flight   -j_bn - e_0,c <= d <= e_0: F = 0
 *     coast flank   d < -j_bn - e_0,c:         F = k_c(phi_c) (d + j_bn + e_0,c) + c_m d_dot, F := 0 if F > 0
 *
 * written, as in the library, in d - e_0 and the gap j_bn + e_0 + e_0,c to the coast flank.
 *
 * with the friction terms mu' F (fric_n, fric_l1, fric_l2) of the flank in contact, the
 * drive rows at phi = theta1 / pitch and the coast rows at phi_c = phi_c0 - theta1 / pitch
 * (both mod 1, linear between the table points), mu' = mu tanh(theta1_dot / omega_f). The
 * contact state is sign(F): drive 1, free 0, coast -1 (the single-line backlash model of
 * Kahraman & Singh, J. Sound Vib. 146 (1991) 135-156; docs/theory-dynamics.md).
 *
 * Each contact state has its own linear part in the exponential integrator (drive: k0 and
 * c_m; free: no mesh spring or damper; coast: k0_coast and c_m). A sub-step whose stages or
 * end change state is redone on the dyadic ladder h/2^l (l <= CONTACT_LADDER_LEVELS) by
 * bisection (contact_located_substep). */
#ifndef GEARMODEL_MESH_CONTACT_H
#define GEARMODEL_MESH_CONTACT_H

#include <math.h>

/* The ladder depth (h / 1024), the most state changes located per sub-step and the most
 * trial pieces per sub-step (gearmodel.dynamics.propagator.LADDER_LEVELS,
 * gearmodel.dynamics.stepper.MAX_EVENTS, MAX_TRIALS). */
#define CONTACT_LADDER_LEVELS 10
#define CONTACT_MAX_EVENTS 8
#define CONTACT_MAX_TRIALS (CONTACT_MAX_EVENTS * (2 * CONTACT_LADDER_LEVELS + 2))
/* State and its parts: x (13: q, qdot, the regulator's integrator), the four varying inputs
 * (r, mu' F fric_n, mu' F fric_l1, mu' F fric_l2) and the three constant ones (T1, T2, w2). */
#define CONTACT_NX 13
#define CONTACT_NU 4
#define CONTACT_NC 3
/* The constant inputs that may vary affinely over a sub-step, a + b tau: T1 and T2 (the
 * effective torques of the shafts' far ends, helical_gear_pair.c). */
#define CONTACT_NS 2

enum { CONTACT_COAST = -1, CONTACT_FREE = 0, CONTACT_DRIVE = 1 };

#if defined(__GNUC__)
#define CONTACT_INLINE static inline __attribute__((always_inline))
#else
#define CONTACT_INLINE static inline
#endif

/* The mesh law of one prepared parameter set (pointers into the model unit's rows). */
typedef struct {
    int n;                  /* phases of the table */
    int uniform, pow2;      /* uniform grid; uniform with n a power of two */
    double ph0;             /* the first phase */
    const double *phase;    /* the grid (non-uniform lookup) */
    /* the rows at mu, 8 per phase interval: k, dk, fric_n, d, fric_l1, d, fric_l2, d
     * (values and forward differences); drive rows over phi, coast rows over phi_c */
    const double *seg, *seg_coast;
    /* the no-load errors at mu, 2 per phase interval (value, forward difference), of the drive
     * and the coast flanks; NULL when both rows are 0 (perfect flanks: the law subtracts nothing) */
    const double *seg_e0, *seg_e0_coast;
    double c_mesh, j_bn, coast_offset, mu, inv_pitch, inv_friction_speed;
    double k0[3], cm[3];    /* the linear part's mesh spring and damper, index state + 1 */
    double g[6];            /* delta = g . q */
} ContactLaw;

/* Python's a % 1.0, in [0, 1]: a - floor(a) (one rounding of the exact value, as Python's). */
CONTACT_INLINE double contact_mod1(double a) {
    double f;
    if (!(fabs(a) < 4.5e15)) return a - floor(a);   /* beyond the exact range of the cast */
    f = (double)(long long)a;                        /* truncation; floor for a >= 0 */
    if (f > a) f -= 1.0;
    return a - f;
}

/* tanh, with the saturated range written out: libm's tanh is exactly +-1 there. */
CONTACT_INLINE double contact_tanh(double x) { return x > 22.0 ? 1.0 : x < -22.0 ? -1.0 : tanh(x); }

/* Interval and weight of mesh position pos (any real; periodic) on the phase grid
 * (gearmodel.dynamics.mesh_law.phase_interval). */
CONTACT_INLINE void contact_lookup(const ContactLaw *c, double pos, int *idx, double *wt) {
    int n = c->n, i;
    if (c->pow2) {
        /* n = 2^k: y = (pos - ph0) n is exact, and its integer and fractional parts give the
         * same index and weight as Python's ((pos - ph0) % 1.0) * n */
        double y = (pos - c->ph0) * n;
        long long iy;
        if (!(fabs(y) < 4.5e15)) y = 0.0;   /* NaN or huge: a diverging step, refused later */
        iy = (long long)y;
        if ((double)iy > y) iy -= 1;
        *idx = (int)(iy & (long long)(n - 1));
        *wt = y - (double)iy;
    } else if (c->uniform) {
        double v = contact_mod1(pos - c->ph0) * n;
        if (!(v >= 0.0)) v = 0.0;   /* NaN (a diverging step): any valid index, refused later */
        i = (int)v;
        if (i >= n) i = n - 1;
        *idx = i;
        *wt = v - i;
    } else {
        double ph = contact_mod1(pos), hi, lo;
        int a = 0, b = n;   /* number of grid points <= ph */
        if (!(ph >= 0.0)) ph = 0.0;
        while (a < b) {
            int mid = (a + b) / 2;
            if (c->phase[mid] <= ph) a = mid + 1;
            else b = mid;
        }
        i = a - 1;
        if (i < 0) {
            lo = c->phase[n - 1] - 1.0;
            hi = c->phase[0];
            *idx = n - 1;
            *wt = (ph - lo) / (hi - lo);
        } else {
            hi = i + 1 < n ? c->phase[i + 1] : c->phase[0] + 1.0;
            *idx = i;
            *wt = (ph - c->phase[i]) / (hi - c->phase[i]);
        }
    }
}

/* The mesh law: F [N] at approach d [m], rate dd [m/s], mesh position pos = theta1 / pitch
 * and signed friction coefficient mu; q = (mu F fric_n, mu F fric_l1, mu F fric_l2) of the
 * flank in contact (gearmodel.dynamics.mesh_law.mesh_law_scalar, contact_loss=True). */
CONTACT_INLINE double contact_force(const ContactLaw *c, double d, double dd, double pos, double mu, double *q) {
    int i = 0;
    double w = 0.0, f, mf, e0 = 0.0, jn = c->j_bn;
    const double *sg;
    if (c->seg_e0 != NULL) {                         /* modified flanks: the approach net of e_0 */
        contact_lookup(c, pos, &i, &w);
        e0 = c->seg_e0[2 * i] + w * c->seg_e0[2 * i + 1];
        d = d - e0;
    }
    if (d > 0.0) {                                   /* drive flank */
        if (c->seg_e0 == NULL) contact_lookup(c, pos, &i, &w);
        sg = c->seg + 8 * i;
        f = (sg[0] + w * sg[1]) * d + c->c_mesh * dd;
        if (!(f < 0.0)) {                            /* (F < 0: the teeth would pull, contact lost) */
            mf = mu * f;
            q[0] = mf * (sg[2] + w * sg[3]);
            q[1] = mf * (sg[4] + w * sg[5]);
            q[2] = mf * (sg[6] + w * sg[7]);
            return f;
        }
    } else {
        if (c->seg_e0 != NULL) {                     /* the gap to the coast flank at d = 0 */
            contact_lookup(c, c->coast_offset - pos, &i, &w);
            jn = c->j_bn + e0 + (c->seg_e0_coast[2 * i] + w * c->seg_e0_coast[2 * i + 1]);
        }
        if (d < -jn) {                               /* coast flank */
            if (c->seg_e0 == NULL) contact_lookup(c, c->coast_offset - pos, &i, &w);
            sg = c->seg_coast + 8 * i;
            f = (sg[0] + w * sg[1]) * (d + jn) + c->c_mesh * dd;
            if (!(f > 0.0)) {
                mf = mu * f;
                q[0] = mf * (sg[2] + w * sg[3]);
                q[1] = mf * (sg[4] + w * sg[5]);
                q[2] = mf * (sg[6] + w * sg[7]);
                return f;
            }
        }
    }
    q[0] = q[1] = q[2] = 0.0;                        /* free flight, or contact lost */
    return 0.0;
}

/* The contact state of mesh force f: its sign. */
CONTACT_INLINE int contact_state_of(double f) { return (f > 0.0) - (f < 0.0); }

/* The varying inputs u (4) of contact state `state` at (delta, delta_dot, theta1,
 * theta1_dot): r = F - k0_s delta - c_s delta_dot and the friction terms
 * (gearmodel.dynamics.mesh_law.make_mesh_inputs); returns F. */
CONTACT_INLINE double contact_inputs(const ContactLaw *c, int state, double delta, double ddot, double th, double thd,
                                     double *u) {
    double f = contact_force(c, delta, ddot, th * c->inv_pitch, c->mu * contact_tanh(thd * c->inv_friction_speed), u + 1);
    u[0] = f - c->k0[state + 1] * delta - c->cm[state + 1] * ddot;
    return f;
}

/* One ExpRK3 step of length h/2^l in one contact state, in the textbook form of
 * gearmodel.dynamics.stepper._piece_function (the stages' matrices of the state's linear
 * part; row-major, 13 rows): X2 = phi2 x + a2u u_n + a2c c, X3 = phi3 x + a3u u_n +
 * a3u2 u_2 + a3c c, x_{n+1} = phi x + a1u u_n + a1u3 u_3 + a1c c. With constant inputs
 * affine over the piece, c + b tau (b: the slopes of T1, T2), each line adds the exact
 * response to b tau: int_0^s exp(A (s - tau)) tau dtau B = s g1(s), s the line's step
 * (g1(s) = s phi_2(A s) B): a2s b, a3s b and a1s b, a2s = (h/3) g1_s2, a3s = (2h/3) g1_s3,
 * a1s = h g1 on the columns of T1 and T2 (`sloped` 0: none formed). */
typedef struct {
    int state, sloped;
    double phi[CONTACT_NX * CONTACT_NX], phi2[CONTACT_NX * CONTACT_NX], phi3[CONTACT_NX * CONTACT_NX];
    double a2u[CONTACT_NX * CONTACT_NU], a2c[CONTACT_NX * CONTACT_NC];
    double a3u[CONTACT_NX * CONTACT_NU], a3u2[CONTACT_NX * CONTACT_NU], a3c[CONTACT_NX * CONTACT_NC];
    double a1u[CONTACT_NX * CONTACT_NU], a1u3[CONTACT_NX * CONTACT_NU], a1c[CONTACT_NX * CONTACT_NC];
    double a2s[CONTACT_NX * CONTACT_NS], a3s[CONTACT_NX * CONTACT_NS], a1s[CONTACT_NX * CONTACT_NS];
} ContactPiece;

/* The piece of contact state `state` from the propagator blocks of its step h (row-major, 13
 * rows; the g arrays have `nu` >= 7 columns: the four varying inputs, then T1, T2, w2):
 * phi = exp(A h), g0 = h phi_1(A h) B, g1 = h phi_2(A h) B, and the same at h/3 (phi_s2,
 * g0_s2) and 2h/3 (phi_s3, g0_s3, g1_s3); g1_s2 = (h/3) phi_2(A h/3) B forms the slope
 * matrices (NULL: a piece for constant inputs only). */
void contact_piece_init(ContactPiece *p, int state, int nu, const double *phi, const double *g0, const double *g1,
                        const double *phi_s2, const double *g0_s2, const double *phi_s3, const double *g0_s3,
                        const double *g1_s3, const double *g1_s2, double h);

/* The piece of contact state `state` at ladder level `level` (step h / 2^level), or NULL if
 * it cannot be formed; ctx is the caller's (the model unit forms them on first use). */
typedef const ContactPiece *(*ContactLadder)(void *ctx, int state, int level);

/* One internal sub-step h from the full state x (13, overwritten by the result) with the
 * constant inputs c (T1, T2, w2) at its start, the changes of contact state located on the
 * dyadic ladder (gearmodel.dynamics.stepper._located_substep). slope (NULL: none) gives
 * T1, T2 affine over the sub-step, c + slope tau: a piece starting at tau0 takes them at
 * tau0 and their slope exactly (its ladder pieces must be sloped). *events (optional) is
 * increased by the number of located changes. 0 on success; 1 if a piece of the ladder
 * could not be formed. */
int contact_located_substep(const ContactLaw *law, ContactLadder ladder, void *ctx, const double *c,
                            const double *slope, double h, double *x, long *events);

/* The contact state at the full state x (13): the sign of the mesh force there. */
int contact_state_at(const ContactLaw *law, const double *x);

#endif
