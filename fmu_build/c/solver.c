/* Embedded ODE solvers DOPRI54, ROW23 and AUTO; see solver.h. */
#include "solver.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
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
/* auto switches to RODAS4 (not ROW23) below this rtol */
#define RODAS_RTOL 1e-5

/* ---- ROW23 (ode23s) constants ---- */
#define ROW_D (1.0 / (2.0 + 1.4142135623730951))
#define ROW_E32 (6.0 + 1.4142135623730951)

/* stiffness switching (Hairer's test for DOPRI54, spectral radius of J for ROW23) */
#define STIFF_HRHO 3.25
#define STIFF_STEPS 15
#define NONSTIFF_RESET 6
#define ROW_CHECK_EVERY 10
#define ROW_RELAX_HRHO 1.0
#define ROW_RELAX_CHECKS 3

/* event location: to 1e-10 s, or a few ulp of t where doubles are coarser; never more iterations */
#define EVENT_TOL 1e-10
#define EVENT_ULPS 4.0
#define EVENT_MAX_ITER 200
/* octaves of a step's dense output searched for the near side after starting on the far side */
#define EVENT_SCAN_OCTAVES 40

static int fail(Solver *s, const char *what) {
    snprintf(s->msg, sizeof s->msg, "%s at t = %.17g s", what, s->t);
    return -1;
}

const char *solver_message(const Solver *s) { return s->msg; }

const char *solver_method_name(int method) {
    static const char *const names[SOLVER_N_METHODS] = SOLVER_METHOD_NAMES;
    return (method >= 0 && method < SOLVER_N_METHODS) ? names[method] : "unknown";
}

