/* Model Exchange: time, states, derivatives, event indicators and the event iteration. */
#include "fmu_internal.h"

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- Model Exchange ---- */
int fmu_set_time(Instance *inst, double t) {
    if (fmu_check(inst, F_SET_TIME)) return ST_ERROR;
    if (!isfinite(t)) return fmu_error(inst, "%s: time must be finite, got %g", fmu_call_name(inst, F_SET_TIME), t);
    inst->time = t;
    inst->derived_valid = 0;
    return ST_OK;
}

int fmu_set_states(Instance *inst, const double *x, size_t n) {
    const char *fn = fmu_call_name(inst, F_SET_STATES);
    if (fmu_check(inst, F_SET_STATES)) return ST_ERROR;
    if (n != MODEL_NX) return fmu_error(inst, "%s: expected %d states, got %zu", fn, MODEL_NX, n);
    if (!x) return fmu_error(inst, "%s: null pointer", fn);
    for (size_t i = 0; i < n; i++)
        if (!isfinite(x[i])) return fmu_error(inst, "%s: state %zu is not finite (%g)", fn, i, x[i]);
    if (!inst->stopped) memcpy(inst->x, x, sizeof inst->x);
    inst->derived_valid = 0;
    return ST_OK;
}

int fmu_get_states(Instance *inst, double *x, size_t n) {
    const char *fn = fmu_call_name(inst, F_GET_STATES);
    if (fmu_check(inst, F_GET_STATES)) return ST_ERROR;
    if (n != MODEL_NX) return fmu_error(inst, "%s: expected %d states, got %zu", fn, MODEL_NX, n);
    if (!x) return fmu_error(inst, "%s: null pointer", fn);
    memcpy(x, inst->x, sizeof inst->x);
    return ST_OK;
}

int fmu_get_derivatives(Instance *inst, double *dx, size_t n) {
    const char *fn = fmu_call_name(inst, F_GET_DERIVATIVES);
    if (fmu_check(inst, F_GET_DERIVATIVES)) return ST_ERROR;
    if (n != MODEL_NX) return fmu_error(inst, "%s: expected %d states, got %zu", fn, MODEL_NX, n);
    if (!dx) return fmu_error(inst, "%s: null pointer", fn);
    if (fmu_update_derived(inst)) return ST_ERROR;
    memcpy(dx, inst->xdot, sizeof inst->xdot);
    return ST_OK;
}

/* the event indicators as the importer sees them: 1 while one is switched off or the motion has
 * stopped; ST_ERROR (logged) if they cannot be evaluated */
int fmu_get_event_indicators(Instance *inst, double *g, size_t n) {
    const char *fn = fmu_call_name(inst, F_GET_EVENT_INDICATORS);
    if (fmu_check(inst, F_GET_EVENT_INDICATORS)) return ST_ERROR;
    if (n != MODEL_NEVENT) return fmu_error(inst, "%s: expected %d indicators, got %zu", fn, MODEL_NEVENT, n);
    if (n == 0) return ST_OK;
    if (!g) return fmu_error(inst, "%s: null pointer", fn);
    if (inst->mode == MODE_INIT && (fmu_validate(inst) || fmu_initial_state(inst, fn))) return ST_ERROR;
    return fmu_event_values(inst, g);              /* n == MODEL_NEVENT: all of them, evaluated once */
}

int fmu_get_nominals(Instance *inst, double *nominals, size_t n) {
    const char *fn = fmu_call_name(inst, F_GET_NOMINALS);
    if (fmu_check(inst, F_GET_NOMINALS)) return ST_ERROR;
    if (n != MODEL_NX) return fmu_error(inst, "%s: expected %d, got %zu", fn, MODEL_NX, n);
    if (!nominals) return fmu_error(inst, "%s: null pointer", fn);
    memcpy(nominals, model_nominals, sizeof(double) * MODEL_NX);
    return ST_OK;
}

int fmu_enter_event_mode(Instance *inst) {
    if (fmu_check(inst, F_ENTER_EVENT)) return ST_ERROR;
    inst->mode = MODE_EVENT;
    return ST_OK;
}

int fmu_enter_continuous_mode(Instance *inst) {
    if (fmu_check(inst, F_ENTER_CONT)) return ST_ERROR;
    inst->mode = MODE_CONT;
    return ST_OK;
}

/* a step event is due: the chart-boundary indicator has been crossed */
static int chart_event_due(Instance *inst) {
#if MODEL_CHART_EVENT >= 0
    return !inst->stopped && fmu_event_value(inst, MODEL_CHART_EVENT) <= 0;
#else
    (void)inst;
    return 0;
#endif
}

/* a reset indicator lies beyond 0, moving further, and crossed it more than ZENO_INTERVAL ago (by
 * its rate): an event the importer did not locate (a bounce shorter than its step; a located root
 * lies within the importer's time resolution) is due now, so the motion never passes through it */
static int missed_reset_due(Instance *inst) {
#if MODEL_RESET_MASK
    double g[MODEL_NEVENT], gdot[MODEL_NEVENT];
    if (inst->stopped || fmu_event_indicators(inst, g, gdot)) return 0;
    for (int i = 0; i < MODEL_NEVENT; i++)
        if (((MODEL_RESET_MASK >> i) & 1u) && fmu_crossed_late_by(inst, g[i], gdot[i]) > 0) return 1;
#else
    (void)inst;
#endif
    return 0;
}

int fmu_completed_integrator_step(Instance *inst, int *enter_event_mode, int *terminate) {
    if (fmu_check(inst, F_COMPLETED_STEP)) return ST_ERROR;
    *terminate = 0;
    *enter_event_mode = chart_event_due(inst) || missed_reset_due(inst);
    return ST_OK;
}

int fmu_update_discrete_states(Instance *inst, int *states_changed, int *terminate) {
    if (fmu_check(inst, F_UPDATE_DISCRETE)) return ST_ERROR;
    inst->event_due = 0;                  /* Co-Simulation: the event left to Event Mode is handled here */
    *states_changed = 0;
    *terminate = 0;
    int was_stopped = inst->stopped;
    if (inst->time > inst->t_start && fmu_stop_due(inst)) {
        fmu_stop_motion(inst, "reached");
        *states_changed = 1;
    }
    if (!inst->stopped) {
        int reset;
        if (fmu_apply_resets(inst, &reset)) return ST_ERROR;
        if (reset) *states_changed = 1;
    }
    if (!was_stopped && inst->stopped && fmu_setting_int(inst, S_TERMINATE_ON_STOP, 0)) {
        *terminate = 1;
        inst->terminated = 1;
    }
    if (!inst->stopped) {
        int from = inst->chart, r = model_chart_update(&inst->chart, inst->x);
        if (r < 0) return fmu_error(inst, "chart change failed at t = %.17g s", inst->time);
        if (r > 0) {
            *states_changed = 1;
            inst->derived_valid = 0;
            fmu_log_chart_change(inst, inst->time, from, inst->chart);
        }
    }
    return ST_OK;
}

