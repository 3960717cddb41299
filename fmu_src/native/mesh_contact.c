/* The sub-step through a change of contact state (backlash, both flanks) of the
 * HelicalGearPair model unit: the C port of gearmodel.dynamics.stepper._piece_function and
 * _located_substep, in the same order of operations (mesh_contact.h states the law).
 *
 * A sub-step h is taken with the linear part of the contact state at its start; if the
 * state at a stage (t + h/3, t + 2h/3) or at its end differs, it is redone from its start
 * on the dyadic ladder h/2^l (l <= CONTACT_LADDER_LEVELS): bisection to the piece of
 * h/2^CONTACT_LADDER_LEVELS in which the state changes, that piece taken across, and the
 * rest of the sub-step in aligned dyadic pieces with the new state's linear part. At most
 * CONTACT_MAX_EVENTS changes and CONTACT_MAX_TRIALS trial pieces are located per sub-step
 * (chattering and grazing bounded); beyond, pieces are taken with the state at their start.
 * Each piece is the third-order exponential Runge-Kutta step of Hochbruck & Ostermann
 * (SIAM J. Numer. Anal. 43 (2005) 1069-1090; c = 0, 1/3, 2/3) in its textbook form; with the
 * constant inputs T1, T2 affine over the sub-step (the gear pair's shafts), a piece takes them at
 * its start and their slope exactly (an input a + b tau over a step s adds g0 a + s g1 b).
 * Deterministic: the same sequence of operations for the same inputs. */
#include <string.h>

#include "mesh_contact.h"

/* out = A v for A (rows x cols, row-major), each row summed from the left. */
static void mat_vec(const double *a, int rows, int cols, const double *v, double *out) {
    int i, j;
    for (i = 0; i < rows; i++) {
        double s = 0.0;
        for (j = 0; j < cols; j++) s += a[i * cols + j] * v[j];
        out[i] = s;
    }
}

void contact_piece_init(ContactPiece *p, int state, int nu, const double *phi, const double *g0, const double *g1,
                        const double *phi_s2, const double *g0_s2, const double *phi_s3, const double *g0_s3,
                        const double *g1_s3, const double *g1_s2, double h) {
    int i, j;
    p->state = state;
    p->sloped = g1_s2 != NULL;
    memcpy(p->phi, phi, sizeof p->phi);
    memcpy(p->phi2, phi_s2, sizeof p->phi2);
    memcpy(p->phi3, phi_s3, sizeof p->phi3);
    for (i = 0; i < CONTACT_NX; i++) {
        for (j = 0; j < CONTACT_NU; j++) {
            p->a2u[i * CONTACT_NU + j] = g0_s2[i * nu + j];
            p->a3u[i * CONTACT_NU + j] = g0_s3[i * nu + j] - 2.0 * g1_s3[i * nu + j];
            p->a3u2[i * CONTACT_NU + j] = 2.0 * g1_s3[i * nu + j];
            p->a1u[i * CONTACT_NU + j] = g0[i * nu + j] - 1.5 * g1[i * nu + j];
            p->a1u3[i * CONTACT_NU + j] = 1.5 * g1[i * nu + j];
        }
        for (j = 0; j < CONTACT_NC; j++) {
            p->a2c[i * CONTACT_NC + j] = g0_s2[i * nu + CONTACT_NU + j];
            p->a3c[i * CONTACT_NC + j] = g0_s3[i * nu + CONTACT_NU + j];
            p->a1c[i * CONTACT_NC + j] = g0[i * nu + CONTACT_NU + j];
        }
        for (j = 0; j < CONTACT_NS && g1_s2 != NULL; j++) {
            p->a2s[i * CONTACT_NS + j] = (h / 3.0) * g1_s2[i * nu + CONTACT_NU + j];
            p->a3s[i * CONTACT_NS + j] = (2.0 * h / 3.0) * g1_s3[i * nu + CONTACT_NU + j];
            p->a1s[i * CONTACT_NS + j] = h * g1[i * nu + CONTACT_NU + j];
        }
    }
}

/* The inputs u (4) of contact state `state` at the full state x, and the state there. */
static int inputs_at(const ContactLaw *law, int state, const double *x, double *u) {
    double y[4];
    int j;
    y[0] = y[1] = 0.0;
    for (j = 0; j < 6; j++) y[0] += law->g[j] * x[j];
    for (j = 0; j < 6; j++) y[1] += law->g[j] * x[6 + j];
    y[2] = x[2];
    y[3] = x[8];
    return contact_state_of(contact_inputs(law, state, y[0], y[1], y[2], y[3], u));
}

int contact_state_at(const ContactLaw *law, const double *x) {
    double u[CONTACT_NU];
    return inputs_at(law, CONTACT_DRIVE, x, u);
}

/* z = ((a + b) + c) [+ d] elementwise over the 13 states (numpy's sum of the products). */
static void sum3(const double *a, const double *b, const double *c, double *z) {
    int i;
    for (i = 0; i < CONTACT_NX; i++) z[i] = (a[i] + b[i]) + c[i];
}

