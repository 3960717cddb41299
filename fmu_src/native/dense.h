/* Small dense matrices (row-major double arrays, n <= DENSE_MAX; dense_expm_work any n): the matrix
 * exponential, a linear solve and the largest eigenvalue of a symmetric matrix, for
 * the exponential integrators of the native model units. */
#ifndef GEARMODEL_DENSE_H
#define GEARMODEL_DENSE_H

#define DENSE_MAX 32

/* The instruction sets of the hot loops (the sub-steps, the products of the matrix exponential),
 * one clone each, chosen at load time by GCC's function multi-versioning on x86-64 Linux:
 * AVX-512F, AVX2 and baseline x86-64. Without floating-point contraction every clone gives
 * the same bits (GEARMODEL_BASELINE_ONLY builds the baseline alone, which
 * tests/test_fmu_native_c.py compares bit for bit); the clones say so themselves
 * (optimize("fp-contract=off")), because AVX-512F has fused multiply-adds, which GCC's default
 * (-ffp-contract=fast) would use in that clone alone when the shipped source is compiled
 * without this project's flags. None under the address sanitizer. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__) \
    && !defined(__SANITIZE_ADDRESS__) && !defined(GEARMODEL_BASELINE_ONLY)
#define DENSE_HOT_CLONES __attribute__((target_clones("avx512f", "avx2", "default"), optimize("fp-contract=off")))
#else
#define DENSE_HOT_CLONES
#endif

/* out = exp(a) (n x n) by scaling and squaring with the [6/6] Pade approximant. 0 on
 * success, nonzero if n is out of range or the Pade denominator is singular. */
int dense_expm(int n, const double *a, double *out);

/* The doubles of workspace dense_expm_work needs for an n x n matrix. */
#define DENSE_EXPM_WORK(n) (6 * (n) * (n))

/* dense_expm for any n >= 1, in the caller's workspace of DENSE_EXPM_WORK(n) doubles (the
 * same operations: dense_expm runs it in DENSE_MAX-sized stack arrays). */
int dense_expm_work(int n, const double *a, double *out, double *work);

/* Solve a x = b in place (a: n x n, destroyed; b: n x m, overwritten by x) by Gaussian
 * elimination with partial pivoting. 0 on success, nonzero if a is singular. */
int dense_solve(int n, double *a, int m, double *b);

/* The largest eigenvalue of the symmetric n x n matrix a (cyclic Jacobi rotations). */
double dense_sym_max_eigenvalue(int n, const double *a);

/* c (n x p) = a (n x m) b (m x p); c overlaps neither a nor b. */
void dense_matmul(int n, int m, int p, const double *restrict a, const double *restrict b, double *restrict c);

/* The balancing of an exponential integrator's (A, B) for step h (nx states, nb inputs):
 * as = D^-1 A D, bs = D^-1 B S with the state scales dsc (D = diag(dsc), given) and the input
 * scales ssc (S = diag(ssc), returned) that bring each column of h bs to the 1-norm of h as. */
void dense_balance(int nx, int nb, const double *a, const double *b, const double *dsc, double h, double *as,
                   double *bs, double *ssc);

/* The doubles of workspace dense_phi_blocks needs for nx states, nb inputs and 2 levels. */
#define DENSE_PHI_WORK(nx, nb) (2 * ((nx) + 2 * (nb)) * ((nx) + 2 * (nb)) + DENSE_EXPM_WORK((nx) + 2 * (nb)))

/* [exp(A h), h phi_1(A h) B, h phi_2(A h) B] (levels 1: the first two; e1 unused, may be NULL)
 * of (as, bs) (nx x nx, nx x nb) from one block exponential (Van Loan), in the caller's
 * workspace of DENSE_PHI_WORK(nx, nb) doubles. 0 on success, nonzero for levels other than 1 or 2 and
 * as dense_expm_work. */
int dense_phi_blocks(int nx, int nb, const double *as, const double *bs, double h, int levels, double *work,
                     double *e, double *e0, double *e1);

/* The matrices of one ExpRK3 step h (gearmodel.dynamics.propagator._make_propagator) of x' = A x + B u:
 * phi = exp(A h), g0 = h phi_1(A h) B, g1 = h phi_2(A h) B; phi_s2, g0_s2 at h/3; phi_s3, g0_s3,
 * g1_s3 at 2h/3 (phi_s2 and phi_s3 nx x nx, the g* nx x nb). Computed balanced (dense_balance with
 * the state scales dsc) and returned unscaled. */
typedef struct {
    double *phi, *g0, *g1, *phi_s2, *g0_s2, *phi_s3, *g0_s3, *g1_s3;
} DenseExpRK3;

/* The doubles of workspace dense_exprk3 needs for nx states and nb inputs. */
#define DENSE_EXPRK3_WORK(nx, nb) (4 * (nx) * (nx) + 6 * (nx) * (nb) + (nb) + DENSE_PHI_WORK(nx, nb))

/* dense_exprk3: 0 on success, nonzero as dense_expm_work; work: DENSE_EXPRK3_WORK(nx, nb) doubles. */
int dense_exprk3(int nx, int nb, const double *a, const double *b, const double *dsc, double h, double *work,
                 const DenseExpRK3 *out);

#endif
