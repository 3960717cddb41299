/* Small dense linear algebra for the native model units.
 *
 * dense_expm follows the numpy reference gearmodel.dynamics.expm step for step (same
 * scaling rule, same Pade coefficients, same order of operations), so that the native
 * and the numpy propagators agree to round-off.
 *
 * References: N. J. Higham, "The scaling and squaring method for the matrix
 * exponential revisited", SIAM J. Matrix Anal. Appl. 26 (2005) 1179-1193 (theta_6 = 0.54,
 * scaling to ||A/2^s||_1 <= 0.5); G. H. Golub, C. F. Van Loan, Matrix Computations,
 * 4th ed., Johns Hopkins 2013, sections 3.4 (partial pivoting) and 8.5 (cyclic Jacobi);
 * C. F. Van Loan, "Computing integrals involving the matrix exponential", IEEE Trans. Autom.
 * Control 23 (1978) 395-404 (the phi blocks of dense_phi_blocks). dense_balance follows
 * gearmodel.dynamics.propagator._make_propagator's scaling step for step. */
#include "dense.h"

#include <math.h>
#include <string.h>

static const double PADE6[7] = {1.0, 1.0 / 2, 5.0 / 44, 1.0 / 66, 1.0 / 792, 1.0 / 15840, 1.0 / 665280};

/* Each c[i][j] is 0 + a[i][0] b[0][j] + a[i][1] b[1][j] + ..., summed from the left; the loop
 * runs over k outside j, so that a row of c is formed as independent sums over its columns
 * (the same roundings in the same order, without one long chain per element). Static, so
 * that its clones' dispatcher is not exported. */
DENSE_HOT_CLONES
static void matmul_rows(int n, int m, int p, const double *restrict a, const double *restrict b, double *restrict c) {
    int i, j, k;
    for (i = 0; i < n; i++) {
        double *restrict ci = c + i * p;
        for (j = 0; j < p; j++) ci[j] = 0.0;
        for (k = 0; k < m; k++) {
            const double aik = a[i * m + k], *restrict bk = b + k * p;
            for (j = 0; j < p; j++) ci[j] += aik * bk[j];
        }
    }
}

void dense_matmul(int n, int m, int p, const double *restrict a, const double *restrict b, double *restrict c) {
    matmul_rows(n, m, p, a, b, c);
}

/* dense_solve without the size limit (the callers' arrays hold n x n and n x m). */
DENSE_HOT_CLONES
static int solve_any(int n, double *a, int m, double *b) {
    int i, j, k;
    for (k = 0; k < n; k++) {
        int piv = k;
        double best = fabs(a[k * n + k]);
        for (i = k + 1; i < n; i++)
            if (fabs(a[i * n + k]) > best) {
                best = fabs(a[i * n + k]);
                piv = i;
            }
        if (!(best > 0.0)) return 1;
        if (piv != k) {
            for (j = 0; j < n; j++) {
                double t = a[k * n + j];
                a[k * n + j] = a[piv * n + j];
                a[piv * n + j] = t;
            }
            for (j = 0; j < m; j++) {
                double t = b[k * m + j];
                b[k * m + j] = b[piv * m + j];
                b[piv * m + j] = t;
            }
        }
        for (i = k + 1; i < n; i++) {
            double f = a[i * n + k] / a[k * n + k];
            if (f == 0.0) continue;
            for (j = k; j < n; j++) a[i * n + j] -= f * a[k * n + j];
            for (j = 0; j < m; j++) b[i * m + j] -= f * b[k * m + j];
        }
    }
    /* back substitution: b[k][j] - a[k][k+1] b[k+1][j] - ... in that order, by rows of b */
    for (k = n - 1; k >= 0; k--) {
        double *bk = b + k * m;
        for (i = k + 1; i < n; i++) {
            const double aki = a[k * n + i], *bi = b + i * m;
            for (j = 0; j < m; j++) bk[j] -= aki * bi[j];
        }
        for (j = 0; j < m; j++) bk[j] = bk[j] / a[k * n + k];
    }
    return 0;
}

int dense_solve(int n, double *a, int m, double *b) {
    if (n < 1 || n > DENSE_MAX || m < 1 || m > DENSE_MAX) return 1;
    return solve_any(n, a, m, b);
}

