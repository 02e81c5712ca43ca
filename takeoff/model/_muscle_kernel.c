/* Muscle geometry kernel: the arithmetic of muscle_evaluation.SinglePosePlan.outputs in C, pose by pose.
 *
 * Python calls poses(program, constants, q, work, out) with five C-contiguous buffers, laid out by
 * muscle_evaluation.SinglePosePlan._kernel_arrays:
 *   program   int32:   [c, n_res, n_spans, n_groups, blend_off,
 *                      per span (n_terms, v, coords_off, rec_off, g0, g1), per group (n_terms, o0, n_members, w0),
 *                      then, at coords_off, the span's v coordinate indices and, at rec_off, its n_terms monomial
 *                      entries: parent << 5 | j, monomial r = monomial parent * x_j (entry 0: the constant 1)]
 *   constants float64: [centre (c), inv_scale (c), W of all groups, row-major (n_members, n_terms), each at w0]
 *   q         float64 (n, c)  poses, rad / m;  x = (q - centre) * inv_scale
 *   work      float64 at least c + max over spans of n_terms * kp   (x, then one span's Z)
 *   out       float64 (n, n_res): per pose, out[o0 + a * k + j] = sum_t W[a, t] Z[t, j],  k = 1 + v
 * At blend_off (0: none), blended muscles (muscle_blend): [n_blends, per blend (coordinate, k, below, above,
 * pair_of_coordinate, n_pairs, n_pairs x (pair_below, pair_above))], out indices of the two halves' lengths and
 * moment arms, and constants[k], [k + 1] = at, width; after the products the lower half's slots get the blended
 * muscle: l = l_b + s (l_a - l_b), r = r_b + s (r_a - r_b), r_j -= ds/dq_j (l_a - l_b).
 * Z (n_terms, kp) holds [monomial, -d monomial / dq_1 .. -d monomial / dq_v] in rows padded with zeros to kp, a
 * multiple of 4; its rows come from their parents' by forward differentiation (row r = row parent * x_j, and
 * column 1 + j gains monomial parent * dx_j/dq_j), so it costs one short vector operation per monomial. A span's
 * groups are its degree bands (a lower one multiplies a prefix of the rows). Z lives one span at a time in the
 * first-level cache; W is read once. On x86-64 processors with AVX2 and FMA (checked at import) the products use
 * them; elsewhere plain C. The GIL is released while it runs; work and out must not be shared between threads.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

/* out (nm, k) = W (nm, nt) @ Z (nt, kp)[:, :k], plain C: KP constant and B members at a time, so that the
 * compiler unrolls and vectorises and the B * KP sums are independent */
#define C_GROUP(KP, B)                                                                                    \
    static void c_group_##KP(const double *W, const double *Z, double *out, int64_t nm, int64_t nt, int64_t k) \
    {                                                                                                     \
        int64_t a = 0;                                                                                    \
        for (; a + B <= nm; a += B) {                                                                     \
            double s[B][KP] = {{0}};                                                                      \
            for (int64_t t = 0; t < nt; t++)                                                              \
                for (int b = 0; b < B; b++)                                                               \
                    for (int j = 0; j < KP; j++) s[b][j] += W[(a + b) * nt + t] * Z[t * KP + j];          \
            for (int b = 0; b < B; b++)                                                                   \
                for (int64_t j = 0; j < k; j++) out[(a + b) * k + j] = s[b][j];                           \
        }                                                                                                 \
        for (; a < nm; a++) {                                                                             \
            double s[KP] = {0};                                                                           \
            for (int64_t t = 0; t < nt; t++)                                                              \
                for (int j = 0; j < KP; j++) s[j] += W[a * nt + t] * Z[t * KP + j];                       \
            for (int64_t j = 0; j < k; j++) out[a * k + j] = s[j];                                        \
        }                                                                                                 \
    }
C_GROUP(4, 4)
C_GROUP(8, 2)

static void c_group(const double *W, const double *Z, double *out, int64_t nm, int64_t nt, int64_t k, int64_t kp)
{
    if (kp == 4) {
        c_group_4(W, Z, out, nm, nt, k);
    } else if (kp == 8) {
        c_group_8(W, Z, out, nm, nt, k);
    } else {
        for (int64_t a = 0; a < nm; a++)
            for (int64_t j = 0; j < k; j++) {
                double s = 0.0;
                for (int64_t t = 0; t < nt; t++) s += W[a * nt + t] * Z[t * kp + j];
                out[a * k + j] = s;
            }
    }
}

