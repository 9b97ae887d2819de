/* Benchmark support of the toolkit's native library: flights repeated in C (no Python in the
 * loop), and the floor of a flight -- what its right-hand-side, Jacobian and LU work alone costs,
 * timed on the very points the flight evaluated them at. SI units (time in s). */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "model.h"
#include "model_problem.h"
#include "native.h"
#include "solver_internal.h"

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* seconds per flight from 0 to t_end (repeated), with the solver's statistics of one flight; -1 on failure */
BM_EXPORT double bm_time_flight(int repeats, int method, double rtol, double atol, int chart,
                                const double *x0, const double *u, const double *p, double t_end,
                                int stop_at_event, double *x_end, long *stats) {
    Solver solver, *s = &solver;
    double start = now();
    for (int r = 0; r < repeats; r++) {
        SolverContext ctx = {chart, chart, u, p, stop_at_event, 0, 0, 0.0, 0, 0, 0.0};
        OdeProblem prob = model_problem(&ctx);
        if (solver_init(s, &prob, method, rtol, atol, 0.0, 0.0, x0) != 0) return -1;
        if (solver_advance(s, t_end) == SOLVER_ERROR) return -1;
    }
    double elapsed = (now() - start) / repeats;
    memcpy(x_end, s->x_out, sizeof(double) * MODEL_NX);
    for (int i = 0; i < SOLVER_N_STATS; i++) stats[i] = s->stats[i];
    return elapsed;
}

/* seconds per call of the right-hand side (times[0]) and of the Jacobian (times[1]) at one point */
BM_EXPORT int bm_time_functions(int repeats, int chart, const double *x, const double *u, const double *p,
                                double *times) {
    double dx[MODEL_NX], J[MODEL_NX * MODEL_NX], T[MODEL_NX], sink = 0;
    double start = now();
    for (int r = 0; r < repeats; r++) { model_rhs(chart, 0.0, x, u, p, dx); sink += dx[0]; }
    times[0] = (now() - start) / repeats;
    start = now();
    for (int r = 0; r < repeats; r++) { model_jac(chart, 0.0, x, u, p, J, T); sink += J[0]; }
    times[1] = (now() - start) / repeats;
    return sink == sink ? 0 : 1;
}

/* keeps the timed evaluations' results alive (the compiler may not drop the calls) */
static volatile double bench_sink;

/* the points (t, chart, x) a flight evaluated its right-hand side or its Jacobian at */
typedef struct {
    long n, cap;
    double *t, *x;
    int *chart;
} Points;

/* a problem that forwards to `inner` and records where its rhs and Jacobian are evaluated */
typedef struct {
    OdeProblem inner;
    const SolverContext *ctx;       /* inner's context: the chart of each point */
    Points f, jac;
} Recorder;

static void record(Points *pts, int chart, double t, const double *x) {
    if (pts->n >= pts->cap) return;
    pts->t[pts->n] = t;
    pts->chart[pts->n] = chart;
    memcpy(pts->x + pts->n * MODEL_NX, x, sizeof(double) * MODEL_NX);
    pts->n++;
}

static int recording_rhs(void *c, double t, const double *x, double *dx) {
    Recorder *r = (Recorder *)c;
    record(&r->f, r->ctx->chart, t, x);
    return r->inner.rhs(r->inner.ctx, t, x, dx);
}

static int recording_jac(void *c, double t, const double *x, double *J, double *T) {
    Recorder *r = (Recorder *)c;
    record(&r->jac, r->ctx->chart, t, x);
    return r->inner.jac(r->inner.ctx, t, x, J, T);
}

static int recording_hook(void *c, double t, double *x) {
    Recorder *r = (Recorder *)c;
    return r->inner.step_hook(r->inner.ctx, t, x);
}

static double recording_event(void *c, double t, const double *x) {
    Recorder *r = (Recorder *)c;
    return r->inner.event(r->inner.ctx, t, x);
}

static int alloc_points(Points *pts, long cap) {
    long size = cap > 0 ? cap : 1;
    pts->n = 0;
    pts->cap = cap;
    pts->t = malloc(sizeof(double) * size);
    pts->x = malloc(sizeof(double) * MODEL_NX * size);
    pts->chart = malloc(sizeof(int) * size);
    return pts->t && pts->x && pts->chart ? 0 : -1;
}