int dense_expm(int n, const double *a, double *out) {
    double work[DENSE_EXPM_WORK(DENSE_MAX)];
    if (n < 1 || n > DENSE_MAX) return 1;
    return dense_expm_work(n, a, out, work);
}

int dense_expm_work(int n, const double *a, double *out, double *work) {
    double *x, *xp, *t, *p, *u, *q, nrm = 0.0, scale;
    int i, j, s = 0, nn = n * n;
    if (n < 1) return 1;
    x = work, xp = x + nn, t = xp + nn, p = t + nn, u = p + nn, q = u + nn;
    for (j = 0; j < n; j++) {
        double col = 0.0;
        for (i = 0; i < n; i++) col += fabs(a[i * n + j]);
        if (col > nrm) nrm = col;
    }
    if (!isfinite(nrm)) return 1;
    if (nrm > 0.5) s = (int)ceil(log2(nrm / 0.5));
    if (s < 0) s = 0;
    if (s > 1000) return 1;
    scale = pow(2.0, (double)s);
    for (i = 0; i < nn; i++) x[i] = a[i] / scale;
    memset(p, 0, sizeof(double) * (size_t)nn);
    memset(u, 0, sizeof(double) * (size_t)nn);
    memset(xp, 0, sizeof(double) * (size_t)nn);
    for (i = 0; i < n; i++) {
        p[i * n + i] = PADE6[0];
        xp[i * n + i] = 1.0;
    }
    for (j = 1; j <= 6; j++) {
        dense_matmul(n, n, n, xp, x, t);
        memcpy(xp, t, sizeof(double) * (size_t)nn);
        for (i = 0; i < nn; i++) {
            if (j % 2) u[i] = u[i] + PADE6[j] * xp[i];
            else p[i] = p[i] + PADE6[j] * xp[i];
        }
    }
    for (i = 0; i < nn; i++) {
        q[i] = p[i] - u[i];   /* denominator */
        out[i] = p[i] + u[i]; /* numerator, overwritten by the solution */
    }
    if (solve_any(n, q, n, out) != 0) return 1;
    for (j = 0; j < s; j++) {
        dense_matmul(n, n, n, out, out, t);
        memcpy(out, t, sizeof(double) * (size_t)nn);
    }
    return 0;
}

