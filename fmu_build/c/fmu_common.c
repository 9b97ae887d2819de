/* The model-independent FMU core (see fmu_common.h). */
#include "fmu_common.h"

#include <float.h>
#include <math.h>
#include <stddef.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "state_io.h"

#define MODES_AFTER_INIT (MODE_EVENT | MODE_CONT | MODE_STEP | MODE_TERMINATED | MODE_ERROR)
#define MODES_GET (MODE_INIT | MODES_AFTER_INIT)
#define MODES_SET (MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_CONT | MODE_STEP)
#define MODES_ALL (MODE_INSTANTIATED | MODES_GET)
#define IF_ME 1
#define IF_CS 2
#define IF_BOTH (IF_ME | IF_CS)

/* where each FMI call may be made: its names in FMI 2 and FMI 3, the modes and the interfaces */
static const struct { const char *fmi2, *fmi3; int modes, interfaces; } CALLS[F_COUNT] = {
    [F_GET_FLOAT64] = {"fmi2GetReal", "fmi3GetFloat64", MODES_GET, IF_BOTH},
    [F_SET_FLOAT64] = {"fmi2SetReal", "fmi3SetFloat64", MODES_SET, IF_BOTH},
    [F_GET_INT] = {"fmi2GetInteger/fmi2GetBoolean", "fmi3GetInt32/fmi3GetBoolean", MODES_GET, IF_BOTH},
    [F_SET_INT] = {"fmi2SetInteger/fmi2SetBoolean", "fmi3SetInt32/fmi3SetBoolean", MODES_SET, IF_BOTH},
    [F_GET_STRING] = {"fmi2GetString", "fmi3GetString", MODES_GET, IF_BOTH},
    [F_SET_STRING] = {"fmi2SetString", "fmi3SetString", MODES_SET, IF_BOTH},
    [F_SETUP_EXPERIMENT] = {"fmi2SetupExperiment", "fmi3EnterInitializationMode", MODE_INSTANTIATED, IF_BOTH},
    [F_ENTER_INIT] = {"fmi2EnterInitializationMode", "fmi3EnterInitializationMode", MODE_INSTANTIATED, IF_BOTH},
    [F_EXIT_INIT] = {"fmi2ExitInitializationMode", "fmi3ExitInitializationMode", MODE_INIT, IF_BOTH},
    [F_TERMINATE] = {"fmi2Terminate", "fmi3Terminate", MODE_EVENT | MODE_CONT | MODE_STEP, IF_BOTH},
    [F_SET_TIME] = {"fmi2SetTime", "fmi3SetTime", MODE_EVENT | MODE_CONT, IF_ME},
    [F_SET_STATES] = {"fmi2SetContinuousStates", "fmi3SetContinuousStates", MODE_EVENT | MODE_CONT, IF_ME},
    [F_GET_STATES] = {"fmi2GetContinuousStates", "fmi3GetContinuousStates", MODES_AFTER_INIT, IF_ME},
    [F_GET_DERIVATIVES] = {"fmi2GetDerivatives", "fmi3GetContinuousStateDerivatives", MODES_AFTER_INIT, IF_ME},
    [F_GET_EVENT_INDICATORS] = {"fmi2GetEventIndicators", "fmi3GetEventIndicators", MODES_GET, IF_ME},
    [F_GET_NOMINALS] = {"fmi2GetNominalsOfContinuousStates", "fmi3GetNominalsOfContinuousStates", MODES_ALL, IF_ME},
    [F_COMPLETED_STEP] = {"fmi2CompletedIntegratorStep", "fmi3CompletedIntegratorStep", MODE_CONT, IF_ME},
    [F_ENTER_EVENT] = {"fmi2EnterEventMode", "fmi3EnterEventMode", MODE_CONT, IF_ME},
    [F_ENTER_CONT] = {"fmi2EnterContinuousTimeMode", "fmi3EnterContinuousTimeMode", MODE_EVENT, IF_ME},
    [F_UPDATE_DISCRETE] = {"fmi2NewDiscreteStates", "fmi3UpdateDiscreteStates", MODE_EVENT, IF_ME},
    [F_DO_STEP] = {"fmi2DoStep", "fmi3DoStep", MODE_STEP, IF_CS},
    [F_DIRECTIONAL] = {"fmi2GetDirectionalDerivative", "fmi3GetDirectionalDerivative",
                       MODE_INIT | MODE_EVENT | MODE_CONT | MODE_STEP | MODE_TERMINATED, IF_BOTH},
    [F_ADJOINT] = {"fmi2GetDirectionalDerivative", "fmi3GetAdjointDerivative",
                   MODE_INIT | MODE_EVENT | MODE_CONT | MODE_STEP | MODE_TERMINATED, IF_BOTH},
    [F_GET_STATE] = {"fmi2GetFMUstate", "fmi3GetFMUState", MODES_ALL, IF_BOTH},
    [F_SET_STATE] = {"fmi2SetFMUstate", "fmi3SetFMUState", MODES_ALL, IF_BOTH},
};

static const char *call_name(const Instance *inst, FmiCall call) {
    return inst->fmi_version == 2 ? CALLS[call].fmi2 : CALLS[call].fmi3;
}

static const char *mode_name(int mode) {
    switch (mode) {
    case MODE_INSTANTIATED: return "Instantiated";
    case MODE_INIT: return "Initialization Mode";
    case MODE_EVENT: return "Event Mode";
    case MODE_CONT: return "Continuous-Time Mode";
    case MODE_STEP: return "Step Mode";
    case MODE_TERMINATED: return "Terminated";
    case MODE_ERROR: return "Error";
    default: return "unknown";
    }
}

