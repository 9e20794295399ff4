/*
 * trifocal_floor: the compiled floor for the geometry core's two bulk operations.
 *
 *   construct  the trifocal tensor of three cameras, docs/conventions.md §1, eq. 22:
 *              T[n][u][v] = det[P_i[PAIRS[n]]; P_j[u]; P_k[v]], PAIRS = [(1,2), (2,0), (0,1)]
 *   check      the 42 algebraic constraints of docs/conventions.md §2 on T / ||T||_F, in this order:
 *              rank 3, epipolar 2, vertical 9, row 9, column 9, extended rank 10
 *
 * Plain C11 with libc and libm, no intrinsics, no threads: per-item code written once, with
 * strides, and run over blocks of BLOCK items laid out item-innermost, so that the compiler
 * vectorises across items (as numpy does across the batch axis). It is the floor a numpy core
 * is compared with, not a competitor to ship. Build (bench/native_bench.py does):
 *
 *   cc -O3 -march=native -std=c11 -fno-math-errno -o bench/build/trifocal_floor \
 *      bench/native/trifocal_floor.c -lm
 *
 * -fno-math-errno changes no value: it drops the errno branch after sqrt, which otherwise
 * stops the vectoriser (about 3.5x slower check). `trifocal_floor info` says whether it was on.
 *
 * Usage:
 *   trifocal_floor bench N [N ...]   time construct and check for N random camera triples;
 *                                    one JSON object per line on stdout
 *   trifocal_floor eval              read items from stdin, one per line:
 *                                      "C" and 36 numbers (P1, P2, P3 row-major) -> tensor + residuals
 *                                      "T" and 27 numbers (T[n][u][v])           -> residuals
 *                                    and print one JSON object per item (%.17g), so that a test
 *                                    can compare with the numpy core on inputs of its choosing
 *   trifocal_floor selftest          fast construction against 27 plain 4x4 determinants
 *   trifocal_floor info              compiler, whether math errno was on, block size (JSON)
 *
 * Options for bench: --reps R (timed repetitions, default 7), --seed S, --min-ms M (each
 * repetition runs whole passes over the N items until it lasts at least M ms, default 20, so
 * that N = 1 is not a measurement of clock_gettime).
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define NOINLINE __attribute__((noinline))
/* Keeps the compiler from merging repeated passes over the same input into one. */
#define BARRIER() __asm__ volatile("" ::: "memory")

enum { CAM = 12, CAMS = 36, TEN = 27, NRES = 42 };

static const int PAIRS[3][2] = {{1, 2}, {2, 0}, {0, 1}};
static const int UNORDERED[3][2] = {{0, 1}, {0, 2}, {1, 2}};

/* ---------------------------------------------------------------- random cameras */

/* splitmix64: the same stream as java.util.SplittableRandom(seed).nextLong(), so the Java
 * harness can draw the same cameras from the same seed. */
static uint64_t rng_state;

