/* SHA-256 message digest, written from FIPS PUB 180-4 (NIST, 2015), sections 4.1.2,
 * 4.2.2, 5.1.1, 5.3.3 and 6.2: used to verify the FMU's resource files against the
 * hashes compiled into it and to checksum serialized FMU states. */
#include "sha256.h"

#include <stdint.h>
#include <string.h>

static const uint32_t K[64] = {
    0x428a2f98u, 0x71374491u, 0xb5c0fbcfu, 0xe9b5dba5u, 0x3956c25bu, 0x59f111f1u, 0x923f82a4u, 0xab1c5ed5u,
    0xd807aa98u, 0x12835b01u, 0x243185beu, 0x550c7dc3u, 0x72be5d74u, 0x80deb1feu, 0x9bdc06a7u, 0xc19bf174u,
    0xe49b69c1u, 0xefbe4786u, 0x0fc19dc6u, 0x240ca1ccu, 0x2de92c6fu, 0x4a7484aau, 0x5cb0a9dcu, 0x76f988dau,
    0x983e5152u, 0xa831c66du, 0xb00327c8u, 0xbf597fc7u, 0xc6e00bf3u, 0xd5a79147u, 0x06ca6351u, 0x14292967u,
    0x27b70a85u, 0x2e1b2138u, 0x4d2c6dfcu, 0x53380d13u, 0x650a7354u, 0x766a0abbu, 0x81c2c92eu, 0x92722c85u,
    0xa2bfe8a1u, 0xa81a664bu, 0xc24b8b70u, 0xc76c51a3u, 0xd192e819u, 0xd6990624u, 0xf40e3585u, 0x106aa070u,
    0x19a4c116u, 0x1e376c08u, 0x2748774cu, 0x34b0bcb5u, 0x391c0cb3u, 0x4ed8aa4au, 0x5b9cca4fu, 0x682e6ff3u,
    0x748f82eeu, 0x78a5636fu, 0x84c87814u, 0x8cc70208u, 0x90befffau, 0xa4506cebu, 0xbef9a3f7u, 0xc67178f2u};

#define ROTR(x, n) (((x) >> (n)) | ((x) << (32 - (n))))

static void compress(uint32_t h[8], const unsigned char block[64]) {
    uint32_t w[64], a, b, c, d, e, f, g, hh, t1, t2;
    int i;
    for (i = 0; i < 16; i++)
        w[i] = ((uint32_t)block[4 * i] << 24) | ((uint32_t)block[4 * i + 1] << 16) | ((uint32_t)block[4 * i + 2] << 8)
               | (uint32_t)block[4 * i + 3];
    for (i = 16; i < 64; i++) {
        uint32_t s0 = ROTR(w[i - 15], 7) ^ ROTR(w[i - 15], 18) ^ (w[i - 15] >> 3);
        uint32_t s1 = ROTR(w[i - 2], 17) ^ ROTR(w[i - 2], 19) ^ (w[i - 2] >> 10);
        w[i] = w[i - 16] + s0 + w[i - 7] + s1;
    }
    a = h[0]; b = h[1]; c = h[2]; d = h[3]; e = h[4]; f = h[5]; g = h[6]; hh = h[7];
    for (i = 0; i < 64; i++) {
        t1 = hh + (ROTR(e, 6) ^ ROTR(e, 11) ^ ROTR(e, 25)) + ((e & f) ^ (~e & g)) + K[i] + w[i];
        t2 = (ROTR(a, 2) ^ ROTR(a, 13) ^ ROTR(a, 22)) + ((a & b) ^ (a & c) ^ (b & c));
        hh = g; g = f; f = e; e = d + t1; d = c; c = b; b = a; a = t1 + t2;
    }
    h[0] += a; h[1] += b; h[2] += c; h[3] += d; h[4] += e; h[5] += f; h[6] += g; h[7] += hh;
}

#if defined(__x86_64__) && defined(__GNUC__)
/* The same compression with the x86 SHA extensions (SHA-NI: sha256rnds2 does two rounds,
 * sha256msg1/msg2 the message schedule; Intel, "Intel SHA Extensions", 2013), about 6x the
 * portable code: the gear FMU hashes its mesh table (0.85 MB for the paper set) at every fmi2Instantiate. The state
 * is held as the instructions want it, (a, b, e, f) and (c, d, g, h). Used only where CPUID
 * reports SHA, SSSE3 and SSE4.1 (has_sha_extensions), and only for inputs of at least
 * SHA_NI_MIN_BLOCKS blocks: CPUID traps to the hypervisor in a virtual machine (about 5 us a
 * call), which would make the 1 KB FMU-state checksums slower, and the result is not cached
 * (no mutable global state). */
#include <cpuid.h>
#include <immintrin.h>
#define HAVE_SHA_EXTENSIONS 1
#define SHA_NI_MIN_BLOCKS 1024   /* 64 KiB: the portable code takes ~0.3 ms for it */

