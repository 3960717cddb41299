/* Prints, for each length given on the command line, the SHA-256 of the first bytes of a
 * deterministic pseudo-random buffer with both code paths (sha256: SHA extensions where the
 * CPU has them; sha256_portable), as "length digest digest". tests/test_fmu_native_c.py
 * compares them with Python's hashlib on the same buffer. */
#include <stdio.h>
#include <stdlib.h>

#include "sha256.h"

int main(int argc, char **argv) {
    size_t size = 0, i;
    unsigned char *data, a[SHA256_DIGEST], b[SHA256_DIGEST];
    char ha[2 * SHA256_DIGEST + 1], hb[2 * SHA256_DIGEST + 1];
    unsigned long x = 12345u;
    int k;
    for (k = 1; k < argc; k++) {
        size_t n = strtoul(argv[k], NULL, 10);
        if (n > size) size = n;
    }
    data = malloc(size + 1);
    if (data == NULL) return 2;
    for (i = 0; i < size; i++) {   /* the same linear congruential bytes as the Python side */
        x = (x * 1103515245u + 12345u) & 0xffffffffu;
        data[i] = (unsigned char)((x >> 16) & 0xffu);
    }
    for (k = 1; k < argc; k++) {
        size_t n = strtoul(argv[k], NULL, 10);
        sha256(data, n, a);
        sha256_portable(data, n, b);
        sha256_hex(a, ha);
        sha256_hex(b, hb);
        printf("%lu %s %s\n", (unsigned long)n, ha, hb);
    }
    free(data);
    return 0;
}