static void sum4(const double *a, const double *b, const double *c, const double *d, double *z) {
    int i;
    for (i = 0; i < CONTACT_NX; i++) z[i] = ((a[i] + b[i]) + c[i]) + d[i];
}

/* z += the slope term s b of one line of a sloped piece (s: a2s, a3s or a1s). */
static void add_slope(const double *s, const double *slope, double *z) {
    double t[CONTACT_NX];
    int i;
    mat_vec(s, CONTACT_NX, CONTACT_NS, slope, t);
    for (i = 0; i < CONTACT_NX; i++) z[i] += t[i];
}

/* One ExpRK3 piece from x into x1 in the piece's contact state, the constant inputs c at its
 * start and with their slopes (NULL: constant); returns whether the state at stage 2, stage 3
 * or the end differs from it, and the state at the end in *zone_end. */
static int piece_step(const ContactLaw *law, const ContactPiece *p, const double *c, const double *slope,
                      const double *x, double *x1, int *zone_end) {
    double un[CONTACT_NU], u2[CONTACT_NU], u3[CONTACT_NU], u1[CONTACT_NU];
    double a[CONTACT_NX], b[CONTACT_NX], e[CONTACT_NX], d[CONTACT_NX], x2[CONTACT_NX], x3[CONTACT_NX];
    int st = p->state, z2, z3, z1;
    (void)inputs_at(law, st, x, un);
    mat_vec(p->phi2, CONTACT_NX, CONTACT_NX, x, a);
    mat_vec(p->a2u, CONTACT_NX, CONTACT_NU, un, b);
    mat_vec(p->a2c, CONTACT_NX, CONTACT_NC, c, e);
    sum3(a, b, e, x2);
    if (slope != NULL) add_slope(p->a2s, slope, x2);
    z2 = inputs_at(law, st, x2, u2);
    mat_vec(p->phi3, CONTACT_NX, CONTACT_NX, x, a);
    mat_vec(p->a3u, CONTACT_NX, CONTACT_NU, un, b);
    mat_vec(p->a3u2, CONTACT_NX, CONTACT_NU, u2, d);
    mat_vec(p->a3c, CONTACT_NX, CONTACT_NC, c, e);
    sum4(a, b, d, e, x3);
    if (slope != NULL) add_slope(p->a3s, slope, x3);
    z3 = inputs_at(law, st, x3, u3);
    mat_vec(p->phi, CONTACT_NX, CONTACT_NX, x, a);
    mat_vec(p->a1u, CONTACT_NX, CONTACT_NU, un, b);
    mat_vec(p->a1u3, CONTACT_NX, CONTACT_NU, u3, d);
    mat_vec(p->a1c, CONTACT_NX, CONTACT_NC, c, e);
    sum4(a, b, d, e, x1);
    if (slope != NULL) add_slope(p->a1s, slope, x1);
    z1 = inputs_at(law, st, x1, u1);
    *zone_end = z1;
    return z2 != st || z3 != st || z1 != st;
}

/* Count of trailing zero bits of pos > 0: the level of the largest aligned piece from pos. */
static int trailing_zeros(long pos) {
    int k = 0;
    while (!(pos & 1L)) {
        pos >>= 1;
        k++;
    }
    return k;
}

int contact_located_substep(const ContactLaw *law, ContactLadder ladder, void *ctx, const double *c,
                            const double *slope, double h, double *x, long *events) {
    const long total = 1L << CONTACT_LADDER_LEVELS;
    double x_new[CONTACT_NX], c_at[CONTACT_NC];
    long pos = 0;
    int lev = 0, n_events = 0, trials = 0, state = contact_state_at(law, x), j;
    memcpy(c_at, c, sizeof c_at);
    while (pos < total) {
        const ContactPiece *p = ladder(ctx, state, lev);
        int changed, zone;
        if (p == NULL || (slope != NULL && !p->sloped)) return 1;
        if (slope != NULL) {   /* the inputs at the piece's start tau0 = pos h / 2^L (h / 2^L exact) */
            const double tau0 = (double)pos * (h / (double)total);
            for (j = 0; j < CONTACT_NS; j++) c_at[j] = c[j] + tau0 * slope[j];
        }
        changed = piece_step(law, p, c_at, slope, x, x_new, &zone);
        trials++;
        if (changed && lev < CONTACT_LADDER_LEVELS && n_events < CONTACT_MAX_EVENTS && trials < CONTACT_MAX_TRIALS) {
            lev++;   /* bisect: the state changes within this piece */
            continue;
        }
        memcpy(x, x_new, sizeof x_new);
        pos += total >> lev;
        if (zone != state) {
            n_events++;
            state = zone;
        }
        if (pos < total) lev = CONTACT_LADDER_LEVELS - trailing_zeros(pos);
    }
    if (events != NULL) *events += n_events;
    return 0;
}
