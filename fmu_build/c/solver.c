/* The embedded solver's driver (see solver.h): one step-size controller for every method of the
 * table (solver_internal.h, solver_methods.c), output times with dense output, state events,
 * the step hook, stiffness switching (AUTO), and the solver's state as plain numbers. */
#include "solver_internal.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

/* auto switches to RODAS4 (not ROW23) below this rtol: ROW23 wins by work-precision only at
 * tolerances this loose (see docs/solvers.md) */
#define RODAS_RTOL 1e-2
/* a Rosenbrock method goes back to DOPRI54 after ROW_RELAX_CHECKS checks in a row (one every
 * ROW_CHECK_EVERY steps) find h rho(J) below ROW_RELAX_HRHO */
#define ROW_CHECK_EVERY 10
#define ROW_RELAX_HRHO 1.0
#define ROW_RELAX_CHECKS 3

/* event location: to 1e-10 s, or a few ulp of t where doubles are coarser; never more iterations */
#define EVENT_TOL 1e-10
#define EVENT_ULPS 4.0
#define EVENT_MAX_ITER 200
/* octaves of a step's dense output searched for the near side after starting on the far side */
#define EVENT_SCAN_OCTAVES 40

/* the PI controller's memory: the last accepted error norm (at least FACOLD_MIN) and its logarithm */
void solver_set_facold(Solver *s, double facold, double log_facold) {
    s->facold = facold > FACOLD_MIN ? facold : FACOLD_MIN;
    s->log_facold = facold > FACOLD_MIN ? log_facold : LOG_FACOLD_MIN;
}

static int fail(Solver *s, const char *what) {
    snprintf(s->msg, sizeof s->msg, "%s at t = %.17g s", what, s->t);
    return -1;
}

const char *solver_message(const Solver *s) { return s->msg; }

const char *solver_method_name(int method) {
    static const char *const names[SOLVER_N_METHODS] = SOLVER_METHOD_NAMES;
    return (method >= 0 && method < SOLVER_N_METHODS) ? names[method] : "unknown";
}

/* the absolute tolerance of each state: atol scaled by its nominal; 0, or -1 if a nominal is not > 0 */
int solver_scale_tolerances(Solver *s) {
    for (int i = 0; i < s->prob.n; i++) {
        double nominal = s->prob.nominal ? s->prob.nominal[i] : 1.0;
        if (!(nominal > 0) || !isfinite(nominal)) return -1;
        s->abstol[i] = s->atol * nominal;
    }
    return 0;
}

void solver_partition_active(Solver *s) {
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
    solver_set_facold(s, FACOLD_MIN, LOG_FACOLD_MIN);
    s->dense_method = -1;
    s->dense_pending = 0;
    s->dense_rebased = s->out_rebased = s->event_pending = 0;
    s->g_prev = s->prob.event ? s->prob.event(s->prob.ctx, t, x) : 0.0;
}

int solver_is_rosenbrock(int method) { return method >= 0 && method < SOLVER_N_METHODS && solver_methods[method].implicit; }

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
    if (!solver_all_finite(x0, prob->n)) return fail(s, "initial state is not finite");
    s->method = method;
    s->current = method == SOLVER_AUTO ? SOLVER_DOPRI54 : method;
    s->stiff_method = rtol < RODAS_RTOL ? SOLVER_RODAS4 : SOLVER_ROW23;
    s->rtol = rtol;
    s->atol = atol;
    if (solver_scale_tolerances(s)) return fail(s, "a state's nominal is not > 0");
    s->h_fixed = h_fixed;
    s->max_steps = 10000000L;
    s->h = 0;
    solver_partition_active(s);
    solver_reset_state(s, t0, x0);
    return 0;
}

