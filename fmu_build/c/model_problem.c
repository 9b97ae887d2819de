/* The ODE problem of a model for the embedded solvers (see model_problem.h). */
#include <math.h>

#include "model_problem.h"

#define NU_BUF (MODEL_NU > 0 ? MODEL_NU : 1)

/* the inputs at solver time t (ctx->u itself unless they are interpolated) */
static const double *inputs_at(const SolverContext *ctx, double t, double *buf) {
    if (!ctx->u_moving) return ctx->u;
    double tau = t - ctx->t_u;
    for (int i = 0; i < MODEL_NU; i++) buf[i] = ctx->u[i] + tau * (ctx->du[i] + 0.5 * tau * ctx->du[MODEL_NU + i]);
    return buf;
}

void model_input_rates_at(const SolverContext *ctx, double t, double *u, double *rate1, double *rate2) {
    double tau = t - ctx->t_u, buf[NU_BUF];
    const double *now = inputs_at(ctx, t, buf);
    for (int i = 0; i < MODEL_NU; i++) {
        u[i] = now[i];
        rate1[i] = ctx->u_moving ? ctx->du[i] + tau * ctx->du[MODEL_NU + i] : 0.0;
        rate2[i] = ctx->u_moving ? ctx->du[MODEL_NU + i] : 0.0;
    }
}

static int ctx_rhs(void *c, double t, const double *x, double *dx) {
    SolverContext *ctx = (SolverContext *)c;
    double buf[NU_BUF];
    return model_rhs(ctx->chart, ctx->t0 + t, x, inputs_at(ctx, t, buf), ctx->p, dx);
}

/* J and T = df/dt, which under interpolated inputs includes (df/du) du/dt */
static int ctx_jac(void *c, double t, const double *x, double *J, double *T) {
    SolverContext *ctx = (SolverContext *)c;
    double u[NU_BUF] = {0}, rate1[NU_BUF] = {0}, rate2[NU_BUF] = {0}, extra[MODEL_NX];
    if (!ctx->u_moving) return model_jac(ctx->chart, ctx->t0 + t, x, ctx->u, ctx->p, J, T);
    model_input_rates_at(ctx, t, u, rate1, rate2);
    if (model_jac(ctx->chart, ctx->t0 + t, x, u, ctx->p, J, T)) return -1;
    if (model_rhs_input_rate(ctx->chart, ctx->t0 + t, x, u, ctx->p, rate1, extra)) return -1;
    for (int i = 0; i < MODEL_NX; i++) T[i] += extra[i];
    return 0;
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
    double g[MODEL_NEVENT], low = HUGE_VAL, buf[NU_BUF];
    if (model_events(ctx->chart, ctx->t0 + t, x, inputs_at(ctx, t, buf), ctx->p, g, 0) != 0) return NAN;   /* the solver fails */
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
                       ((ctx->stop_event && MODEL_STOP_EVENT >= 0) || MODEL_RESET_MASK) ? ctx_event : 0,
                       model_nominals, model_lu_factor, model_lu_solve, model_jac_nonzeros, model_n_jac_nonzeros};
    return prob;
}

int model_output_chart(const SolverContext *ctx, const Solver *s) {
    return s->out_rebased ? ctx->prev_chart : ctx->chart;
}
