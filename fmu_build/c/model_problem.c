/* The ODE problem of a model for the embedded solvers (see model_problem.h). */
#include "model_problem.h"

static int ctx_rhs(void *c, double t, const double *x, double *dx) {
    SolverContext *ctx = (SolverContext *)c;
    return model_rhs(ctx->chart, t, x, ctx->u, ctx->p, dx);
}

static int ctx_jac(void *c, double t, const double *x, double *J, double *T) {
    SolverContext *ctx = (SolverContext *)c;
    return model_jac(ctx->chart, t, x, ctx->u, ctx->p, J, T);
}

static int ctx_hook(void *c, double t, double *x) {
    (void)t;
    return model_chart_update(&((SolverContext *)c)->chart, x);
}

static double ctx_event(void *c, double t, const double *x) {
    (void)c; (void)t;
#if MODEL_EVENT_INDEX >= 0
    return x[MODEL_EVENT_INDEX];
#else
    (void)x;
    return 1.0;
#endif
}

OdeProblem model_problem(SolverContext *ctx) {
    OdeProblem prob = {MODEL_NX, ctx, ctx_rhs, ctx_jac, model_jac_active, model_n_jac_active,
                       MODEL_NCHART > 1 ? ctx_hook : 0,
                       (ctx->floor && MODEL_EVENT_INDEX >= 0) ? ctx_event : 0};
    return prob;
}
