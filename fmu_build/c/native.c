/* The Python toolkit's entry point into the embedded solvers (loaded with ctypes).
 * Same solver.c and generated model code as the Co-Simulation FMUs. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"
#include "model_problem.h"
#include "solver.h"

#include "native.h"

BM_EXPORT int bm_sizes(int *sizes) {
    sizes[0] = MODEL_NX; sizes[1] = MODEL_NU; sizes[2] = MODEL_NP;
    sizes[3] = MODEL_NY; sizes[4] = MODEL_NCHART; sizes[5] = MODEL_STOP_EVENT;
    return 0;
}

BM_EXPORT int bm_rhs(int chart, double t, const double *x, const double *u, const double *p, double *xdot) {
    return model_rhs(chart, t, x, u, p, xdot);
}

BM_EXPORT int bm_outputs(int chart, double t, const double *x, const double *u, const double *p, double *y) {
    return model_outputs(chart, t, x, u, p, y);
}

/* Integrate from (t0, chart, x0) through the output times t_out (ascending; the
 * solver steps across them and interpolates, as the Co-Simulation FMU does), stopping at the
 * floor event if stop_at_event. Writes x_out (n_out x NX), chart_out; returns
 * the number of rows written, or -1 with msg. result[0] = event time (NaN if
 * none), result[1..NX] = state at the event, then its chart. stats: the
 * SOLVER_N_STATS statistics in shared_lists.h's order. */
BM_EXPORT int bm_simulate(int method, double rtol, double atol, double h_fixed,
                          double t0, int chart, const double *x0, const double *u, const double *p,
                          int n_out, const double *t_out, double *x_out, int *chart_out,
                          int stop_at_event, double *result, long *stats,
                          double *log_t, double *log_h, int *log_method, long log_cap, long *log_n,
                          char *msg, int msg_len) {
    Solver solver, *s = &solver;   /* on the stack: calls are independent and thread-safe */
    SolverContext ctx = {chart, chart, u, p, stop_at_event, 0, 0, 0.0, 0, 0, 0.0};
    OdeProblem prob = model_problem(&ctx);
    int rows = 0;
    result[0] = NAN;
    if (solver_init(s, &prob, method, rtol, atol, h_fixed, t0, x0) != 0) {
        snprintf(msg, msg_len, "%s", solver_message(s));
        return -1;
    }
    s->log_t = log_t; s->log_h = log_h; s->log_method = log_method; s->log_cap = log_cap;
    s->interpolate = 1;
    for (int i = 0; i < n_out; i++) {
        SolverStatus st = solver_advance(s, t_out[i]);
        if (st == SOLVER_ERROR) {
            snprintf(msg, msg_len, "%s (%s)", solver_message(s), solver_method_name(s->current));
            rows = -1;
            break;
        }
        if (st == SOLVER_EVENT) {
            result[0] = s->t_out;
            memcpy(result + 1, s->x_out, sizeof(double) * MODEL_NX);
            result[1 + MODEL_NX] = model_output_chart(&ctx, s);
            break;
        }
        memcpy(x_out + (long)rows * MODEL_NX, s->x_out, sizeof(double) * MODEL_NX);
        chart_out[rows] = model_output_chart(&ctx, s);
        rows++;
    }
    for (int i = 0; i < SOLVER_N_STATS; i++) stats[i] = s->stats[i];
    *log_n = s->log_n;
    return rows;
}

/* One attempted step of size h from (t0, x0) with fixed step h (no error control): the new
 * state y1 and the method's error estimate err (both NX); 0, or -1 with msg. For tests of the
 * methods' stability functions and error estimates. */
BM_EXPORT int bm_one_step(int method, double h, double t0, int chart, const double *x0, const double *u,
                          const double *p, double *y1, double *err, char *msg, int msg_len) {
    Solver solver, *s = &solver;
    SolverContext ctx = {chart, chart, u, p, 0, 0, 0, 0.0, 0, 0, 0.0};
    OdeProblem prob = model_problem(&ctx);
    prob.step_hook = 0;
    if (solver_init(s, &prob, method, 1e-6, 1e-9, h, t0, x0) != 0 || solver_advance(s, t0 + h) == SOLVER_ERROR) {
        snprintf(msg, msg_len, "%s", solver_message(s));
        return -1;
    }
    memcpy(y1, s->x, sizeof(double) * MODEL_NX);
    memcpy(err, s->err, sizeof(double) * MODEL_NX);
    return 0;
}
