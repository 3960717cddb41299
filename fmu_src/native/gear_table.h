/* The gear pair's mesh table file, resources/mesh_table.bin (written by
 * gearmodel.native_table.native_table_bytes): read, bounds-checked and verified against the
 * SHA-256 compiled into the FMU (fmu_resource_sha256), for the HelicalGearPair model unit.
 *
 * Layout (little-endian): "GMTABLE5", u32 n_phase, u32 n_mu, u32 flags, u32 header_len,
 * f64 z1, base_radius1, base_radius2, base_helix_angle, path_length, torque_nominal,
 * n_computed, coast_phase_offset, f64 phase[n_phase], f64 mu[n_mu], f64 k_mesh, fric_n,
 * fric_l1, fric_l2 [n_mu][n_phase] of the drive flanks; if flags bit 1, the same four of the
 * coast flanks over the coast phase (else symmetric teeth: the same k, the friction factors
 * negated); if flags bit 0, f64 no_load_te, no_load_te_coast [n_mu][n_phase] (the no-load
 * transmission errors e_0 [m] of modified flanks; else both 0, perfect flanks); then what only
 * the Python readers use and this reader hashes and skips: f64 ste [n_mu][n_phase], ste_coast
 * (with bit 1), contact_length[n_phase] and the table's JSON header (header_len bytes); then
 * the SHA-256 of all preceding bytes. */
#ifndef GEARMODEL_GEAR_TABLE_H
#define GEARMODEL_GEAR_TABLE_H

#include <stddef.h>

#include "model.h"

#define TABLE_FILE "mesh_table.bin"
/* The (n_mu, n_phase) rows in memory, from k to e0c below, after the phase and mu grids. */
#define GEAR_TABLE_ROWS 10

typedef struct {
    int n_phase, n_mu;
    double z1, rb1, rb2, beta_b, path_length, torque_nominal;
    double n_computed;     /* phases the load-sharing model computed (the table may be resampled) */
    double coast_phase0;   /* the coast phase offset of the teeth without backlash allowance */
    double *phase, *mu;    /* the grids; one allocation holds every array, from phase on */
    double *k, *fn, *fl1, *fl2;       /* drive rows (n_mu, n_phase) row-major */
    double *kc, *fnc, *fl1c, *fl2c;   /* coast rows, over the coast phase */
    double *e0, *e0c;                 /* the no-load errors of the drive and the coast flanks */
} GearTable;

/* Read and check <resource_dir>/mesh_table.bin into *t: 0, or 1 with the reason in msg (*t
 * then holds nothing to free). */
int gear_table_read(const char *resource_dir, const ModelAllocator *alloc, GearTable *t, char *msg, size_t len);

/* Give back the arrays of a table read by gear_table_read (harmless on a zeroed one). */
void gear_table_free(GearTable *t, const ModelAllocator *alloc);

#endif
