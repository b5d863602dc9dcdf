/* Plain C baselines for benches/bench_kernels.py: the loops phaserkit runs, written the way a
 * lab engineer would write them (one sample at a time, section after section, -O2, no
 * intrinsics). Loaded with ctypes; every array is a contiguous double array, every state is
 * updated in place so that consecutive calls continue the stream.
 *
 * Coefficients of a section: (b0, b1, b2, a1, a2), a0 = 1, y = b0 x + b1 x1 + b2 x2 - a1 y1 - a2 y2.
 */
#include <math.h>
#include <stdlib.h>

/* ---- fixed biquad cascades ------------------------------------------------------------- */

/* Direct form I: st holds (x1, x2, y1, y2) per section. */
void sos_df1(const double *c, int n, double *st, const double *x, double *y, long len)
{
    for (long i = 0; i < len; i++) {
        double v = x[i];
        for (int k = 0; k < n; k++) {
            const double *q = c + 5 * k;
            double *s = st + 4 * k;
            double out = q[0] * v + q[1] * s[0] + q[2] * s[1] - q[3] * s[2] - q[4] * s[3];
            s[1] = s[0];
            s[0] = v;
            s[3] = s[2];
            s[2] = out;
            v = out;
        }
        y[i] = v;
    }
}

/* Transposed direct form II (scipy's sosfilt): st holds (z0, z1) per section. */
void sos_tdf2(const double *c, int n, double *st, const double *x, double *y, long len)
{
    for (long i = 0; i < len; i++) {
        double v = x[i];
        for (int k = 0; k < n; k++) {
            const double *q = c + 5 * k;
            double *z = st + 2 * k;
            double out = q[0] * v + z[0];
            z[0] = q[1] * v - q[3] * out + z[1];
            z[1] = q[2] * v - q[4] * out;
            v = out;
        }
        y[i] = v;
    }
}

/* ---- variable phaser ------------------------------------------------------------------- */

/* Reversal amplitude estimator (half the distance between the last two confirmed reversals);
 * est = (amplitude, running extreme, last reversal, direction, started). */
static double reversal(double *est, double u, double h)
{
    if (est[4] == 0.0) {
        est[1] = u;
        est[2] = u;
        est[3] = 0.0;
        est[4] = 1.0;
    } else if (est[3] > 0.0) {
        if (u > est[1]) {
            est[1] = u;
        } else if (est[1] - u > h) {
            est[0] = 0.5 * fabs(est[1] - est[2]);
            est[2] = est[1];
            est[1] = u;
            est[3] = -1.0;
        }
    } else if (est[3] < 0.0) {
        if (u < est[1]) {
            est[1] = u;
        } else if (u - est[1] > h) {
            est[0] = 0.5 * fabs(est[1] - est[2]);
            est[2] = est[1];
            est[1] = u;
            est[3] = 1.0;
        }
    } else {
        if (u - est[2] > h) {
            est[3] = 1.0;
            est[1] = u;
        } else if (est[2] - u > h) {
            est[3] = -1.0;
            est[1] = u;
        }
    }
    return est[0];
}

/* Per sample: the estimate, its segment [amps[j], amps[j+1]] found from the previous one,
 * every section coefficient interpolated linearly (designs and slopes: m x n x 5, slopes of
 * segment j at row j), then the cascade. structure: 0 = DF-I, 1 = TDF-II, 2 = DF-II; st holds 4
 * values per section (DF-I: x1 x2 y1 y2; TDF-II: z0 z1; DF-II: w1 w2). seg carries the segment
 * across calls. */
void vp_run(const double *amps, int m, const double *designs, const double *slopes, int n, int structure,
            double hyst, double *est, double *st, int *seg, const double *x, double *y, long len)
{
    double c[5 * 16];
    int j = *seg;
    for (long i = 0; i < len; i++) {
        double u = x[i];
        double a = reversal(est, u, hyst);
        if (a < amps[0]) a = amps[0];
        if (a > amps[m - 1]) a = amps[m - 1];
        if (m == 1) {
            j = 0;
        } else {
            while (j > 0 && a < amps[j]) j--;
            while (j < m - 2 && a >= amps[j + 1]) j++;
        }
        double dx = a - amps[j];
        const double *d = designs + (long)j * n * 5;
        const double *s = slopes + (long)j * n * 5;
        for (int k = 0; k < 5 * n; k++) c[k] = d[k] + dx * s[k];
        double v = u;
        for (int k = 0; k < n; k++) {
            const double *q = c + 5 * k;
            double *z = st + 4 * k;
            double out;
            if (structure == 0) {
                out = q[0] * v + q[1] * z[0] + q[2] * z[1] - q[3] * z[2] - q[4] * z[3];
                z[1] = z[0];
                z[0] = v;
                z[3] = z[2];
                z[2] = out;
            } else if (structure == 1) {
                out = q[0] * v + z[0];
                z[0] = q[1] * v - q[3] * out + z[1];
                z[1] = q[2] * v - q[4] * out;
            } else {
                double w = v - q[3] * z[0] - q[4] * z[1];
                out = q[0] * w + q[1] * z[0] + q[2] * z[1];
                z[1] = z[0];
                z[0] = w;
            }
            v = out;
        }
        y[i] = v;
    }
    *seg = j;
}