void fmu_logf(Instance *inst, int status, const char *category, const char *fmt, ...) {
    char msg[512];
    va_list ap;
    if (!inst || !inst->log) return;
    if (status == ST_OK && !inst->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    inst->log(inst, status, category, msg);
}

static int error(Instance *inst, const char *fmt, ...) {
    char msg[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (inst->log) inst->log(inst, ST_ERROR, "logStatusError", msg);
    return ST_ERROR;
}

int fmu_check(Instance *inst, FmiCall call) {
    if (!inst) return ST_ERROR;
    int iface = inst->cosim ? IF_CS : IF_ME;
    if (!(CALLS[call].interfaces & iface))
        return error(inst, "%s is a %s function; this instance is %s", call_name(inst, call),
                     inst->cosim ? "Model Exchange" : "Co-Simulation", inst->cosim ? "Co-Simulation" : "Model Exchange");
    if (!(inst->mode & CALLS[call].modes))
        return error(inst, "%s must not be called in %s", call_name(inst, call), mode_name(inst->mode));
    return ST_OK;
}

/* ---- variables and settings ---- */
static int setting_vr(int code) {
    return (code >= 0 && code < FMU_N_SETTINGS) ? fmu_setting_vr[code] : -1;
}

static int setting_int(const Instance *inst, int code, int fallback) {
    int vr = setting_vr(code);
    return vr >= 0 ? inst->ival[vr] : fallback;
}

static double setting_real(const Instance *inst, int code) {
    int vr = setting_vr(code);
    return vr >= 0 ? inst->real[vr] : NAN;
}

static inline const char *setting_name(int code) {
    int vr = setting_vr(code);
    return vr >= 0 ? fmu_vars[vr].name : "?";
}

/* the terminal event is on (its Boolean setting, true if the model has none) */
static int stop_event_on(const Instance *inst) {
    return MODEL_STOP_EVENT >= 0 && setting_int(inst, S_STOP_EVENT, 1);
}

static void apply_start_values(Instance *inst) {
    for (int vr = 0; vr < FMU_NVARS; vr++) {
        const FmuVar *v = &fmu_vars[vr];
        inst->real[vr] = v->type == T_FLOAT64 ? v->start : 0.0;
        inst->ival[vr] = v->type == T_FLOAT64 ? 0 : (int)v->start;
        if (v->kind == K_INPUT) inst->u[v->index] = v->start;
    }
    inst->chart = 0;
    inst->stopped = inst->terminated = inst->derived_valid = inst->solver_ready = inst->rtol_user_set = 0;
    inst->n_fast_resets = 0;
    inst->last_reset_time = -DBL_MAX;   /* no reset yet */
    inst->stop_time_defined = 0;
    inst->stop_time = 0.0;
    inst->time = inst->t_start = inst->last_successful_time = inst->t_stop = 0.0;
    memset(inst->x, 0, sizeof inst->x);
}

Instance *fmu_instantiate(int fmi_version, int cosim, const char *name, const char *token,
                          LogFn log, void *env, void *logger, int logging_on) {
    Instance *inst = (Instance *)calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    inst->fmi_version = fmi_version;
    inst->cosim = cosim;
    inst->log = log;
    inst->env = env;
    inst->logger = logger;
    inst->logging_on = logging_on;
    snprintf(inst->name, sizeof inst->name, "%s", name ? name : "");
    if (!name || !name[0]) {
        error(inst, "instance name must not be empty");
        free(inst);
        return NULL;
    }
    if (!token || strcmp(token, FMU_TOKEN) != 0) {
        error(inst, "wrong %s: got %s, this FMU is %s", fmi_version == 2 ? "GUID" : "instantiation token",
              token ? token : "(null)", FMU_TOKEN);
        free(inst);
        return NULL;
    }
    apply_start_values(inst);
    inst->mode = MODE_INSTANTIATED;
    return inst;
}

void fmu_free(Instance *inst) { free(inst); }

int fmu_reset(Instance *inst) {
    apply_start_values(inst);
    inst->mode = MODE_INSTANTIATED;
    return ST_OK;
}

/* ---- model evaluation ---- */
static void fill_parameters(Instance *inst) {
    for (int vr = 0; vr < FMU_NVARS; vr++) {
        const FmuVar *v = &fmu_vars[vr];
        if (v->kind == K_PARAM) inst->p[v->index] = inst->real[vr];
        else if (v->kind == K_OPTION) inst->p[v->index] = inst->ival[vr];   /* a String option as its code */
    }
}

/* a Float64 value must be finite and inside the variable's range; `context` prefixes the message */
static int check_value(Instance *inst, const FmuVar *v, double value, const char *context) {
    if (!isfinite(value)) return error(inst, "%s%s must be finite, got %g", context, v->name, value);
    if (v->has_low && (v->low_open ? !(value > v->low) : !(value >= v->low)))
        return error(inst, "%s%s must be %s %g, got %g", context, v->name, v->low_open ? ">" : ">=", v->low, value);
    if (v->has_high && !(value <= v->high))
        return error(inst, "%s%s must be <= %g, got %g", context, v->name, v->high, value);
    return ST_OK;
}

static int validate(Instance *inst) {
    for (int vr = 0; vr < FMU_NVARS; vr++) {
        const FmuVar *v = &fmu_vars[vr];
        if (v->type == T_FLOAT64 && v->causality == C_PARAMETER && check_value(inst, v, inst->real[vr], ""))
            return ST_ERROR;
    }
    return ST_OK;
}

static inline int event_indicators(const Instance *inst, double *g, double *gdot) {
#if MODEL_NEVENT > 0
    return model_events(inst->chart, inst->time, inst->x, inst->u, inst->p, g, gdot);
#else
    (void)inst; (void)g; (void)gdot;
    return 0;
#endif
}

/* the name of event indicator i (its variable), for messages */
static const char *event_name(int i) {
    for (int vr = 0; vr < FMU_NVARS; vr++)
        if (fmu_vars[vr].kind == K_EVENT && fmu_vars[vr].index == i) return fmu_vars[vr].name;
    return "event indicator";
}

/* the motion stops (outputs frozen from now on); `event`: the indicator that stopped it */
static void stop_motion_by(Instance *inst, int event, const char *how) {
    inst->stopped = 1;
    inst->t_stop = inst->time;
    inst->derived_valid = 0;
    fmu_logf(inst, ST_OK, "logEvents", "%s event (%s) %s at t = %.17g s", event == MODEL_STOP_EVENT ? "stop" : "reset",
             event_name(event), how, inst->time);
}

static void stop_motion(Instance *inst, const char *how) { stop_motion_by(inst, MODEL_STOP_EVENT, how); }

/* the initial state; with the stop event on, a start beyond it is an error and one on it (moving
 * further) stops at once */
static int initial_state(Instance *inst, const char *fn) {
    double ic[FMU_NIC > 0 ? FMU_NIC : 1];
    for (int vr = 0; vr < FMU_NVARS; vr++)
        if (fmu_vars[vr].kind == K_IC) ic[fmu_vars[vr].index] = inst->real[vr];
        else if (fmu_vars[vr].start_ic >= 0) ic[fmu_vars[vr].start_ic] = inst->real[vr];
    fill_parameters(inst);
    inst->stopped = 0;
    inst->t_stop = 0.0;
    if (fmu_model_initial_state(ic, inst->p, &inst->chart, inst->x) != 0)
        return error(inst, "%s: computing the initial state failed", fn);
    for (int i = 0; i < MODEL_NX; i++)
        if (!isfinite(inst->x[i])) return error(inst, "%s: the initial state is not finite (state %d)", fn, i);
    inst->derived_valid = 0;
#if MODEL_STOP_EVENT >= 0
    if (stop_event_on(inst)) {
        double g[MODEL_NEVENT], gdot[MODEL_NEVENT];
        if (event_indicators(inst, g, gdot)) return error(inst, "%s: evaluating the event indicators failed", fn);
        if (g[MODEL_STOP_EVENT] < 0)
            return error(inst, "%s: the initial state lies beyond the stop event: %s = %g < 0 (set %s = false to allow "
                         "it)", fn, event_name(MODEL_STOP_EVENT), g[MODEL_STOP_EVENT], setting_name(S_STOP_EVENT));
        if (g[MODEL_STOP_EVENT] == 0 && gdot[MODEL_STOP_EVENT] <= 0) stop_motion(inst, "reached at the start");
    }
#endif
    return ST_OK;
}

static int update_derived(Instance *inst) {
    if (inst->derived_valid) return ST_OK;
    if (inst->stopped) memset(inst->xdot, 0, sizeof inst->xdot);
    else if (model_rhs(inst->chart, inst->time, inst->x, inst->u, inst->p, inst->xdot) != 0)
        return error(inst, "evaluating the derivatives failed at t = %.17g s", inst->time);
    if (model_outputs(inst->chart, inst->time, inst->x, inst->u, inst->p, inst->y) != 0)
        return error(inst, "evaluating the outputs failed at t = %.17g s", inst->time);
    for (int i = 0; i < MODEL_NX; i++)
        if (!isfinite(inst->xdot[i]))
            return error(inst, "non-finite derivative of state %d at t = %.17g s", i, inst->time);
    inst->derived_valid = 1;
    return ST_OK;
}

/* ---- solver glue (Co-Simulation) ---- */
static void log_chart_change(void *owner, double t, int from, int to) {
    fmu_logf((Instance *)owner, ST_OK, "logEvents", "chart changed from %d to %d at t = %.17g s", from, to, t);
}

/* the solver's problem over this instance (after instantiation, a restore or a reset) */
static OdeProblem bind_problem(Instance *inst) {
    inst->ctx.chart = inst->ctx.prev_chart = inst->chart;
    inst->ctx.u = inst->u;
    inst->ctx.p = inst->p;
    inst->ctx.stop_event = stop_event_on(inst) && !inst->stopped;
    inst->ctx.on_chart_change = log_chart_change;
    inst->ctx.owner = inst;
    inst->ctx.t0 = inst->t_start;
    return model_problem(&inst->ctx);
}

static int start_solver(Instance *inst) {
    OdeProblem prob = bind_problem(inst);
    if (solver_init(&inst->solver, &prob, setting_int(inst, S_SOLVER, SOLVER_AUTO),
                    setting_real(inst, S_RTOL), setting_real(inst, S_ATOL), 0.0, inst->time - inst->t_start, inst->x) != 0)
        return error(inst, "solver: %s", solver_message(&inst->solver));
    inst->solver.max_steps = 1000000L;   /* per communication step: fail, never hang */
    inst->solver.interpolate = 1;        /* communication points cost no step while the inputs stay */
    inst->solver_ready = 1;
    return ST_OK;
}

/* ---- initialization ---- */
int fmu_setup_experiment(Instance *inst, double start_time, int stop_time_defined, double stop_time) {
    const char *fn = call_name(inst, F_SETUP_EXPERIMENT);
    if (fmu_check(inst, F_SETUP_EXPERIMENT)) return ST_ERROR;
    if (!isfinite(start_time)) return error(inst, "%s: start time must be finite, got %g", fn, start_time);
    if (stop_time_defined && !(isfinite(stop_time) && stop_time >= start_time))
        return error(inst, "%s: stop time %.17g s must be finite and not before the start time %.17g s", fn, stop_time,
                     start_time);
    inst->time = inst->t_start = inst->last_successful_time = start_time;
    inst->stop_time_defined = stop_time_defined != 0;
    inst->stop_time = stop_time_defined ? stop_time : 0.0;
    return ST_OK;
}

int fmu_enter_initialization(Instance *inst) {
    if (fmu_check(inst, F_ENTER_INIT)) return ST_ERROR;
    inst->mode = MODE_INIT;
    return ST_OK;
}

int fmu_exit_initialization(Instance *inst) {
    if (fmu_check(inst, F_EXIT_INIT)) return ST_ERROR;
    if (validate(inst) || initial_state(inst, call_name(inst, F_EXIT_INIT))) { inst->mode = MODE_ERROR; return ST_ERROR; }
    if (inst->cosim) {
        if (start_solver(inst)) { inst->mode = MODE_ERROR; return ST_ERROR; }
        inst->mode = MODE_STEP;
    } else {
        inst->mode = MODE_EVENT;
    }
    fmu_logf(inst, ST_OK, "logEvents", "initialized in chart %d at t = %.17g s", inst->chart, inst->time);
    return ST_OK;
}

int fmu_terminate(Instance *inst) {
    if (fmu_check(inst, F_TERMINATE)) return ST_ERROR;
    inst->mode = MODE_TERMINATED;
    return ST_OK;
}

/* ---- variable access ---- */
static int bad_vr(Instance *inst, unsigned vr, int type, const char *function) {
    if (vr >= FMU_NVARS) return error(inst, "%s: unknown value reference %u", function, vr);
    if (fmu_vars[vr].type != type)
        return error(inst, "%s: value reference %u (%s) has another type", function, vr, fmu_vars[vr].name);
    return ST_OK;
}

static int settable(Instance *inst, const FmuVar *v, const char *function) {
    int allowed;
    switch (v->causality) {
    case C_PARAMETER: allowed = MODE_INSTANTIATED | MODE_INIT; break;
    case C_INPUT: allowed = MODES_SET; break;
    case C_OUTPUT: case C_LOCAL:
        if (v->start_ic >= 0) { allowed = MODE_INSTANTIATED | MODE_INIT; break; }   /* a state's start value */
        /* fall through */
    default:
        return error(inst, "%s: %s is not settable (causality %s)", function, v->name,
                     v->causality == C_OUTPUT ? "output" : v->causality == C_INDEPENDENT ? "independent" : "local");
    }
    if (!(inst->mode & allowed))
        return error(inst, "%s: %s cannot be set in %s", function, v->name, mode_name(inst->mode));
    return ST_OK;
}

/* in Initialization Mode, values that depend on the initial state are computed from the start values */
static int initial_values_for(Instance *inst, const unsigned *vr, size_t n, const char *fn) {
    if (inst->mode != MODE_INIT) return ST_OK;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= FMU_NVARS) continue;
        int kind = fmu_vars[vr[i]].kind;
        if (kind == K_STATE || kind == K_DER || kind == K_OUTPUT || kind == K_EVENT || kind == K_CHART ||
            kind == K_STOPPED || kind == K_STOP_TIME)
            return validate(inst) || initial_state(inst, fn) ? ST_ERROR : ST_OK;
    }
    return ST_OK;
}

