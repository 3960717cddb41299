/* HelicalGearPair3D: the 3-D lumped model of a helical gear pair with tooth friction, 6 DOF
 * per gear (native model unit; the FMI glue is fmi2_glue.c).
 *
 * The C port of the library's numpy reference, gearmodel.dynamics3d (prepare,
 * static_equilibrium, advance, outputs and bearing_loads), in the same order of
 * operations. Each gear body has x (normal to the plane of action, the friction
 * direction), y (along the transverse line of action), z (axial), the tilts psi_x, psi_y
 * and the spin theta, on bearings with stiffness and damping per direction and in
 * tilting (or the tilts locked; for a gear off the mid-span of its two bearings the bearing
 * matrices couple x with psi_y and y with psi_x, Parameters3D.bearing_matrices). The mesh is
 * one spring-damper along the tooth normal at
 * the load centre of the contact lines; with g(a) the structure vector for the lever
 * a = rho_c sin(beta_b) - z_c cos(beta_b) of the load centre (rho_c, z_c from the table),
 * delta0 = g(a0) . q and dpsi = psi_x1 - psi_x2:
 *
 *     delta = delta0 + (a - a0) dpsi,   F = k_e delta + c_m delta_dot,
 *     F = 0 if delta <= 0 or F < 0 (contact loss),
 *
 * and the friction mu' F (fric_n, fric_l1, fric_l2, fric_z) along x, about the spin axes and
 * about y, mu' = mu tanh(theta1_dot / omega_f). The integrator is the library's third-order
 * exponential Runge-Kutta scheme (Hochbruck & Ostermann 2005; c = 0, 1/3, 2/3, b2 = 0): the
 * linear part x' = A x + B u + B_c c (masses, bearings, the mean mesh stiffness k0 g0 g0^T
 * and the mesh damping) is propagated exactly by block matrix exponentials (Van Loan 1978)
 * of the balanced system, the six mesh inputs u are evaluated at the three stages from six
 * observed scalars C x. The mesh table (resources/mesh_table_3d.bin, layout in
 * gearmodel/dynamics3d/table_file.py) is read with bounds checks and verified against the
 * SHA-256 compiled into this FMU. docs/theory-3d.md states the equations and signs; the
 * numpy and the C steppers agree to round-off (tests/test_fmu_3d.py).
 *
 * References: A. Kahraman, J. Mech. Des. 116 (1994) 706-712; P. Velex, M. Maatar, J. Sound
 * Vib. 191 (1996) 629-660; P. Velex, V. Cahouet, J. Mech. Des. 122 (2000) 515-522;
 * M. Hochbruck, A. Ostermann, SIAM J. Numer. Anal. 43 (2005) 1069-1090; C. Van Loan, IEEE
 * Trans. Autom. Control 23 (1978) 395-404; N. J. Higham, SIAM J. Matrix Anal. Appl. 26
 * (2005) 1179-1193 (scaling and squaring, [6/6] Pade). */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dense.h"
#include "fmu_config.h"   /* VR_<NAME>: value references from the contract */
#include "model.h"
#include "sha256.h"
#include "unit_support.h"

/* State layout of gearmodel.dynamics3d: q (12), qdot (12), xi (the speed loop's integrator,
 * constant here: the FMU's load is the input T2). Per gear x, y, z, psi_x, psi_y, theta. */
enum { NDOF = 12, NX = 25, NU = 6, NC = 3, NB = NU + NC, NOBS = 6 };
enum { X1 = 0, Y1, Z1, PX1, PY1, TH1, X2, Y2, Z2, PX2, PY2, TH2 };
/* Rows multiplying x_n in one product (phi, then the two stages' C phi_s), column-major. */
enum { R_PHI = 0, R_S2 = NX, R_S3 = NX + NOBS, NSX = NX + 2 * NOBS, NSX_PAD = 40 };
#define N_CACHE 4
#define TABLE_MAGIC "GMTAB3D2"
#define TABLE_FILE "mesh_table_3d.bin"
#define N_SCALARS 7
#define N_GRID 7
#define MAX_PHASE 65536
#define MAX_MU 1024
#define MAX_GRID 4000000u
#define MAX_HEADER_LEN (1ul << 20)   /* the JSON header the Python reader needs (not read here) */
#define SCALARS_AT 20                /* magic, n_phase, n_mu, header_len */
#define PI 3.14159265358979323846
/* gearmodel.dynamics3d.MAX_SUBSTEPS: both backends refuse the same steps. */
#define MAX_SUBSTEPS_3D 200000L

/* Library constants (gearmodel.dynamics3d.Parameters3D defaults, not FMU parameters). */
static const double NOMINAL_SPEED = 31.56e3 / 1000.0;    /* PAPER_POWER / PAPER_TORQUE [rad/s] */
static const double FRICTION_SPEED_SCALE = 0.01;          /* omega_f [rad/s] */
static const double MU_LIMIT = 0.5;

/* The step matrices of one internal step h (gearmodel.dynamics3d.integrator.Step3D), the
 * products' matrices stored by columns (column j at [j * rows]) so that a product sums each
 * row over j = 0, 1, ... in order (the rounding of a row-by-row dot product) while the
 * loop over the rows vectorises. */
typedef struct {
    double h;
    double sx_t[NX * NSX_PAD];     /* [phi; p2x; p3x] */
    double wu_t[NU * NX], wu3_t[NU * NX];
    double wc[NX * NC];            /* row-major, applied once per communication step */
    double p2u_t[NU * NOBS], p3u_t[NU * NOBS], p3u2_t[NU * NOBS];
    double p2c[NOBS * NC], p3c[NOBS * NC];
    double c_t[NX * NOBS];         /* the observation matrix C */
} Step3D;

