/* Reading the gear pair's mesh table file (gear_table.h states the layout). Every size is
 * checked before it is used: the file's length against the largest table the format allows
 * and against the counts in its header; every value for finiteness, and the grids, the gear
 * scalars and the stiffness rows for their ranges. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "gear_table.h"
#include "sha256.h"

#define TABLE_MAGIC "GMTABLE5"
#define HEADER_BYTES 24
#define HAS_NO_LOAD_TE 1u
#define HAS_COAST_ROWS 2u
/* f64 scalars of the header and (n_mu, n_phase) rows of the table: drive k, fric_n, fric_l1,
 * fric_l2 (always stored), the same of the coast flanks (stored if flags has HAS_COAST_ROWS,
 * else the mirror of the drive rows: the same k, the friction factors negated), the no-load
 * errors of both (stored if flags has HAS_NO_LOAD_TE, else 0); GEAR_TABLE_ROWS in memory. The Python
 * readers' part: ste (and ste_coast with the coast rows), a phase row (contact_length) and
 * the JSON header. */
#define N_SCALARS 8
#define MAX_HEADER_LEN (1ul << 20)
/* the largest no-load error [m]: 1 m, beyond any flank modification (MicroGeometry allows 1 mm
 * per amount) and finite */
#define MAX_NO_LOAD_ERROR 1.0
#define MAX_PHASE 65536
#define MAX_MU 1024
#define MAX_GRID 4000000ul
#define PI 3.14159265358979323846

static int read_file(const char *path, const ModelAllocator *al, unsigned char **data, size_t *size, char *msg,
                     size_t len) {
    FILE *f = fopen(path, "rb");
    long n;
    if (f == NULL) {
        snprintf(msg, len, "cannot open the mesh table %s", path);
        return 1;
    }
    if (fseek(f, 0, SEEK_END) != 0 || (n = ftell(f)) < 0 || fseek(f, 0, SEEK_SET) != 0) {
        fclose(f);
        snprintf(msg, len, "cannot read the size of %s", path);
        return 1;
    }
    /* Bounded before allocating: the largest table the format allows. */
    if ((unsigned long)n > HEADER_BYTES + 8ul * (N_SCALARS + 2ul * MAX_PHASE + MAX_MU + (GEAR_TABLE_ROWS + 2ul) * MAX_GRID)
                               + MAX_HEADER_LEN + SHA256_DIGEST) {
        fclose(f);
        snprintf(msg, len, "%s is too large (%ld bytes) to be a mesh table", path, n);
        return 1;
    }
    *data = (unsigned char *)al->calloc_fn((size_t)n + 1, 1);
    if (*data == NULL) {
        fclose(f);
        snprintf(msg, len, "out of memory reading %s", path);
        return 1;
    }
    if (fread(*data, 1, (size_t)n, f) != (size_t)n) {
        fclose(f);
        al->free_fn(*data);
        snprintf(msg, len, "cannot read %s", path);
        return 1;
    }
    fclose(f);
    *size = (size_t)n;
    return 0;
}