/* ---- Preisach level stacks --------------------------------------------------------------- */

/* A stack of dominant extrema stored as levels (key) with the output at each turning point.
 * Entry 0 is negative saturation (a minimum at level 0). The Everett mass between levels comes
 * from g[ia * stride + jb] = mass of relays with alpha level < ia and beta level < jb; rising to
 * a maximum at level k above a minimum at level kb switches g(k, nb) - g(k, kb), falling to a
 * minimum at level k below a maximum at level kb switches g(kb, nb) - g(kb, k). A sample whose
 * level equals the top's (same direction) changes nothing but the input. */
typedef struct {
    int *key;
    double *yk;
    int t;        /* index of the top */
    double last;  /* last (clamped) input */
    double y;
} lstack;

static void stack_step(lstack *s, const double *g, int stride, int nb, int kmax, int kmin, double v)
{
    if (v == s->last) return;
    int rising = v > s->last;
    s->last = v;
    int t = s->t;
    if (rising) {
        int k = kmax;
        if (t % 2 == 1) {
            if (k == s->key[t]) return;
        } else {
            t++;
        }
        while (t >= 3 && k >= s->key[t - 2]) t -= 2;
        int kb = s->key[t - 1];
        s->key[t] = k;
        s->yk[t] = s->yk[t - 1] + 2.0 * (g[(long)k * stride + nb] - g[(long)k * stride + kb]);
    } else {
        int k = kmin;
        if (t % 2 == 0) {
            if (t == 0 || k == s->key[t]) return;
        } else {
            t++;
        }
        while (t >= 2 && k <= s->key[t - 2]) t -= 2;
        if (t == 0) {
            s->t = 0;
            s->y = s->yk[0];
            return;
        }
        int kb = s->key[t - 1];
        s->key[t] = k;
        s->yk[t] = s->yk[t - 1] - 2.0 * (g[(long)kb * stride + nb] - g[(long)kb * stride + k]);
    }
    s->t = t;
    s->y = s->yk[t];
}

static int count_le(const double *a, int n, double v) /* #{a[i] <= v}, a ascending */
{
    int lo = 0, hi = n;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (a[mid] <= v) lo = mid + 1; else hi = mid;
    }
    return lo;
}

static int count_lt(const double *a, int n, double v) /* #{a[i] < v} */
{
    int lo = 0, hi = n;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (a[mid] < v) lo = mid + 1; else hi = mid;
    }
    return lo;
}

/* Relays: levels are the classes of distinct alpha values au (na) and beta values bu (nb),
 * g is (na + 1) x (nb + 1). mem holds 2 * cap ints/doubles of stack (cap entries) + 3 scalars:
 * the caller passes key (cap ints), yk (cap doubles) and sc = (t, last, y). */
void pre_relays(const double *au, int na, const double *bu, int nb, const double *g, double lo, double hi,
                int *key, double *yk, double *sc, const double *x, double *y, long len)
{
    lstack s = {key, yk, (int)sc[0], sc[1], sc[2]};
    for (long i = 0; i < len; i++) {
        double v = x[i];
        if (v < lo) v = lo;
        if (v > hi) v = hi;
        if (v != s.last) {
            int k = v > s.last ? count_le(au, na, v) : count_lt(bu, nb, v);
            stack_step(&s, g, nb + 1, nb, k, k, v);
        }
        y[i] = s.y;
    }
    sc[0] = s.t;
    sc[1] = s.last;
    sc[2] = s.y;
}

/* A density on an n x n grid over [lo, hi], as a level stack: the input's level is its cell
 * (uniform, one multiplication), g is (n + 1) x (n + 1), the mass of cells i < ia, j < jb. */
void pre_grid(int n, const double *g, double lo, double hi, int *key, double *yk, double *sc, const double *x,
              double *y, long len)
{
    lstack s = {key, yk, (int)sc[0], sc[1], sc[2]};
    double inv_h = n / (hi - lo);
    for (long i = 0; i < len; i++) {
        double v = x[i];
        if (v < lo) v = lo;
        if (v > hi) v = hi;
        int k = (int)((v - lo) * inv_h);
        if (k > n) k = n;
        stack_step(&s, g, n + 1, n, k, k, v);
        y[i] = s.y;
    }
    sc[0] = s.t;
    sc[1] = s.last;
    sc[2] = s.y;
}