static int use_avx2 = 0; /* set at import where the processor has AVX2 and FMA */

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define HAVE_AVX2_PATH 1
#define AVX2 __attribute__((target("avx2,fma")))
/* B members at once, each with KV four-double accumulators, and U of those sets over alternate terms t: the
 * B * KV * U independent sums (8 or more) hide the FMA latency also for the last one or two members */
#define AVX_BLOCK(KV, B, U)                                                                               \
    static AVX2 void avx_##KV##_##B(const double *W, const double *Z, double *out, int64_t nt, int64_t k) \
    {                                                                                                     \
        __m256d s[U][B][KV];                                                                              \
        for (int c = 0; c < U; c++)                                                                       \
            for (int b = 0; b < B; b++)                                                                   \
                for (int h = 0; h < KV; h++) s[c][b][h] = _mm256_setzero_pd();                            \
        int64_t t = 0;                                                                                    \
        for (; t + U <= nt; t += U)                                                                       \
            for (int c = 0; c < U; c++) {                                                                 \
                __m256d z[KV];                                                                            \
                for (int h = 0; h < KV; h++) z[h] = _mm256_loadu_pd(Z + ((t + c) * KV + h) * 4);          \
                for (int b = 0; b < B; b++) {                                                             \
                    const __m256d u = _mm256_broadcast_sd(W + b * nt + t + c);                            \
                    for (int h = 0; h < KV; h++) s[c][b][h] = _mm256_fmadd_pd(u, z[h], s[c][b][h]);       \
                }                                                                                         \
            }                                                                                             \
        for (; t < nt; t++) {                                                                             \
            __m256d z[KV];                                                                                \
            for (int h = 0; h < KV; h++) z[h] = _mm256_loadu_pd(Z + (t * KV + h) * 4);                    \
            for (int b = 0; b < B; b++) {                                                                 \
                const __m256d u = _mm256_broadcast_sd(W + b * nt + t);                                    \
                for (int h = 0; h < KV; h++) s[0][b][h] = _mm256_fmadd_pd(u, z[h], s[0][b][h]);           \
            }                                                                                             \
        }                                                                                                 \
        double tmp[4 * KV];                                                                               \
        for (int b = 0; b < B; b++) {                                                                     \
            for (int h = 0; h < KV; h++) {                                                                \
                __m256d acc = s[0][b][h];                                                                 \
                for (int c = 1; c < U; c++) acc = _mm256_add_pd(acc, s[c][b][h]);                         \
                _mm256_storeu_pd(tmp + 4 * h, acc);                                                       \
            }                                                                                             \
            for (int64_t j = 0; j < k; j++) out[b * k + j] = tmp[j];                                      \
        }                                                                                                 \
    }
AVX_BLOCK(1, 8, 1)
AVX_BLOCK(1, 4, 2)
AVX_BLOCK(1, 2, 4)
AVX_BLOCK(1, 1, 8)
AVX_BLOCK(2, 4, 1)
AVX_BLOCK(2, 2, 2)
AVX_BLOCK(2, 1, 4)

/* blocks of 8 / 4 / 2 / 1 members (kp 4) or 4 / 2 / 1 (kp 8): enough independent sums to hide the FMA latency */
static AVX2 void avx_group(const double *W, const double *Z, double *out, int64_t nm, int64_t nt, int64_t k,
                           int64_t kp)
{
    int64_t a = 0;
    if (kp == 4) {
        for (; a + 8 <= nm; a += 8) avx_1_8(W + a * nt, Z, out + a * k, nt, k);
        if (a + 4 <= nm) { avx_1_4(W + a * nt, Z, out + a * k, nt, k); a += 4; }
        if (a + 2 <= nm) { avx_1_2(W + a * nt, Z, out + a * k, nt, k); a += 2; }
        if (a < nm) avx_1_1(W + a * nt, Z, out + a * k, nt, k);
    } else if (kp == 8) {
        for (; a + 4 <= nm; a += 4) avx_2_4(W + a * nt, Z, out + a * k, nt, k);
        if (a + 2 <= nm) { avx_2_2(W + a * nt, Z, out + a * k, nt, k); a += 2; }
        if (a < nm) avx_2_1(W + a * nt, Z, out + a * k, nt, k);
    } else {
        c_group(W, Z, out, nm, nt, k, kp);
    }
}
#endif