static uint32_t le32(const unsigned char *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

/* Parse and check the table (layout: gear_table.h). */
static int parse_table(GearTable *m, const ModelAllocator *al, const unsigned char *d, size_t size, char *msg,
                       size_t len) {
    unsigned char digest[SHA256_DIGEST];
    char hex[2 * SHA256_DIGEST + 1];
    size_t np, nm, expected, i, grid, stored, py_rows, at;
    unsigned long flags, header_len;
    double sc[N_SCALARS];
    const unsigned char *p;
    uint16_t one = 1;
    if (*(const unsigned char *)&one != 1) {
        snprintf(msg, len, "the mesh table format is little-endian; this host is not");
        return 1;
    }
    if (size < HEADER_BYTES + SHA256_DIGEST || memcmp(d, TABLE_MAGIC, 8) != 0) {
        snprintf(msg, len, "%s is not a gearmodel mesh table (format %s)", TABLE_FILE, TABLE_MAGIC);
        return 1;
    }
    np = le32(d + 8);
    nm = le32(d + 12);
    flags = le32(d + 16);
    header_len = le32(d + 20);
    if (np < 2 || np > MAX_PHASE || nm < 1 || nm > MAX_MU || np * nm > MAX_GRID) {
        snprintf(msg, len, "%s has %lu phases and %lu friction coefficients; allowed: 2..%d and 1..%d",
                 TABLE_FILE, (unsigned long)np, (unsigned long)nm, MAX_PHASE, MAX_MU);
        return 1;
    }
    if ((flags & ~(HAS_NO_LOAD_TE | HAS_COAST_ROWS)) != 0 || header_len > MAX_HEADER_LEN) {
        snprintf(msg, len, "%s has flags %lu and a header of %lu bytes; allowed: flags 0..%u, at most %lu bytes",
                 TABLE_FILE, flags, header_len, HAS_NO_LOAD_TE | HAS_COAST_ROWS, MAX_HEADER_LEN);
        return 1;
    }
    grid = np * nm;
    /* the rows this reader takes from the file, and those of the Python readers */
    stored = 4 + ((flags & HAS_COAST_ROWS) ? 4 : 0) + ((flags & HAS_NO_LOAD_TE) ? 2 : 0);
    py_rows = (flags & HAS_COAST_ROWS) ? 2 : 1;
    expected = HEADER_BYTES + 8 * (N_SCALARS + np + nm + stored * grid + py_rows * grid + np) + header_len
               + SHA256_DIGEST;
    if (size != expected) {
        snprintf(msg, len, "%s has %lu bytes, expected %lu (truncated or damaged)", TABLE_FILE,
                 (unsigned long)size, (unsigned long)expected);
        return 1;
    }
    sha256(d, size - SHA256_DIGEST, digest);
    sha256_hex(digest, hex);
    if (memcmp(digest, d + size - SHA256_DIGEST, SHA256_DIGEST) != 0 || strcmp(hex, fmu_resource_sha256) != 0) {
        snprintf(msg, len, "%s does not match the SHA-256 this FMU was built with (damaged or replaced)", TABLE_FILE);
        return 1;
    }
    p = d + HEADER_BYTES;
    memcpy(sc, p, sizeof sc);
    p += sizeof sc;
    m->n_phase = (int)np;
    m->n_mu = (int)nm;
    m->z1 = sc[0]; m->rb1 = sc[1]; m->rb2 = sc[2]; m->beta_b = sc[3]; m->path_length = sc[4];
    m->torque_nominal = sc[5];
    m->n_computed = sc[6];
    m->coast_phase0 = sc[7];
    /* zeroed: the no-load errors of perfect flanks, when the file does not store them */
    m->phase = (double *)al->calloc_fn(np + nm + GEAR_TABLE_ROWS * grid, sizeof(double));
    if (m->phase == NULL) {
        snprintf(msg, len, "out of memory for the mesh table");
        return 1;
    }
    m->mu = m->phase + np;
    m->k = m->mu + nm;
    m->fn = m->k + grid;
    m->fl1 = m->fn + grid;
    m->fl2 = m->fl1 + grid;
    m->kc = m->fl2 + grid;
    m->fnc = m->kc + grid;
    m->fl1c = m->fnc + grid;
    m->fl2c = m->fl1c + grid;
    m->e0 = m->fl2c + grid;
    m->e0c = m->e0 + grid;
    at = np + nm + 4 * grid;   /* the grids and the drive rows, in memory as in the file */
    memcpy(m->phase, p, at * sizeof(double));
    if (flags & HAS_COAST_ROWS) {
        memcpy(m->kc, p + at * sizeof(double), 4 * grid * sizeof(double));
        at += 4 * grid;
    } else {   /* symmetric teeth: gearmodel.mesh_table.coast_rows, exact */
        for (i = 0; i < grid; i++) {
            m->kc[i] = m->k[i];
            m->fnc[i] = -m->fn[i];
            m->fl1c[i] = -m->fl1[i];
            m->fl2c[i] = -m->fl2[i];
        }
    }
    if (flags & HAS_NO_LOAD_TE) memcpy(m->e0, p + at * sizeof(double), 2 * grid * sizeof(double));
    for (i = 0; i < np + nm + GEAR_TABLE_ROWS * grid; i++)
        if (!isfinite(m->phase[i])) {
            snprintf(msg, len, "%s contains NaN or inf", TABLE_FILE);
            return 1;
        }
    for (i = 0; i < N_SCALARS; i++)   /* (an infinite z1, rb1 or rb2 would pass the ranges below) */
        if (!isfinite(sc[i])) {
            snprintf(msg, len, "%s has non-finite gear scalars", TABLE_FILE);
            return 1;
        }
    if (!(m->z1 >= 6 && m->z1 == floor(m->z1) && m->rb1 > 0 && m->rb2 > 0 && m->beta_b >= 0 && m->beta_b < PI / 2
          && m->path_length > 0          && m->n_computed >= 2 && m->n_computed <= (double)np && m->n_computed == floor(m->n_computed)
          && m->coast_phase0 >= 0.0 && m->coast_phase0 < 1.0)) {
        snprintf(msg, len, "%s has invalid gear scalars", TABLE_FILE);
        return 1;
    }
    for (i = 0; i < np; i++)
        if (m->phase[i] < 0 || m->phase[i] >= 1 || (i > 0 && !(m->phase[i] > m->phase[i - 1]))) {
            snprintf(msg, len, "%s: the phase grid must be strictly increasing within [0, 1)", TABLE_FILE);
            return 1;
        }
    for (i = 0; i < nm; i++)
        if ((i == 0 && m->mu[0] != 0.0) || (i > 0 && !(m->mu[i] > m->mu[i - 1]))) {
            snprintf(msg, len, "%s: the mu grid must start at 0 and increase strictly", TABLE_FILE);
            return 1;
        }
    for (i = 0; i < grid; i++)
        if (!(m->k[i] > 0) || !(m->kc[i] > 0)) {
            snprintf(msg, len, "%s: the mesh stiffness must be positive everywhere (both flanks)", TABLE_FILE);
            return 1;
        }
    for (i = 0; i < grid; i++)
        if (!(fabs(m->e0[i]) <= MAX_NO_LOAD_ERROR) || !(fabs(m->e0c[i]) <= MAX_NO_LOAD_ERROR)) {
            snprintf(msg, len, "%s: the no-load transmission error must lie within [-%g, %g] m (both flanks)",
                     TABLE_FILE, MAX_NO_LOAD_ERROR, MAX_NO_LOAD_ERROR);
            return 1;
        }
    return 0;
}

int gear_table_read(const char *resource_dir, const ModelAllocator *alloc, GearTable *t, char *msg, size_t len) {
    char path[4200];
    unsigned char *data = NULL;
    size_t size = 0;
    int bad;
    memset(t, 0, sizeof *t);
    if (resource_dir == NULL) {
        snprintf(msg, len, "the FMU needs its resources (a file: URI of its resources folder)");
        return 1;
    }
    if (strlen(resource_dir) + strlen(TABLE_FILE) + 2 > sizeof path) {
        snprintf(msg, len, "the resource path is too long");
        return 1;
    }
    snprintf(path, sizeof path, "%s/%s", resource_dir, TABLE_FILE);
    if (read_file(path, alloc, &data, &size, msg, len) != 0) return 1;
    bad = parse_table(t, alloc, data, size, msg, len);
    alloc->free_fn(data);
    if (bad) gear_table_free(t, alloc);
    return bad;
}

void gear_table_free(GearTable *t, const ModelAllocator *alloc) {
    if (t->phase != NULL) alloc->free_fn(t->phase);
    memset(t, 0, sizeof *t);
}