static double event_value(Instance *inst, int index);

int fmu_get_float64(Instance *inst, const unsigned *vr, size_t n, double *value) {
    const char *fn = call_name(inst, F_GET_FLOAT64);
    if (fmu_check(inst, F_GET_FLOAT64)) return ST_ERROR;
    if (n > 0 && (!vr || !value)) return error(inst, "%s: null pointer for %zu values", fn, n);
    if (initial_values_for(inst, vr, n, fn)) return ST_ERROR;
    for (size_t i = 0; i < n; i++) {
        if (bad_vr(inst, vr[i], T_FLOAT64, fn)) return ST_ERROR;
        const FmuVar *v = &fmu_vars[vr[i]];
        switch (v->kind) {
        case K_TIME: value[i] = inst->time; break;
        case K_STATE: value[i] = inst->x[v->index]; break;
        case K_DER:
            if (update_derived(inst)) return ST_ERROR;
            value[i] = inst->xdot[v->index];
            break;
        case K_OUTPUT:
            if (update_derived(inst)) return ST_ERROR;
            value[i] = inst->y[v->index];
            break;
        case K_INPUT: value[i] = inst->u[v->index]; break;
        case K_STOP_TIME: value[i] = inst->t_stop; break;
        case K_EVENT: value[i] = event_value(inst, v->index); if (isnan(value[i])) return ST_ERROR; break;
        default: value[i] = inst->real[vr[i]];
        }
    }
    return ST_OK;
}

/* an input, a parameter or a setting changed: the solver restarts from the current state */
static void restart_solver(Instance *inst) {
    if (!inst->cosim || !inst->solver_ready) return;
    inst->ctx.chart = inst->ctx.prev_chart = inst->chart;
    solver_reset_state(&inst->solver, inst->time - inst->t_start, inst->x);
}

int fmu_set_float64(Instance *inst, const unsigned *vr, size_t n, const double *value) {
    const char *fn = call_name(inst, F_SET_FLOAT64);
    if (fmu_check(inst, F_SET_FLOAT64)) return ST_ERROR;
    if (n > 0 && (!vr || !value)) return error(inst, "%s: null pointer for %zu values", fn, n);
    char context[64];
    snprintf(context, sizeof context, "%s: ", fn);
    for (size_t i = 0; i < n; i++) {
        if (bad_vr(inst, vr[i], T_FLOAT64, fn)) return ST_ERROR;
        const FmuVar *v = &fmu_vars[vr[i]];
        if (settable(inst, v, fn)) return ST_ERROR;
        if (check_value(inst, v, value[i], context)) return ST_ERROR;
    }
    for (size_t i = 0; i < n; i++) {
        const FmuVar *v = &fmu_vars[vr[i]];
        if (v->kind == K_INPUT) {
            if (inst->u[v->index] != value[i]) {
                inst->u[v->index] = value[i];
                inst->derived_valid = 0;
                restart_solver(inst);
            }
        } else {
            inst->real[vr[i]] = value[i];
            if (v->kind == K_SETTING && v->index == S_RTOL) inst->rtol_user_set = 1;
        }
    }
    return ST_OK;
}