/* Z rows 1 .. nt-1 of one span from their parents (row 0 = [1, 0 ..]): row r = row parent * x_j + monomial
 * parent * U_j, with U_j (KP,) = dscale_j at column 1 + j; KP constant and no partial writes, so each row is one
 * or two vector FMAs. A parent row comes earlier than its child (restrict holds). */
#define Z_ROWS(NAME, ATTR, KP)                                                                                \
    static ATTR void NAME##_row(double *restrict zr, const double *restrict zp, double xj, const double *u)     \
    {                                                                                                         \
        const double m = zp[0];                                                                               \
        for (int i = 0; i < KP; i++) zr[i] = zp[i] * xj + m * u[i];                                           \
    }                                                                                                         \
    static ATTR void NAME(double *z, const int32_t *rec, int64_t nt, const double *xs, const double *U)       \
    {                                                                                                         \
        for (int64_t r = 1; r < nt; r++) {                                                                    \
            const int j = rec[r] & 31;                                                                        \
            NAME##_row(z + r * KP, z + (int64_t)(rec[r] >> 5) * KP, xs[j], U + j * KP);                     \
        }                                                                                                     \
    }
Z_ROWS(z_rows_4, , 4)
Z_ROWS(z_rows_8, , 8)
#ifdef HAVE_AVX2_PATH
Z_ROWS(avx_z_rows_4, AVX2, 4)
Z_ROWS(avx_z_rows_8, AVX2, 8)
#endif

static void z_rows(double *z, const int32_t *rec, int64_t nt, const double *xs, const double *U, int64_t kp)
{
#ifdef HAVE_AVX2_PATH
    if (use_avx2 && kp == 4) { avx_z_rows_4(z, rec, nt, xs, U); return; }
    if (use_avx2 && kp == 8) { avx_z_rows_8(z, rec, nt, xs, U); return; }
#endif
    if (kp == 4) { z_rows_4(z, rec, nt, xs, U); return; }
    if (kp == 8) { z_rows_8(z, rec, nt, xs, U); return; }
    for (int64_t r = 1; r < nt; r++) {
        const double *zp = z + (int64_t)(rec[r] >> 5) * kp, *u = U + (rec[r] & 31) * kp;
        double *zr = z + r * kp;
        const double xj = xs[rec[r] & 31], m = zp[0];
        for (int64_t i = 0; i < kp; i++) zr[i] = zp[i] * xj + m * u[i];
    }
}

/* One pose: x, then span by span its Z rows and its groups' products into out (n_res,) */
static void one_pose(const int32_t *P, const int32_t *spans, const int32_t *groups, int64_t n_spans, int64_t c,
                     const double *centre, const double *inv_scale, const double *W, const double *q, double *x,
                     double *z, double *out)
{
    for (int64_t j = 0; j < c; j++) x[j] = (q[j] - centre[j]) * inv_scale[j];
    for (int64_t s = 0; s < n_spans; s++) {
        const int32_t *S = spans + 6 * s, *coords = P + S[2], *rec = P + S[3];
        const int64_t nt = S[0], v = S[1], k = 1 + v, kp = (v + 4) & ~(int64_t)3;
        double xs[31], U[31 * 32];
        memset(U, 0, (size_t)(v * kp) * sizeof(double));
        for (int64_t j = 0; j < v; j++) {
            xs[j] = x[coords[j]];
            U[j * kp + 1 + j] = -inv_scale[coords[j]]; /* moment arm = -dl/dq = -(dl/dx) / scale */
        }
        memset(z, 0, (size_t)kp * sizeof(double));
        z[0] = 1.0;
        z_rows(z, rec, nt, xs, U, kp);
        for (int64_t g = S[4]; g < S[5]; g++) {
            const int32_t *G = groups + 4 * g;
#ifdef HAVE_AVX2_PATH
            if (use_avx2) {
                avx_group(W + G[3], z, out + G[1], G[2], G[0], k, kp);
                continue;
            }
#endif
            c_group(W + G[3], z, out + G[1], G[2], G[0], k, kp);
        }
    }
}