/* Interleaved per phase interval: value and forward difference of k, lever, fric_n,
 * fric_l1, fric_l2, fric_z (one cache line and a half per lookup). */
enum { SEG = 12 };

struct Model {
    ModelAllocator alloc;
    /* the mesh table */
    int n_phase, n_mu;
    double z1, rb1, rb2, beta_b, path_length, torque_nominal, face_width;
    double *phase, *mu, *grid[N_GRID];   /* grid arrays (n_mu, n_phase) row-major */
    /* prepared for one parameter set */
    double mu_par, c_mesh, omega1;
    int lock_tilt;
    double cb, sb, pitch, ip, k0, a0, f_max, h_max, ph0;
    double mass[NDOF], minv[NDOF], k_b[NDOF], c_b[NDOF], g0[NDOF], free_dof[NDOF];
    double k_bo[NDOF * NDOF], c_bo[NDOF * NDOF];   /* off-diagonal bearing coupling (row-major) */
    int coupled;                                   /* a body sits off its bearings' mid-span */
    double *row[N_GRID + 1];   /* rows at mu (k, rho, z, fn, fl1, fl2, fz), then the lever */
    double *seg;
    Step3D cache[N_CACHE];
    int n_cached, next_slot;
    double last_dt, last_h;
    long last_n;
};

/* Order of the grid arrays in the file (gearmodel.dynamics3d.table3d.GRID_ARRAYS). */
enum { G_K = 0, G_RHO, G_Z, G_FN, G_FL1, G_FL2, G_FZ, G_LEVER };

size_t model_n_states(void) { return NX; }