double dense_sym_max_eigenvalue(int n, const double *a) {
    double m[DENSE_MAX * DENSE_MAX], best;
    int i, j, k, sweep;
    if (n < 1 || n > DENSE_MAX) return NAN;
    memcpy(m, a, sizeof(double) * (size_t)(n * n));
    for (sweep = 0; sweep < 100; sweep++) {
        double off = 0.0, diag = 0.0;
        for (i = 0; i < n; i++) {
            diag += m[i * n + i] * m[i * n + i];
            for (j = i + 1; j < n; j++) off += m[i * n + j] * m[i * n + j];
        }
        if (off <= 1e-30 * diag || off == 0.0) break;
        for (i = 0; i < n; i++)
            for (j = i + 1; j < n; j++) {
                double apq = m[i * n + j], theta, tt, c, s;
                if (apq == 0.0) continue;
                theta = (m[j * n + j] - m[i * n + i]) / (2.0 * apq);
                tt = (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
                c = 1.0 / sqrt(tt * tt + 1.0);
                s = tt * c;
                for (k = 0; k < n; k++) {   /* columns i, j */
                    double mki = m[k * n + i], mkj = m[k * n + j];
                    m[k * n + i] = c * mki - s * mkj;
                    m[k * n + j] = s * mki + c * mkj;
                }
                for (k = 0; k < n; k++) {   /* rows i, j */
                    double mik = m[i * n + k], mjk = m[j * n + k];
                    m[i * n + k] = c * mik - s * mjk;
                    m[j * n + k] = s * mik + c * mjk;
                }
            }
    }
    best = m[0];
    for (i = 1; i < n; i++)
        if (m[i * n + i] > best) best = m[i * n + i];
    return best;
}

void dense_balance(int nx, int nb, const double *a, const double *b, const double *dsc, double h, double *as,
                   double *bs, double *ssc) {
    double na = 0.0;
    int i, j;
    for (i = 0; i < nx; i++) {
        for (j = 0; j < nx; j++) as[i * nx + j] = a[i * nx + j] * dsc[j] / dsc[i];
        for (j = 0; j < nb; j++) bs[i * nb + j] = b[i * nb + j] / dsc[i];
    }
    for (j = 0; j < nx; j++) {
        double col = 0.0;
        for (i = 0; i < nx; i++) col += fabs(as[i * nx + j] * h);
        if (col > na) na = col;
    }
    if (na < 1e-300) na = 1e-300;
    for (j = 0; j < nb; j++) {
        double cn = 0.0;
        for (i = 0; i < nx; i++) cn += fabs(bs[i * nb + j] * h);
        ssc[j] = cn > 0 ? na / cn : 1.0;
        for (i = 0; i < nx; i++) bs[i * nb + j] = bs[i * nb + j] * ssc[j];
    }
}

int dense_phi_blocks(int nx, int nb, const double *as, const double *bs, double h, int levels, double *work,
                     double *e, double *e0, double *e1) {
    int n = nx + levels * nb, i, j;
    double *big = work, *ex = big + n * n;
    if (levels < 1 || levels > 2) return 1;   /* DENSE_PHI_WORK holds 2 levels; e0 needs 1 */
    memset(big, 0, sizeof(double) * (size_t)(n * n));
    for (i = 0; i < nx; i++) {
        for (j = 0; j < nx; j++) big[i * n + j] = as[i * nx + j] * h;
        for (j = 0; j < nb; j++) big[i * n + nx + j] = bs[i * nb + j] * h;
    }
    for (i = 1; i < levels; i++)
        for (j = 0; j < nb; j++) big[(nx + (i - 1) * nb + j) * n + nx + i * nb + j] = 1.0;
    if (dense_expm_work(n, big, ex, ex + n * n) != 0) return 1;
    for (i = 0; i < nx; i++) {
        for (j = 0; j < nx; j++) e[i * nx + j] = ex[i * n + j];
        for (j = 0; j < nb; j++) e0[i * nb + j] = ex[i * n + nx + j];
        if (levels > 1)
            for (j = 0; j < nb; j++) e1[i * nb + j] = ex[i * n + nx + nb + j];
    }
    return 0;
}

int dense_exprk3(int nx, int nb, const double *a, const double *b, const double *dsc, double h, double *work,
                 const DenseExpRK3 *out) {
    double *as = work, *bs = as + nx * nx, *ssc = bs + nx * nb;
    double *e = ssc + nb, *e0 = e + nx * nx, *e1 = e0 + nx * nb, *e2 = e1 + nx * nb, *e20 = e2 + nx * nx;
    double *e3 = e20 + nx * nb, *e30 = e3 + nx * nx, *e31 = e30 + nx * nb, *phi_work = e31 + nx * nb;
    int i, j;
    dense_balance(nx, nb, a, b, dsc, h, as, bs, ssc);
    if (dense_phi_blocks(nx, nb, as, bs, h, 2, phi_work, e, e0, e1)
        || dense_phi_blocks(nx, nb, as, bs, h / 3.0, 1, phi_work, e2, e20, NULL)
        || dense_phi_blocks(nx, nb, as, bs, 2.0 * h / 3.0, 2, phi_work, e3, e30, e31))
        return 1;
    for (i = 0; i < nx; i++) {
        for (j = 0; j < nx; j++) {
            double sx = dsc[i] / dsc[j];
            out->phi[i * nx + j] = e[i * nx + j] * sx;
            out->phi_s2[i * nx + j] = e2[i * nx + j] * sx;
            out->phi_s3[i * nx + j] = e3[i * nx + j] * sx;
        }
        for (j = 0; j < nb; j++) {
            double su = dsc[i] / ssc[j];
            out->g0[i * nb + j] = e0[i * nb + j] * su;
            out->g1[i * nb + j] = e1[i * nb + j] * su;
            out->g0_s2[i * nb + j] = e20[i * nb + j] * su;
            out->g0_s3[i * nb + j] = e30[i * nb + j] * su;
            out->g1_s3[i * nb + j] = e31[i * nb + j] * su;
        }
    }
    return 0;
}