/* The blend table at P + off: 0, or -1 where an index leaves its buffer (off 0: no table) */
static int check_blends(const int32_t *P, Py_ssize_t n_p, int64_t off, int64_t c, int64_t n_res, Py_ssize_t n_c)
{
    if (off == 0) return 0;
    const int32_t *r = P + off, *end = P + n_p;
    const int64_t nb = r[0];
    r++;
    for (int64_t b = 0; b < nb; b++) {
        if (r + 6 > end) return -1;
        const int64_t np_ = r[5];
        if (r[0] < 0 || r[0] >= c || r[1] < 0 || r[1] + 1 >= n_c || np_ < 1 || r + 6 + 2 * np_ > end) return -1;
        for (int i = 2; i < 5; i++)
            if (r[i] < 0 || r[i] >= n_res) return -1;
        for (int64_t i = 0; i < 2 * np_; i++)
            if (r[6 + i] < 0 || r[6 + i] >= n_res) return -1;
        r += 6 + 2 * np_;
    }
    return 0;
}

/* The blended muscles of one pose into their lower halves' slots of out (layout at the top of this file) */
static void blend_pose(const int32_t *r, const double *C, const double *q, double *out)
{
    const int64_t nb = r[0];
    r++;
    for (int64_t b = 0; b < nb; b++) {
        const double at = C[r[1]], width = C[r[1] + 1];
        const double t = tanh((q[r[0]] - at) / width), s = 0.5 + 0.5 * t, ds = (0.5 - 0.5 * t * t) / width;
        const double diff = out[r[3]] - out[r[2]];
        out[r[2]] += s * diff;
        for (int64_t i = 0; i < r[5]; i++) out[r[6 + 2 * i]] += s * (out[r[7 + 2 * i]] - out[r[6 + 2 * i]]);
        out[r[4]] -= ds * diff;
        r += 6 + 2 * r[5];
    }
}

/* Returns 0, or -1 where the buffers do not match the program (checked before any write). deep: check every
 * entry of the program as well and return without evaluating (check(), once per plan); otherwise the header,
 * the span and the group tables only (a few dozen numbers), then evaluate. */
static int run(const int32_t *P, Py_ssize_t n_p, const double *C, Py_ssize_t n_c, const double *q, Py_ssize_t n_q,
               double *work, Py_ssize_t n_work, double *out, Py_ssize_t n_out, int deep)
{
    if (n_p < 5) return -1;
    const int64_t c = P[0], n_res = P[1], n_spans = P[2], n_groups = P[3], blend_off = P[4];
    if (c < 1 || n_res < 0 || n_spans < 0 || n_groups < 0 || n_p < 5 + 6 * n_spans + 4 * n_groups) return -1;
    if (blend_off < 0 || blend_off >= n_p || check_blends(P, n_p, blend_off, c, n_res, n_c) != 0) return -1;
    const int64_t n_poses = n_q / c;
    if (n_q % c != 0 || n_out != n_poses * n_res || n_c < 2 * c) return -1;
    const int32_t *spans = P + 5, *groups = spans + 6 * n_spans;
    int64_t need_z = 0, g_next = 0;
    for (int64_t s = 0; s < n_spans; s++) {
        const int32_t *S = spans + 6 * s; /* n_terms, v, coords_off, rec_off, g0, g1 */
        const int64_t nt = S[0], v = S[1], kp = (v + 4) & ~(int64_t)3;
        if (nt < 1 || v < 1 || v > 31 || S[2] < 0 || S[2] + v > n_p || S[3] < 0 || S[3] + nt > n_p) return -1;
        if (S[4] != g_next || S[5] < S[4] || S[5] > n_groups) return -1; /* groups: contiguous, in order */
        g_next = S[5];
        if (nt * kp > need_z) need_z = nt * kp;
        for (int64_t g = S[4]; g < S[5]; g++) {
            const int32_t *G = groups + 4 * g; /* n_terms, o0, n_members, w0 */
            if (G[0] < 0 || G[0] > nt || G[1] < 0 || G[2] < 0 || G[3] < 0) return -1;
            if ((int64_t)G[1] + (int64_t)G[2] * (1 + v) > n_res || 2 * c + G[3] + (int64_t)G[2] * G[0] > n_c)
                return -1;
        }
    }
    if (g_next != n_groups || n_work < c + need_z) return -1;
    if (deep) {
        for (int64_t s = 0; s < n_spans; s++) {
            const int32_t *S = spans + 6 * s, *coords = P + S[2], *rec = P + S[3];
            for (int64_t j = 0; j < S[1]; j++)
                if (coords[j] < 0 || coords[j] >= c) return -1;
            for (int64_t r = 1; r < S[0]; r++) /* an earlier monomial times one of the span's coordinates */
                if (rec[r] < 0 || (rec[r] >> 5) >= r || (rec[r] & 31) >= S[1]) return -1;
        }
        return 0;
    }
    const double *centre = C, *inv_scale = C + c, *W = C + 2 * c;
    double *x = work, *z = work + c;
    for (int64_t pose = 0; pose < n_poses; pose++, q += c, out += n_res) {
        one_pose(P, spans, groups, n_spans, c, centre, inv_scale, W, q, x, z, out);
        if (blend_off) blend_pose(P + blend_off, C, q, out);
    }
    return 0;
}