int fmu_importer_tolerance(Instance *inst, double tolerance) {
    int vr = setting_vr(S_RTOL);
    if (!inst->cosim || inst->rtol_user_set || vr < 0) return ST_OK;
    if (check_value(inst, &fmu_vars[vr], tolerance, "the importer's tolerance for ")) return ST_ERROR;
    inst->real[vr] = tolerance;
    fmu_logf(inst, ST_OK, "logEvents", "rtol = %g from the importer's tolerance", tolerance);
    return ST_OK;
}

int fmu_get_int(Instance *inst, int type, const unsigned *vr, size_t n, int *value) {
    const char *fn = call_name(inst, F_GET_INT);
    if (fmu_check(inst, F_GET_INT)) return ST_ERROR;
    if (n > 0 && (!vr || !value)) return error(inst, "%s: null pointer for %zu values", fn, n);
    if (initial_values_for(inst, vr, n, fn)) return ST_ERROR;
    for (size_t i = 0; i < n; i++) {
        if (bad_vr(inst, vr[i], type, fn)) return ST_ERROR;
        const FmuVar *v = &fmu_vars[vr[i]];
        switch (v->kind) {
        case K_CHART: value[i] = inst->chart; break;
        case K_STOPPED: value[i] = inst->stopped; break;
        case K_STATISTIC: {
            long s = inst->solver_ready ? inst->solver.stats[v->index] : 0;
            value[i] = s > 2147483647L ? 2147483647 : (int)s;
            break;
        }
        default: value[i] = inst->ival[vr[i]];
        }
    }
    return ST_OK;
}

int fmu_set_int(Instance *inst, int type, const unsigned *vr, size_t n, const int *value) {
    const char *fn = call_name(inst, F_SET_INT);
    if (fmu_check(inst, F_SET_INT)) return ST_ERROR;
    if (n > 0 && (!vr || !value)) return error(inst, "%s: null pointer for %zu values", fn, n);
    for (size_t i = 0; i < n; i++) {
        if (bad_vr(inst, vr[i], type, fn)) return ST_ERROR;
        if (settable(inst, &fmu_vars[vr[i]], fn)) return ST_ERROR;
    }
    for (size_t i = 0; i < n; i++) inst->ival[vr[i]] = type == T_BOOLEAN ? (value[i] != 0) : value[i];
    return ST_OK;
}

int fmu_get_string(Instance *inst, const unsigned *vr, size_t n, const char **value) {
    const char *fn = call_name(inst, F_GET_STRING);
    if (fmu_check(inst, F_GET_STRING)) return ST_ERROR;
    if (n > 0 && (!vr || !value)) return error(inst, "%s: null pointer for %zu values", fn, n);
    for (size_t i = 0; i < n; i++) {
        if (bad_vr(inst, vr[i], T_STRING, fn)) return ST_ERROR;
        const FmuVar *v = &fmu_vars[vr[i]];
        int code = inst->ival[vr[i]];
        value[i] = (code >= 0 && code < v->n_options) ? v->options[code] : "";
    }
    return ST_OK;
}

static int option_code(const FmuVar *v, const char *value) {
    for (int c = 0; c < v->n_options; c++)
        if (strcmp(value, v->options[c]) == 0) return c;
    return -1;
}

/* every value checked first, then all set (any count: value references may repeat) */
int fmu_set_string(Instance *inst, const unsigned *vr, size_t n, const char *const *value) {
    const char *fn = call_name(inst, F_SET_STRING);
    if (fmu_check(inst, F_SET_STRING)) return ST_ERROR;
    if (n > 0 && (!vr || !value)) return error(inst, "%s: null pointer for %zu values", fn, n);
    for (size_t i = 0; i < n; i++) {
        if (bad_vr(inst, vr[i], T_STRING, fn)) return ST_ERROR;
        const FmuVar *v = &fmu_vars[vr[i]];
        if (settable(inst, v, fn)) return ST_ERROR;
        if (!value[i]) return error(inst, "%s: null string for %s", fn, v->name);
        if (option_code(v, value[i]) < 0) {
            char valid[256] = "";
            for (int c = 0; c < v->n_options; c++) {
                strncat(valid, c ? ", " : "", sizeof valid - strlen(valid) - 1);
                strncat(valid, v->options[c], sizeof valid - strlen(valid) - 1);
            }
            return error(inst, "%s: unknown %s '%s'; valid: %s", fn, v->name, value[i], valid);
        }
    }
    for (size_t i = 0; i < n; i++) inst->ival[vr[i]] = option_code(&fmu_vars[vr[i]], value[i]);
    return ST_OK;
}

/* ---- reset events ---- */
/* resets closer together than this (s), ZENO_RESETS times in a row, are an accumulation (Zeno) */
#define ZENO_INTERVAL 1e-9
#define ZENO_RESETS 3
/* a Co-Simulation step handles at most this many events (then fails, never hangs) */
#define MAX_EVENTS_PER_STEP 100000

/* seconds since a reset indicator g (rate gdot) crossed 0, by its rate, if that was more than
 * ZENO_INTERVAL (or 1e-12 |t|) ago -- a crossing found late, not one just located -- else 0 */
static inline double crossed_late_by(const Instance *inst, double g, double gdot) {
    double lag = fmax(ZENO_INTERVAL, 1e-12 * fabs(inst->time));
    return (gdot < 0 && g < gdot * lag) ? g / gdot : 0.0;
}

/* The reset events due now (indicator at or beyond 0 and not moving back), in index order: the
 * state is replaced by the reset's; *changed says whether it was. A crossing found late (more than
 * ZENO_INTERVAL ago by the indicator's rate: an importer that stepped past it) is reset where it
 * happened -- the state taken back to the crossing, reset, and carried forward again (first order)
 * -- so a late event neither gains nor loses what the motion did meanwhile. The motion stops after a
 * reset that says so, after one the indicator does not move back from, or at the ZENO_RESETS-th
 * reset in a row within ZENO_INTERVAL of the one before: the events accumulate (Zeno). */
static int apply_resets(Instance *inst, int *changed) {
    *changed = 0;
#if MODEL_RESET_MASK
    double g[MODEL_NEVENT], gdot[MODEL_NEVENT];
    if (inst->stopped) return ST_OK;
    if (event_indicators(inst, g, gdot))
        return error(inst, "evaluating the event indicators failed at t = %.17g s", inst->time);
    for (int i = 0; i < MODEL_NEVENT && !inst->stopped; i++) {
        if (!((MODEL_RESET_MASK >> i) & 1u) || !(g[i] <= 0 && gdot[i] <= 0)) continue;
        double late = crossed_late_by(inst, g[i], gdot[i]);
        double xc[MODEL_NX], xn[MODEL_NX], dx[MODEL_NX], stop = 0.0;
        memcpy(xc, inst->x, sizeof xc);
        if (late > 0) {
            if (model_rhs(inst->chart, inst->time, inst->x, inst->u, inst->p, dx))
                return error(inst, "evaluating the derivatives failed at t = %.17g s", inst->time);
            for (int k = 0; k < MODEL_NX; k++) xc[k] -= late * dx[k];
        }
        if (model_reset(i, inst->chart, inst->time - late, xc, inst->u, inst->p, xn, &stop) != 1)
            return error(inst, "the reset of %s failed at t = %.17g s", event_name(i), inst->time);
        if (late > 0) {
            if (model_rhs(inst->chart, inst->time, xn, inst->u, inst->p, dx))
                return error(inst, "evaluating the derivatives failed at t = %.17g s", inst->time);
            for (int k = 0; k < MODEL_NX; k++) xn[k] += late * dx[k];
        }
        for (int k = 0; k < MODEL_NX; k++)
            if (!isfinite(xn[k])) return error(inst, "the reset of %s gives a non-finite state %d at t = %.17g s",
                                               event_name(i), k, inst->time);
        memcpy(inst->x, xn, sizeof xn);
        inst->derived_valid = 0;
        *changed = 1;
        inst->n_fast_resets = inst->time - late - inst->last_reset_time < ZENO_INTERVAL ? inst->n_fast_resets + 1 : 0;
        inst->last_reset_time = inst->time - late;
        if (late > 0)
            fmu_logf(inst, ST_OK, "logEvents", "reset event (%s) at t = %.17g s, found %.3g s late", event_name(i),
                     inst->time - late, late);
        else
            fmu_logf(inst, ST_OK, "logEvents", "reset event (%s) at t = %.17g s", event_name(i), inst->time);
        if (stop > 0) { stop_motion_by(inst, i, "stops the motion after its reset"); break; }
        if (inst->n_fast_resets + 1 >= ZENO_RESETS) {
            stop_motion_by(inst, i, "accumulates (Zeno: resets less than 1e-9 s apart); the motion stops");
            break;
        }
        if (event_indicators(inst, g, gdot))
            return error(inst, "evaluating the event indicators failed at t = %.17g s", inst->time);
        if (g[i] <= 0 && gdot[i] <= 0) {
            stop_motion_by(inst, i, "does not move the motion back (Zeno: the events accumulate); the motion stops");
            break;
        }
    }
#else
    (void)inst;
#endif
    return ST_OK;
}

