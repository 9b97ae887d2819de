/* Co-Simulation: the embedded solver over the instance, and the communication step. */
#include "fmu_internal.h"

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- solver glue (Co-Simulation) ---- */
void fmu_log_chart_change(void *owner, double t, int from, int to) {
    fmu_logf((Instance *)owner, ST_OK, "logEvents", "chart changed from %d to %d at t = %.17g s", from, to, t);
}

/* the solver's problem over this instance (after instantiation, a restore or a reset) */
OdeProblem fmu_bind_problem(Instance *inst) {
    inst->ctx.chart = inst->ctx.prev_chart = inst->chart;
    inst->ctx.u = inst->u;
    inst->ctx.p = inst->p;
    inst->ctx.stop_event = fmu_stop_event_on(inst) && !inst->stopped;
    inst->ctx.on_chart_change = fmu_log_chart_change;
    inst->ctx.owner = inst;
    inst->ctx.t0 = inst->t_start;
    inst->ctx.u_moving = 0;            /* between steps the inputs stand (begin_inputs moves them) */
    inst->ctx.du = &inst->u_der[0][0];
    inst->ctx.t_u = 0.0;
    return model_problem(&inst->ctx);
}

int fmu_start_solver(Instance *inst) {
    OdeProblem prob = fmu_bind_problem(inst);
    if (solver_init(&inst->solver, &prob, fmu_setting_int(inst, S_SOLVER, SOLVER_AUTO),
                    fmu_setting_real(inst, S_RTOL), fmu_setting_real(inst, S_ATOL), 0.0, inst->time - inst->t_start, inst->x) != 0)
        return fmu_error(inst, "solver: %s", solver_message(&inst->solver));
    inst->solver.max_steps = 1000000L;   /* per communication step: fail, never hang */
    inst->solver.interpolate = 1;        /* communication points cost no step while the inputs stay */
    inst->solver_ready = 1;
    return ST_OK;
}

void fmu_restart_solver(Instance *inst) {
    if (!inst->cosim || !inst->solver_ready) return;
    inst->ctx.chart = inst->ctx.prev_chart = inst->chart;
    solver_reset_state(&inst->solver, inst->time - inst->t_start, inst->x);
}

/* ---- Co-Simulation ---- */
/* why the solver failed, with the fastest-changing state when the step size underflowed */
static int solver_failure(Instance *inst) {
    const char *fn = fmu_call_name(inst, F_DO_STEP), *msg = solver_message(&inst->solver);
    double dx[MODEL_NX];
    inst->mode = MODE_ERROR;
    if (strstr(msg, "underflow") && model_rhs(inst->chart, inst->time, inst->x, inst->u, inst->p, dx) == 0) {
        int fastest = 0;
        double worst = -1;
        for (int i = 0; i < MODEL_NX; i++) {
            double scale = inst->solver.abstol[i] + inst->solver.rtol * fabs(inst->x[i]);
            double rate = fabs(dx[i]) / scale;
            if (!(rate <= worst)) { worst = rate; fastest = i; }
        }
        const char *name = "a state";
        for (int vr = 0; vr < FMU_NVARS; vr++)
            if (fmu_vars[vr].kind == K_STATE && fmu_vars[vr].index == fastest) name = fmu_vars[vr].name;
        return fmu_error(inst, "%s: solver %s failed: %s; the state %s changes at |d%s/dt| = %.3g per s: "
                     "check that the parameters are physical", fn, solver_method_name(inst->solver.current), msg,
                     name, name, fabs(dx[fastest]));
    }
    return fmu_error(inst, "%s: solver %s failed: %s", fn, solver_method_name(inst->solver.current), msg);
}

/* ---- interpolated inputs ---- */
static int inputs_move(const Instance *inst) {
    for (int i = 0; i < MODEL_NU; i++)
        if (inst->u_der[0][i] != 0.0 || inst->u_der[1][i] != 0.0) return 1;
    return 0;
}

