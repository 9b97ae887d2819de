/* The ODE problem of a model for the embedded solvers (see model_problem.h). */
#include <math.h>

#include "model_problem.h"

static int ctx_rhs(void *c, double t, const double *x, double *dx) {
    SolverContext *ctx = (SolverContext *)c;
    return model_rhs(ctx->chart, ctx->t0 + t, x, ctx->u, ctx->p, dx);
}

static int ctx_jac(void *c, double t, const double *x, double *J, double *T) {
    SolverContext *ctx = (SolverContext *)c;
    return model_jac(ctx->chart, ctx->t0 + t, x, ctx->u, ctx->p, J, T);
}

static int ctx_hook(void *c, double t, double *x) {
    SolverContext *ctx = (SolverContext *)c;
    int from = ctx->chart, r = model_chart_update(&ctx->chart, x);
    ctx->prev_chart = from;
    if (r > 0 && ctx->on_chart_change) ctx->on_chart_change(ctx->owner, ctx->t0 + t, from, ctx->chart);
    return r;
}

/* the solver's event function: the lowest of the terminal event (if on) and the reset events */
static double ctx_event(void *c, double t, const double *x) {
    SolverContext *ctx = (SolverContext *)c;
#if MODEL_STOP_EVENT >= 0 || MODEL_RESET_MASK
    double g[MODEL_NEVENT], low = HUGE_VAL;
    if (model_events(ctx->chart, ctx->t0 + t, x, ctx->u, ctx->p, g, 0) != 0) return NAN;   /* the solver fails */
    for (int i = 0; i < MODEL_NEVENT; i++)
        if ((i == MODEL_STOP_EVENT && ctx->stop_event) || ((MODEL_RESET_MASK >> i) & 1u)) low = fmin(low, g[i]);
    return low == HUGE_VAL ? 1.0 : low;
#else
    (void)ctx; (void)t; (void)x;
    return 1.0;
#endif
}

OdeProblem model_problem(SolverContext *ctx) {
    OdeProblem prob = {MODEL_NX, ctx, ctx_rhs, ctx_jac, model_jac_active, model_n_jac_active,
                       MODEL_NCHART > 1 ? ctx_hook : 0,
                       ((ctx->stop_event && MODEL_STOP_EVENT >= 0) || MODEL_RESET_MASK) ? ctx_event : 0};
    return prob;
}

int model_output_chart(const SolverContext *ctx, const Solver *s) {
    return s->out_rebased ? ctx->prev_chart : ctx->chart;
}