/* the terminal event is due at the current state (Co-Simulation: at a located event) */
static int stop_due(Instance *inst) {
#if MODEL_STOP_EVENT >= 0
    return !inst->stopped && stop_event_on(inst) && event_value(inst, MODEL_STOP_EVENT) <= 0;
#else
    (void)inst;
    return 0;
#endif
}

/* ---- Model Exchange ---- */
int fmu_set_time(Instance *inst, double t) {
    if (fmu_check(inst, F_SET_TIME)) return ST_ERROR;
    if (!isfinite(t)) return error(inst, "%s: time must be finite, got %g", call_name(inst, F_SET_TIME), t);
    inst->time = t;
    inst->derived_valid = 0;
    return ST_OK;
}

int fmu_set_states(Instance *inst, const double *x, size_t n) {
    const char *fn = call_name(inst, F_SET_STATES);
    if (fmu_check(inst, F_SET_STATES)) return ST_ERROR;
    if (n != MODEL_NX) return error(inst, "%s: expected %d states, got %zu", fn, MODEL_NX, n);
    if (!x) return error(inst, "%s: null pointer", fn);
    for (size_t i = 0; i < n; i++)
        if (!isfinite(x[i])) return error(inst, "%s: state %zu is not finite (%g)", fn, i, x[i]);
    if (!inst->stopped) memcpy(inst->x, x, sizeof inst->x);
    inst->derived_valid = 0;
    return ST_OK;
}

int fmu_get_states(Instance *inst, double *x, size_t n) {
    const char *fn = call_name(inst, F_GET_STATES);
    if (fmu_check(inst, F_GET_STATES)) return ST_ERROR;
    if (n != MODEL_NX) return error(inst, "%s: expected %d states, got %zu", fn, MODEL_NX, n);
    if (!x) return error(inst, "%s: null pointer", fn);
    memcpy(x, inst->x, sizeof inst->x);
    return ST_OK;
}

int fmu_get_derivatives(Instance *inst, double *dx, size_t n) {
    const char *fn = call_name(inst, F_GET_DERIVATIVES);
    if (fmu_check(inst, F_GET_DERIVATIVES)) return ST_ERROR;
    if (n != MODEL_NX) return error(inst, "%s: expected %d states, got %zu", fn, MODEL_NX, n);
    if (!dx) return error(inst, "%s: null pointer", fn);
    if (update_derived(inst)) return ST_ERROR;
    memcpy(dx, inst->xdot, sizeof inst->xdot);
    return ST_OK;
}

/* the event indicators as the importer sees them: 1 while one is switched off or the motion has
 * stopped; ST_ERROR (logged) if they cannot be evaluated */
static int event_values(Instance *inst, double *g) {
#if MODEL_NEVENT > 0
    if (!inst->stopped && event_indicators(inst, g, NULL))
        return error(inst, "evaluating the event indicators failed");
    for (int i = 0; i < MODEL_NEVENT; i++)
        if (inst->stopped || (i == MODEL_STOP_EVENT && !stop_event_on(inst))) g[i] = 1.0;
#else
    (void)inst; (void)g;
#endif
    return ST_OK;
}

static double event_value(Instance *inst, int index) {
    double g[MODEL_NEVENT > 0 ? MODEL_NEVENT : 1];
    if (index < 0 || index >= MODEL_NEVENT) return 1.0;
    return event_values(inst, g) ? NAN : g[index];
}

int fmu_get_event_indicators(Instance *inst, double *g, size_t n) {
    const char *fn = call_name(inst, F_GET_EVENT_INDICATORS);
    if (fmu_check(inst, F_GET_EVENT_INDICATORS)) return ST_ERROR;
    if (n != MODEL_NEVENT) return error(inst, "%s: expected %d indicators, got %zu", fn, MODEL_NEVENT, n);
    if (n == 0) return ST_OK;
    if (!g) return error(inst, "%s: null pointer", fn);
    if (inst->mode == MODE_INIT && (validate(inst) || initial_state(inst, fn))) return ST_ERROR;
    return event_values(inst, g);              /* n == MODEL_NEVENT: all of them, evaluated once */
}

int fmu_get_nominals(Instance *inst, double *nominals, size_t n) {
    const char *fn = call_name(inst, F_GET_NOMINALS);
    if (fmu_check(inst, F_GET_NOMINALS)) return ST_ERROR;
    if (n != MODEL_NX) return error(inst, "%s: expected %d, got %zu", fn, MODEL_NX, n);
    if (!nominals) return error(inst, "%s: null pointer", fn);
    memcpy(nominals, fmu_nominals, sizeof(double) * MODEL_NX);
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
    return !inst->stopped && event_value(inst, MODEL_CHART_EVENT) <= 0;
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
    if (inst->stopped || event_indicators(inst, g, gdot)) return 0;
    for (int i = 0; i < MODEL_NEVENT; i++)
        if (((MODEL_RESET_MASK >> i) & 1u) && crossed_late_by(inst, g[i], gdot[i]) > 0) return 1;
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
    *states_changed = 0;
    *terminate = 0;
    int was_stopped = inst->stopped;
    if (inst->time > inst->t_start && stop_due(inst)) {
        stop_motion(inst, "reached");
        *states_changed = 1;
    }
    if (!inst->stopped) {
        int reset;
        if (apply_resets(inst, &reset)) return ST_ERROR;
        if (reset) *states_changed = 1;
    }
    if (!was_stopped && inst->stopped && setting_int(inst, S_TERMINATE_ON_STOP, 0)) {
        *terminate = 1;
        inst->terminated = 1;
    }
    if (!inst->stopped) {
        int from = inst->chart, r = model_chart_update(&inst->chart, inst->x);
        if (r < 0) return error(inst, "chart change failed at t = %.17g s", inst->time);
        if (r > 0) {
            *states_changed = 1;
            inst->derived_valid = 0;
            log_chart_change(inst, inst->time, from, inst->chart);
        }
    }
    return ST_OK;
}