/* at the start of a step: the inputs as their Taylor polynomials about the communication point */
static void begin_inputs(Instance *inst) {
    if (!inputs_move(inst)) return;
    memcpy(inst->u_base, inst->u, sizeof inst->u_base);
    inst->ctx.u = inst->u_base;
    inst->ctx.du = &inst->u_der[0][0];
    inst->ctx.t_u = inst->time - inst->t_start;
    inst->ctx.u_moving = 1;
}

/* the inputs (and their rates) at the instance's time, inside or at the end of a step */
static void inputs_now(Instance *inst) {
    if (inst->ctx.u_moving)
        model_input_rates_at(&inst->ctx, inst->time - inst->t_start, inst->u, inst->u_rate[0], inst->u_rate[1]);
}

/* at the end of a step: the inputs hold their values there, the derivatives set for it are used up
 * (u_rate keeps the polynomial's at the end, for the output derivatives), the solver restarts */
static void end_inputs(Instance *inst) {
    if (!inst->ctx.u_moving) return;
    inputs_now(inst);
    inst->ctx.u_moving = 0;
    inst->ctx.u = inst->u;
    memset(inst->u_der, 0, sizeof inst->u_der);
    if (!inst->stopped) fmu_restart_solver(inst);
}

int fmu_set_input_derivatives(Instance *inst, const unsigned *vr, size_t n, const int *order, const double *value) {
    const char *fn = fmu_call_name(inst, F_SET_INPUT_DERIVATIVES);
    if (fmu_check(inst, F_SET_INPUT_DERIVATIVES)) return ST_ERROR;
    if (n > 0 && (!vr || !order || !value)) return fmu_error(inst, "%s: null pointer for %zu values", fn, n);
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= FMU_NVARS) return fmu_error(inst, "%s: unknown value reference %u", fn, vr[i]);
        const FmuVar *v = &fmu_vars[vr[i]];
        if (v->kind != K_INPUT) return fmu_error(inst, "%s: %s is not a Float64 input", fn, v->name);
        if (order[i] < 1 || order[i] > FMU_MAX_DERIVATIVE_ORDER)
            return fmu_error(inst, "%s: derivative order %d of %s; this FMU takes orders 1 to %d", fn, order[i], v->name,
                             FMU_MAX_DERIVATIVE_ORDER);
        if (!isfinite(value[i])) return fmu_error(inst, "%s: derivative of %s must be finite, got %g", fn, v->name, value[i]);
    }
    for (size_t i = 0; i < n; i++) {
        const FmuVar *v = &fmu_vars[vr[i]];
        inst->u_der[order[i] - 1][v->index] = inst->u_rate[order[i] - 1][v->index] = value[i];
    }
    inst->derived_valid = 0;
    fmu_restart_solver(inst);    /* the inputs move otherwise from here */
    return ST_OK;
}

/* the row of y holding an output variable's value, or -1 */
static int output_row(const FmuVar *v) {
    if (v->kind == K_OUTPUT) return v->index;
    if (v->kind == K_STATE && v->causality == C_OUTPUT) return fmu_state_output_index[v->index];
    return -1;
}

