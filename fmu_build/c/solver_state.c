/* The embedded solver's state as plain numbers (see solver.h, state_io.h): saved whole, and loaded
 * with every field validated, so that a restored solver continues bit for bit. */
#include "solver_internal.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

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
    if (s->dense_pending) {                 /* saved whole: the stages it needs are not saved */
        double cont[5][SOLVER_MAX_N];
        memcpy(cont, s->cont, sizeof cont);
        solver_methods[s->dense_method].complete_dense(s, cont);
        for (int j = 0; j < 5; j++) sw_f64s(w, cont[j], n);
    } else {
        for (int j = 0; j < 5; j++) sw_f64s(w, s->cont[j], n);
    }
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
    solver_partition_active(s);
    int n = prob->n;
    if (sr_int(r) != n) return bad_field(s, "n (number of states)");
    long long method = sr_int(r), current = sr_int(r), stiff = sr_int(r), interpolate = sr_int(r);
    if (method < 0 || method >= SOLVER_N_METHODS) return bad_field(s, "method");
    if (current != SOLVER_DOPRI54 && !solver_is_rosenbrock((int)current)) return bad_field(s, "current method");
    if (method != SOLVER_AUTO && current != method) return bad_field(s, "current method (differs from the method chosen)");
    if (!solver_is_rosenbrock((int)stiff)) return bad_field(s, "stiff method");
    if (interpolate != 0 && interpolate != 1) return bad_field(s, "interpolate");
    if ((method != SOLVER_DOPRI54 || current != SOLVER_DOPRI54) && !prob->jac) return bad_field(s, "method (no Jacobian)");
    s->method = (int)method; s->current = (int)current; s->stiff_method = (int)stiff; s->interpolate = (int)interpolate;
    s->rtol = sr_f64(r); s->atol = sr_f64(r); s->h_fixed = sr_f64(r);
    long long max_steps = sr_int(r);
    if (!(s->rtol > 0) || !isfinite(s->rtol)) return bad_field(s, "rtol");
    if (!(s->atol > 0) || !isfinite(s->atol) || solver_scale_tolerances(s)) return bad_field(s, "atol");
    if (!(s->h_fixed >= 0) || !isfinite(s->h_fixed)) return bad_field(s, "h_fixed");
    if (max_steps < 1) return bad_field(s, "max_steps");
    s->max_steps = (long)max_steps;
    s->t = sr_f64(r); s->h = sr_f64(r);
    if (!isfinite(s->t)) return bad_field(s, "t");
    if (!(s->h >= 0) || !isfinite(s->h)) return bad_field(s, "h");
    sr_f64s(r, s->x, n); sr_f64s(r, s->f0, n);
    if (!solver_all_finite(s->x, n)) return bad_field(s, "x (not finite)");
    long long flags[4];
    for (int i = 0; i < 4; i++) {
        flags[i] = sr_int(r);
        if (flags[i] != 0 && flags[i] != 1) return bad_field(s, "validity flag");
    }
    s->f0_valid = (int)flags[0]; s->J_valid = (int)flags[1]; s->W_valid = (int)flags[2];
    s->last_rejected = (int)flags[3];
    if (s->f0_valid && !solver_all_finite(s->f0, n)) return bad_field(s, "f0 (not finite)");
    double facold = sr_f64(r);
    if (!(facold > 0) || !isfinite(facold)) return bad_field(s, "facold");
    solver_set_facold(s, facold, log(facold));
    long long counts[3];
    for (int i = 0; i < 3; i++) {
        counts[i] = sr_int(r);
        if (counts[i] < 0 || counts[i] > 1000000000LL) return bad_field(s, "stiffness counter");
    }
    s->stiff_count = (int)counts[0]; s->nonstiff_count = (int)counts[1]; s->row_checks_ok = (int)counts[2];
    s->t_prev = sr_f64(r); s->h_prev = sr_f64(r);
    long long dense = sr_int(r);
    if (dense != -1 && dense != SOLVER_DOPRI54 && !solver_is_rosenbrock((int)dense)) return bad_field(s, "dense_method");
    s->dense_method = (int)dense;
    for (int j = 0; j < 5; j++) sr_f64s(r, s->cont[j], n);
    if (dense >= 0) {
        if (!isfinite(s->t_prev) || !(s->h_prev > 0) || !isfinite(s->h_prev)) return bad_field(s, "t_prev/h_prev");
        for (int j = 0; j < 5; j++)
            if (!solver_all_finite(s->cont[j], n)) return bad_field(s, "dense output (not finite)");
    }
    sr_f64s(r, s->J, n * n); sr_f64s(r, s->T, n);
    if (s->J_valid && (!solver_all_finite(s->J, n * n) || !solver_all_finite(s->T, n))) return bad_field(s, "J (not finite)");
    sr_f64s(r, s->W, n * n); s->W_hd = sr_f64(r);
    for (int i = 0; i < n; i++) {
        long long p = sr_int(r);
        if (p < 0 || p >= (s->n_act > 0 ? s->n_act : 1)) return bad_field(s, "pivot");
        s->piv[i] = (int)p;
    }
    if (s->W_valid && (!solver_all_finite(s->W, n * n) || !isfinite(s->W_hd))) return bad_field(s, "W (not finite)");
    if (s->W_valid) solver_derive_lu(s);
    s->W_static = s->W_valid && s->prob.lu_factor && s->prob.lu_solve;   /* factors without row swaps */
    for (int c = 0; c < s->n_act; c++) s->W_static &= s->piv[c] == c;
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
    if (!isfinite(s->t_out) || s->t_out > s->t || !solver_all_finite(s->x_out, n)) return bad_field(s, "output (t_out, x_out)");
    if (s->t_out < s->t && s->dense_method < 0) return bad_field(s, "output time (no dense output)");
    for (int i = 0; i < SOLVER_N_STATS; i++) {
        long long v = sr_int(r);
        if (v < 0) return bad_field(s, "statistics");
        s->stats[i] = (long)v;
    }
    if (r->failed) return bad_field(s, "(state truncated)");
    return 0;
}