/* ---- Co-Simulation ---- */
/* why the solver failed, with the fastest-changing state when the step size underflowed */
static int solver_failure(Instance *inst) {
    const char *fn = call_name(inst, F_DO_STEP), *msg = solver_message(&inst->solver);
    double dx[MODEL_NX];
    inst->mode = MODE_ERROR;
    if (strstr(msg, "underflow") && model_rhs(inst->chart, inst->time, inst->x, inst->u, inst->p, dx) == 0) {
        int fastest = 0;
        double worst = -1;
        for (int i = 0; i < MODEL_NX; i++) {
            double scale = inst->solver.atol + inst->solver.rtol * fabs(inst->x[i]);
            double rate = fabs(dx[i]) / scale;
            if (!(rate <= worst)) { worst = rate; fastest = i; }
        }
        const char *name = "a state";
        for (int vr = 0; vr < FMU_NVARS; vr++)
            if (fmu_vars[vr].kind == K_STATE && fmu_vars[vr].index == fastest) name = fmu_vars[vr].name;
        return error(inst, "%s: solver %s failed: %s; the state %s changes at |d%s/dt| = %.3g per s: "
                     "check that the parameters are physical", fn, solver_method_name(inst->solver.current), msg,
                     name, name, fabs(dx[fastest]));
    }
    return error(inst, "%s: solver %s failed: %s", fn, solver_method_name(inst->solver.current), msg);
}

int fmu_do_step(Instance *inst, double t, double h, int *terminate, int *returned_early) {
    const char *fn = call_name(inst, F_DO_STEP);
    *terminate = 0;
    *returned_early = 0;
    if (fmu_check(inst, F_DO_STEP)) return ST_ERROR;
    if (inst->terminated) {
        *terminate = 1;
        return error(inst, "%s: the simulation has terminated (stop event %s at t = %.17g s)", fn,
                     event_name(MODEL_STOP_EVENT), inst->t_stop);
    }
    if (!isfinite(t) || !isfinite(h) || !(h > 0))
        return error(inst, "%s: step size must be positive and finite (t = %g, h = %g)", fn, t, h);
    if (fabs(t - inst->time) > 1e-9 * fmax(1.0, fabs(t)))
        return error(inst, "%s: communication point %.17g s differs from the FMU's time %.17g s", fn, t, inst->time);
    double target = t + h;
    if (!(target > inst->time))
        return error(inst, "%s: step size %g s is below the time resolution at t = %.17g s", fn, h, t);
    if (inst->stop_time_defined && target > inst->stop_time + 1e-9 * fmax(1.0, fabs(inst->stop_time)))
        return error(inst, "%s: the step to t = %.17g s passes the experiment's stop time %.17g s (%s)", fn, target,
                     inst->stop_time, call_name(inst, F_SETUP_EXPERIMENT));
    inst->derived_valid = 0;
    if (inst->stopped) {
        if (setting_int(inst, S_TERMINATE_ON_STOP, 0)) {   /* stopped at the start */
            inst->terminated = *terminate = 1;
            return inst->fmi_version == 2 ? ST_DISCARD : ST_OK;
        }
        inst->time = inst->last_successful_time = target;
        return ST_OK;
    }
    for (long events = 0;; events++) {
        if (events > MAX_EVENTS_PER_STEP) {        /* the state has moved on: the instance is in error */
            inst->mode = MODE_ERROR;
            return error(inst, "%s: more than %d events in one communication step at t = %.17g s (events accumulate?)",
                         fn, MAX_EVENTS_PER_STEP, inst->time);
        }
        SolverStatus st = solver_advance(&inst->solver, target - inst->t_start);
        if (st == SOLVER_ERROR) {                  /* where it failed */
            inst->chart = inst->ctx.chart;
            memcpy(inst->x, inst->solver.x, sizeof inst->x);
            inst->time = inst->last_successful_time = inst->t_start + inst->solver.t;
            return solver_failure(inst);
        }
        inst->chart = model_output_chart(&inst->ctx, &inst->solver);
        memcpy(inst->x, inst->solver.x_out, sizeof inst->x);
        inst->time = inst->t_start + inst->solver.t_out;
        inst->derived_valid = 0;
        if (st != SOLVER_EVENT) break;
        int reset = 0;
        if (stop_due(inst)) stop_motion(inst, "reached");
        else if (apply_resets(inst, &reset)) { inst->mode = MODE_ERROR; return ST_ERROR; }
        if (inst->stopped) {
            inst->last_successful_time = inst->time;
            if (setting_int(inst, S_TERMINATE_ON_STOP, 0)) {
                inst->terminated = *terminate = 1;
                return inst->fmi_version == 2 ? ST_DISCARD : ST_OK;
            }
            if (inst->fmi_version == 3 && inst->early_return_allowed) {
                *returned_early = 1;
                return ST_OK;
            }
            inst->time = target;   /* at rest until the end of the step */
            break;
        }
        /* a reset (or an indicator that turned back by itself): the method restarts from here */
        inst->ctx.chart = inst->ctx.prev_chart = inst->chart;
        solver_reset_state(&inst->solver, inst->time - inst->t_start, inst->x);
        inst->solver.h = 0.0;     /* a new initial step: the motion after an event is a new problem */
        if (!(inst->time < target)) break;
    }
    inst->last_successful_time = inst->time;
    return ST_OK;
}

/* ---- derivatives ---- */
static int seed_slot(Instance *inst, unsigned vr, int *is_state, int *index) {
    if (vr >= FMU_NVARS) return error(inst, "derivative: unknown value reference %u", vr);
    const FmuVar *v = &fmu_vars[vr];
    if (v->kind == K_STATE) { *is_state = 1; *index = v->index; return ST_OK; }
    if (v->kind == K_INPUT) { *is_state = 0; *index = v->index; return ST_OK; }
    return error(inst, "derivative: %s is not a known (a state or an input)", v->name);
}

static int unknown_slot(Instance *inst, unsigned vr, int *index) {
    if (vr >= FMU_NVARS) return error(inst, "derivative: unknown value reference %u", vr);
    const FmuVar *v = &fmu_vars[vr];
    if (v->kind == K_DER) { *index = v->index; return ST_OK; }
    if (v->kind == K_OUTPUT) { *index = MODEL_NX + v->index; return ST_OK; }
    if (v->kind == K_STATE && fmu_state_output_index[v->index] >= 0) {   /* the y entry equal to it */
        *index = MODEL_NX + fmu_state_output_index[v->index];
        return ST_OK;
    }
    return error(inst, "derivative: %s is not an unknown (a derivative or an output)", v->name);
}

int fmu_directional(Instance *inst, const unsigned *unknowns, size_t n_unknown,
                    const unsigned *knowns, size_t n_known, const double *seed, double *sens) {
    double sx[MODEL_NX] = {0}, su[MODEL_NU > 0 ? MODEL_NU : 1] = {0}, out[MODEL_NX + MODEL_NY];
    const char *fn = call_name(inst, F_DIRECTIONAL);
    if (fmu_check(inst, F_DIRECTIONAL)) return ST_ERROR;
    if (inst->mode == MODE_INIT && initial_state(inst, fn)) return ST_ERROR;   /* at the initial state */
    if ((n_unknown && (!unknowns || !sens)) || (n_known && (!knowns || !seed)))
        return error(inst, "%s: null pointer", fn);
    for (size_t j = 0; j < n_known; j++) {
        int is_state, idx;
        if (seed_slot(inst, knowns[j], &is_state, &idx)) return ST_ERROR;
        if (is_state) sx[idx] += seed[j]; else su[idx] += seed[j];
    }
    if (inst->stopped) memset(out, 0, sizeof out);
    else if (fmu_model_directional(inst->chart, inst->time, inst->x, inst->u, inst->p, sx, su, out, out + MODEL_NX))
        return error(inst, "%s: evaluation failed", fn);
    for (size_t i = 0; i < n_unknown; i++) {
        int idx;
        if (unknown_slot(inst, unknowns[i], &idx)) return ST_ERROR;
        sens[i] = out[idx];
    }
    return ST_OK;
}

