/* Reads one mesh table file with the gear pair's reader (gear_table.c), for the checks of
 * forged tables in tests/test_fmu_native_c.py.
 *
 *     table_reader <directory holding mesh_table.bin>
 *
 * The FMU's reader accepts only the table whose SHA-256 the FMU was built with, so a forged
 * table never reaches the checks of its contents in an FMU; this driver is compiled with
 * -DTABLE_SHA256='"<hex>"' of the forged table instead (fmu_resource_sha256 of model.h).
 * Prints "accepted <hex>" (exit 0), hex the SHA-256 of the table in memory as the model unit
 * uses it (the grids and the ten rows, phase, mu, k, fric_n, fric_l1, fric_l2, their coast
 * rows, no_load_te, no_load_te_coast, as little-endian f64), or "refused: <reason>" (exit 3). */
#include <stdio.h>
#include <stdlib.h>

#include "gear_table.h"
#include "sha256.h"

const char fmu_resource_sha256[] = TABLE_SHA256;

int main(int argc, char **argv) {
    const ModelAllocator alloc = {calloc, free};
    GearTable table;
    char msg[1024], hex[2 * SHA256_DIGEST + 1];
    unsigned char digest[SHA256_DIGEST];
    size_t grid;
    if (argc != 2) {
        fprintf(stderr, "usage: %s <directory holding mesh_table.bin>\n", argv[0]);
        return 2;
    }
    if (gear_table_read(argv[1], &alloc, &table, msg, sizeof msg) != 0) {
        printf("refused: %s\n", msg);
        return 3;
    }
    /* one allocation from phase on (gear_table.h): the grids, then the rows in this order */
    grid = (size_t)table.n_phase * (size_t)table.n_mu;
    sha256((const unsigned char *)table.phase,
           ((size_t)table.n_phase + (size_t)table.n_mu + GEAR_TABLE_ROWS * grid) * sizeof(double), digest);
    sha256_hex(digest, hex);
    gear_table_free(&table, &alloc);
    printf("accepted %s\n", hex);
    return 0;
}