int fmu_get_output_derivatives(Instance *inst, const unsigned *vr, size_t n, const int *order, double *value) {
    const char *fn = fmu_call_name(inst, F_GET_OUTPUT_DERIVATIVES);
    double y1[MODEL_NY], y2[MODEL_NY];
    if (fmu_check(inst, F_GET_OUTPUT_DERIVATIVES)) return ST_ERROR;
    if (n > 0 && (!vr || !order || !value)) return fmu_error(inst, "%s: null pointer for %zu values", fn, n);
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= FMU_NVARS) return fmu_error(inst, "%s: unknown value reference %u", fn, vr[i]);
        const FmuVar *v = &fmu_vars[vr[i]];
        if (v->type != T_FLOAT64 || output_row(v) < 0)
            return fmu_error(inst, "%s: %s is not a continuous-time Float64 output", fn, v->name);
        if (order[i] < 1 || order[i] > FMU_MAX_DERIVATIVE_ORDER)
            return fmu_error(inst, "%s: derivative order %d of %s; maxOutputDerivativeOrder is %d", fn, order[i], v->name,
                             FMU_MAX_DERIVATIVE_ORDER);
    }
    if (n == 0) return ST_OK;
    if (inst->mode == MODE_INIT && (fmu_validate(inst) || fmu_initial_state(inst, fn))) return ST_ERROR;
    if (inst->stopped) {                    /* at rest: the outputs are frozen */
        memset(y1, 0, sizeof y1);
        memset(y2, 0, sizeof y2);
    } else if (fmu_model_output_derivatives(inst->chart, inst->time, inst->x, inst->u, inst->p, inst->u_rate[0],
                                            inst->u_rate[1], y1, y2)) {
        return fmu_error(inst, "%s: evaluation failed at t = %.17g s", fn, inst->time);
    }
    for (size_t i = 0; i < n; i++) {
        int row = output_row(&fmu_vars[vr[i]]);
        value[i] = order[i] == 1 ? y1[row] : y2[row];
        if (!isfinite(value[i]))
            return fmu_error(inst, "%s: derivative of %s is not finite at t = %.17g s", fn, fmu_vars[vr[i]].name, inst->time);
    }
    return ST_OK;
}

/* ---- the communication step ---- */
/* the state event located at the instance's time: the stop, or the resets due. 0, or ST_ERROR */
static int handle_event(Instance *inst) {
    int reset = 0;
    if (fmu_stop_due(inst)) fmu_stop_motion(inst, "reached");
    else if (fmu_apply_resets(inst, &reset)) { inst->mode = MODE_ERROR; return ST_ERROR; }
    inst->event_due = 0;
    return ST_OK;
}

/* after an event the motion goes on: the method restarts from the instance's state */
static void restart_after_event(Instance *inst) {
    inst->ctx.stop_event = fmu_stop_event_on(inst) && !inst->stopped;
    fmu_restart_solver(inst);
    inst->solver.h = 0.0;     /* a new initial step: the motion after an event is a new problem */
}

static int check_step(Instance *inst, double t, double h) {
    const char *fn = fmu_call_name(inst, F_DO_STEP);
    if (fmu_check(inst, F_DO_STEP)) return ST_ERROR;
    if (inst->terminated)
        return fmu_error(inst, "%s: the simulation has terminated (stop event %s at t = %.17g s)", fn,
                         fmu_event_name(MODEL_STOP_EVENT), inst->t_stop);
    if (!isfinite(t) || !isfinite(h) || !(h > 0))
        return fmu_error(inst, "%s: step size must be positive and finite (t = %g, h = %g)", fn, t, h);
    if (fabs(t - inst->time) > 1e-9 * fmax(1.0, fabs(t)))
        return fmu_error(inst, "%s: communication point %.17g s differs from the FMU's time %.17g s", fn, t, inst->time);
    if (!(t + h > inst->time))
        return fmu_error(inst, "%s: step size %g s is below the time resolution at t = %.17g s", fn, h, t);
    if (inst->stop_time_defined && t + h > inst->stop_time + 1e-9 * fmax(1.0, fabs(inst->stop_time)))
        return fmu_error(inst, "%s: the step to t = %.17g s passes the experiment's stop time %.17g s (%s)", fn, t + h,
                         inst->stop_time, fmu_call_name(inst, F_SETUP_EXPERIMENT));
    return ST_OK;
}

/* the motion has stopped (before this step, or at an event in it: `now`): terminate, return early at the
 * stop found now, or rest until target */