int fmu_adjoint(Instance *inst, const unsigned *unknowns, size_t n_unknown,
                const unsigned *knowns, size_t n_known, const double *seed, double *sens) {
    double bar[MODEL_NX + MODEL_NY] = {0}, bx[MODEL_NX], bu[MODEL_NU > 0 ? MODEL_NU : 1];
    const char *fn = call_name(inst, F_ADJOINT);
    if (fmu_check(inst, F_ADJOINT)) return ST_ERROR;
    if (inst->mode == MODE_INIT && initial_state(inst, fn)) return ST_ERROR;
    if ((n_unknown && (!unknowns || !seed)) || (n_known && (!knowns || !sens)))
        return error(inst, "%s: null pointer", fn);
    for (size_t i = 0; i < n_unknown; i++) {
        int idx;
        if (unknown_slot(inst, unknowns[i], &idx)) return ST_ERROR;
        bar[idx] += seed[i];
    }
    if (inst->stopped) { memset(bx, 0, sizeof bx); memset(bu, 0, sizeof bu); }
    else if (fmu_model_adjoint(inst->chart, inst->time, inst->x, inst->u, inst->p, bar, bar + MODEL_NX, bx, bu))
        return error(inst, "%s: evaluation failed", fn);
    for (size_t j = 0; j < n_known; j++) {
        int is_state, idx;
        if (seed_slot(inst, knowns[j], &is_state, &idx)) return ST_ERROR;
        sens[j] = is_state ? bx[idx] : bu[idx];
    }
    return ST_OK;
}

/* ---- FMU state ----
 * Layout (each item one little-endian 8-byte word, see state_io.h):
 *   magic "BMFMUST1", format version, token (48 bytes), FMI version, interface (1 CS, 0 ME),
 *   FMU_NVARS, MODEL_NX, MODEL_NU, MODEL_NCHART, total size in bytes,
 *   mode, real[FMU_NVARS], ival[FMU_NVARS], time, t_start, last_successful_time, t_stop, x, u,
 *   chart, stopped, terminated, rtol_user_set, solver_ready, the solver's two charts, the solver's state
 *   (zeros if not ready), the reset history (last_reset_time, n_fast_resets),
 *   FNV-1a checksum of everything before it. */
#define STATE_MAGIC 0x315453554d464d42ull     /* "BMFMUST1" */
#define STATE_FORMAT 1
#define STATE_TOKEN_WORDS 6
#define STATE_RESET_WORDS 2

static void write_state(const Instance *inst, StateWriter *w, size_t total_size) {
    char token[8 * STATE_TOKEN_WORDS] = {0};
    uint64_t word;
    strncpy(token, FMU_TOKEN, sizeof token - 1);
    sw_u64(w, STATE_MAGIC);
    sw_int(w, STATE_FORMAT);
    for (int i = 0; i < STATE_TOKEN_WORDS; i++) { memcpy(&word, token + 8 * i, 8); sw_u64(w, word); }
    sw_int(w, inst->fmi_version); sw_int(w, inst->cosim);
    sw_int(w, FMU_NVARS); sw_int(w, MODEL_NX); sw_int(w, MODEL_NU); sw_int(w, MODEL_NCHART);
    sw_int(w, (long long)total_size);
    sw_int(w, inst->mode);
    sw_f64s(w, inst->real, FMU_NVARS);
    for (int i = 0; i < FMU_NVARS; i++) sw_int(w, inst->ival[i]);
    sw_f64(w, inst->time); sw_f64(w, inst->t_start); sw_f64(w, inst->last_successful_time); sw_f64(w, inst->t_stop);
    sw_f64s(w, inst->x, MODEL_NX);
    sw_f64s(w, inst->u, MODEL_NU);
    sw_int(w, inst->chart); sw_int(w, inst->stopped); sw_int(w, inst->terminated);
    sw_int(w, inst->rtol_user_set); sw_int(w, inst->solver_ready);
    sw_int(w, inst->ctx.chart); sw_int(w, inst->ctx.prev_chart);   /* the solver's charts */
    if (inst->solver_ready) solver_save(&inst->solver, w);
    else {
        StateWriter count = {NULL, 0};
        Solver blank;
        memset(&blank, 0, sizeof blank);
        blank.prob.n = MODEL_NX;
        solver_save(&blank, &count);
        for (size_t i = 0; i < count.pos / 8; i++) sw_u64(w, 0);
    }
    sw_f64(w, inst->last_reset_time); sw_int(w, inst->n_fast_resets);      /* STATE_RESET_WORDS */
}

size_t fmu_serialized_size(void) {
    static const Instance probe;    /* zeros: only the sizes matter */
    StateWriter w = {NULL, 0};
    write_state(&probe, &w, 0);
    return w.pos + 8;               /* + checksum */
}

static int fill_state(const Instance *inst, unsigned char *buf) {
    size_t size = fmu_serialized_size();
    StateWriter w = {buf, 0};
    write_state(inst, &w, size);
    if (w.pos + 8 != size) return -1;
    sw_u64(&w, state_checksum(buf, size - 8));
    return 0;
}

/* a state block an importer hands back for reuse must be one of this FMU's (checked by its magic, size
 * and token words before anything is written into it) */
static int reusable(Instance *inst, const void *reuse, const char *fn) {
    StateReader r = {(const unsigned char *)reuse, fmu_serialized_size(), 0, 0, ""};
    char token[8 * STATE_TOKEN_WORDS + 1] = {0};
    if (sr_u64(&r) != STATE_MAGIC)
        return error(inst, "%s: the state given for reuse is not an FMU state of beermat-fmi (no magic number)", fn);
    sr_int(&r);                                                       /* the format version */
    for (int i = 0; i < STATE_TOKEN_WORDS; i++) { uint64_t word = sr_u64(&r); memcpy(token + 8 * i, &word, 8); }
    for (int i = 0; i < 6; i++) sr_int(&r);                           /* FMI version, interface, sizes */
    long long total = sr_int(&r);
    if (strcmp(token, FMU_TOKEN) != 0 || total != (long long)fmu_serialized_size())
        return error(inst, "%s: the state given for reuse is another FMU's (%lld bytes, token %.40s); free it and "
                     "pass NULL", fn, total, token);
    return ST_OK;
}

static const char *serialize_name(const Instance *inst, int de) {
    if (inst->fmi_version == 2) return de ? "fmi2DeSerializeFMUstate" : "fmi2SerializeFMUstate";
    return de ? "fmi3DeserializeFMUState" : "fmi3SerializeFMUState";
}

void *fmu_get_state(Instance *inst, void *reuse) {
    if (fmu_check(inst, F_GET_STATE)) return NULL;
    if (reuse && reusable(inst, reuse, call_name(inst, F_GET_STATE))) return NULL;
    unsigned char *buf = reuse ? (unsigned char *)reuse : (unsigned char *)malloc(fmu_serialized_size());
    if (!buf) { error(inst, "%s: out of memory", call_name(inst, F_GET_STATE)); return NULL; }
    if (fill_state(inst, buf)) {
        if (!reuse) free(buf);
        error(inst, "%s: internal error: state size", call_name(inst, F_GET_STATE));
        return NULL;
    }
    return buf;
}

void fmu_free_state(void *state) { free(state); }

static int is_flag(long long v) { return v == 0 || v == 1; }

