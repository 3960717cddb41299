/* SHA-256 (FIPS PUB 180-4, Secure Hash Standard, NIST 2015, section 6.2). */
#ifndef GEARMODEL_SHA256_H
#define GEARMODEL_SHA256_H
#include <stddef.h>
#define SHA256_DIGEST 32
/* With the x86 SHA extensions where the CPU has them, else the portable code: the same digest. */
void sha256(const unsigned char *data, size_t len, unsigned char digest[SHA256_DIGEST]);
/* The portable code only (to test the other path against). */
void sha256_portable(const unsigned char *data, size_t len, unsigned char digest[SHA256_DIGEST]);
/* Lower-case hexadecimal form of a digest (65 bytes with the terminator). */
void sha256_hex(const unsigned char digest[SHA256_DIGEST], char hex[2 * SHA256_DIGEST + 1]);
#endif