static int stopped_step(Instance *inst, double target, int now, int *terminate, int *returned_early) {
    inst->last_successful_time = inst->time;
    if (fmu_setting_int(inst, S_TERMINATE_ON_STOP, 0)) {
        inst->terminated = *terminate = 1;
        return inst->fmi_version == 2 ? ST_DISCARD : ST_OK;
    }
    if (now && inst->fmi_version == 3 && inst->early_return_allowed && inst->time < target) {
        *returned_early = 1;
        return ST_OK;
    }
    inst->time = inst->last_successful_time = target;   /* at rest until the end of the step */
    return ST_OK;
}

/* Integrate to target through the events on the way. Events: with Event Mode and early return (FMI 3)
 * the step returns at the first one, left to the importer (*event_needed); with early return only, at
 * the first one after handling it here; else every event is handled here and the step goes on. */
static int integrate(Instance *inst, double target, int *terminate, int *returned_early, int *event_needed) {
    for (long events = 0;; events++) {
        if (events > MAX_EVENTS_PER_STEP) {        /* the state has moved on: the instance is in error */
            inst->mode = MODE_ERROR;
            return fmu_error(inst, "%s: more than %d events in one communication step at t = %.17g s (events accumulate?)",
                             fmu_call_name(inst, F_DO_STEP), MAX_EVENTS_PER_STEP, inst->time);
        }
        SolverStatus st = solver_advance(&inst->solver, target - inst->t_start);
        if (st == SOLVER_ERROR) {                  /* where it failed */
            inst->chart = inst->ctx.chart;
            memcpy(inst->x, inst->solver.x, sizeof inst->x);
            inst->time = inst->last_successful_time = inst->t_start + inst->solver.t;
            inputs_now(inst);
            return solver_failure(inst);
        }
        inst->chart = model_output_chart(&inst->ctx, &inst->solver);
        memcpy(inst->x, inst->solver.x_out, sizeof inst->x);
        inst->time = inst->t_start + inst->solver.t_out;
        inst->derived_valid = 0;
        inputs_now(inst);
        if (st != SOLVER_EVENT) return ST_OK;
        int early = inst->fmi_version == 3 && inst->early_return_allowed && inst->time < target;
        if (early && inst->event_mode_used) {      /* the importer handles it in Event Mode */
            inst->event_due = *event_needed = *returned_early = 1;
            fmu_logf(inst, ST_OK, "logEvents", "state event at t = %.17g s: returning early for Event Mode", inst->time);
            return ST_OK;
        }
        if (handle_event(inst)) return ST_ERROR;
        if (inst->stopped) return stopped_step(inst, target, 1, terminate, returned_early);
        restart_after_event(inst);
        if (early) { *returned_early = 1; return ST_OK; }
        if (!(inst->time < target)) return ST_OK;
    }
}

int fmu_do_step(Instance *inst, double t, double h, int *terminate, int *returned_early, int *event_needed) {
    *terminate = *returned_early = *event_needed = 0;
    if (check_step(inst, t, h)) {
        if (inst->terminated) *terminate = 1;
        return ST_ERROR;
    }
    double target = t + h;
    inst->derived_valid = 0;
    if (inst->event_due) {                 /* an event the importer left unhandled: handled here */
        if (handle_event(inst)) return ST_ERROR;
        if (!inst->stopped) restart_after_event(inst);
    }
    if (inst->stopped) return stopped_step(inst, target, 0, terminate, returned_early);   /* at rest: no early return */
    begin_inputs(inst);
    int status = integrate(inst, target, terminate, returned_early, event_needed);
    if (status == ST_ERROR) return status;
    end_inputs(inst);
    if (!*terminate) inst->last_successful_time = inst->time;
    return status;
}

int fmu_enter_step_mode(Instance *inst) {
    if (fmu_check(inst, F_ENTER_STEP)) return ST_ERROR;
    inst->event_due = 0;
    if (!inst->stopped) restart_after_event(inst);   /* states, inputs or the chart may have changed */
    inst->mode = MODE_STEP;
    return ST_OK;
}