static void free_points(Points *pts) { free(pts->t); free(pts->x); free(pts->chart); }

/* seconds per evaluation over the recorded points (repeated until `min_time`), through the
 * problem's own callbacks (as the solver calls them) */
static double time_rhs(const OdeProblem *prob, SolverContext *ctx, const Points *pts, double min_time) {
    double dx[MODEL_NX], start = now(), elapsed = 0;
    long calls = 0;
    if (pts->n == 0) return 0.0;
    do {
        for (long k = 0; k < pts->n; k++) {
            ctx->chart = pts->chart[k];
            prob->rhs(ctx, pts->t[k], pts->x + k * MODEL_NX, dx);
            bench_sink = dx[0];
        }
        calls += pts->n;
    } while ((elapsed = now() - start) < min_time);
    return elapsed / calls;
}

/* seconds per Jacobian over the recorded points, with factor_W (hd) after each if `factor` */
static double time_jac(Solver *s, SolverContext *ctx, const Points *pts, double hd, int factor, double min_time) {
    double start = now(), elapsed = 0;
    long calls = 0;
    if (pts->n == 0) return 0.0;
    do {
        for (long k = 0; k < pts->n; k++) {
            ctx->chart = pts->chart[k];
            s->prob.jac(ctx, pts->t[k], pts->x + k * MODEL_NX, s->J, s->T);
            bench_sink = factor ? solver_factor_W(s, hd) : s->J[0];
        }
        calls += pts->n;
    } while ((elapsed = now() - start) < min_time);
    return elapsed / calls;
}

/* One flight (0 to t_end) timed, and its floor: times = {seconds per flight (the mean of
 * `repeats`), seconds per rhs, per Jacobian and per LU factorisation, each timed on the points of
 * that flight (rhs and Jacobian through the problem's callbacks), the numbers of rhs and Jacobian
 * points recorded}; stats: those of the recorded flight (as bm_time_flight's). 0, or -1. */
BM_EXPORT int bm_flight_floor(int repeats, int method, double rtol, double atol, int chart,
                              const double *x0, const double *u, const double *p, double t_end,
                              int stop_at_event, double min_time, double *times, long *stats) {
    double x_end[MODEL_NX];
    times[0] = bm_time_flight(repeats, method, rtol, atol, chart, x0, u, p, t_end, stop_at_event, x_end, stats);
    if (times[0] < 0) return -1;
    Solver solver, *s = &solver;
    SolverContext ctx = {chart, chart, u, p, stop_at_event, 0, 0, 0.0, 0, 0, 0.0};
    OdeProblem inner = model_problem(&ctx), rec = inner;
    Recorder r = {inner, &ctx, {0, 0, 0, 0, 0}, {0, 0, 0, 0, 0}};
    int ok = alloc_points(&r.f, stats[STAT_NFEV]) == 0 && alloc_points(&r.jac, stats[STAT_NJEV]) == 0;
    rec.ctx = &r;
    rec.rhs = recording_rhs;
    rec.jac = inner.jac ? recording_jac : 0;
    rec.step_hook = inner.step_hook ? recording_hook : 0;
    rec.event = inner.event ? recording_event : 0;
    ok = ok && solver_init(s, &rec, method, rtol, atol, 0.0, 0.0, x0) == 0 && solver_advance(s, t_end) != SOLVER_ERROR;
    double h_mean = s->stats[STAT_STEPS] > 0 ? t_end / s->stats[STAT_STEPS] : 1e-3;
    if (ok) {
        for (int i = 0; i < SOLVER_N_STATS; i++) stats[i] = s->stats[i];
        times[4] = (double)r.f.n;
        times[5] = (double)r.jac.n;
        s->prob = inner;
        times[1] = time_rhs(&inner, &ctx, &r.f, min_time);
        times[2] = time_jac(s, &ctx, &r.jac, 0.25 * h_mean, 0, min_time);
        times[3] = fmax(0.0, time_jac(s, &ctx, &r.jac, 0.25 * h_mean, 1, min_time) - times[2]);
    }
    free_points(&r.f);
    free_points(&r.jac);
    return ok ? 0 : -1;
}