static PyObject *call(PyObject *const *args, Py_ssize_t nargs, int deep, const char *name)
{
    if (nargs != 5) {
        PyErr_Format(PyExc_TypeError, "%s(program, constants, q, work, out): 5 buffers expected", name);
        return NULL;
    }
    static const char *what[5] = {"program (int32)", "constants (float64)", "q (float64)", "work (float64)",
                                  "out (float64)"};
    static const Py_ssize_t size[5] = {4, 8, 8, 8, 8};
    Py_buffer b[5];
    int got = 0;
    for (; got < 5; got++) {
        int flags = got >= 3 ? (PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) : PyBUF_C_CONTIGUOUS;
        if (PyObject_GetBuffer(args[got], &b[got], flags) < 0) goto fail;
        if (b[got].itemsize != size[got] || b[got].len % size[got] != 0) {
            PyErr_Format(PyExc_TypeError, "%s: %s expected", name, what[got]);
            got++;
            goto fail;
        }
    }
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = run((const int32_t *)b[0].buf, b[0].len / 4, (const double *)b[1].buf, b[1].len / 8,
             (const double *)b[2].buf, b[2].len / 8, (double *)b[3].buf, b[3].len / 8, (double *)b[4].buf,
             b[4].len / 8, deep);
    Py_END_ALLOW_THREADS
    for (int i = 0; i < 5; i++) PyBuffer_Release(&b[i]);
    if (rc != 0) {
        PyErr_Format(PyExc_ValueError, "%s: the program does not match its buffers (corrupt plan)", name);
        return NULL;
    }
    Py_RETURN_NONE;
fail:
    for (int i = 0; i < got; i++) PyBuffer_Release(&b[i]);
    return NULL;
}

static PyObject *poses(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    return call(args, nargs, 0, "poses");
}

static PyObject *check(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    return call(args, nargs, 1, "check");
}

static PyObject *set_instruction_set(PyObject *self, PyObject *arg)
{
    (void)self;
    const char *name = PyUnicode_AsUTF8(arg);
    if (name == NULL) return NULL;
    const char *before = use_avx2 ? "avx2+fma" : "c";
    if (strcmp(name, "c") == 0) {
        use_avx2 = 0;
    } else if (strcmp(name, "avx2+fma") == 0) {
#ifdef HAVE_AVX2_PATH
        if (!(__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"))) {
            PyErr_SetString(PyExc_ValueError, "set_instruction_set: this processor lacks AVX2 or FMA");
            return NULL;
        }
        use_avx2 = 1;
#else
        PyErr_SetString(PyExc_ValueError, "set_instruction_set: built without the AVX2 path (not x86-64 GCC/Clang)");
        return NULL;
#endif
    } else {
        PyErr_Format(PyExc_ValueError, "set_instruction_set: 'c' or 'avx2+fma' expected, not '%s'", name);
        return NULL;
    }
    if (PyObject_SetAttrString(self, "instruction_set", arg) < 0) return NULL;
    return PyUnicode_FromString(before);
}

static PyMethodDef methods[] = {
    {"poses", (PyCFunction)(void (*)(void))poses, METH_FASTCALL,
     "poses(program, constants, q, work, out): all muscle lengths and -dl/dq at the poses q (n, c) into out."},
    {"check", (PyCFunction)(void (*)(void))check, METH_FASTCALL,
     "check(program, constants, q, work, out): ValueError unless every index of the program lies in its buffers."},
    {"set_instruction_set", (PyCFunction)set_instruction_set, METH_O,
     "set_instruction_set('c' | 'avx2+fma'): the products' code path from now on (tests); returns the one before."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "_muscle_kernel",
    .m_doc = "Muscle geometry kernel, pose by pose (see muscle_evaluation.SinglePosePlan).",
    .m_size = -1,
    .m_methods = methods,
};


PyMODINIT_FUNC PyInit__muscle_kernel(void)
{
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
#ifdef HAVE_AVX2_PATH
    __builtin_cpu_init();
    use_avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#endif
    if (PyModule_AddStringConstant(m, "instruction_set", use_avx2 ? "avx2+fma" : "c") < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