/* Check a state block and, if load is set, load it into inst (only after every check passed). */
static int read_state(Instance *inst, const unsigned char *buf, size_t size, const char *fn, int load) {
    StateReader r = {buf, size, 0, 0, ""};
    char token[8 * STATE_TOKEN_WORDS + 1] = {0};
    size_t expected = fmu_serialized_size();
    if (!buf) return error(inst, "%s: null pointer", fn);
    if (size < 8 || sr_u64(&r) != STATE_MAGIC)
        return error(inst, "%s: not an FMU state of beermat-fmi (no magic number)", fn);
    long long format = sr_int(&r);
    if (format != STATE_FORMAT)
        return error(inst, "%s: state format version %lld; this FMU reads version %d", fn, format, STATE_FORMAT);
    for (int i = 0; i < STATE_TOKEN_WORDS; i++) { uint64_t word = sr_u64(&r); memcpy(token + 8 * i, &word, 8); }
    long long fmi = sr_int(&r), cosim = sr_int(&r);
    long long nvars = sr_int(&r), nx = sr_int(&r), nu = sr_int(&r), nchart = sr_int(&r), total = sr_int(&r);
    if (r.failed) return error(inst, "%s: state truncated (%zu bytes)", fn, size);
    if (total != (long long)size || size != expected)
        return error(inst, "%s: state of %zu bytes (its header says %lld); this FMU's states have %zu", fn, size,
                     total, expected);
    StateReader tail = {buf, size, size - 8, 0, ""};
    uint64_t stored = sr_u64(&tail);
    if (stored != state_checksum(buf, size - 8)) return error(inst, "%s: checksum mismatch: the state is corrupted", fn);
    if (strcmp(token, FMU_TOKEN) != 0)
        return error(inst, "%s: the state is of another FMU (token %.40s; this FMU is %s)", fn, token, FMU_TOKEN);
    if (fmi != inst->fmi_version)
        return error(inst, "%s: the state was saved by an FMI %lld instance; this instance is FMI %d", fn, fmi,
                     inst->fmi_version);
    if (cosim != inst->cosim)
        return error(inst, "%s: the state was saved by a %s instance; this instance is %s", fn,
                     cosim ? "Co-Simulation" : "Model Exchange", inst->cosim ? "Co-Simulation" : "Model Exchange");
    if (nvars != FMU_NVARS || nx != MODEL_NX || nu != MODEL_NU || nchart != MODEL_NCHART)
        return error(inst, "%s: state sizes (%lld variables, %lld states) differ from this FMU's", fn, nvars, nx);
    /* the fields, into a scratch instance: inst is untouched unless everything is valid */
    Instance *tmp = (Instance *)malloc(sizeof(Instance));
    if (!tmp) return error(inst, "%s: out of memory", fn);
    *tmp = *inst;
    const char *bad = NULL;
    long long mode = sr_int(&r);
    int modes = inst->cosim ? (MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_TERMINATED | MODE_ERROR)
                            : (MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_CONT | MODE_TERMINATED | MODE_ERROR);
    if (mode <= 0 || mode > MODE_ERROR || (mode & (mode - 1)) || !(mode & modes)) bad = "mode";
    tmp->mode = (int)mode;
    sr_f64s(&r, tmp->real, FMU_NVARS);
    for (int i = 0; i < FMU_NVARS; i++) {
        long long v = sr_int(&r);
        const FmuVar *var = &fmu_vars[i];
        tmp->ival[i] = (int)v;
        if (var->type == T_FLOAT64 && var->causality == C_PARAMETER && !bad) {
            double value = tmp->real[i];
            if (!isfinite(value) || (var->has_low && (var->low_open ? !(value > var->low) : !(value >= var->low))) ||
                (var->has_high && !(value <= var->high)))
                bad = var->name;
        }
        if (var->type == T_BOOLEAN && !is_flag(v) && !bad) bad = var->name;
        if (var->type == T_STRING && (v < 0 || v >= var->n_options) && !bad) bad = var->name;
        if (var->type == T_INT32 && (v < -2147483647LL || v > 2147483647LL) && !bad) bad = var->name;
    }
    tmp->time = sr_f64(&r); tmp->t_start = sr_f64(&r); tmp->last_successful_time = sr_f64(&r); tmp->t_stop = sr_f64(&r);
    if (!bad && (!isfinite(tmp->time) || !isfinite(tmp->t_start) || !isfinite(tmp->last_successful_time) ||
                 !isfinite(tmp->t_stop)))
        bad = "time";
    sr_f64s(&r, tmp->x, MODEL_NX);
    sr_f64s(&r, tmp->u, MODEL_NU);
    for (int i = 0; i < MODEL_NX && !bad; i++) if (!isfinite(tmp->x[i])) bad = "x (states)";
    for (int i = 0; i < MODEL_NU && !bad; i++) if (!isfinite(tmp->u[i])) bad = "u (inputs)";
    long long chart = sr_int(&r), stopped = sr_int(&r), terminated = sr_int(&r), rtol_set = sr_int(&r),
              ready = sr_int(&r), solver_chart = sr_int(&r), prev_chart = sr_int(&r);
    {   /* the reset history: the last words before the checksum */
        StateReader h = {buf, size, size - 8 - 8 * STATE_RESET_WORDS, 0, ""};
        tmp->last_reset_time = sr_f64(&h);
        long long fast = sr_int(&h);
        if (!bad && (isnan(tmp->last_reset_time) || fast < 0 || fast >= ZENO_RESETS)) bad = "reset history";
        tmp->n_fast_resets = (int)fast;
    }
    if (!bad && (chart < 0 || chart >= MODEL_NCHART)) bad = "chart";
    if (!bad && (solver_chart < 0 || solver_chart >= MODEL_NCHART || prev_chart < 0 || prev_chart >= MODEL_NCHART))
        bad = "solver chart";
    if (!bad && (!is_flag(stopped) || !is_flag(terminated) || !is_flag(rtol_set) || !is_flag(ready))) bad = "flags";
    if (!bad && ready && !inst->cosim) bad = "solver (a Model Exchange state has none)";
    tmp->chart = (int)chart; tmp->stopped = (int)stopped; tmp->terminated = (int)terminated;
    tmp->rtol_user_set = (int)rtol_set; tmp->solver_ready = (int)ready;
    if (!bad) {
        fill_parameters(tmp);
        tmp->derived_valid = 0;
        if (tmp->solver_ready) {
            OdeProblem prob = bind_problem(tmp);
            if (solver_load(&tmp->solver, &prob, &r) != 0) bad = solver_message(&tmp->solver);
            else if (!tmp->stopped && tmp->t_start + tmp->solver.t_out != tmp->time) bad = "solver time (differs from the FMU's)";
        }
    }
    if (bad) {
        error(inst, "%s: invalid field in the state: %s", fn, bad);
        free(tmp);
        return ST_ERROR;
    }
    if (load) {
        *inst = *tmp;
        inst->solver.prob = bind_problem(inst);   /* the context lives in inst, not in tmp */
        inst->ctx.chart = (int)solver_chart;
        inst->ctx.prev_chart = (int)prev_chart;
    }
    free(tmp);
    return ST_OK;
}

int fmu_set_state(Instance *inst, const void *state) {
    if (fmu_check(inst, F_SET_STATE)) return ST_ERROR;
    return read_state(inst, (const unsigned char *)state, fmu_serialized_size(), call_name(inst, F_SET_STATE), 1);
}

int fmu_serialize(Instance *inst, const void *state, char *buffer, size_t size) {
    size_t need = fmu_serialized_size();
    if (!state || !buffer) return error(inst, "%s: null pointer", serialize_name(inst, 0));
    if (size < need) return error(inst, "%s: buffer of %zu bytes < %zu", serialize_name(inst, 0), size, need);
    memcpy(buffer, state, need);
    return ST_OK;
}

void *fmu_deserialize(Instance *inst, const char *buffer, size_t size, void *reuse) {
    const char *fn = serialize_name(inst, 1);
    if (read_state(inst, (const unsigned char *)buffer, size, fn, 0)) return NULL;
    if (reuse && reusable(inst, reuse, fn)) return NULL;
    void *state = reuse ? reuse : malloc(size);
    if (!state) { error(inst, "%s: out of memory", fn); return NULL; }
    memcpy(state, buffer, size);
    return state;
}