static int all_finite(const double *v, int n) {
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* 0 ok, 1 non-finite result, -1 callback error */
static int eval_f(Solver *s, double t, const double *x, double *dx) {
    s->stats[STAT_NFEV]++;
    if (s->prob.rhs(s->prob.ctx, t, x, dx) != 0) return -1;
    return all_finite(dx, s->prob.n) ? 0 : 1;
}

static double err_norm(const Solver *s, const double *e, const double *y0, const double *y1) {
    double sum = 0;
    for (int i = 0; i < s->prob.n; i++) {
        double sk = s->atol + s->rtol * fmax(fabs(y0[i]), fabs(y1[i]));
        double q = e[i] / sk;
        sum += q * q;
    }
    return sqrt(sum / s->prob.n);
}

static void partition_active(Solver *s) {
    int n = s->prob.n, is_active[SOLVER_MAX_N];
    for (int i = 0; i < n; i++) is_active[i] = s->prob.active ? 0 : 1;
    if (s->prob.active)
        for (int j = 0; j < s->prob.n_active; j++) is_active[s->prob.active[j]] = 1;
    s->n_act = s->n_pas = 0;
    for (int i = 0; i < n; i++) {
        if (is_active[i]) s->act[s->n_act++] = i;
        else s->passive[s->n_pas++] = i;
    }
}

void solver_reset_state(Solver *s, double t, const double *x) {
    s->t = s->t_out = t;
    memcpy(s->x, x, sizeof(double) * s->prob.n);
    memcpy(s->x_out, x, sizeof(double) * s->prob.n);
    s->f0_valid = s->J_valid = s->W_valid = 0;
    s->last_rejected = 0;
    s->facold = 1e-4;
    s->dense_method = -1;
    s->dense_rebased = s->out_rebased = s->event_pending = 0;
    s->g_prev = s->prob.event ? s->prob.event(s->prob.ctx, t, x) : 0.0;
}

static int is_rosenbrock(int method) { return method == SOLVER_ROW23 || method == SOLVER_RODAS4; }

int solver_init(Solver *s, const OdeProblem *prob, SolverMethod method,
                double rtol, double atol, double h_fixed, double t0, const double *x0) {
    memset(s, 0, sizeof *s);
    s->prob = *prob;
    s->t = t0;
    if (prob->n < 1 || prob->n > SOLVER_MAX_N) return fail(s, "number of states out of range");
    if (!prob->rhs) return fail(s, "no right-hand side");
    if (method < 0 || method >= SOLVER_N_METHODS) return fail(s, "unknown solver method");
    if (method != SOLVER_DOPRI54 && !prob->jac) return fail(s, "the Rosenbrock methods need a Jacobian");
    if (!(rtol > 0) || !isfinite(rtol)) return fail(s, "rtol must be > 0");
    if (!(atol > 0) || !isfinite(atol)) return fail(s, "atol must be > 0");
    if (!(h_fixed >= 0) || !isfinite(h_fixed)) return fail(s, "fixed step must be >= 0");
    if (!isfinite(t0)) return fail(s, "start time must be finite");
    if (!all_finite(x0, prob->n)) return fail(s, "initial state is not finite");
    s->method = method;
    s->current = method == SOLVER_AUTO ? SOLVER_DOPRI54 : method;
    s->stiff_method = rtol < RODAS_RTOL ? SOLVER_RODAS4 : SOLVER_ROW23;
    s->rtol = rtol;
    s->atol = atol;
    s->h_fixed = h_fixed;
    s->max_steps = 10000000L;
    s->h = 0;
    partition_active(s);
    solver_reset_state(s, t0, x0);
    return 0;
}

/* Hairer's initial step size for a method of order `order`. */
static int initial_step(Solver *s, int order, double *h_out) {
    int n = s->prob.n;
    double d0 = 0, d1 = 0, d2 = 0;
    for (int i = 0; i < n; i++) {
        double sk = s->atol + s->rtol * fabs(s->x[i]);
        d0 += (s->x[i] / sk) * (s->x[i] / sk);
        d1 += (s->f0[i] / sk) * (s->f0[i] / sk);
    }
    d0 = sqrt(d0 / n);
    d1 = sqrt(d1 / n);
    double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    for (int i = 0; i < n; i++) s->ytmp[i] = s->x[i] + h0 * s->f0[i];
    int r = eval_f(s, s->t + h0, s->ytmp, s->k[1]);
    if (r < 0) return -1;
    if (r == 0) {
        for (int i = 0; i < n; i++) {
            double sk = s->atol + s->rtol * fabs(s->x[i]);
            double q = (s->k[1][i] - s->f0[i]) / sk;
            d2 += q * q;
        }
        d2 = sqrt(d2 / n) / h0;
    } else {
        d2 = 1e10;
    }
    double dm = fmax(d1, d2);
    double h1 = dm <= 1e-15 ? fmax(1e-6, h0 * 1e-3) : pow(0.01 / dm, 1.0 / (order + 1));
    /* a state that starts at 0 with a tiny atol makes Hairer's estimate tiny; the controller grows
       the step from a floor well above the underflow limit */
    *h_out = fmax(fmin(100 * h0, h1), 256.0 * DBL_EPSILON * fmax(1.0, fabs(s->t)));
    return 0;
}

/* ---- linear algebra for the Rosenbrock methods: W = I - hd J on the active block, LU with pivoting ---- */
static int factor_W(Solver *s, double hd) {
    int na = s->n_act, n = s->prob.n;
    double *W = s->W;
    for (int c = 0; c < na; c++)
        for (int r = 0; r < na; r++)
            W[r + c * na] = (r == c ? 1.0 : 0.0) - hd * s->J[s->act[r] + s->act[c] * n];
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
    return 0;
}

/* out = W^{-1} b, using W's block structure (passive columns are identity columns) */
static void solve_W(const Solver *s, const double *b, double *out) {
    int na = s->n_act, n = s->prob.n;
    const double *W = s->W;
    double z[SOLVER_MAX_N] = {0};
    for (int r = 0; r < na; r++) z[r] = b[s->act[r]];
    for (int c = 0; c < na; c++) {            /* P b: the row swaps of the factorisation, in order */
        int p = s->piv[c];
        if (p != c) { double tmp = z[c]; z[c] = z[p]; z[p] = tmp; }
    }
    for (int c = 0; c < na; c++)              /* L (unit lower) */
        for (int r = c + 1; r < na; r++) z[r] -= W[r + c * na] * z[c];
    for (int c = na - 1; c >= 0; c--) {
        z[c] /= W[c + c * na];
        for (int r = 0; r < c; r++) z[r] -= W[r + c * na] * z[c];
    }
    for (int r = 0; r < na; r++) out[s->act[r]] = z[r];
    double hd = s->W_hd;
    for (int q = 0; q < s->n_pas; q++) {
        int i = s->passive[q];
        double acc = b[i];
        for (int c = 0; c < na; c++) acc += hd * s->J[i + s->act[c] * n] * z[c];
        out[i] = acc;
    }
}

static int eval_jac(Solver *s) {
    int n = s->prob.n;
    memset(s->J, 0, sizeof(double) * n * n);
    memset(s->T, 0, sizeof(double) * n);
    s->stats[STAT_NJEV]++;
    if (s->prob.jac(s->prob.ctx, s->t, s->x, s->J, s->T) != 0) return -1;
    if (!all_finite(s->J, n * n) || !all_finite(s->T, n)) return 1;
    s->J_valid = 1;
    s->W_valid = 0;
    return 0;
}

/* spectral radius of J by power iteration (for switching ROW23 back to DOPRI54) */
static double spectral_radius(const Solver *s) {
    int n = s->prob.n;
    double v[SOLVER_MAX_N], w[SOLVER_MAX_N], logsum = 0;
    for (int i = 0; i < n; i++) v[i] = 1.0 + 0.1 * i;
    double nv = 0;
    for (int i = 0; i < n; i++) nv += v[i] * v[i];
    nv = sqrt(nv);
    for (int i = 0; i < n; i++) v[i] /= nv;
    const int iters = 12;
    for (int it = 0; it < iters; it++) {
        double nw = 0;
        for (int r = 0; r < n; r++) {
            double acc = 0;
            for (int c = 0; c < n; c++) acc += s->J[r + c * n] * v[c];
            w[r] = acc;
            nw += acc * acc;
        }
        nw = sqrt(nw);
        if (nw == 0.0) return 0.0;
        logsum += log(nw);
        for (int i = 0; i < n; i++) v[i] = w[i] / nw;
    }
    return exp(logsum / iters);
}

/* ---- one attempted step of each method: 0 accepted, 1 rejected, -1 rhs error, -2 non-finite Jacobian ---- */
static int step_dopri(Solver *s, double h, double *h_new) {
    int n = s->prob.n, r = 0;
    double t = s->t, *x = s->x;
    double *K[DP_STAGES] = {s->f0, s->k[1], s->k[2], s->k[3], s->k[4], s->k[5], s->k[6]};
    double ysti[SOLVER_MAX_N] = {0}, *e = s->err;
    for (int st = 1; st < DP_STAGES; st++) {       /* stage 5 is kept for the stiffness test, 6 is y1 */
        double *y = st == DP_STAGES - 1 ? s->y1 : st == DP_STAGES - 2 ? ysti : s->ytmp;
        for (int i = 0; i < n; i++) {
            double acc = DP_A[st][0] * K[0][i];
            for (int j = 1; j < st; j++) acc += DP_A[st][j] * K[j][i];
            y[i] = x[i] + h * acc;
        }
        if ((r = eval_f(s, t + DP_C[st] * h, y, K[st]))) break;
    }
    if (r) {
        if (r < 0) return -1;
        *h_new = 0.25 * h;                       /* non-finite stage: shrink */
        return 1;
    }
    for (int i = 0; i < n; i++) {
        double acc = DP_E[0] * K[0][i];
        for (int j = 1; j < DP_STAGES; j++) acc += DP_E[j] * K[j][i];
        e[i] = h * acc;
    }
    double err = err_norm(s, e, x, s->y1);
    if (s->h_fixed > 0) { *h_new = s->h_fixed; err = 0; }
    else {
        const double beta = 0.04, safe = 0.9, facc1 = 5.0, facc2 = 0.1;
        double fac11 = pow(err, 0.2 - beta * 0.75);
        double fac = fac11 / pow(s->facold, beta);
        fac = fmax(facc2, fmin(facc1, fac / safe));
        if (err > 1.0) {
            *h_new = h / fmin(facc1, fac11 / safe);
            return 1;
        }
        *h_new = h / fac;
        s->facold = fmax(err, 1e-4);
    }
    /* accepted: dense output, stiffness test */
    const double *k7 = K[DP_STAGES - 1], *k6 = K[DP_STAGES - 2];
    for (int i = 0; i < n; i++) {
        double dy = s->y1[i] - x[i], bspl = h * K[0][i] - dy, acc = DP_D[0] * K[0][i];
        for (int j = 1; j < DP_STAGES; j++) acc += DP_D[j] * K[j][i];
        s->cont[0][i] = x[i];
        s->cont[1][i] = dy;
        s->cont[2][i] = bspl;
        s->cont[3][i] = dy - h * k7[i] - bspl;
        s->cont[4][i] = h * acc;
    }
    s->dense_method = SOLVER_DOPRI54;
    if (s->method == SOLVER_AUTO) {
        double num = 0, den = 0;
        for (int i = 0; i < n; i++) {
            num += (k7[i] - k6[i]) * (k7[i] - k6[i]);
            den += (s->y1[i] - ysti[i]) * (s->y1[i] - ysti[i]);
        }
        if (den > 0 && h * sqrt(num / den) > STIFF_HRHO) {
            s->nonstiff_count = 0;
            s->stiff_count++;
        } else if (++s->nonstiff_count >= NONSTIFF_RESET) {
            s->stiff_count = 0;
        }
    }
    memcpy(s->f0, k7, sizeof(double) * n);   /* FSAL */
    return 0;
}

static int step_row(Solver *s, double h, double *h_new) {
    int n = s->prob.n, r;
    double t = s->t, *x = s->x, *F0 = s->f0;
    double *k1 = s->k[0], *k2 = s->k[1], *k3 = s->k[2], *F1 = s->k[3], *F2 = s->k[4];
    double b[SOLVER_MAX_N] = {0}, *e = s->err;
    if (!s->J_valid) {
        r = eval_jac(s);
        if (r < 0) return -1;
        if (r > 0) return -2;
    }
    if (!s->W_valid || s->W_hd != h * ROW_D) {
        if (factor_W(s, h * ROW_D) != 0) { *h_new = 0.25 * h; return 1; }
    }
    double hdT = h * ROW_D;
    for (int i = 0; i < n; i++) b[i] = F0[i] + hdT * s->T[i];
    solve_W(s, b, k1);
    for (int i = 0; i < n; i++) s->ytmp[i] = x[i] + 0.5 * h * k1[i];
    if ((r = eval_f(s, t + 0.5 * h, s->ytmp, F1))) goto bad;
    for (int i = 0; i < n; i++) b[i] = F1[i] - k1[i];
    solve_W(s, b, k2);
    for (int i = 0; i < n; i++) { k2[i] += k1[i]; s->y1[i] = x[i] + h * k2[i]; }
    if ((r = eval_f(s, t + h, s->y1, F2))) goto bad;
    for (int i = 0; i < n; i++)
        b[i] = F2[i] - ROW_E32 * (k2[i] - F1[i]) - 2.0 * (k1[i] - F0[i]) + hdT * s->T[i];
    solve_W(s, b, k3);
    for (int i = 0; i < n; i++) e[i] = h / 6.0 * (k1[i] - 2.0 * k2[i] + k3[i]);
    double err = err_norm(s, e, x, s->y1);
    if (s->h_fixed > 0) *h_new = s->h_fixed;
    else {
        /* ode23s: grow by 0.8 err^(-1/3) up to 5x; on failure shrink, at most halving */
        double fac = err == 0.0 ? 5.0 : 0.8 * pow(err, -1.0 / 3.0);
        if (err > 1.0) { *h_new = h * fmax(0.5, fac); return 1; }
        *h_new = h * fmin(5.0, fac);
    }
    for (int i = 0; i < n; i++) {
        s->cont[0][i] = x[i];
        s->cont[1][i] = k1[i];
        s->cont[2][i] = k2[i];
    }
    s->dense_method = SOLVER_ROW23;
    memcpy(s->f0, F2, sizeof(double) * n);   /* F2 is the next F0 */
    s->J_valid = 0;
    return 0;
bad:
    if (r < 0) return -1;
    *h_new = 0.25 * h;
    return 1;
}

static int step_rodas(Solver *s, double h, double *h_new) {
    int n = s->prob.n, r = 0;
    double t = s->t, *x = s->x, *y = s->ytmp, *F = s->y1, b[SOLVER_MAX_N] = {0}, *K[RD_STAGES];
    for (int st = 0; st < RD_STAGES; st++) K[st] = s->k[st];
    if (!s->J_valid) {
        r = eval_jac(s);
        if (r < 0) return -1;
        if (r > 0) return -2;
    }
    double ghd = h * RD_GAMMA;
    if (!s->W_valid || s->W_hd != ghd) {
        if (factor_W(s, ghd) != 0) { *h_new = 0.25 * h; return 1; }
    }
    for (int st = 0; st < RD_STAGES; st++) {
        const double *Fst = s->f0;
        if (st > 0) {
            for (int i = 0; i < n; i++) {
                double acc = 0;
                for (int j = 0; j < st; j++) acc += RD_A[st][j] * K[j][i];
                y[i] = x[i] + acc;
            }
            if ((r = eval_f(s, t + RD_ALPHA[st] * h, y, F))) break;
            Fst = F;
        }
        for (int i = 0; i < n; i++) {
            double acc = 0;
            for (int j = 0; j < st; j++) acc += RD_C[st][j] * K[j][i];
            b[i] = Fst[i] + h * RD_D[st] * s->T[i] + acc / h;
        }
        solve_W(s, b, K[st]);                          /* k = ((1/(gamma h)) I - J)^-1 b */
        for (int i = 0; i < n; i++) K[st][i] *= ghd;
    }
    if (r) {
        if (r < 0) return -1;
        *h_new = 0.25 * h;
        return 1;
    }
    for (int i = 0; i < n; i++) { s->y1[i] = y[i] + K[RD_STAGES - 1][i]; s->err[i] = K[RD_STAGES - 1][i]; }
    double err = err_norm(s, s->err, x, s->y1);
    if (s->h_fixed > 0) *h_new = s->h_fixed;
    else {
        double fac = err == 0.0 ? 6.0 : 0.9 * pow(err, -0.25);
        if (err > 1.0) { *h_new = h * fmax(0.2, fac); return 1; }
        *h_new = h * fmin(6.0, fmax(0.2, fac));
    }
    for (int i = 0; i < n; i++) {
        double d2 = 0, d3 = 0;
        for (int j = 0; j < RD_STAGES - 1; j++) { d2 += RD_DENSE[0][j] * K[j][i]; d3 += RD_DENSE[1][j] * K[j][i]; }
        s->cont[0][i] = x[i];
        s->cont[1][i] = s->y1[i];
        s->cont[2][i] = d2;
        s->cont[3][i] = d3;
    }
    s->dense_method = SOLVER_RODAS4;
    s->f0_valid = 0;                          /* not FSAL: f(y1) at the start of the next step */
    s->J_valid = 0;
    return 0;
}

int solver_dense(const Solver *s, double t, double *x) {
    int n = s->prob.n;
    if (s->dense_method < 0) {
        if (t == s->t) { memcpy(x, s->x, sizeof(double) * n); return 0; }
        return -1;
    }
    double th = (t - s->t_prev) / s->h_prev;
    if (s->dense_method == SOLVER_DOPRI54) {
        double th1 = 1.0 - th;
        for (int i = 0; i < n; i++)
            x[i] = s->cont[0][i] + th * (s->cont[1][i] + th1 * (s->cont[2][i]
                   + th * (s->cont[3][i] + th1 * s->cont[4][i])));
    } else if (s->dense_method == SOLVER_RODAS4) {
        double th1 = 1.0 - th;
        for (int i = 0; i < n; i++)
            x[i] = th1 * s->cont[0][i] + th * (s->cont[1][i] + th1 * (s->cont[2][i] + th * s->cont[3][i]));
    } else {
        double a = th * (1.0 - th) / (1.0 - 2.0 * ROW_D), b = th * (th - 2.0 * ROW_D) / (1.0 - 2.0 * ROW_D);
        for (int i = 0; i < n; i++) x[i] = s->cont[0][i] + s->h_prev * (a * s->cont[1][i] + b * s->cont[2][i]);
    }
    return 0;
}

/* root of the event function in [a, t] of the last step, g(a) = g_a > 0 >= g_b = g(t) (Illinois); sets t, x */
static void locate_event(Solver *s, double a, double g_a, double g_b) {
    double b = s->t, xm[SOLVER_MAX_N];
    double tol = fmax(EVENT_TOL, EVENT_ULPS * DBL_EPSILON * fabs(b));
    int side = 0;
    for (int it = 0; it < EVENT_MAX_ITER && b - a > tol; it++) {
        double m = b - g_b * (b - a) / (g_b - g_a);
        if (!(m > a && m < b)) m = 0.5 * (a + b);
        solver_dense(s, m, xm);
        double gm = s->prob.event(s->prob.ctx, m, xm);
        if (gm > 0) {
            a = m; g_a = gm;
            if (side == -1) g_b *= 0.5;
            side = -1;
        } else {
            b = m; g_b = gm;
            if (side == 1) g_a *= 0.5;
            side = 1;
        }
    }
    solver_dense(s, b, xm);
    s->t = b;
    memcpy(s->x, xm, sizeof(double) * s->prob.n);
    s->g_prev = g_b;
    s->f0_valid = s->J_valid = s->W_valid = 0;
}

/* The step began on the far side of the event (g <= 0: at a restart after a state reset, or in
 * contact) and ends there: the earliest point of its dense output where g > 0, so that a return to
 * the near side and back within one step (a short bounce) is still located. The points: 2^-k of
 * the step for k = EVENT_SCAN_OCTAVES .. 1 (a bounce of any length from 2^-k steps on holds one),
 * then every 1/32 of the second half. Returns g there (> 0) and its time in *t_at, or 0 if the
 * motion stayed on the far side. */
static double rearm_point(Solver *s, double *t_at) {
    double xm[SOLVER_MAX_N];
    for (int k = -EVENT_SCAN_OCTAVES; k < 16; k++) {
        double fraction = k < 0 ? ldexp(1.0, k) : (17.0 + k) / 32.0;
        double tm = s->t_prev + s->h_prev * fraction;
        if (!(tm > s->t_prev)) continue;
        solver_dense(s, tm, xm);
        double gm = s->prob.event(s->prob.ctx, tm, xm);
        if (gm > 0) { *t_at = tm; return gm; }
    }
    return 0.0;
}

static void log_step(Solver *s, double h) {
    if (s->log_n < s->log_cap) {
        s->log_t[s->log_n] = s->t;
        s->log_h[s->log_n] = h;
        if (s->log_method) s->log_method[s->log_n] = s->current;
        s->log_n++;
    }
}

/* the output (t_out, x_out); rebased: x is in the coordinates before the last step hook's change */
static void set_output(Solver *s, double t, const double *x, int rebased) {
    s->t_out = t;
    if (x != s->x_out) memcpy(s->x_out, x, sizeof(double) * s->prob.n);
    s->out_rebased = rebased;
}

SolverStatus solver_advance(Solver *s, double t_target) {
    int n = s->prob.n, interpolating = s->interpolate && s->h_fixed == 0;
    long steps = 0;
    if (!isfinite(t_target)) { fail(s, "target time is not finite"); return SOLVER_ERROR; }
    if (t_target < s->t_out) { fail(s, "target time lies before the current time"); return SOLVER_ERROR; }
    if (s->event_pending) {                 /* the stop event found past the previous output time */
        if (t_target >= s->t) {
            s->event_pending = 0;
            set_output(s, s->t, s->x, 0);
            return SOLVER_EVENT;
        }
        solver_dense(s, t_target, s->x_out);
        set_output(s, t_target, s->x_out, 0);
        return SOLVER_OK;
    }
    if (interpolating && s->dense_method >= 0 && t_target < s->t) {   /* inside the last step */
        solver_dense(s, t_target, s->x_out);
        set_output(s, t_target, s->x_out, s->dense_rebased);
        return SOLVER_OK;
    }
    while (s->t < t_target) {
        if (++steps > s->max_steps) {
            snprintf(s->msg, sizeof s->msg, "too many steps (%ld in one call) at t = %.17g s", s->max_steps, s->t);
            return SOLVER_ERROR;
        }
        if (!s->f0_valid) {
            int r = eval_f(s, s->t, s->x, s->f0);
            if (r < 0) { fail(s, "right-hand side failed"); return SOLVER_ERROR; }
            if (r > 0) { fail(s, "non-finite derivative"); return SOLVER_ERROR; }
            s->f0_valid = 1;
        }
        if (s->h_fixed > 0) s->h = s->h_fixed;
        else if (s->h <= 0) {
            if (initial_step(s, s->current == SOLVER_ROW23 ? 2 : s->current == SOLVER_RODAS4 ? 4 : 5, &s->h) != 0) {
                fail(s, "right-hand side failed"); return SOLVER_ERROR;
            }
        }
        double h = s->h;
        int last = 0;
        if (!interpolating && s->t + 1.01 * h >= t_target) { h = t_target - s->t; last = 1; }
        else h = (s->t + h) - s->t;          /* the step the time grid can represent */
        double h_min = 16.0 * DBL_EPSILON * fmax(1.0, fabs(s->t));
        if (h < h_min && !last) {
            snprintf(s->msg, sizeof s->msg, "step size underflow (h = %.3g s < %.3g s) at t = %.17g s", h, h_min, s->t);
            return SOLVER_ERROR;
        }
        double h_new = h;
        int r = s->current == SOLVER_ROW23 ? step_row(s, h, &h_new)
                : s->current == SOLVER_RODAS4 ? step_rodas(s, h, &h_new) : step_dopri(s, h, &h_new);
        if (r == -1) { fail(s, "right-hand side failed"); return SOLVER_ERROR; }
        if (r == -2) { fail(s, "non-finite Jacobian"); return SOLVER_ERROR; }
        if (r == 1) {
            s->stats[STAT_REJECTED]++;
            if (s->h_fixed > 0) {                /* a fixed step cannot shrink: fail at once */
                fail(s, "fixed step failed (non-finite stage or singular matrix)");
                return SOLVER_ERROR;
            }
            s->last_rejected = 1;
            s->h = h_new;
            if (s->h < h_min) {
                snprintf(s->msg, sizeof s->msg, "step size underflow (h = %.3g s < %.3g s) at t = %.17g s",
                         s->h, h_min, s->t);
                return SOLVER_ERROR;
            }
            continue;
        }
        /* accepted */
        if (s->last_rejected && h_new > h) h_new = h;
        s->last_rejected = 0;
        s->stats[STAT_STEPS]++;
        s->stats[is_rosenbrock(s->current) ? STAT_STEPS_ROW : STAT_STEPS_DOPRI]++;
        s->t_prev = s->t;
        s->h_prev = h;
        s->t = last ? t_target : s->t + h;
        memcpy(s->x, s->y1, sizeof(double) * n);
        /* a step shortened to hit t_target keeps the longer proposal unless it was hard */
        if (!(last && h < s->h && h_new >= h)) s->h = h_new;
        log_step(s, h);
        if (!all_finite(s->x, n)) { fail(s, "non-finite state"); return SOLVER_ERROR; }
        s->dense_rebased = 0;
        if (s->prob.event) {
            double g = s->prob.event(s->prob.ctx, s->t, s->x), t_from = s->t_prev;
            if (!isfinite(g)) { fail(s, "event indicator not finite"); return SOLVER_ERROR; }
            double g_from = s->g_prev;
            int crossed = g_from > 0 && g <= 0;
            if (!crossed && g <= 0 && (g_from = rearm_point(s, &t_from)) > 0) crossed = 1;
            if (crossed) {
                double xt[SOLVER_MAX_N];
                if (interpolating && t_target < s->t) {   /* the root may lie past the output time */
                    solver_dense(s, t_target, xt);
                    if (t_target <= t_from || s->prob.event(s->prob.ctx, t_target, xt) > 0) {
                        locate_event(s, t_from, g_from, g);
                        s->event_pending = 1;
                        set_output(s, t_target, xt, 0);
                        return SOLVER_OK;
                    }
                }
                locate_event(s, t_from, g_from, g);
                set_output(s, s->t, s->x, 0);
                return SOLVER_EVENT;
            }
            if (s->g_prev <= 0 && g < s->g_prev) {   /* on the far side and going deeper: the event is now */
                s->g_prev = g;
                if (interpolating && t_target < s->t) {
                    solver_dense(s, t_target, s->x_out);
                    s->event_pending = 1;
                    set_output(s, t_target, s->x_out, 0);
                    return SOLVER_OK;
                }
                set_output(s, s->t, s->x, 0);
                return SOLVER_EVENT;
            }
            s->g_prev = g;
        }
        if (s->prob.step_hook) {
            int hr = s->prob.step_hook(s->prob.ctx, s->t, s->x);
            if (hr < 0) { fail(s, "step hook failed"); return SOLVER_ERROR; }
            if (hr > 0) { s->f0_valid = s->J_valid = s->W_valid = 0; s->dense_rebased = 1; }
        }
        /* the Rosenbrock methods: back to DOPRI54 once h rho(J) says it would be stable */
        if (s->method == SOLVER_AUTO && is_rosenbrock(s->current) && s->stats[STAT_STEPS_ROW] % ROW_CHECK_EVERY == 0)
            s->row_checks_ok = (s->h * spectral_radius(s) < ROW_RELAX_HRHO) ? s->row_checks_ok + 1 : 0;
        /* stiffness switching */
        if (s->method == SOLVER_AUTO) {
            if (s->current == SOLVER_DOPRI54 && s->stiff_count >= STIFF_STEPS) {
                s->current = s->stiff_method;
                s->stiff_count = s->nonstiff_count = s->row_checks_ok = 0;
                s->J_valid = s->W_valid = 0;
                s->stats[STAT_NSWITCH]++;
            } else if (is_rosenbrock(s->current) && s->row_checks_ok >= ROW_RELAX_CHECKS) {
                s->current = SOLVER_DOPRI54;
                s->row_checks_ok = s->stiff_count = s->nonstiff_count = 0;
                s->facold = 1e-4;
                s->stats[STAT_NSWITCH]++;
            }
        }
    }
    if (interpolating && t_target < s->t) {
        solver_dense(s, t_target, s->x_out);
        set_output(s, t_target, s->x_out, s->dense_rebased);
    } else {
        set_output(s, s->t, s->x, 0);
    }
    return SOLVER_OK;
}

/* ---- the solver's state as plain numbers ---- */
void solver_save(const Solver *s, StateWriter *w) {
    int n = s->prob.n;
    sw_int(w, n);
    sw_int(w, s->method); sw_int(w, s->current); sw_int(w, s->stiff_method); sw_int(w, s->interpolate);
    sw_f64(w, s->rtol); sw_f64(w, s->atol); sw_f64(w, s->h_fixed); sw_int(w, s->max_steps);
    sw_f64(w, s->t); sw_f64(w, s->h);
    sw_f64s(w, s->x, n); sw_f64s(w, s->f0, n);
    sw_int(w, s->f0_valid); sw_int(w, s->J_valid); sw_int(w, s->W_valid); sw_int(w, s->last_rejected);
    sw_f64(w, s->facold);
    sw_int(w, s->stiff_count); sw_int(w, s->nonstiff_count); sw_int(w, s->row_checks_ok);
    sw_f64(w, s->t_prev); sw_f64(w, s->h_prev); sw_int(w, s->dense_method);
    for (int j = 0; j < 5; j++) sw_f64s(w, s->cont[j], n);
    sw_f64s(w, s->J, n * n); sw_f64s(w, s->T, n);
    sw_f64s(w, s->W, n * n); sw_f64(w, s->W_hd);
    for (int i = 0; i < n; i++) sw_int(w, s->piv[i]);
    sw_f64(w, s->g_prev);
    sw_int(w, s->dense_rebased); sw_int(w, s->event_pending); sw_int(w, s->out_rebased);
    sw_f64(w, s->t_out); sw_f64s(w, s->x_out, n);
    for (int i = 0; i < SOLVER_N_STATS; i++) sw_int(w, s->stats[i]);
}

static int bad_field(Solver *s, const char *field) {
    snprintf(s->msg, sizeof s->msg, "invalid solver field %s", field);
    return -1;
}

int solver_load(Solver *s, const OdeProblem *prob, StateReader *r) {
    memset(s, 0, sizeof *s);
    s->prob = *prob;
    partition_active(s);
    int n = prob->n;
    if (sr_int(r) != n) return bad_field(s, "n (number of states)");
    long long method = sr_int(r), current = sr_int(r), stiff = sr_int(r), interpolate = sr_int(r);
    if (method < 0 || method >= SOLVER_N_METHODS) return bad_field(s, "method");
    if (current != SOLVER_DOPRI54 && !is_rosenbrock((int)current)) return bad_field(s, "current method");
    if (method != SOLVER_AUTO && current != method) return bad_field(s, "current method (differs from the method chosen)");
    if (!is_rosenbrock((int)stiff)) return bad_field(s, "stiff method");
    if (interpolate != 0 && interpolate != 1) return bad_field(s, "interpolate");
    if ((method != SOLVER_DOPRI54 || current != SOLVER_DOPRI54) && !prob->jac) return bad_field(s, "method (no Jacobian)");
    s->method = (int)method; s->current = (int)current; s->stiff_method = (int)stiff; s->interpolate = (int)interpolate;
    s->rtol = sr_f64(r); s->atol = sr_f64(r); s->h_fixed = sr_f64(r);
    long long max_steps = sr_int(r);
    if (!(s->rtol > 0) || !isfinite(s->rtol)) return bad_field(s, "rtol");
    if (!(s->atol > 0) || !isfinite(s->atol)) return bad_field(s, "atol");
    if (!(s->h_fixed >= 0) || !isfinite(s->h_fixed)) return bad_field(s, "h_fixed");
    if (max_steps < 1) return bad_field(s, "max_steps");
    s->max_steps = (long)max_steps;
    s->t = sr_f64(r); s->h = sr_f64(r);
    if (!isfinite(s->t)) return bad_field(s, "t");
    if (!(s->h >= 0) || !isfinite(s->h)) return bad_field(s, "h");
    sr_f64s(r, s->x, n); sr_f64s(r, s->f0, n);
    if (!all_finite(s->x, n)) return bad_field(s, "x (not finite)");
    long long flags[4];
    for (int i = 0; i < 4; i++) {
        flags[i] = sr_int(r);
        if (flags[i] != 0 && flags[i] != 1) return bad_field(s, "validity flag");
    }
    s->f0_valid = (int)flags[0]; s->J_valid = (int)flags[1]; s->W_valid = (int)flags[2];
    s->last_rejected = (int)flags[3];
    if (s->f0_valid && !all_finite(s->f0, n)) return bad_field(s, "f0 (not finite)");
    s->facold = sr_f64(r);
    if (!(s->facold > 0) || !isfinite(s->facold)) return bad_field(s, "facold");
    long long counts[3];
    for (int i = 0; i < 3; i++) {
        counts[i] = sr_int(r);
        if (counts[i] < 0 || counts[i] > 1000000000LL) return bad_field(s, "stiffness counter");
    }
    s->stiff_count = (int)counts[0]; s->nonstiff_count = (int)counts[1]; s->row_checks_ok = (int)counts[2];
    s->t_prev = sr_f64(r); s->h_prev = sr_f64(r);
    long long dense = sr_int(r);
    if (dense != -1 && dense != SOLVER_DOPRI54 && !is_rosenbrock((int)dense)) return bad_field(s, "dense_method");
    s->dense_method = (int)dense;
    for (int j = 0; j < 5; j++) sr_f64s(r, s->cont[j], n);
    if (dense >= 0) {
        if (!isfinite(s->t_prev) || !(s->h_prev > 0) || !isfinite(s->h_prev)) return bad_field(s, "t_prev/h_prev");
        for (int j = 0; j < 5; j++)
            if (!all_finite(s->cont[j], n)) return bad_field(s, "dense output (not finite)");
    }
    sr_f64s(r, s->J, n * n); sr_f64s(r, s->T, n);
    if (s->J_valid && (!all_finite(s->J, n * n) || !all_finite(s->T, n))) return bad_field(s, "J (not finite)");
    sr_f64s(r, s->W, n * n); s->W_hd = sr_f64(r);
    for (int i = 0; i < n; i++) {
        long long p = sr_int(r);
        if (p < 0 || p >= (s->n_act > 0 ? s->n_act : 1)) return bad_field(s, "pivot");
        s->piv[i] = (int)p;
    }
    if (s->W_valid && (!all_finite(s->W, n * n) || !isfinite(s->W_hd))) return bad_field(s, "W (not finite)");
    s->g_prev = sr_f64(r);
    if (!isfinite(s->g_prev)) return bad_field(s, "g_prev");
    long long outflags[3];
    for (int i = 0; i < 3; i++) {
        outflags[i] = sr_int(r);
        if (outflags[i] != 0 && outflags[i] != 1) return bad_field(s, "output flag");
    }
    s->dense_rebased = (int)outflags[0]; s->event_pending = (int)outflags[1]; s->out_rebased = (int)outflags[2];
    s->t_out = sr_f64(r);
    sr_f64s(r, s->x_out, n);
    if (!isfinite(s->t_out) || s->t_out > s->t || !all_finite(s->x_out, n)) return bad_field(s, "output (t_out, x_out)");
    if (s->t_out < s->t && s->dense_method < 0) return bad_field(s, "output time (no dense output)");
    for (int i = 0; i < SOLVER_N_STATS; i++) {
        long long v = sr_int(r);
        if (v < 0) return bad_field(s, "statistics");
        s->stats[i] = (long)v;
    }
    if (r->failed) return bad_field(s, "(state truncated)");
    return 0;
}