/* ------------------------------------------------------------------ table file */
static uint32_t le32(const unsigned char *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static int read_table_file(const char *path, const ModelAllocator *al, unsigned char **data, size_t *size, char *msg,
                           size_t len) {
    FILE *f = fopen(path, "rb");
    long n;
    if (f == NULL) return unit_fail(msg, len, "cannot open the mesh table %s", path);
    if (fseek(f, 0, SEEK_END) != 0 || (n = ftell(f)) < 0 || fseek(f, 0, SEEK_SET) != 0) {
        fclose(f);
        return unit_fail(msg, len, "cannot read the size of %s", path);
    }
    /* Bounded before allocating: the largest table the format allows. */
    if ((unsigned long)n > SCALARS_AT + 8ul * (N_SCALARS + MAX_PHASE + MAX_MU + (unsigned long)N_GRID * MAX_GRID)
                           + MAX_HEADER_LEN + SHA256_DIGEST) {
        fclose(f);
        return unit_fail(msg, len, "%s is too large (%ld bytes) to be a 3-D mesh table", path, n);
    }
    *data = (unsigned char *)al->calloc_fn((size_t)n + 1, 1);
    if (*data == NULL) {
        fclose(f);
        return unit_fail(msg, len, "out of memory reading %s", path);
    }
    if (fread(*data, 1, (size_t)n, f) != (size_t)n) {
        fclose(f);
        al->free_fn(*data);
        *data = NULL;
        return unit_fail(msg, len, "cannot read %s", path);
    }
    fclose(f);
    *size = (size_t)n;
    return 0;
}

static int load_table(Model *m, const unsigned char *d, size_t size, char *msg, size_t len) {
    unsigned char digest[SHA256_DIGEST];
    char hex[2 * SHA256_DIGEST + 1];
    size_t np, nm, header_len, expected, i, grid, total;
    double sc[N_SCALARS];
    uint16_t one = 1;
    int g;
    if (*(const unsigned char *)&one != 1)
        return unit_fail(msg, len, "the mesh table format is little-endian; this host is not");
    if (size < SCALARS_AT + SHA256_DIGEST || memcmp(d, TABLE_MAGIC, 8) != 0)
        return unit_fail(msg, len, "%s is not a gearmodel 3-D mesh table (format %s)", TABLE_FILE, TABLE_MAGIC);
    np = le32(d + 8);
    nm = le32(d + 12);
    header_len = le32(d + 16);
    if (np < 2 || np > MAX_PHASE || nm < 1 || nm > MAX_MU || np * nm > MAX_GRID)
        return unit_fail(msg, len, "%s has %lu phases and %lu friction coefficients; allowed: 2..%d and 1..%d",
                         TABLE_FILE, (unsigned long)np, (unsigned long)nm, MAX_PHASE, MAX_MU);
    if (header_len > MAX_HEADER_LEN)
        return unit_fail(msg, len, "%s has a header of %lu bytes; allowed: at most %lu", TABLE_FILE,
                         (unsigned long)header_len, MAX_HEADER_LEN);
    grid = np * nm;
    total = np + nm + N_GRID * grid;
    expected = SCALARS_AT + 8 * (N_SCALARS + total) + header_len + SHA256_DIGEST;
    if (size != expected)
        return unit_fail(msg, len, "%s has %lu bytes, expected %lu (truncated or damaged)", TABLE_FILE,
                         (unsigned long)size, (unsigned long)expected);
    sha256(d, size - SHA256_DIGEST, digest);
    sha256_hex(digest, hex);
    if (memcmp(digest, d + size - SHA256_DIGEST, SHA256_DIGEST) != 0 || strcmp(hex, fmu_resource_sha256) != 0)
        return unit_fail(msg, len, "%s does not match the SHA-256 this FMU was built with (damaged or replaced)",
                         TABLE_FILE);
    memcpy(sc, d + SCALARS_AT, sizeof sc);
    m->n_phase = (int)np;
    m->n_mu = (int)nm;
    m->z1 = sc[0]; m->rb1 = sc[1]; m->rb2 = sc[2]; m->beta_b = sc[3]; m->path_length = sc[4];
    m->torque_nominal = sc[5]; m->face_width = sc[6];
    m->phase = (double *)m->alloc.calloc_fn(total, sizeof(double));
    if (m->phase == NULL) return unit_fail(msg, len, "out of memory for the mesh table");
    memcpy(m->phase, d + SCALARS_AT + sizeof sc, total * sizeof(double));
    m->mu = m->phase + np;
    for (g = 0; g < N_GRID; g++) m->grid[g] = m->mu + nm + (size_t)g * grid;
    for (i = 0; i < total; i++)
        if (!isfinite(m->phase[i])) return unit_fail(msg, len, "%s contains NaN or inf", TABLE_FILE);
    for (i = 0; i < N_SCALARS; i++)
        if (!isfinite(sc[i])) return unit_fail(msg, len, "%s has non-finite gear scalars", TABLE_FILE);
    if (!(m->z1 >= 6 && m->z1 <= 1e4 && m->z1 == floor(m->z1) && m->rb1 > 0 && m->rb2 > 0 && m->beta_b >= 0
          && m->beta_b < PI / 2 && m->path_length > 0 && m->face_width > 0))
        return unit_fail(msg, len, "%s has invalid gear scalars", TABLE_FILE);
    for (i = 0; i < np; i++) {
        if (m->phase[i] < 0 || m->phase[i] >= 1 || (i > 0 && !(m->phase[i] > m->phase[i - 1])))
            return unit_fail(msg, len, "%s: the phase grid must be strictly increasing within [0, 1)", TABLE_FILE);
        /* the model needs a uniform grid (gearmodel.dynamics3d.prepare, atol 1e-12) */
        if (fabs(m->phase[i] - (m->phase[0] + (double)i / (double)np)) > 1e-12)
            return unit_fail(msg, len, "%s: the 3-D model needs a uniform phase grid", TABLE_FILE);
    }
    for (i = 0; i < nm; i++)
        if ((i == 0 && m->mu[0] != 0.0) || (i > 0 && !(m->mu[i] > m->mu[i - 1])))
            return unit_fail(msg, len, "%s: the mu grid must start at 0 and increase strictly", TABLE_FILE);
    for (i = 0; i < grid; i++) {
        if (!(m->grid[G_K][i] > 0))
            return unit_fail(msg, len, "%s: the mesh stiffness must be positive everywhere", TABLE_FILE);
        if (fabs(m->grid[G_Z][i]) > 0.5 * m->face_width * (1 + 1e-12))
            return unit_fail(msg, len, "%s: the load centre must lie within the face width", TABLE_FILE);
    }
    return 0;
}

Model *model_new(const char *resource_dir, const ModelAllocator *alloc, char *msg, size_t msg_len) {
    Model *m;
    char path[4200];
    unsigned char *data = NULL;
    size_t size = 0;
    int bad, g;
    if (resource_dir == NULL) {
        unit_fail(msg, msg_len, "the FMU needs its resources (a file: URI of its resources folder)");
        return NULL;
    }
    if (strlen(resource_dir) + strlen(TABLE_FILE) + 2 > sizeof path) {
        unit_fail(msg, msg_len, "the resource path is too long");
        return NULL;
    }
    snprintf(path, sizeof path, "%s/%s", resource_dir, TABLE_FILE);
    m = (Model *)unit_allocate(alloc, sizeof(Model), "3-D gear pair model", msg, msg_len);
    if (m == NULL) return NULL;
    if (read_table_file(path, &m->alloc, &data, &size, msg, msg_len) != 0) {
        model_free(m);
        return NULL;
    }
    bad = load_table(m, data, size, msg, msg_len);
    m->alloc.free_fn(data);
    if (bad) {
        model_free(m);
        return NULL;
    }
    /* rows at mu (8 of n_phase) and the interleaved segments (SEG per phase) */
    m->row[0] = (double *)m->alloc.calloc_fn((size_t)(N_GRID + 1 + SEG) * (size_t)m->n_phase, sizeof(double));
    if (m->row[0] == NULL) {
        unit_fail(msg, msg_len, "out of memory");
        model_free(m);
        return NULL;
    }
    for (g = 1; g <= N_GRID; g++) m->row[g] = m->row[g - 1] + m->n_phase;
    m->seg = m->row[N_GRID] + m->n_phase;
    return m;
}

void model_free(Model *m) {
    if (m == NULL) return;
    if (m->phase != NULL) m->alloc.free_fn(m->phase);
    if (m->row[0] != NULL) m->alloc.free_fn(m->row[0]);
    m->alloc.free_fn(m);
}

/* ------------------------------------------------------------------ prepare */
/* The row of grid array a at mu (MeshTable3D.rows: searchsorted(side=right) - 1, clipped). */
static void row_at_mu(const Model *m, const double *a, double *v) {
    int i = 0, j, n = m->n_phase;
    double w;
    if (m->n_mu == 1) {
        for (j = 0; j < n; j++) v[j] = a[j];
        return;
    }
    while (i + 1 < m->n_mu && m->mu[i + 1] <= m->mu_par) i++;
    if (i > m->n_mu - 2) i = m->n_mu - 2;
    w = (m->mu_par - m->mu[i]) / (m->mu[i + 1] - m->mu[i]);
    for (j = 0; j < n; j++) v[j] = (1.0 - w) * a[i * n + j] + w * a[(i + 1) * n + j];
}

/* Model3D.structure_vector(lever). */
static void structure_vector(const Model *m, double lever, double *g) {
    double cb = m->cb, sb = m->sb;
    g[X1] = 0.0; g[Y1] = cb; g[Z1] = sb; g[PX1] = lever; g[PY1] = -m->rb1 * sb; g[TH1] = m->rb1 * cb;
    g[X2] = 0.0; g[Y2] = -cb; g[Z2] = -sb; g[PX2] = -(lever - m->path_length * sb); g[PY2] = -m->rb2 * sb;
    g[TH2] = -m->rb2 * cb;
}

int model_prepare(Model *m, const double *values, char *msg, size_t msg_len) {
    static const int rows_used[6] = {G_K, G_LEVER, G_FN, G_FL1, G_FL2, G_FZ};
    double kb[6], cbv[6], kk[NDOF * NDOF], lam, lock = values[VR_LOCK_TILT];
    int i, j, n = m->n_phase, fi[NDOF], nf = 0;
    m->mu_par = values[VR_MU];
    if (m->mu_par > m->mu[m->n_mu - 1] || m->mu_par > MU_LIMIT)
        return unit_fail(msg, msg_len, "parameter mu=%.17g is outside the mesh table's range [0, %.17g]", m->mu_par,
                         m->mu[m->n_mu - 1] < MU_LIMIT ? m->mu[m->n_mu - 1] : MU_LIMIT);
    if (lock != 0.0 && lock != 1.0)
        return unit_fail(msg, msg_len, "parameter lock_tilt=%.17g must be 0 (free tilts) or 1 (locked)", lock);
    m->lock_tilt = lock == 1.0;
    m->c_mesh = values[VR_C_MESH];
    m->omega1 = values[VR_OMEGA1_START] > 0 ? values[VR_OMEGA1_START] : NOMINAL_SPEED;
    m->cb = cos(m->beta_b);
    m->sb = sin(m->beta_b);
    m->pitch = 2.0 * PI / m->z1;
    m->ip = 1.0 / m->pitch;
    for (i = 0; i < N_GRID; i++) row_at_mu(m, m->grid[i], m->row[i]);
    for (j = 0; j < n; j++) m->row[G_LEVER][j] = m->row[G_RHO][j] * m->sb - m->row[G_Z][j] * m->cb;
    m->k0 = m->a0 = 0.0;
    for (j = 0; j < n; j++) {
        m->k0 += m->row[G_K][j];
        m->a0 += m->row[G_LEVER][j];
    }
    m->k0 /= n;
    m->a0 /= n;
    for (j = 0; j < n; j++) {
        double *sg = m->seg + SEG * j;
        for (i = 0; i < 6; i++) {
            const double *r = m->row[rows_used[i]];
            sg[2 * i] = r[j];
            sg[2 * i + 1] = (j + 1 < n ? r[j + 1] : r[0]) - r[j];
        }
    }
    /* Parameters3D.bearing_stiffness / bearing_damping per body: (x, y, z, tilt, tilt, 0) */
    kb[0] = values[VR_K_BEARING_X]; kb[1] = values[VR_K_BEARING]; kb[2] = values[VR_K_BEARING_Z];
    kb[3] = kb[4] = values[VR_K_TILT]; kb[5] = 0.0;
    cbv[0] = values[VR_C_BEARING_X]; cbv[1] = values[VR_C_BEARING]; cbv[2] = values[VR_C_BEARING_Z];
    cbv[3] = cbv[4] = values[VR_C_TILT]; cbv[5] = 0.0;
    for (i = 0; i < 6; i++) {
        m->k_b[i] = m->k_b[6 + i] = kb[i];
        m->c_b[i] = m->c_b[6 + i] = cbv[i];
    }
    /* Parameters3D.bearing_matrices: the mid-span values moved to the body centre by its
     * offset e (K[x,psi_y] = -k_x e, K[y,psi_x] = k_y e, the tilts + k e^2) */
    memset(m->k_bo, 0, sizeof m->k_bo);
    memset(m->c_bo, 0, sizeof m->c_bo);
    m->coupled = 0;
    for (i = 0; i < 2; i++) {
        double e = values[i == 0 ? VR_BEARING_OFFSET1 : VR_BEARING_OFFSET2];
        int o = 6 * i;
        m->k_b[o + PX1] = kb[3] + kb[1] * e * e;
        m->k_b[o + PY1] = kb[4] + kb[0] * e * e;
        m->c_b[o + PX1] = cbv[3] + cbv[1] * e * e;
        m->c_b[o + PY1] = cbv[4] + cbv[0] * e * e;
        if (e != 0.0) {
            m->k_bo[(o + X1) * NDOF + o + PY1] = m->k_bo[(o + PY1) * NDOF + o + X1] = -kb[0] * e;
            m->k_bo[(o + Y1) * NDOF + o + PX1] = m->k_bo[(o + PX1) * NDOF + o + Y1] = kb[1] * e;
            m->c_bo[(o + X1) * NDOF + o + PY1] = m->c_bo[(o + PY1) * NDOF + o + X1] = -cbv[0] * e;
            m->c_bo[(o + Y1) * NDOF + o + PX1] = m->c_bo[(o + PX1) * NDOF + o + Y1] = cbv[1] * e;
            m->coupled = 1;
        }
    }
    m->mass[X1] = m->mass[Y1] = m->mass[Z1] = values[VR_M1];
    m->mass[PX1] = m->mass[PY1] = values[VR_JD1];
    m->mass[TH1] = values[VR_J1];
    m->mass[X2] = m->mass[Y2] = m->mass[Z2] = values[VR_M2];
    m->mass[PX2] = m->mass[PY2] = values[VR_JD2];
    m->mass[TH2] = values[VR_J2];
    for (i = 0; i < NDOF; i++) {
        int tilt = i == PX1 || i == PY1 || i == PX2 || i == PY2;
        m->free_dof[i] = (tilt && m->lock_tilt) ? 0.0 : 1.0;
        m->minv[i] = m->free_dof[i] != 0.0 ? 1.0 / m->mass[i] : 0.0;
        if (m->free_dof[i] != 0.0) fi[nf++] = i;
    }
    structure_vector(m, m->a0, m->g0);
    /* f_max from the free DOFs of K_b + k0 g0 g0^T, mass-normalised */
    for (i = 0; i < nf; i++)
        for (j = 0; j < nf; j++) {
            int a = fi[i], b = fi[j];
            double k = (a == b ? m->k_b[a] : m->k_bo[a * NDOF + b]) + m->k0 * (m->g0[a] * m->g0[b]);
            kk[i * nf + j] = k / sqrt(m->mass[a] * m->mass[b]);
        }
    lam = dense_sym_max_eigenvalue(nf, kk);
    m->f_max = sqrt(lam > 0.0 ? lam : 0.0) / (2.0 * PI);
    m->h_max = 2.0 * m->pitch / m->omega1 / n;
    if (1.0 / (2.0 * PI * m->f_max) < m->h_max) m->h_max = 1.0 / (2.0 * PI * m->f_max);
    m->ph0 = m->phase[0];
    m->n_cached = m->next_slot = 0;
    m->last_dt = m->last_h = 0.0;
    m->last_n = 0;
    return 0;
}

/* ------------------------------------------------------------------ step matrices */
/* (A, [B, B_c]) of the linear part without the speed loop (input_matrices, regulated=False). */
static void input_matrices(const Model *m, double *a, double *bb) {
    int i, j, o = NDOF;
    memset(a, 0, sizeof(double) * NX * NX);
    memset(bb, 0, sizeof(double) * NX * NB);
    for (i = 0; i < NDOF; i++) {
        a[i * NX + NDOF + i] = m->free_dof[i];
        for (j = 0; j < NDOF; j++) {
            double kl = (i == j ? m->k_b[i] : m->k_bo[i * NDOF + j]) + m->k0 * (m->g0[i] * m->g0[j]);
            double cl = (i == j ? m->c_b[i] : m->c_bo[i * NDOF + j]) + m->c_mesh * (m->g0[i] * m->g0[j]);
            a[(o + i) * NX + j] = -kl * m->minv[i];
            a[(o + i) * NX + NDOF + j] = -cl * m->minv[i];
        }
        bb[(o + i) * NB + 0] = -m->g0[i] * m->minv[i];
    }
    bb[(o + PX1) * NB + 1] = -m->minv[PX1];
    bb[(o + PX2) * NB + 1] = m->minv[PX2];
    bb[(o + X1) * NB + 2] = m->minv[X1];
    bb[(o + X2) * NB + 2] = -m->minv[X2];
    bb[(o + TH1) * NB + 3] = -m->minv[TH1];
    bb[(o + TH2) * NB + 4] = m->minv[TH2];
    bb[(o + PY1) * NB + 5] = m->minv[PY1];
    bb[(o + PY2) * NB + 5] = -m->minv[PY2];
    bb[(o + TH1) * NB + NU + 0] = m->minv[TH1];
    bb[(o + TH2) * NB + NU + 1] = -m->minv[TH2];
}

/* The observation matrix C (NOBS x NX): (g0.q, g0.qdot, theta1, theta1_dot, dpsi, dpsi_dot). */
static void observation_matrix(const Model *m, double *c) {
    int j;
    memset(c, 0, sizeof(double) * NOBS * NX);
    for (j = 0; j < NDOF; j++) {
        c[0 * NX + j] = m->g0[j];
        c[1 * NX + NDOF + j] = m->g0[j];
    }
    c[2 * NX + TH1] = 1.0;
    c[3 * NX + NDOF + TH1] = 1.0;
    c[4 * NX + PX1] = 1.0;
    c[4 * NX + PX2] = -1.0;
    c[5 * NX + NDOF + PX1] = 1.0;
    c[5 * NX + NDOF + PX2] = -1.0;
}

/* out (NOBS x cols) = C (NOBS x NX) @ a (NX x cols, row stride lda, first column col0). */
static void c_times(const double *c, const double *a, int lda, int col0, int cols, double *out) {
    int i, j, k;
    for (i = 0; i < NOBS; i++)
        for (j = 0; j < cols; j++) {
            double s = 0.0;
            for (k = 0; k < NX; k++) s += c[i * NX + k] * a[k * lda + col0 + j];
            out[i * cols + j] = s;
        }
}

/* Step3D for sub-step h (integrator._make_step, regulated=False); work: the caller's scratch. */
static int make_step(const Model *m, double h, Step3D *st, double *scratch) {
    double *a = scratch, *bb = a + NX * NX;
    double *phi = bb + NX * NB, *g = phi + NX * NX, *hh = g + NX * NB, *phi2 = hh + NX * NB, *g2 = phi2 + NX * NX;
    double *phi3 = g2 + NX * NB, *g3 = phi3 + NX * NX, *h3 = g3 + NX * NB, *c = h3 + NX * NB;
    double *tmp = c + NOBS * NX, *work = tmp + NX * NB;
    double dsc[NX], om, o6[NOBS * NX];
    const DenseExpRK3 blocks = {phi, g, hh, phi2, g2, phi3, g3, h3};
    int i, j;
    input_matrices(m, a, bb);
    om = 2.0 * PI * (m->f_max > 1.0 ? m->f_max : 1.0);
    for (i = 0; i < NX; i++) dsc[i] = (i >= NDOF && i < 2 * NDOF) ? om : 1.0;
    if (dense_exprk3(NX, NB, a, bb, dsc, h, work, &blocks)) return 1;
    observation_matrix(m, c);
    memset(st, 0, sizeof *st);
    st->h = h;
    /* x_{n+1} = phi x + (G - 3/2 H)_u u_n + 3/2 H_u u_3 + G_c c */
    for (i = 0; i < NX; i++) {
        for (j = 0; j < NX; j++) st->sx_t[j * NSX_PAD + R_PHI + i] = phi[i * NX + j];
        for (j = 0; j < NU; j++) {
            st->wu_t[j * NX + i] = g[i * NB + j] - 1.5 * hh[i * NB + j];
            st->wu3_t[j * NX + i] = 1.5 * hh[i * NB + j];
        }
        for (j = 0; j < NC; j++) st->wc[i * NC + j] = g[i * NB + NU + j];
    }
    /* stage 2: C phi_s2, C G_s2,u, C G_s2,c; stage 3: C phi_s3, C (G_s3 - 2 H_s3)_u, C 2 H_s3,u, C G_s3,c */
    c_times(c, phi2, NX, 0, NX, o6);
    for (i = 0; i < NOBS; i++)
        for (j = 0; j < NX; j++) st->sx_t[j * NSX_PAD + R_S2 + i] = o6[i * NX + j];
    c_times(c, phi3, NX, 0, NX, o6);
    for (i = 0; i < NOBS; i++)
        for (j = 0; j < NX; j++) st->sx_t[j * NSX_PAD + R_S3 + i] = o6[i * NX + j];
    c_times(c, g2, NB, 0, NU, o6);
    for (i = 0; i < NOBS; i++)
        for (j = 0; j < NU; j++) st->p2u_t[j * NOBS + i] = o6[i * NU + j];
    c_times(c, g2, NB, NU, NC, st->p2c);
    for (i = 0; i < NX; i++)
        for (j = 0; j < NU; j++) tmp[i * NU + j] = g3[i * NB + j] - 2.0 * h3[i * NB + j];
    c_times(c, tmp, NU, 0, NU, o6);
    for (i = 0; i < NOBS; i++)
        for (j = 0; j < NU; j++) st->p3u_t[j * NOBS + i] = o6[i * NU + j];
    for (i = 0; i < NX; i++)
        for (j = 0; j < NU; j++) tmp[i * NU + j] = 2.0 * h3[i * NB + j];
    c_times(c, tmp, NU, 0, NU, o6);
    for (i = 0; i < NOBS; i++)
        for (j = 0; j < NU; j++) st->p3u2_t[j * NOBS + i] = o6[i * NU + j];
    c_times(c, g3, NB, NU, NC, st->p3c);
    for (i = 0; i < NOBS; i++)
        for (j = 0; j < NX; j++) st->c_t[j * NOBS + i] = c[i * NX + j];
    for (i = 0; i < NX * NSX_PAD; i++)
        if (!isfinite(st->sx_t[i])) return 1;
    return 0;
}

/* Doubles of make_step's scratch. */
#define STEP_SCRATCH (4 * NX * NX + 6 * NX * NB + NOBS * NX + NX * NB + DENSE_EXPRK3_WORK(NX, NB))

/* h rounded to 12 significant digits, as gearmodel.dynamics3d.internal_step does (both
 * conversions are correctly rounded, so C and Python agree bit for bit). */
static double snap12(double h) {
    char text[64];
    snprintf(text, sizeof text, "%.11e", h);
    return strtod(text, NULL);
}

static const Step3D *step_for(Model *m, double h) {
    int i, bad;
    Step3D *st;
    double *scratch;
    for (i = 0; i < m->n_cached; i++)
        if (m->cache[i].h == h) return &m->cache[i];
    scratch = (double *)m->alloc.calloc_fn(STEP_SCRATCH, sizeof(double));
    if (scratch == NULL) return NULL;
    st = &m->cache[m->next_slot];
    bad = make_step(m, h, st, scratch);
    m->alloc.free_fn(scratch);
    if (bad) {
        st->h = 0.0;   /* never matches a step (h > 0) */
        return NULL;
    }
    if (m->n_cached < N_CACHE) m->n_cached++;
    m->next_slot = (m->next_slot + 1) % N_CACHE;
    return st;
}

/* ------------------------------------------------------------------ mesh law */
/* tanh, with the saturated range written out: libm's tanh is exactly +-1 there. */
static inline double tanh_sat(double x) { return x > 22.0 ? 1.0 : x < -22.0 ? -1.0 : tanh(x); }

/* Python's a % 1.0 for finite a: a - floor(a), one rounding of the exact value as Python's. */
static inline double pymod1(double a) { return a - floor(a); }

typedef struct { double f, a, k; } MeshState;

/* gearmodel.dynamics3d.model.mesh_law: the six inputs u from the observed y, and F, a, k_e. */
static inline MeshState mesh_law(const Model *m, const double *y, double *u) {
    MeshState s;
    double pos = y[2] * m->ip, v = pymod1(pos - m->ph0) * m->n_phase, w, da, d, dd, f, mf;
    const double *sg;
    int i;
    /* A non-finite angle (a diverging step) gives NaN here, and (int)NaN is undefined: any
     * valid index will do, the glue refuses the non-finite state after the step. */
    if (!(v >= 0.0 && v < 4.5e15)) v = 0.0;
    i = (int)v;
    if (i >= m->n_phase) i = m->n_phase - 1;
    w = v - i;
    sg = m->seg + SEG * i;
    s.k = sg[0] + w * sg[1];
    s.a = sg[2] + w * sg[3];
    da = s.a - m->a0;
    d = y[0] + da * y[4];
    dd = y[1] + da * y[5];
    f = s.k * d + m->c_mesh * dd;
    if (d <= 0.0 || f < 0.0) f = 0.0;
    mf = m->mu_par * tanh_sat(y[3] * (1.0 / FRICTION_SPEED_SCALE)) * f;
    u[0] = f - m->k0 * y[0] - m->c_mesh * y[1];
    u[1] = f * da;
    u[2] = mf * (sg[4] + w * sg[5]);
    u[3] = mf * (sg[6] + w * sg[7]);
    u[4] = mf * (sg[8] + w * sg[9]);
    u[5] = mf * (sg[10] + w * sg[11]);
    s.f = f;
    return s;
}

/* observe(): C x by the dot products of the library's observe. */
static void observe(const Model *m, const double *x, double *y) {
    int j;
    double d = 0.0, dd = 0.0;
    for (j = 0; j < NDOF; j++) d += m->g0[j] * x[j];
    for (j = 0; j < NDOF; j++) dd += m->g0[j] * x[NDOF + j];
    y[0] = d; y[1] = dd; y[2] = x[TH1]; y[3] = x[NDOF + TH1];
    y[4] = x[PX1] - x[PX2]; y[5] = x[NDOF + PX1] - x[NDOF + PX2];
}

/* ------------------------------------------------------------------ inputs, initial state */
int model_check_inputs(const Model *m, const double *values, char *msg, size_t msg_len) {
    (void)m; (void)values; (void)msg; (void)msg_len;
    return 0;   /* |T1|, |T2| limits are the contract ranges, checked by the glue */
}

const char *model_input_warning(const Model *m, const double *values) {
    (void)m;
    if (values[VR_T1] < 0.0)
        return "input T1 < 0 N.m loads the coast flanks, which the model does not contain: the teeth "
               "separate (F_mesh = 0) until T1 drives again";
    return NULL;
}

/* gearmodel.dynamics3d.static_equilibrium at theta1 = 0 (the table row at phase 0). */
int model_initial_state(Model *m, const double *values, double *x, char *msg, size_t msg_len) {
    double T1 = values[VR_T1], omega1 = values[VR_OMEGA1_START], sigma, f, g[NDOF], w[NDOF], applied[NDOF];
    double k, lever, fn, fl1, fl2, fz, delta, dot = 0.0;
    int j;
    if (!(T1 >= 0.0))
        return unit_fail(msg, msg_len, "input T1=%.17g N.m must be >= 0 at initialization: a negative pinion torque "
                         "loads the coast flanks, which the model does not contain", T1);
    sigma = tanh(omega1 / FRICTION_SPEED_SCALE);
    k = m->row[G_K][0]; lever = m->row[G_LEVER][0]; fn = m->row[G_FN][0];
    fl1 = m->row[G_FL1][0]; fl2 = m->row[G_FL2][0]; fz = m->row[G_FZ][0];
    f = T1 / (m->rb1 * m->cb + m->mu_par * sigma * fl1);
    structure_vector(m, lever, g);
    memset(w, 0, sizeof w);
    w[X1] = fn; w[X2] = -fn; w[PY1] = fz; w[PY2] = -fz; w[TH1] = -fl1; w[TH2] = fl2;
    for (j = 0; j < NDOF; j++) applied[j] = -f * g[j] + sigma * m->mu_par * f * w[j];
    memset(x, 0, sizeof(double) * NX);
    for (j = 0; j < NDOF; j++)
        if (j != TH1 && j != TH2 && m->free_dof[j] != 0.0) x[j] = applied[j] / m->k_b[j];
    if (m->coupled) {   /* the 2 x 2 translation-tilt blocks, analysis._solve_pair */
        static const int pairs[4][2] = {{X1, PY1}, {Y1, PX1}, {X2, PY2}, {Y2, PX2}};
        int p;
        for (p = 0; p < 4; p++) {
            int jt = pairs[p][0], jr = pairs[p][1];
            double ktt = m->k_b[jt], ktr = m->k_bo[jt * NDOF + jr], krr = m->k_b[jr], psi;
            if (m->free_dof[jr] == 0.0) continue;
            psi = (applied[jr] - ktr * (applied[jt] / ktt)) / (krr - ktr * (ktr / ktt));
            x[jt] = (applied[jt] - ktr * psi) / ktt;
            x[jr] = psi;
        }
    }
    delta = 0.0 + (f + m->c_mesh * 0.0) / k;
    for (j = 0; j < NDOF; j++) dot += g[j] * x[j];
    x[TH2] = (dot - delta) / (m->rb2 * m->cb);
    x[NDOF + TH1] = omega1;
    x[NDOF + TH2] = omega1 * m->rb1 / m->rb2;
    return 0;
}

/* ------------------------------------------------------------------ stepping */
/* acc (rows) = M (column-major, stride ld) @ v (cols): each row summed over j in order. */
static inline void product(const double *restrict M, int ld, int rows, int cols, const double *restrict v,
                           double *restrict acc) {
    int i, j;
    for (i = 0; i < rows; i++) acc[i] = M[i] * v[0];
    for (j = 1; j < cols; j++) {
        const double *col = M + j * ld, vj = v[j];
        for (i = 0; i < rows; i++) acc[i] += col[i] * vj;
    }
}

/* The n sub-steps of gearmodel.dynamics3d.advance from x (in place), b2, b3, bx the
 * constant inputs' shares. */
DENSE_HOT_CLONES
static void substeps(const Model *m, const Step3D *st, long n, const double *b2, const double *b3, const double *bx,
                     double *x) {
    double sx[NSX_PAD], y[NOBS], t[NX], t2[NX], u1[NU], u2[NU], u3[NU], o[NOBS];
    long s;
    int i;
    observe(m, x, y);
    mesh_law(m, y, u1);
    for (s = 0; s < n; s++) {
        product(st->sx_t, NSX_PAD, NSX, NX, x, sx);              /* phi x, p2x x, p3x x */
        product(st->p2u_t, NOBS, NOBS, NU, u1, o);
        for (i = 0; i < NOBS; i++) y[i] = (sx[R_S2 + i] + o[i]) + b2[i];
        mesh_law(m, y, u2);
        product(st->p3u_t, NOBS, NOBS, NU, u1, o);
        product(st->p3u2_t, NOBS, NOBS, NU, u2, t);
        for (i = 0; i < NOBS; i++) y[i] = ((sx[R_S3 + i] + o[i]) + t[i]) + b3[i];
        mesh_law(m, y, u3);
        product(st->wu_t, NX, NX, NU, u1, t);
        product(st->wu3_t, NX, NX, NU, u3, t2);
        for (i = 0; i < NX; i++) x[i] = ((sx[R_PHI + i] + t[i]) + t2[i]) + bx[i];
        product(st->c_t, NOBS, NOBS, NX, x, y);
        mesh_law(m, y, u1);
    }
}

int model_step(Model *m, const double *values, double t, double dt, const double *x_in, double *x_out, char *msg,
               size_t msg_len) {
    double lim = m->h_max, q, h, cvec[NC], b2[NOBS], b3[NOBS], bx[NX];
    const Step3D *st;
    long n;
    int i, j;
    (void)t;
    if (values[VR_MAX_INTERNAL_STEP] < lim) lim = values[VR_MAX_INTERNAL_STEP];
    q = dt / lim * (1.0 - 1e-12);
    if (!(q <= (double)MAX_SUBSTEPS_3D))
        return unit_fail(msg, msg_len, "the step of %.17g s needs more than %ld internal steps of at most %.6g s; take "
                         "shorter communication steps or a larger max_internal_step", dt, MAX_SUBSTEPS_3D, lim);
    n = (long)ceil(q);
    if (n < 1) n = 1;
    if (dt == m->last_dt && n == m->last_n) {
        h = m->last_h;
    } else {
        h = snap12(dt / (double)n);
        m->last_dt = dt;
        m->last_n = n;
        m->last_h = h;
    }
    st = step_for(m, h);
    if (st == NULL)
        return unit_fail(msg, msg_len, "the step matrices for the internal step %.17g s could not be computed", h);
    cvec[0] = values[VR_T1];
    cvec[1] = values[VR_T2];
    cvec[2] = 0.0;
    for (i = 0; i < NOBS; i++) {
        double s2 = 0.0, s3 = 0.0;
        for (j = 0; j < NC; j++) {
            s2 += st->p2c[i * NC + j] * cvec[j];
            s3 += st->p3c[i * NC + j] * cvec[j];
        }
        b2[i] = s2;
        b3[i] = s3;
    }
    for (i = 0; i < NX; i++) {
        double s = 0.0;
        for (j = 0; j < NC; j++) s += st->wc[i * NC + j] * cvec[j];
        bx[i] = s;
    }
    memcpy(x_out, x_in, sizeof(double) * NX);
    substeps(m, st, n, b2, b3, bx, x_out);
    return 0;
}

/* ------------------------------------------------------------------ outputs */
/* gearmodel.dynamics3d.outputs and bearing_loads at one state. */
void model_outputs(const Model *m, const double *values, const double *s, double *out) {
    double y[NOBS], u[NU], g[NDOF], qf[NDOF], load[NDOF], power = 0.0;
    const double *v = s + NDOF;
    MeshState ms;
    int j;
    (void)values;
    observe(m, s, y);
    ms = mesh_law(m, y, u);
    structure_vector(m, ms.a, g);
    memset(qf, 0, sizeof qf);
    qf[X1] = u[2]; qf[X2] = -u[2]; qf[PY1] = u[5]; qf[PY2] = -u[5]; qf[TH1] = -u[3]; qf[TH2] = u[4];
    for (j = 0; j < NDOF; j++) power += qf[j] * v[j];
    for (j = 0; j < NDOF; j++) {
        load[j] = m->k_b[j] * s[j] + m->c_b[j] * v[j];
        if (m->coupled) {   /* + (K_off q + C_off qdot): one non-zero term each, exact in any order */
            double ks = 0.0, cs = 0.0;
            int k;
            for (k = 0; k < NDOF; k++) {
                ks += m->k_bo[j * NDOF + k] * s[k];
                cs += m->c_bo[j * NDOF + k] * v[k];
            }
            load[j] += ks + cs;
        }
        if (m->lock_tilt && (j == PX1 || j == PY1 || j == PX2 || j == PY2)) load[j] = -ms.f * g[j] + qf[j];
    }
    out[VR_X1] = s[X1]; out[VR_Y1] = s[Y1]; out[VR_Z1] = s[Z1]; out[VR_PSI_X1] = s[PX1]; out[VR_PSI_Y1] = s[PY1];
    out[VR_THETA1] = s[TH1];
    out[VR_X2] = s[X2]; out[VR_Y2] = s[Y2]; out[VR_Z2] = s[Z2]; out[VR_PSI_X2] = s[PX2]; out[VR_PSI_Y2] = s[PY2];
    out[VR_THETA2] = s[TH2];
    out[VR_OMEGA1] = v[TH1]; out[VR_OMEGA2] = v[TH2];
    out[VR_X1_DOT] = v[X1]; out[VR_Y1_DOT] = v[Y1]; out[VR_Z1_DOT] = v[Z1];
    out[VR_X2_DOT] = v[X2]; out[VR_Y2_DOT] = v[Y2]; out[VR_Z2_DOT] = v[Z2];
    out[VR_F_MESH] = ms.f;
    out[VR_DTE] = y[0] + (ms.a - m->a0) * y[4];
    out[VR_K_MESH] = ms.k;
    out[VR_FRICTION_POWER] = -power;
    out[VR_F_BEARING_X1] = load[X1]; out[VR_F_BEARING_Y1] = load[Y1]; out[VR_F_BEARING_Z1] = load[Z1];
    out[VR_M_BEARING_X1] = load[PX1]; out[VR_M_BEARING_Y1] = load[PY1];
    out[VR_F_BEARING_X2] = load[X2]; out[VR_F_BEARING_Y2] = load[Y2]; out[VR_F_BEARING_Z2] = load[Z2];
    out[VR_M_BEARING_X2] = load[PX2]; out[VR_M_BEARING_Y2] = load[PY2];
}