static uint64_t splitmix64(void) {
    uint64_t z = (rng_state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

/* uniform in [-1, 1), as 2 * SplittableRandom.nextDouble() - 1 */
static double uniform_pm1(void) { return 2.0 * ((double)(splitmix64() >> 11) * 0x1.0p-53) - 1.0; }

/* ---------------------------------------------------------------- construction (eq. 22) */

/* Fast form: for each n the pair of rows of P_i is a line L_n (six 2x2 minors); meeting it
 * with the plane P_j[u] gives the point w (the signed 3x3 minors of [P_i[a]; P_i[b]; P_j[u]]),
 * and T[n][u][v] = w . P_k[v] is the Laplace expansion of the 4x4 determinant along its last
 * row. Same value as the determinant, about a sixth of the multiplications. */
/* Per-item kernels read element j of their input at in[j * s] and write element k of their
 * output at out[k * rs]: s = rs = 1 for one item, BLOCK inside a transposed block. Every loop is
 * unrolled completely so that the block loop around an inlined call is straight-line code. */
#define UNROLL _Pragma("GCC unroll 27")
#define ALWAYS_INLINE static inline __attribute__((always_inline))

ALWAYS_INLINE void tensor_from_cameras(const double *restrict P, long s, double *restrict T,
                                       long rs) {
    /* P: the three cameras P_i, P_j, P_k, row-major, 36 numbers */
#define PI(r, c) P[s * (4 * (r) + (c))]
#define PJ(r, c) P[s * (12 + 4 * (r) + (c))]
#define PK(r, c) P[s * (24 + 4 * (r) + (c))]
    UNROLL for (int n = 0; n < 3; n++) {
        const int a = PAIRS[n][0], b = PAIRS[n][1];
        /* p_cd = a_c b_d - a_d b_c */
        double p01 = PI(a, 0) * PI(b, 1) - PI(a, 1) * PI(b, 0);
        double p02 = PI(a, 0) * PI(b, 2) - PI(a, 2) * PI(b, 0);
        double p03 = PI(a, 0) * PI(b, 3) - PI(a, 3) * PI(b, 0);
        double p12 = PI(a, 1) * PI(b, 2) - PI(a, 2) * PI(b, 1);
        double p13 = PI(a, 1) * PI(b, 3) - PI(a, 3) * PI(b, 1);
        double p23 = PI(a, 2) * PI(b, 3) - PI(a, 3) * PI(b, 2);
        UNROLL for (int u = 0; u < 3; u++) {
            double c0 = PJ(u, 0), c1 = PJ(u, 1), c2 = PJ(u, 2), c3 = PJ(u, 3);
            /* det3 of rows a, b, c over three columns, expanded along c */
            double m123 = c1 * p23 - c2 * p13 + c3 * p12;
            double m023 = c0 * p23 - c2 * p03 + c3 * p02;
            double m013 = c0 * p13 - c1 * p03 + c3 * p01;
            double m012 = c0 * p12 - c1 * p02 + c2 * p01;
            /* cofactors of the last row of the 4x4 matrix [a; b; c; x] */
            double w0 = -m123, w1 = m023, w2 = -m013, w3 = m012;
            UNROLL for (int v = 0; v < 3; v++)
                T[rs * (9 * n + 3 * u + v)] =
                    w0 * PK(v, 0) + w1 * PK(v, 1) + w2 * PK(v, 2) + w3 * PK(v, 3);
        }
    }
#undef PI
#undef PJ
#undef PK
}

/* Reference form, only for selftest: 27 plain 4x4 determinants by cofactor expansion. */
static double det4(const double M[4][4]) {
    double s = 0.0;
    for (int c = 0; c < 4; c++) {
        double m[3][3];
        for (int r = 1; r < 4; r++)
            for (int cc = 0, k = 0; cc < 4; cc++)
                if (cc != c) m[r - 1][k++] = M[r][cc];
        double d3 = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                    m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                    m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
        s += ((c & 1) ? -1.0 : 1.0) * M[0][c] * d3;
    }
    return s;
}

static void tensor_from_cameras_reference(const double *Pi, const double *Pj, const double *Pk,
                                          double *T) {
    for (int n = 0; n < 3; n++)
        for (int u = 0; u < 3; u++)
            for (int v = 0; v < 3; v++) {
                double M[4][4];
                memcpy(M[0], Pi + 4 * PAIRS[n][0], 4 * sizeof(double));
                memcpy(M[1], Pi + 4 * PAIRS[n][1], 4 * sizeof(double));
                memcpy(M[2], Pj + 4 * u, 4 * sizeof(double));
                memcpy(M[3], Pk + 4 * v, 4 * sizeof(double));
                T[9 * n + 3 * u + v] = det4((const double(*)[4])M);
            }
}

/* ---------------------------------------------------------------- constraints (section 2) */

ALWAYS_INLINE double det3v(const double *x, const double *y, const double *z) {
    /* d(x, y, z): determinant of the matrix with columns x, y, z */
    return x[0] * (y[1] * z[2] - y[2] * z[1]) - y[0] * (x[1] * z[2] - x[2] * z[1]) +
           z[0] * (x[1] * y[2] - x[2] * y[1]);
}

ALWAYS_INLINE void cross(const double *x, const double *y, double *out) {
    out[0] = x[1] * y[2] - x[2] * y[1];
    out[1] = x[2] * y[0] - x[0] * y[2];
    out[2] = x[0] * y[1] - x[1] * y[0];
}

/* eq. 24-25 */
ALWAYS_INLINE double Q(const double *l1, const double *l2, const double *l3, const double *l4) {
    return det3v(l1, l3, l4) * det3v(l1, l2, l4) - det3v(l2, l3, l4) * det3v(l1, l2, l3);
}

/* Unit vector orthogonal to x0, x1, x2 (the columns of a slice for its left null vector, the
 * rows for its right one): the smallest singular vector of M = [x0 x1 x2], as the core's SVD
 * gives it, up to sign. The cross products k0 = x1 x x2, k1 = x2 x x0, k2 = x0 x x1 are the
 * columns of cof(M) = det(M) M^-T, whose dominant singular vector that is. The largest k is
 * exact when M has rank 2 (a true tensor); off the manifold, REFINE power steps with
 * cof(M) cof(M)^T shrink its error by (s3/s2)^2 each, so for a tensor at distance 1e-3 from
 * the manifold the two agree to rounding. Far from it (s3 ~ s2) they do not: the floor does
 * not pay for a full 3x3 SVD. A slice of rank < 2 gives NaN. */
#ifndef REFINE
#define REFINE 2
#endif
ALWAYS_INLINE void null_of_three(const double *x0, const double *x1, const double *x2,
                                 double *out) {
    double k0[3], k1[3], k2[3];
    cross(x1, x2, k0);
    cross(x2, x0, k1);
    cross(x0, x1, k2);
    double s0 = k0[0] * k0[0] + k0[1] * k0[1] + k0[2] * k0[2];
    double s1 = k1[0] * k1[0] + k1[1] * k1[1] + k1[2] * k1[2];
    double s2 = k2[0] * k2[0] + k2[1] * k2[1] + k2[2] * k2[2];
    /* selects on values, not pointers, so that the block loop stays free of branches */
    double b0 = k0[0], b1 = k0[1], b2 = k0[2], sb = s0;
    int take = s1 > sb;
    b0 = take ? k1[0] : b0, b1 = take ? k1[1] : b1, b2 = take ? k1[2] : b2;
    sb = take ? s1 : sb;
    take = s2 > sb;
    b0 = take ? k2[0] : b0, b1 = take ? k2[1] : b1, b2 = take ? k2[2] : b2;
    UNROLL for (int it = 0; it < REFINE; it++) {
        double y0 = k0[0] * b0 + k0[1] * b1 + k0[2] * b2; /* y = cof(M)^T b */
        double y1 = k1[0] * b0 + k1[1] * b1 + k1[2] * b2;
        double y2 = k2[0] * b0 + k2[1] * b1 + k2[2] * b2;
        b0 = y0 * k0[0] + y1 * k1[0] + y2 * k2[0];        /* b = cof(M) y */
        b1 = y0 * k0[1] + y1 * k1[1] + y2 * k2[1];
        b2 = y0 * k0[2] + y1 * k1[2] + y2 * k2[2];
    }
    double inv = 1.0 / sqrt(b0 * b0 + b1 * b1 + b2 * b2);
    out[0] = b0 * inv;
    out[1] = b1 * inv;
    out[2] = b2 * inv;
}

/* Fiber of the tensor along one axis, as a 3-vector. */
#define AT(t, n, u, v) ((t)[9 * (n) + 3 * (u) + (v)])

ALWAYS_INLINE void constraints(const double *restrict T0, long s, double *restrict r, long rs) {
    double t[TEN], ss = 0.0;
    UNROLL for (int i = 0; i < TEN; i++) ss += T0[s * i] * T0[s * i];
    double inv = 1.0 / sqrt(ss);
    UNROLL for (int i = 0; i < TEN; i++) t[i] = T0[s * i] * inv;

    /* columns of each slice: col[n][v] = T[n][:, v]; rows are contiguous in t */
    double col[3][3][3];
    UNROLL for (int n = 0; n < 3; n++)
        UNROLL for (int v = 0; v < 3; v++)
            UNROLL for (int u = 0; u < 3; u++) col[n][v][u] = AT(t, n, u, v);

    int k = 0;
    /* rank: det T[n] */
    UNROLL for (int n = 0; n < 3; n++) r[rs * k++] = det3v(col[n][0], col[n][1], col[n][2]);

    /* epipolar: left null vectors (orthogonal to the columns), then right (to the rows) */
    double left[3][3], right[3][3];
    UNROLL for (int n = 0; n < 3; n++) {
        null_of_three(col[n][0], col[n][1], col[n][2], left[n]);
        null_of_three(t + 9 * n, t + 9 * n + 3, t + 9 * n + 6, right[n]);
    }
    r[rs * k++] = det3v(left[0], left[1], left[2]);
    r[rs * k++] = det3v(right[0], right[1], right[2]);

    /* vertical: fibers T[:, u, v] */
    UNROLL for (int p = 0; p < 3; p++)
        UNROLL for (int q = 0; q < 3; q++) {
            int k2 = UNORDERED[p][0], l2 = UNORDERED[p][1];
            int k3 = UNORDERED[q][0], l3 = UNORDERED[q][1];
            double a[3], b[3], c[3], d[3];
            UNROLL for (int n = 0; n < 3; n++) {
                a[n] = AT(t, n, k2, k3);
                b[n] = AT(t, n, l2, k3);
                c[n] = AT(t, n, k2, l3);
                d[n] = AT(t, n, l2, l3);
            }
            r[rs * k++] = Q(a, b, c, d);
        }
    /* row: fibers T[n, :, v] */
    UNROLL for (int p = 0; p < 3; p++)
        UNROLL for (int q = 0; q < 3; q++) {
            int k1 = UNORDERED[p][0], l1 = UNORDERED[p][1];
            int k3 = UNORDERED[q][0], l3 = UNORDERED[q][1];
            r[rs * k++] = Q(col[k1][k3], col[l1][k3], col[k1][l3], col[l1][l3]);
        }
    /* column: fibers T[n, u, :], contiguous */
    UNROLL for (int p = 0; p < 3; p++)
        UNROLL for (int q = 0; q < 3; q++) {
            int k1 = UNORDERED[p][0], l1 = UNORDERED[p][1];
            int k2 = UNORDERED[q][0], l2 = UNORDERED[q][1];
            r[rs * k++] = Q(&AT(t, k1, k2, 0), &AT(t, l1, k2, 0), &AT(t, k1, l2, 0),
                       &AT(t, l1, l2, 0));
        }

    /* extended rank: det(sum_n lam_n T[n]) = sum_{a,b,c} lam_a lam_b lam_c
     * d(T[a][:,0], T[b][:,1], T[c][:,2]) (multilinearity in the columns); D[a][b][c] is that
     * mixed determinant, and each coefficient sums it over the orderings of its monomial. */
    double D[3][3][3];
    UNROLL for (int b = 0; b < 3; b++)
        UNROLL for (int c = 0; c < 3; c++) {
            double x[3];
            cross(col[b][1], col[c][2], x);
            UNROLL for (int a = 0; a < 3; a++)
                D[a][b][c] = col[a][0][0] * x[0] + col[a][0][1] * x[1] + col[a][0][2] * x[2];
        }
    /* order: lam0^3, lam1^3, lam2^3 (= rank), then lam_a^2 lam_b for (a, b) = (0,1), (0,2),
     * (1,0), (1,2), (2,0), (2,1), then lam0 lam1 lam2 */
    UNROLL for (int a = 0; a < 3; a++) r[rs * k++] = D[a][a][a];
    static const int SQ[6][2] = {{0, 1}, {0, 2}, {1, 0}, {1, 2}, {2, 0}, {2, 1}};
    UNROLL for (int s = 0; s < 6; s++) {
        int a = SQ[s][0], b = SQ[s][1];
        r[rs * k++] = D[a][a][b] + D[a][b][a] + D[b][a][a];
    }
    r[rs * k++] = D[0][1][2] + D[0][2][1] + D[1][0][2] + D[1][2][0] + D[2][0][1] + D[2][1][0];
}

/* ---------------------------------------------------------------- batch kernels */

/* Items per block: 4 doubles fill an AVX2 register; 8 (AVX-512) measured slower here. */
#ifndef BLOCK
#define BLOCK 4
#endif

/* Whole blocks are transposed to item-innermost, computed, and transposed back, so the kernels
 * take and return the (N, 36) and (N, 27) arrays a caller has; the transposes are timed. The
 * last N mod BLOCK items go one at a time. */
static NOINLINE void construct_batch(size_t n, const double *restrict cams,
                                     double *restrict tensors) {
    double in[CAMS * BLOCK], out[TEN * BLOCK];
    size_t i0 = 0;
    for (; i0 + BLOCK <= n; i0 += BLOCK) {
        for (int b = 0; b < BLOCK; b++)
            for (int j = 0; j < CAMS; j++) in[BLOCK * j + b] = cams[CAMS * (i0 + b) + j];
        for (int b = 0; b < BLOCK; b++) tensor_from_cameras(in + b, BLOCK, out + b, BLOCK);
        for (int b = 0; b < BLOCK; b++)
            for (int k = 0; k < TEN; k++) tensors[TEN * (i0 + b) + k] = out[BLOCK * k + b];
    }
    for (; i0 < n; i0++) tensor_from_cameras(cams + CAMS * i0, 1, tensors + TEN * i0, 1);
}

static NOINLINE void check_batch(size_t n, const double *restrict tensors,
                                 double *restrict res) {
    double in[TEN * BLOCK], out[NRES * BLOCK];
    size_t i0 = 0;
    for (; i0 + BLOCK <= n; i0 += BLOCK) {
        for (int b = 0; b < BLOCK; b++)
            for (int j = 0; j < TEN; j++) in[BLOCK * j + b] = tensors[TEN * (i0 + b) + j];
        for (int b = 0; b < BLOCK; b++) constraints(in + b, BLOCK, out + b, BLOCK);
        for (int b = 0; b < BLOCK; b++)
            for (int k = 0; k < NRES; k++) res[NRES * (i0 + b) + k] = out[BLOCK * k + b];
    }
    for (; i0 < n; i0++) constraints(tensors + TEN * i0, 1, res + NRES * i0, 1);
}

/* ---------------------------------------------------------------- timing */

static double clock_s(clockid_t id) {
    struct timespec ts;
    clock_gettime(id, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double now_s(void) { return clock_s(CLOCK_MONOTONIC); }

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median_of(double *x, int n) {
    qsort(x, (size_t)n, sizeof(double), cmp_double);
    return n % 2 ? x[n / 2] : 0.5 * (x[n / 2 - 1] + x[n / 2]);
}

typedef void (*kernel_fn)(size_t, const double *, double *);

typedef struct {
    double median, best, cpu_median; /* seconds for one pass over the n items */
    long passes;                      /* passes per repetition */
} timing;

/* reps repetitions of `passes` passes, chosen once so that a repetition lasts at least min_s.
 * Wall time (CLOCK_MONOTONIC) is the figure; this thread's CPU time is kept beside it, since
 * on a shared machine the two differ by the time other processes took the core. */
static timing time_kernel(kernel_fn f, size_t n, const double *in, double *out, int reps,
                          double min_s) {
    timing t = {0, 0, 0, 1};
    for (;;) { /* calibrate; this also warms caches and the branch predictor */
        double t0 = now_s();
        for (long p = 0; p < t.passes; p++) {
            f(n, in, out);
            BARRIER();
        }
        double dt = now_s() - t0;
        if (dt >= min_s) break;
        t.passes *= dt > 0 ? (long)fmin(100.0, fmax(2.0, 1.2 * min_s / dt)) : 100;
    }
    double *wall = malloc(sizeof(double) * (size_t)reps);
    double *cpu = malloc(sizeof(double) * (size_t)reps);
    for (int r = 0; r < reps; r++) {
        double t0 = now_s(), c0 = clock_s(CLOCK_THREAD_CPUTIME_ID);
        for (long p = 0; p < t.passes; p++) {
            f(n, in, out);
            BARRIER();
        }
        cpu[r] = (clock_s(CLOCK_THREAD_CPUTIME_ID) - c0) / (double)t.passes;
        wall[r] = (now_s() - t0) / (double)t.passes;
    }
    t.median = median_of(wall, reps);
    t.best = wall[0];
    t.cpu_median = median_of(cpu, reps);
    free(wall);
    free(cpu);
    return t;
}

static void emit(const char *op, size_t n, timing t, int reps) {
    double per = 1e9 / (double)n;
    printf("{\"impl\":\"c\",\"op\":\"%s\",\"n\":%zu,\"seconds\":%.6e,\"best_seconds\":%.6e,"
           "\"cpu_seconds\":%.6e,\"per_item_ns\":%.3f,\"best_per_item_ns\":%.3f,"
           "\"cpu_per_item_ns\":%.3f,\"reps\":%d,\"passes_per_rep\":%ld}\n",
           op, n, t.median, t.best, t.cpu_median, per * t.median, per * t.best,
           per * t.cpu_median, reps, t.passes);
    fflush(stdout);
}

static int run_bench(int argc, char **argv) {
    int reps = 7;
    double min_ms = 20.0;
    uint64_t seed = 20240905;
    size_t ns[64];
    int nn = 0;
    for (int a = 0; a < argc; a++) {
        if (!strcmp(argv[a], "--reps") && a + 1 < argc) reps = atoi(argv[++a]);
        else if (!strcmp(argv[a], "--min-ms") && a + 1 < argc) min_ms = atof(argv[++a]);
        else if (!strcmp(argv[a], "--seed") && a + 1 < argc) seed = strtoull(argv[++a], 0, 10);
        else if (nn < 64) {
            long v = atol(argv[a]);
            if (v <= 0) {
                fprintf(stderr, "trifocal_floor: N must be a positive integer, got '%s'\n", argv[a]);
                return 2;
            }
            ns[nn++] = (size_t)v;
        }
    }
    if (nn == 0 || reps < 1) {
        fprintf(stderr, "usage: trifocal_floor bench [--reps R] [--min-ms M] [--seed S] N [N ...]\n");
        return 2;
    }
    for (int i = 0; i < nn; i++) {
        size_t n = ns[i];
        double *cams = malloc(sizeof(double) * CAMS * n);
        double *tensors = malloc(sizeof(double) * TEN * n);
        double *res = malloc(sizeof(double) * NRES * n);
        if (!cams || !tensors || !res) {
            fprintf(stderr, "trifocal_floor: out of memory for N = %zu\n", n);
            return 1;
        }
        rng_state = seed;
        for (size_t j = 0; j < CAMS * n; j++) cams[j] = uniform_pm1();
        emit("construct", n, time_kernel(construct_batch, n, cams, tensors, reps, 1e-3 * min_ms),
             reps);
        /* Tensors as a service receives them: estimated, so slightly off the manifold. */
        for (size_t j = 0; j < TEN * n; j++) tensors[j] += 1e-3 * uniform_pm1();
        emit("check", n, time_kernel(check_batch, n, tensors, res, reps, 1e-3 * min_ms), reps);
        double sink = 0.0; /* use the results, and catch a kernel that produced NaN */
        for (size_t j = 0; j < NRES * n; j++) sink += res[j];
        if (!isfinite(sink)) {
            fprintf(stderr, "trifocal_floor: non-finite residuals for N = %zu\n", n);
            return 1;
        }
        free(cams);
        free(tensors);
        free(res);
    }
    return 0;
}

/* ---------------------------------------------------------------- eval and selftest */

static void print_array(const char *name, const double *x, int n) {
    printf("\"%s\":[", name);
    for (int i = 0; i < n; i++) printf(i ? ",%.17g" : "%.17g", x[i]);
    printf("]");
}

static int run_eval(void) {
    char kind[8];
    long item = 0;
    while (scanf("%7s", kind) == 1) {
        double x[CAMS], T[TEN], r[NRES];
        int want = !strcmp(kind, "C") ? CAMS : !strcmp(kind, "T") ? TEN : -1;
        if (want < 0) {
            fprintf(stderr, "trifocal_floor eval: item %ld: expected 'C' or 'T', got '%s'\n",
                    item, kind);
            return 2;
        }
        for (int i = 0; i < want; i++)
            if (scanf("%lf", &x[i]) != 1) {
                fprintf(stderr, "trifocal_floor eval: item %ld: expected %d numbers\n", item,
                        want);
                return 2;
            }
        if (want == CAMS) tensor_from_cameras(x, 1, T, 1);
        else memcpy(T, x, sizeof T);
        constraints(T, 1, r, 1);
        printf("{");
        print_array("tensor", T, TEN);
        printf(",");
        print_array("residuals", r, NRES);
        printf("}\n");
        item++;
    }
    return 0;
}

static int run_selftest(void) {
    rng_state = 1;
    double worst = 0.0;
    for (int i = 0; i < 1000; i++) {
        double c[CAMS], a[TEN], b[TEN], scale = 0.0;
        for (int j = 0; j < CAMS; j++) c[j] = uniform_pm1();
        tensor_from_cameras(c, 1, a, 1);
        tensor_from_cameras_reference(c, c + CAM, c + 2 * CAM, b);
        for (int j = 0; j < TEN; j++) scale = fmax(scale, fabs(b[j]));
        for (int j = 0; j < TEN; j++) worst = fmax(worst, fabs(a[j] - b[j]) / scale);
    }
    printf("{\"selftest\":\"construct_vs_4x4_determinants\",\"max_relative_error\":%.3e}\n", worst);
    return worst < 1e-12 ? 0 : 1;
}

static int run_info(void) {
#ifdef __NO_MATH_ERRNO__
    const char *errno_flag = "false";
#else
    const char *errno_flag = "true";
#endif
    printf("{\"compiler\":\"%s\",\"math_errno\":%s,\"block\":%d}\n", __VERSION__, errno_flag,
           BLOCK);
    return 0;
}

int main(int argc, char **argv) {
    if (argc >= 2 && !strcmp(argv[1], "info")) return run_info();
    if (argc >= 2 && !strcmp(argv[1], "bench")) return run_bench(argc - 2, argv + 2);
    if (argc >= 2 && !strcmp(argv[1], "eval")) return run_eval();
    if (argc >= 2 && !strcmp(argv[1], "selftest")) return run_selftest();
    fprintf(stderr, "usage: trifocal_floor bench N [N ...] | eval < items | selftest | info\n");
    return 2;
}
