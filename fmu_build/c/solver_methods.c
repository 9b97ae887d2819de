/* The integration methods of the embedded solver, each as data and three functions (see
 * solver_internal.h): DOPRI54 (Dormand-Prince 5(4), FSAL, 4th-order dense output), ROW23 (Shampine
 * & Reichelt's ode23s, analytic Jacobian) and RODAS4 (Hairer & Wanner, stiffly accurate, L-stable,
 * 3rd-order dense output). The driver (solver.c) chooses h, accepts or rejects, and handles output
 * times, events, the step hook and stiffness switching. */
#include "solver_internal.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

/* ---- Dormand-Prince 5(4) tableau (Hairer, Norsett, Wanner; dopri5): stages 0..6, stage 6 = solution ---- */
#define DP_STAGES 7
static const double DP_C[DP_STAGES] = {0.0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1.0, 1.0};
static const double DP_A[DP_STAGES][DP_STAGES - 1] = {
    {0},
    {1.0 / 5},
    {3.0 / 40, 9.0 / 40},
    {44.0 / 45, -56.0 / 15, 32.0 / 9},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
    {35.0 / 384, 0.0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
/* error estimate: 5th- minus 4th-order weights */
static const double DP_E[DP_STAGES] = {71.0 / 57600, 0.0, -71.0 / 16695, 71.0 / 1920, -17253.0 / 339200,
                                       22.0 / 525, -1.0 / 40};
/* 4th-order dense output (Hairer's contd5) */
static const double DP_D[DP_STAGES] = {-12715105075.0 / 11282082432.0, 0.0, 87487479700.0 / 32700410799.0,
                                       -10690763975.0 / 1880347072.0, 701980252875.0 / 199316789632.0,
                                       -1453857185.0 / 822651844.0, 69997945.0 / 29380423.0};

/* ---- RODAS4 (Hairer & Wanner, rodas.f METH = 1): stages 0..5, y1 = y_5 + k_5, error k_5 ---- */
#define RD_STAGES 6
#define RD_GAMMA 0.25
static const double RD_ALPHA[RD_STAGES] = {0.0, 0.386, 0.21, 0.63, 1.0, 1.0};
static const double RD_D[RD_STAGES] = {0.25, -0.1043, 0.1035, -0.3620000000000023e-01, 0.0, 0.0};   /* of df/dt */
static const double RD_A[RD_STAGES][RD_STAGES - 1] = {
    {0},
    {0.1544000000000000e+01},
    {0.9466785280815826, 0.2557011698983284},
    {0.3314825187068521e+01, 0.2896124015972201e+01, 0.9986419139977817},
    {0.1221224509226641e+01, 0.6019134481288629e+01, 0.1253708332932087e+02, -0.6878860361058950},
    {0.1221224509226641e+01, 0.6019134481288629e+01, 0.1253708332932087e+02, -0.6878860361058950, 1.0}};
static const double RD_C[RD_STAGES][RD_STAGES - 1] = {
    {0},
    {-0.5668800000000000e+01},
    {-0.2430093356833875e+01, -0.2063599157091915},
    {-0.1073529058151375, -0.9594562251023355e+01, -0.2047028614809616e+02},
    {0.7496443313967647e+01, -0.1024680431464352e+02, -0.3399990352819905e+02, 0.1170890893206160e+02},
    {0.8083246795921522e+01, -0.7981132988064893e+01, -0.3152159432874371e+02, 0.1631930543123136e+02,
     -0.6058818238834054e+01}};
/* dense output x(th) = (1-th) y0 + th (y1 + (1-th) (sum D2_j k_j + th sum D3_j k_j)) */
static const double RD_DENSE[2][RD_STAGES - 1] = {
    {0.1012623508344586e+02, -0.7487995877610167e+01, -0.3480091861555747e+02, -0.7992771707568823e+01,
     0.1025137723295662e+01},
    {-0.6762803392801253, 0.6087714651680015e+01, 0.1643084320892478e+02, 0.2476722511418386e+02,
     -0.6594389125716872e+01}};
/* ---- ROW23 (ode23s) constants ---- */
#define ROW_D (1.0 / (2.0 + 1.4142135623730951))
#define ROW_E32 (6.0 + 1.4142135623730951)

/* ---- linear algebra for the Rosenbrock methods: W = I - hd J on the active block, LU with pivoting ---- */
/* (solver_factor_W: see solver_internal.h) */
/* what solve_W reads: the gather P b, 1 / U's diagonal, and by rows the non-zero entries of L, of U off its
 * diagonal (last row first) and of W_hd J's passive rows; from W, piv, J and W_hd (also after solver_load).
 * The rows keep the order of a column-wise substitution's operations, so leaving out the exact zeros
 * changes no finite result (the flights are those of the dense solve, bit for bit). */
static int keep(Solver *s, int e, int col, double val) {
    if (val == 0.0) return e;
    s->lu_col[e] = col;
    s->lu_val[e] = val;
    return e + 1;
}

void solver_derive_lu(Solver *s) {
    int na = s->n_act, n = s->prob.n, perm[SOLVER_MAX_N], e = 0;
    const double *W = s->W;
    for (int r = 0; r < na; r++) perm[r] = r;
    for (int c = 0; c < na; c++) {           /* the factorisation's row swaps, in order, as one permutation */
        int p = s->piv[c], tmp = perm[c];
        perm[c] = perm[p];
        perm[p] = tmp;
    }
    for (int r = 0; r < na; r++) {
        s->lu_src[r] = s->act[perm[r]];
        s->lu_inv_diag[r] = 1.0 / W[r + r * na];
        for (int c = 0; c < r; c++) e = keep(s, e, c, W[r + c * na]);
        s->lu_end[r] = e;
    }
    for (int r = na - 1; r >= 0; r--) {
        for (int c = na - 1; c > r; c--) e = keep(s, e, c, W[r + c * na]);
        s->lu_end[na + (na - 1 - r)] = e;
    }
    for (int q = 0; q < s->n_pas; q++) {
        for (int c = 0; c < na; c++) e = keep(s, e, c, s->W_hd * s->J[s->passive[q] + s->act[c] * n]);
        s->lu_end[2 * na + q] = e;
    }
}

/* W = I - hd J on the active block (column-major, na x na) */
static void fill_W(Solver *s, double hd) {
    const int na = s->n_act, *restrict act = s->act;
    double *restrict W = s->W;
    for (int c = 0; c < na; c++) {
        const double *restrict column = s->J + act[c] * s->prob.n;
        for (int r = 0; r < na; r++) W[r + c * na] = 0.0 - hd * column[act[r]];
        W[c + c * na] = 1.0 - hd * column[act[c]];
    }
}

/* W = I - hd J factored: by the model's straight-line code without row swaps where the pivots allow it
 * (lu_codegen.py), else with partial pivoting; 0, or -1 if W is singular */
int solver_factor_W(Solver *s, double hd) {
    int na = s->n_act;
    double *W = s->W;
    s->W_valid = s->W_static = 0;
    if (s->prob.lu_factor && s->prob.lu_solve && s->prob.lu_factor(s->J, hd, W, s->lu_inv_diag) == 0) {
        for (int c = 0; c < na; c++) s->piv[c] = c;
        s->stats[STAT_NLU]++;
        s->W_hd = hd;
        s->W_static = s->W_valid = 1;
        return 0;
    }
    fill_W(s, hd);
    for (int c = 0; c < na; c++) {
        int p = c;
        double best = fabs(W[c + c * na]);
        for (int r = c + 1; r < na; r++)
            if (fabs(W[r + c * na]) > best) { best = fabs(W[r + c * na]); p = r; }
        s->piv[c] = p;
        if (best == 0.0 || !isfinite(best)) return -1;
        if (p != c)
            for (int k = 0; k < na; k++) {
                double tmp = W[c + k * na]; W[c + k * na] = W[p + k * na]; W[p + k * na] = tmp;
            }
        double inv = 1.0 / W[c + c * na];
        for (int r = c + 1; r < na; r++) {
            double l = W[r + c * na] * inv;
            W[r + c * na] = l;
            if (l != 0.0)
                for (int k = c + 1; k < na; k++) W[r + k * na] -= l * W[c + k * na];
        }
    }
    s->stats[STAT_NLU]++;
    s->W_hd = hd;
    s->W_valid = 1;
    solver_derive_lu(s);
    return 0;
}

/* out = scale W^{-1} b, using W's block structure (passive columns are identity columns) */
static void solve_W(const Solver *s, const double *restrict b, double scale, double *restrict out) {
    if (s->W_static) { s->prob.lu_solve(s->W, s->lu_inv_diag, s->J, s->W_hd, b, scale, out); return; }
    const int na = s->n_act, *restrict col = s->lu_col, *restrict end = s->lu_end;
    const double *restrict val = s->lu_val;
    double z[SOLVER_MAX_N];
    int e = 0;
    for (int r = 0; r < na; r++) {            /* L y = P b (L unit lower) */
        double acc = b[s->lu_src[r]];
        for (; e < end[r]; e++) acc -= val[e] * z[col[e]];
        z[r] = acc;
    }
    for (int r = na - 1; r >= 0; r--) {       /* U z = y */
        double acc = z[r];
        for (; e < end[na + (na - 1 - r)]; e++) acc -= val[e] * z[col[e]];
        z[r] = acc * s->lu_inv_diag[r];
    }
    for (int r = 0; r < na; r++) out[s->act[r]] = z[r] * scale;
    for (int q = 0; q < s->n_pas; q++) {
        double acc = b[s->passive[q]];
        for (; e < end[2 * na + q]; e++) acc += val[e] * z[col[e]];
        out[s->passive[q]] = acc * scale;
    }
}

int solver_jacobian(Solver *s) {
    int n = s->prob.n;
    memset(s->T, 0, sizeof(double) * n);            /* (J is written in full by the callback) */
    s->stats[STAT_NJEV]++;
    if (s->prob.jac(s->prob.ctx, s->t, s->x, s->J, s->T) != 0) return -1;
    if (s->prob.jac_nonzeros) {
        if (!solver_all_finite_at(s->J, s->prob.jac_nonzeros, s->prob.n_jac_nonzeros)) return 1;
    } else {
        for (int c = 0; c < s->n_act; c++)         /* the passive columns are not read */
            if (!solver_all_finite(s->J + s->act[c] * n, n)) return 1;
    }
    if (!solver_all_finite(s->T, n)) return 1;
    s->J_valid = 1;
    s->W_valid = 0;
    return 0;
}

/* spectral radius of J by power iteration (the stiffness tests). J's passive columns are 0, so its
 * eigenvalues are those of the active block A = J[act, act] and 0: the iteration runs on A alone.
 * The tests compare h rho with a threshold (cap = threshold / h), and two bounds decide them without
 * the iteration, each with a margin for rounding: every norm ratio of the iteration is at most
 * ||A||_2 <= sqrt(||A||_1 ||A||_inf), so that bound is returned when it lies below cap (the estimate
 * would too); and rho is at least the magnitude of the eigenvalues' mean, |trace A| / na, returned
 * when it lies above cap (rho does). */
double solver_spectral_radius(const Solver *s, double cap) {
    const int n = s->prob.n, na = s->n_act;
    double A[SOLVER_MAX_N * SOLVER_MAX_N], v[SOLVER_MAX_N], w[SOLVER_MAX_N], nv = 0, mantissa = 1.0;
    double row_sum[SOLVER_MAX_N] = {0}, norm_1 = 0, norm_inf = 0, trace = 0, largest = 0;
    long exponent = 0;
    for (int c = 0; c < na; c++) {                 /* A's column and row sums, its trace */
        const double *restrict column = s->J + s->act[c] * n;
        double col_sum = 0;
        for (int r = 0; r < na; r++) {
            double a = fabs(column[s->act[r]]);
            col_sum += a;
            row_sum[r] += a;
            largest = fmax(largest, a);
        }
        norm_1 = fmax(norm_1, col_sum);
        trace += column[s->act[c]];
    }
    for (int r = 0; r < na; r++) norm_inf = fmax(norm_inf, row_sum[r]);
    double upper = sqrt(norm_1 * norm_inf), lower = na > 0 ? fabs(trace) / na : 0.0;
    if (upper * (1.0 + 1e-12) < cap) return upper;
    if (lower * (1.0 - 1e-12) > cap) return lower;
    if (!(largest >= DBL_MIN)) return upper;       /* (J negligible: 0 or subnormal) */
    int shift;
    frexp(largest, &shift);                        /* the iteration on A 2^-shift, entries <= 1: no overflow */
    for (int c = 0; c < na; c++)                   /* row-major, contiguous */
        for (int r = 0; r < na; r++) A[r * na + c] = ldexp(s->J[s->act[r] + s->act[c] * n], -shift);
    for (int i = 0; i < na; i++) { v[i] = 1.0 + 0.1 * i; nv += v[i] * v[i]; }
    nv = sqrt(nv);
    for (int i = 0; i < na; i++) v[i] /= nv;
    const int iters = 12;
    for (int it = 0; it < iters; it++) {
        double nw = 0;
        for (int r = 0; r < na; r++) {
            const double *restrict row = A + r * na;
            double acc = 0;
            for (int c = 0; c < na; c++) acc += row[c] * v[c];
            w[r] = acc;
            nw += acc * acc;
        }
        nw = sqrt(nw);
        if (!(nw > 0.0)) return nw == 0.0 ? 0.0 : nw;   /* A nilpotent on v (or not finite: J is checked) */
        int e;
        mantissa = frexp(mantissa * nw, &e);            /* the product of the norms, without overflow */
        exponent += e;
        double inv = 1.0 / nw;
        for (int i = 0; i < na; i++) v[i] = w[i] * inv;
    }
    return ldexp(exp((log(mantissa) + (double)exponent * 0.69314718055994530942) / iters), shift);   /* geometric mean */
}

/* a double's exponent bits plus 1 at their lowest bit: the sign bit is set exactly when it is not finite (all
 * exponent bits set, the one pattern that carries into it); OR-ed over values, checked without branches
 * or a chain of dependent operations */
static uint64_t not_finite_carry(const double *v) {
    uint64_t bits;
    memcpy(&bits, v, sizeof bits);
    return (bits & 0x7ff0000000000000ULL) + 0x0010000000000000ULL;
}

int solver_all_finite(const double *v, int n) {
    uint64_t carry = 0;
    for (int i = 0; i < n; i++) carry |= not_finite_carry(v + i);
    return (carry >> 63) == 0;
}

/* v[index[k]] finite for every k < n (as solver_all_finite) */
int solver_all_finite_at(const double *v, const int *index, int n) {
    uint64_t carry = 0;
    for (int k = 0; k < n; k++) carry |= not_finite_carry(v + index[k]);
    return (carry >> 63) == 0;
}

/* dx = f(t, x) of a stage, without the finiteness check (counts the evaluation): 0, or -1 if the callback
 * failed. Each attempt checks its stages at once through its solution and error estimate instead: a
 * non-finite entry of a stage makes one of them non-finite (every stage enters one with a non-zero
 * coefficient, or is checked on its own), and no sum turns inf or NaN finite */
static int eval_stage(Solver *s, double t, const double *x, double *dx) {
    s->stats[STAT_NFEV]++;
    return s->prob.rhs(s->prob.ctx, t, x, dx) != 0 ? -1 : 0;
}

int solver_eval_f(Solver *s, double t, const double *x, double *dx) {
    if (eval_stage(s, t, x, dx)) return -1;
    return solver_all_finite(dx, s->prob.n) ? 0 : 1;
}

/* 1 unless the attempt's solution y1 and error estimate are finite */
static int attempt_not_finite(const Solver *s) {
    return !solver_all_finite(s->y1, s->prob.n) || !solver_all_finite(s->err, s->prob.n);
}

/* ---- stage sums (DOPRI54's stages, RODAS4's stages and right-hand sides) ---- */
/* out = base + (sum_{j < m} c[j] K_j) scale (1 <= m <= 5), the sum in the order of j, written out per m for
 * the compiler */
static void combine(int n, int m, const double *c, double *const K[], const double *restrict base, double scale,
                    double *restrict out) {
    const double *restrict k0 = K[0], *restrict k1 = K[1], *restrict k2 = K[2], *restrict k3 = K[3],
                 *restrict k4 = K[4];
    switch (m) {
    case 1: for (int i = 0; i < n; i++) out[i] = base[i] + (c[0] * k0[i]) * scale; break;
    case 2: for (int i = 0; i < n; i++) out[i] = base[i] + (c[0] * k0[i] + c[1] * k1[i]) * scale; break;
    case 3:
        for (int i = 0; i < n; i++) out[i] = base[i] + (c[0] * k0[i] + c[1] * k1[i] + c[2] * k2[i]) * scale;
        break;
    case 4:
        for (int i = 0; i < n; i++)
            out[i] = base[i] + (c[0] * k0[i] + c[1] * k1[i] + c[2] * k2[i] + c[3] * k3[i]) * scale;
        break;
    default:
        for (int i = 0; i < n; i++)
            out[i] = base[i] + (c[0] * k0[i] + c[1] * k1[i] + c[2] * k2[i] + c[3] * k3[i] + c[4] * k4[i]) * scale;
    }
}

/* ---- DOPRI54 ---- */
/* the solution y1 = x + h (sum_j b_j k_j), DP_A's last row (a[1] = 0 left out) */
static void dopri_solution(int n, double h, const double *restrict x, double *const K[DP_STAGES],
                           double *restrict y) {
    const double *a = DP_A[DP_STAGES - 1];
    const double *restrict k0 = K[0], *restrict k2 = K[2], *restrict k3 = K[3], *restrict k4 = K[4],
                 *restrict k5 = K[5];
    for (int i = 0; i < n; i++)
        y[i] = x[i] + h * (a[0] * k0[i] + a[2] * k2[i] + a[3] * k3[i] + a[4] * k4[i] + a[5] * k5[i]);
}

static int dopri_attempt(Solver *s, double h) {
    int n = s->prob.n, r = 0;
    double t = s->t;
    double *const K[DP_STAGES] = {s->f0, s->k[1], s->k[2], s->k[3], s->k[4], s->k[5], s->k[6]};
    for (int st = 1; st < DP_STAGES; st++) {       /* stage 5's state stays in ytmp (stiffness test), 6 is y1 */
        double *y = st == DP_STAGES - 1 ? s->y1 : s->ytmp;
        if (st < DP_STAGES - 1) combine(n, st, DP_A[st], K, s->x, h, y);     /* y = x + (sum a K) h */
        else dopri_solution(n, h, s->x, K, y);
        if (st == 1) {                             /* k2 enters neither y1 nor err (b2 = e2 = 0): checked itself */
            if ((r = solver_eval_f(s, t + DP_C[st] * h, y, K[st]))) return r < 0 ? -1 : 1;
        } else if (eval_stage(s, t + DP_C[st] * h, y, K[st])) {
            return -1;
        }
    }
    const double *restrict k0 = K[0], *restrict k2 = K[2], *restrict k3 = K[3], *restrict k4 = K[4],
                 *restrict k5 = K[5], *restrict k6 = K[6];
    double *restrict err = s->err;
    for (int i = 0; i < n; i++)                    /* DP_E[1] = 0 */
        err[i] = h * (DP_E[0] * k0[i] + DP_E[2] * k2[i] + DP_E[3] * k3[i] + DP_E[4] * k4[i] + DP_E[5] * k5[i]
                      + DP_E[6] * k6[i]);
    return attempt_not_finite(s);               /* k3..k6 are in y1 (b != 0), k7 in err (e7 != 0) */
}

/* Hairer's stiffness test: h |lambda| estimated from the last two stages */
static void dopri_stiffness(Solver *s, double h) {
    const double *k7 = s->k[6], *k6 = s->k[5], *y1 = s->y1, *ysti = s->ytmp;
    double num = 0, den = 0;
    for (int i = 0; i < s->prob.n; i++) {
        num += (k7[i] - k6[i]) * (k7[i] - k6[i]);
        den += (y1[i] - ysti[i]) * (y1[i] - ysti[i]);
    }
    if (den > 0 && h * sqrt(num / den) > DOPRI_STIFF_HRHO) {
        s->nonstiff_count = 0;
        s->stiff_count++;
    } else if (++s->nonstiff_count >= NONSTIFF_RESET) {
        s->stiff_count = 0;
    }
}

/* the dense output is left pending: accept keeps x (in cont[0]) and k1 (in cont[2]), which the step
 * and FSAL overwrite; y1 and the other stages stay in their arrays until the next attempt */
static void dopri_accept(Solver *s, double h) {
    int n = s->prob.n;
    memcpy(s->cont[0], s->x, sizeof(double) * n);
    memcpy(s->cont[2], s->f0, sizeof(double) * n);
    s->dense_pending = 1;
    if (s->method == SOLVER_AUTO) dopri_stiffness(s, h);
    memcpy(s->f0, s->k[6], sizeof(double) * n);   /* FSAL */
}

/* Hairer's contd5 coefficients of the step [t_prev, t_prev + h_prev] */
static void dopri_complete_dense(const Solver *s, double (*cont)[SOLVER_MAX_N]) {
    const double h = s->h_prev, *restrict x = s->cont[0], *restrict k0 = s->cont[2], *restrict y1 = s->y1;
    const double *restrict k2 = s->k[2], *restrict k3 = s->k[3], *restrict k4 = s->k[4], *restrict k5 = s->k[5],
                 *restrict k6 = s->k[6];
    for (int i = 0; i < s->prob.n; i++) {          /* DP_D[1] = 0; cont may be s->cont: read first */
        double x0 = x[i], f0 = k0[i], dy = y1[i] - x0, bspl = h * f0 - dy;
        double c4 = h * (DP_D[0] * f0 + DP_D[2] * k2[i] + DP_D[3] * k3[i] + DP_D[4] * k4[i] + DP_D[5] * k5[i]
                         + DP_D[6] * k6[i]);
        cont[0][i] = x0;
        cont[1][i] = dy;
        cont[2][i] = bspl;
        cont[3][i] = dy - h * k6[i] - bspl;
        cont[4][i] = c4;
    }
}

static void dopri_dense(const Solver *s, double th, double *x) {
    double th1 = 1.0 - th;
    for (int i = 0; i < s->prob.n; i++)
        x[i] = s->cont[0][i] + th * (s->cont[1][i] + th1 * (s->cont[2][i]
               + th * (s->cont[3][i] + th1 * s->cont[4][i])));
}

/* J at (t, x) and W = I - hd J factored, as far as not valid yet: 0, 1 singular W, -1, -2 (as attempt) */
static int prepare_W(Solver *s, double hd) {
    if (!s->J_valid) {
        int r = solver_jacobian(s);
        if (r < 0) return -1;
        if (r > 0) return -2;
    }
    if (!s->W_valid || s->W_hd != hd)
        if (solver_factor_W(s, hd) != 0) return 1;
    return 0;
}

/* ---- ROW23 (ode23s) ---- */
static int row_attempt(Solver *s, double h) {
    int n = s->prob.n, r;
    double t = s->t, *x = s->x, *F0 = s->f0;
    double *k1 = s->k[0], *k2 = s->k[1], *k3 = s->k[2], *F1 = s->k[3], *F2 = s->k[4];
    double b[SOLVER_MAX_N] = {0}, hdT = h * ROW_D;
    if ((r = prepare_W(s, hdT))) return r;
    for (int i = 0; i < n; i++) b[i] = F0[i] + hdT * s->T[i];
    solve_W(s, b, 1.0, k1);
    for (int i = 0; i < n; i++) s->ytmp[i] = x[i] + 0.5 * h * k1[i];
    if (eval_stage(s, t + 0.5 * h, s->ytmp, F1)) return -1;          /* F1 is in k2, so in y1 */
    for (int i = 0; i < n; i++) b[i] = F1[i] - k1[i];
    solve_W(s, b, 1.0, k2);
    for (int i = 0; i < n; i++) { k2[i] += k1[i]; s->y1[i] = x[i] + h * k2[i]; }
    if (eval_stage(s, t + h, s->y1, F2)) return -1;                  /* F2 is in k3, so in err */
    for (int i = 0; i < n; i++)
        b[i] = F2[i] - ROW_E32 * (k2[i] - F1[i]) - 2.0 * (k1[i] - F0[i]) + hdT * s->T[i];
    solve_W(s, b, 1.0, k3);
    for (int i = 0; i < n; i++) s->err[i] = h / 6.0 * (k1[i] - 2.0 * k2[i] + k3[i]);
    return attempt_not_finite(s);
}

static void row_accept(Solver *s, double h) {
    (void)h;
    for (int i = 0; i < s->prob.n; i++) {
        s->cont[0][i] = s->x[i];
        s->cont[1][i] = s->k[0][i];
        s->cont[2][i] = s->k[1][i];
    }
    memcpy(s->f0, s->k[4], sizeof(double) * s->prob.n);   /* F2 is the next F0 */
    s->J_valid = 0;
}

static void row_dense(const Solver *s, double th, double *x) {
    double a = th * (1.0 - th) / (1.0 - 2.0 * ROW_D), b = th * (th - 2.0 * ROW_D) / (1.0 - 2.0 * ROW_D);
    for (int i = 0; i < s->prob.n; i++) x[i] = s->cont[0][i] + s->h_prev * (a * s->cont[1][i] + b * s->cont[2][i]);
}

/* ---- RODAS4 ---- */
static int rodas_attempt(Solver *s, double h) {
    int n = s->prob.n, r = 0, autonomous = 1;
    double t = s->t, *restrict y = s->ytmp, *restrict F = s->y1, *restrict T = s->T;
    double b[SOLVER_MAX_N], base[SOLVER_MAX_N], ghd = h * RD_GAMMA, inv_h = 1.0 / h;
    double *const K[RD_STAGES] = {s->k[0], s->k[1], s->k[2], s->k[3], s->k[4], s->k[5]};
    const double *restrict x = s->x;
    if ((r = prepare_W(s, ghd))) return r;
    for (int i = 0; i < n; i++) autonomous &= T[i] == 0.0;     /* then the stages leave out h D T (exactly 0) */
    for (int st = 0; st < RD_STAGES; st++) {
        const double *restrict Fst = s->f0;
        if (st > 0) {
            combine(n, st, RD_A[st], K, x, 1.0, y);           /* y = x + sum a K */
            if (eval_stage(s, t + RD_ALPHA[st] * h, y, F)) return -1;   /* F is in K_st, K_st in y1 or err */
            Fst = F;
        }
        const double *restrict rhs = Fst;
        if (!autonomous) {
            double hD = h * RD_D[st];
            for (int i = 0; i < n; i++) base[i] = Fst[i] + hD * T[i];
            rhs = base;
        }
        if (st > 0) combine(n, st, RD_C[st], K, rhs, inv_h, b);   /* b = F + h D T + (sum c K) / h */
        solve_W(s, st > 0 ? b : rhs, ghd, K[st]);            /* K_st = ((1/(gamma h)) I - J)^-1 b */
    }
    const double *restrict last = K[RD_STAGES - 1];
    for (int i = 0; i < n; i++) { s->y1[i] = y[i] + last[i]; s->err[i] = last[i]; }
    return attempt_not_finite(s);              /* K_1..K_5 are in y1 (RD_A's last row has no zero), K_6 in err */
}

static void rodas_accept(Solver *s, double h) {
    (void)h;
    int n = s->prob.n;
    memcpy(s->cont[0], s->x, sizeof(double) * n);
    memcpy(s->cont[1], s->y1, sizeof(double) * n);
    s->dense_pending = 1;                     /* the rest when an output time, an event or a save needs it */
    s->f0_valid = 0;                          /* not FSAL: f(y1) at the start of the next step */
    s->J_valid = 0;
}

/* the dense output's stage sums of the step [t_prev, t_prev + h_prev] (its stages are in s->k) */
static void rodas_complete_dense(const Solver *s, double (*cont)[SOLVER_MAX_N]) {
    for (int i = 0; i < s->prob.n; i++) {
        double d2 = 0, d3 = 0;
        for (int j = 0; j < RD_STAGES - 1; j++) { d2 += RD_DENSE[0][j] * s->k[j][i]; d3 += RD_DENSE[1][j] * s->k[j][i]; }
        cont[0][i] = s->cont[0][i];
        cont[1][i] = s->cont[1][i];
        cont[2][i] = d2;
        cont[3][i] = d3;
    }
}

static void rodas_dense(const Solver *s, double th, double *x) {
    double th1 = 1.0 - th;
    for (int i = 0; i < s->prob.n; i++)
        x[i] = th1 * s->cont[0][i] + th * (s->cont[1][i] + th1 * (s->cont[2][i] + th * s->cont[3][i]));
}

/* ---- the table ---- */
const Method solver_methods[SOLVER_N_METHODS] = {
    /*                 order, error order, implicit, safety, beta, q_min, q_max, q_reject_max, functions */
    [SOLVER_DOPRI54] = {5, 4, 0, 0.9, 0.04, 0.1, 5.0, 5.0, dopri_attempt, dopri_accept, dopri_dense,
                        dopri_complete_dense},
    [SOLVER_ROW23] = {2, 2, 1, 0.8, 0.0, 0.2, 5.0, 2.0, row_attempt, row_accept, row_dense, 0},
    [SOLVER_RODAS4] = {4, 3, 1, 0.9, 0.0, 1.0 / 6.0, 5.0, 5.0, rodas_attempt, rodas_accept, rodas_dense,
                        rodas_complete_dense},
};