__attribute__((target("sha,ssse3,sse4.1"))) static void compress_blocks_sha_ni(uint32_t h[8],
                                                                                 const unsigned char *data,
                                                                                 size_t blocks) {
    const __m128i byte_swap = _mm_set_epi64x(0x0c0d0e0f08090a0bLL, 0x0405060700010203LL);
    __m128i abcd = _mm_loadu_si128((const __m128i *)(const void *)h);
    __m128i efgh = _mm_loadu_si128((const __m128i *)(const void *)(h + 4));
    __m128i cdab = _mm_shuffle_epi32(abcd, 0xB1);
    __m128i s1 = _mm_shuffle_epi32(efgh, 0x1B);              /* the lanes h g f e */
    __m128i s0 = _mm_alignr_epi8(cdab, s1, 8);               /* (a, b, e, f) */
    size_t k;
    s1 = _mm_blend_epi16(s1, cdab, 0xF0);                    /* (c, d, g, h) */
    for (k = 0; k < blocks; k++, data += 64) {
        __m128i w[4], msg, save0 = s0, save1 = s1;
        int g;
        for (g = 0; g < 16; g++) {
            if (g < 4) {
                w[g] = _mm_shuffle_epi8(_mm_loadu_si128((const __m128i *)(const void *)(data + 16 * g)), byte_swap);
            } else {   /* W[t] = s1(W[t-2]) + W[t-7] + s0(W[t-15]) + W[t-16], four words at a time */
                __m128i t = _mm_sha256msg1_epu32(w[g % 4], w[(g + 1) % 4]);
                t = _mm_add_epi32(t, _mm_alignr_epi8(w[(g + 3) % 4], w[(g + 2) % 4], 4));
                w[g % 4] = _mm_sha256msg2_epu32(t, w[(g + 3) % 4]);
            }
            msg = _mm_add_epi32(w[g % 4], _mm_loadu_si128((const __m128i *)(const void *)(K + 4 * g)));
            s1 = _mm_sha256rnds2_epu32(s1, s0, msg);
            s0 = _mm_sha256rnds2_epu32(s0, s1, _mm_shuffle_epi32(msg, 0x0E));
        }
        s0 = _mm_add_epi32(s0, save0);
        s1 = _mm_add_epi32(s1, save1);
    }
    {
        __m128i feba = _mm_shuffle_epi32(s0, 0x1B);
        __m128i dchg = _mm_shuffle_epi32(s1, 0xB1);
        _mm_storeu_si128((__m128i *)(void *)h, _mm_blend_epi16(feba, dchg, 0xF0));
        _mm_storeu_si128((__m128i *)(void *)(h + 4), _mm_alignr_epi8(dchg, feba, 8));
    }
}

static int has_sha_extensions(void) {
    unsigned int a, b, c, d;
    if (!__get_cpuid(1, &a, &b, &c, &d) || !(c & (1u << 9)) || !(c & (1u << 19))) return 0;   /* SSSE3, SSE4.1 */
    if (__get_cpuid_max(0, NULL) < 7) return 0;
    __cpuid_count(7, 0, a, b, c, d);
    return (b >> 29) & 1u;                                                                     /* SHA */
}
#endif

/* The message blocks of data, portable code or (use_extensions and where available) SHA-NI. */
static void compress_blocks(uint32_t h[8], const unsigned char *data, size_t blocks, int use_extensions) {
    size_t i;
#ifdef HAVE_SHA_EXTENSIONS
    if (use_extensions && blocks >= SHA_NI_MIN_BLOCKS && has_sha_extensions()) {
        compress_blocks_sha_ni(h, data, blocks);
        return;
    }
#else
    (void)use_extensions;
#endif
    for (i = 0; i < blocks; i++) compress(h, data + 64 * i);
}

static void sha256_with(const unsigned char *data, size_t len, unsigned char digest[SHA256_DIGEST],
                        int use_extensions) {
    uint32_t h[8] = {0x6a09e667u, 0xbb67ae85u, 0x3c6ef372u, 0xa54ff53au,
                     0x510e527fu, 0x9b05688cu, 0x1f83d9abu, 0x5be0cd19u};
    unsigned char tail[128];
    size_t full = len / 64, rest = len % 64, i, n;
    uint64_t bits = (uint64_t)len * 8u;
    compress_blocks(h, data, full, use_extensions);
    memset(tail, 0, sizeof tail);
    if (rest > 0) memcpy(tail, data + 64 * full, rest);
    tail[rest] = 0x80;
    n = rest + 1 + 8 <= 64 ? 64 : 128;
    for (i = 0; i < 8; i++) tail[n - 1 - i] = (unsigned char)(bits >> (8 * i));
    compress_blocks(h, tail, n / 64, use_extensions);
    for (i = 0; i < 8; i++) {
        digest[4 * i] = (unsigned char)(h[i] >> 24);
        digest[4 * i + 1] = (unsigned char)(h[i] >> 16);
        digest[4 * i + 2] = (unsigned char)(h[i] >> 8);
        digest[4 * i + 3] = (unsigned char)h[i];
    }
}

void sha256(const unsigned char *data, size_t len, unsigned char digest[SHA256_DIGEST]) {
    sha256_with(data, len, digest, 1);
}

void sha256_portable(const unsigned char *data, size_t len, unsigned char digest[SHA256_DIGEST]) {
    sha256_with(data, len, digest, 0);
}

void sha256_hex(const unsigned char digest[SHA256_DIGEST], char hex[2 * SHA256_DIGEST + 1]) {
    static const char digits[] = "0123456789abcdef";
    int i;
    for (i = 0; i < SHA256_DIGEST; i++) {
        hex[2 * i] = digits[digest[i] >> 4];
        hex[2 * i + 1] = digits[digest[i] & 15];
    }
    hex[2 * SHA256_DIGEST] = '\0';
}