/* Hairer's initial step size for a method of order `order`. */
static int initial_step(Solver *s, int order, double *h_out) {
    int n = s->prob.n;
    double d0 = 0, d1 = 0, d2 = 0;
    for (int i = 0; i < n; i++) {
        double sk = s->abstol[i] + s->rtol * fabs(s->x[i]);
        d0 += (s->x[i] / sk) * (s->x[i] / sk);
        d1 += (s->f0[i] / sk) * (s->f0[i] / sk);
    }
    d0 = sqrt(d0 / n);
    d1 = sqrt(d1 / n);
    double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    for (int i = 0; i < n; i++) s->ytmp[i] = s->x[i] + h0 * s->f0[i];
    int r = solver_eval_f(s, s->t + h0, s->ytmp, s->k[1]);
    if (r < 0) return -1;
    if (r == 0) {
        for (int i = 0; i < n; i++) {
            double sk = s->abstol[i] + s->rtol * fabs(s->x[i]);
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

static double err_norm(const Solver *s, const double *e, const double *y0, const double *y1) {
    double sum = 0;
    for (int i = 0; i < s->prob.n; i++) {
        double a = fabs(y0[i]), b = fabs(y1[i]);     /* finite: no fmax call needed */
        double sk = s->abstol[i] + s->rtol * (a > b ? a : b);
        double q = e[i] / sk;
        sum += q * q;
    }
    return sqrt(sum / s->prob.n);
}

/* The step-size controller of every method (its constants in the table): 1 if a step of size h with
 * error norm err is accepted, 0 if not; *h_new is the next proposal. Fixed steps are always taken. */
static int control(Solver *s, const Method *m, double h, double err, double *h_new) {
    if (s->h_fixed > 0) { *h_new = s->h_fixed; return 1; }
    /* err^alpha / facold^beta as one exponential (log facold kept from the last accepted step) */
    double alpha = 1.0 / (m->error_order + 1) - m->beta * 0.75, log_err = log(err);
    if (err > 1.0) {
        *h_new = h / fmin(m->q_reject_max, exp(alpha * log_err) / m->safety);
        return 0;
    }
    double q = exp(m->beta > 0 ? alpha * log_err - m->beta * s->log_facold : alpha * log_err);
    *h_new = h / fmax(m->q_min, fmin(m->q_max, q / m->safety));
    if (m->beta > 0) solver_set_facold(s, err, log_err);
    return 1;
}

/* the last accepted step's dense output made whole (its stages are still in the work arrays) */
static void complete_dense(Solver *s) {
    if (!s->dense_pending) return;
    solver_methods[s->dense_method].complete_dense(s, s->cont);
    s->dense_pending = 0;
}

int solver_dense(Solver *s, double t, double *x) {
    if (s->dense_method < 0) {
        if (t == s->t) { memcpy(x, s->x, sizeof(double) * s->prob.n); return 0; }
        return -1;
    }
    complete_dense(s);
    solver_methods[s->dense_method].dense(s, (t - s->t_prev) / s->h_prev, x);
    return 0;
}

static int underflow(Solver *s, double h, double h_min) {
    snprintf(s->msg, sizeof s->msg, "step size underflow (h = %.3g s < %.3g s) at t = %.17g s", h, h_min, s->t);
    return -1;
}

/* AUTO at its first step: if DOPRI54's first step (Hairer's estimate, from accuracy alone) would lie
 * outside its stability region (h rho(J) above STIFF_HRHO), start with the Rosenbrock method instead of
 * finding out over STIFF_STEPS steps. 1 switched, 0 not, -1 the Jacobian failed. */
static int stiff_at_start(Solver *s) {
    if (s->method != SOLVER_AUTO || s->current != SOLVER_DOPRI54 || s->stats[STAT_STEPS] > 0) return 0;
    int r = solver_jacobian(s);
    if (r < 0) return -1;
    if (r > 0 || !(s->h * solver_spectral_radius(s, STIFF_HRHO / s->h) > STIFF_HRHO)) return 0;
    s->current = s->stiff_method;
    s->stiff_count = s->nonstiff_count = s->row_checks_ok = 0;
    s->stats[STAT_NSWITCH]++;
    return 1;
}

/* Before a step: f0 at (t, x), a proposal, and the step to try (*last: it ends at t_target exactly,
 * without interpolation). 0, or -1 with the message. */
static int next_step(Solver *s, double t_target, int interpolating, double *h_out, int *last) {
    if (!s->f0_valid) {
        int r = solver_eval_f(s, s->t, s->x, s->f0);
        if (r) return fail(s, r < 0 ? "right-hand side failed" : "non-finite derivative");
        s->f0_valid = 1;
    }
    if (s->h_fixed > 0) s->h = s->h_fixed;
    else if (s->h <= 0) {
        if (initial_step(s, solver_methods[s->current].order, &s->h) != 0) return fail(s, "right-hand side failed");
        if (stiff_at_start(s) < 0) return fail(s, "Jacobian failed");
    }
    double h = s->h, h_min = 16.0 * DBL_EPSILON * fmax(1.0, fabs(s->t));
    *last = 0;
    if (!interpolating && s->t + 1.01 * h >= t_target) { h = t_target - s->t; *last = 1; }
    else h = (s->t + h) - s->t;          /* the step the time grid can represent */
    if (h < h_min && !*last) return underflow(s, h, h_min);
    *h_out = h;
    return 0;
}

/* One attempt of the current method over h, judged by the controller: 1 accepted (*h_new the next
 * proposal), 0 rejected (s->h is the retry), -1 failed with the message. first: no step accepted
 * since the initial step's estimate (a Rosenbrock method then retries at a tenth, as Hairer's RODAS
 * and RADAU5 do: the estimate comes from accuracy alone, and where it falls inside a stiff transient
 * the error shrinks far more slowly than h^(q+1), so that the controller's retries creep down) */
static int attempt(Solver *s, double h, int first, double *h_new) {
    const Method *m = &solver_methods[s->current];
    s->dense_pending = 0;   /* the attempt overwrites the stages: a dense output not completed by now (an
                               output time, an event, a save would have) is not needed any more */
    int r = m->attempt(s, h);
    if (r == -1) return fail(s, "right-hand side failed");
    if (r == -2) return fail(s, "non-finite Jacobian");
    if (r == 0 && control(s, m, h, err_norm(s, s->err, s->x, s->y1), h_new)) return 1;
    if (r == 1) *h_new = 0.25 * h;       /* a stage failed: shrink */
    else if (first && m->implicit) *h_new = 0.1 * h;
    s->stats[STAT_REJECTED]++;
    if (s->h_fixed > 0) return fail(s, "fixed step failed (non-finite stage or singular matrix)");
    s->last_rejected = 1;
    s->h = *h_new;
    double h_min = 16.0 * DBL_EPSILON * fmax(1.0, fabs(s->t));
    return s->h < h_min ? underflow(s, s->h, h_min) : 0;
}

/* the accepted step: its dense output, the new (t, x) and the next proposal */
static void take_step(Solver *s, double h, double h_new, int last, double t_target) {
    solver_methods[s->current].accept(s, h);
    s->dense_method = s->current;
    if (s->last_rejected && h_new > h) h_new = h;
    s->last_rejected = 0;
    s->stats[STAT_STEPS]++;
    s->stats[solver_is_rosenbrock(s->current) ? STAT_STEPS_ROW : STAT_STEPS_DOPRI]++;
    s->t_prev = s->t;
    s->h_prev = h;
    s->t = last ? t_target : s->t + h;
    memcpy(s->x, s->y1, sizeof(double) * s->prob.n);
    /* a step shortened to hit t_target keeps the longer proposal unless it was hard */
    if (!(last && h < s->h && h_new >= h)) s->h = h_new;
    log_step(s, h);
    s->dense_rebased = 0;
}

/* after an accepted step: 1 if it holds a state event (or the event function failed), with the
 * status to return in *st; 0 if the integration goes on */
static int step_event(Solver *s, double t_target, int interpolating, SolverStatus *st) {
    double g = s->prob.event(s->prob.ctx, s->t, s->x), t_from = s->t_prev;
    if (!isfinite(g)) { fail(s, "event indicator not finite"); *st = SOLVER_ERROR; return 1; }
    double g_from = s->g_prev;
    int crossed = g_from > 0 && g <= 0;
    if (!crossed && g <= 0 && (g_from = rearm_point(s, &t_from)) > 0) crossed = 1;
    if (crossed) {
        double xt[SOLVER_MAX_N];
        *st = SOLVER_EVENT;
        if (interpolating && t_target < s->t) {   /* the root may lie past the output time */
            solver_dense(s, t_target, xt);
            if (t_target <= t_from || s->prob.event(s->prob.ctx, t_target, xt) > 0) {
                locate_event(s, t_from, g_from, g);
                s->event_pending = 1;
                set_output(s, t_target, xt, 0);
                *st = SOLVER_OK;
                return 1;
            }
        }
        locate_event(s, t_from, g_from, g);
        set_output(s, s->t, s->x, 0);
        return 1;
    }
    if (s->g_prev <= 0 && g < s->g_prev) {   /* on the far side and going deeper: the event is now */
        s->g_prev = g;
        if (interpolating && t_target < s->t) {
            solver_dense(s, t_target, s->x_out);
            s->event_pending = 1;
            set_output(s, t_target, s->x_out, 0);
            *st = SOLVER_OK;
            return 1;
        }
        set_output(s, s->t, s->x, 0);
        *st = SOLVER_EVENT;
        return 1;
    }
    s->g_prev = g;
    return 0;
}

/* after an accepted step without event: the step hook, then stiffness switching (AUTO). 0, or -1 */
static int after_step(Solver *s) {
    if (s->prob.step_hook) {
        int hr = s->prob.step_hook(s->prob.ctx, s->t, s->x);
        if (hr < 0) return fail(s, "step hook failed");
        if (hr > 0) { s->f0_valid = s->J_valid = s->W_valid = 0; s->dense_rebased = 1; }
    }
    if (s->method != SOLVER_AUTO) return 0;
    if (solver_is_rosenbrock(s->current) && s->stats[STAT_STEPS_ROW] % ROW_CHECK_EVERY == 0)
        s->row_checks_ok = (s->h * solver_spectral_radius(s, ROW_RELAX_HRHO / s->h) < ROW_RELAX_HRHO)
                           ? s->row_checks_ok + 1 : 0;
    if (s->current == SOLVER_DOPRI54 && s->stiff_count >= STIFF_STEPS) {
        s->current = s->stiff_method;
        s->stiff_count = s->nonstiff_count = s->row_checks_ok = 0;
        s->J_valid = s->W_valid = 0;
        s->stats[STAT_NSWITCH]++;
    } else if (solver_is_rosenbrock(s->current) && s->row_checks_ok >= ROW_RELAX_CHECKS) {
        s->current = SOLVER_DOPRI54;
        s->row_checks_ok = s->stiff_count = s->nonstiff_count = 0;
        solver_set_facold(s, FACOLD_MIN, LOG_FACOLD_MIN);
        s->stats[STAT_NSWITCH]++;
    }
    return 0;
}

/* a call whose target lies inside what is known already: 1 with *st if handled */
static int known_output(Solver *s, double t_target, int interpolating, SolverStatus *st) {
    *st = SOLVER_OK;
    if (s->event_pending) {                 /* the stop event found past the previous output time */
        if (t_target >= s->t) {
            s->event_pending = 0;
            set_output(s, s->t, s->x, 0);
            *st = SOLVER_EVENT;
            return 1;
        }
        solver_dense(s, t_target, s->x_out);
        set_output(s, t_target, s->x_out, 0);
        return 1;
    }
    if (interpolating && s->dense_method >= 0 && t_target < s->t) {   /* inside the last step */
        solver_dense(s, t_target, s->x_out);
        set_output(s, t_target, s->x_out, s->dense_rebased);
        return 1;
    }
    return 0;
}

SolverStatus solver_advance(Solver *s, double t_target) {
    int interpolating = s->interpolate && s->h_fixed == 0;
    long steps = 0;
    SolverStatus st;
    if (!isfinite(t_target)) { fail(s, "target time is not finite"); return SOLVER_ERROR; }
    if (t_target < s->t_out) { fail(s, "target time lies before the current time"); return SOLVER_ERROR; }
    if (known_output(s, t_target, interpolating, &st)) return st;
    int first = 0;                          /* no step accepted since the initial step's estimate */
    while (s->t < t_target) {
        double h = 0, h_new = 0;
        int last = 0, r;
        if (++steps > s->max_steps) {
            snprintf(s->msg, sizeof s->msg, "too many steps (%ld in one call) at t = %.17g s", s->max_steps, s->t);
            return SOLVER_ERROR;
        }
        if (s->h <= 0 && s->h_fixed == 0) first = 1;
        if (next_step(s, t_target, interpolating, &h, &last)) return SOLVER_ERROR;
        if ((r = attempt(s, h, first, &h_new)) < 0) return SOLVER_ERROR;
        if (r == 0) continue;
        first = 0;
        take_step(s, h, h_new, last, t_target);
        if (!solver_all_finite(s->x, s->prob.n)) { fail(s, "non-finite state"); return SOLVER_ERROR; }
        if (s->prob.event && step_event(s, t_target, interpolating, &st)) return st;
        if (after_step(s)) return SOLVER_ERROR;
    }
    if (interpolating && t_target < s->t) {
        solver_dense(s, t_target, s->x_out);
        set_output(s, t_target, s->x_out, s->dense_rebased);
    } else {
        set_output(s, s->t, s->x, 0);
    }
    return SOLVER_OK;
}
