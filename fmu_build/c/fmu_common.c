/* The model-independent FMU core (see fmu_common.h). */
#include "fmu_common.h"

#include <math.h>
#include <stddef.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define STATE_MAGIC 0x424d4653u   /* "BMFS" */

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

static int wrong_interface(Instance *inst, const char *function) {
    return error(inst, "%s is a %s function; this instance is %s", function,
                 inst->cosim ? "Model Exchange" : "Co-Simulation", inst->cosim ? "Co-Simulation" : "Model Exchange");
}

int fmu_check_mode(Instance *inst, int allowed, const char *function) {
    if (!inst) return ST_ERROR;
    if (!(inst->mode & allowed))
        return error(inst, "%s must not be called in %s", function, mode_name(inst->mode));
    return ST_OK;
}

/* ---- start values ---- */
static void apply_start_values(Instance *inst) {
    for (int vr = 0; vr < FMU_NVARS; vr++) {
        const FmuVar *v = &fmu_vars[vr];
        inst->real[vr] = v->type == T_FLOAT64 ? v->start : 0.0;
        inst->ival[vr] = v->type == T_FLOAT64 ? 0 : (int)v->start;
        if (v->kind == K_INPUT) inst->u[v->index] = v->start;
    }
    inst->chart = 0;
    inst->landed = inst->terminated = inst->derived_valid = inst->solver_ready = inst->rtol_user_set = 0;
    inst->time = inst->t_start = inst->last_successful_time = inst->t_landing = 0.0;
    memset(inst->x, 0, sizeof inst->x);
}

/* a setting's value by its code (S_...): the value references are a generated table */
static int setting_vr(int code) {
    return (code >= 0 && code < FMU_N_SETTING_VRS) ? fmu_setting_vr[code] : -1;
}

static int setting_int(const Instance *inst, int code) {
    int vr = setting_vr(code);
    return vr >= 0 ? inst->ival[vr] : 0;
}

static double setting_real(const Instance *inst, int code) {
    int vr = setting_vr(code);
    return vr >= 0 ? inst->real[vr] : NAN;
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
    for (int vr = 0; vr < FMU_NVARS; vr++)
        if (fmu_vars[vr].kind == K_PARAM) inst->p[fmu_vars[vr].index] = inst->real[vr];
#if FMU_HAS_LAMINAR
    inst->p[MODEL_NP - 1] = setting_int(inst, S_LAMINAR);
#endif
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

static int initial_state(Instance *inst) {
    double ic[FMU_NIC > 0 ? FMU_NIC : 1];
    for (int vr = 0; vr < FMU_NVARS; vr++)
        if (fmu_vars[vr].kind == K_IC) ic[fmu_vars[vr].index] = inst->real[vr];
    fill_parameters(inst);
    if (fmu_model_initial_state(ic, &inst->chart, inst->x) != 0) return error(inst, "initial state failed");
    for (int i = 0; i < MODEL_NX; i++)
        if (!isfinite(inst->x[i])) return error(inst, "the initial state is not finite (state %d)", i);
    inst->derived_valid = 0;
    return ST_OK;
}

static int update_derived(Instance *inst) {
    if (inst->derived_valid) return ST_OK;
    if (inst->landed) memset(inst->xdot, 0, sizeof inst->xdot);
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
static void bind_solver(Instance *inst) {
    inst->ctx.u = inst->u;
    inst->ctx.p = inst->p;
    inst->solver.prob.ctx = &inst->ctx;
    inst->solver.log_t = inst->solver.log_h = NULL;
    inst->solver.log_method = NULL;
    inst->solver.log_cap = inst->solver.log_n = 0;
}

static int start_solver(Instance *inst) {
    OdeProblem prob;
    inst->ctx.chart = inst->chart;
    inst->ctx.floor = setting_int(inst, S_FLOOR);
    bind_solver(inst);
    prob = model_problem(&inst->ctx);
    if (solver_init(&inst->solver, &prob, (SolverMethod)setting_int(inst, S_SOLVER),
                    setting_real(inst, S_RTOL), setting_real(inst, S_ATOL), 0.0, inst->time, inst->x) != 0)
        return error(inst, "solver: %s", solver_message(&inst->solver));
    inst->solver.max_steps = 1000000L;   /* per communication step: fail, never hang */
    inst->solver_ready = 1;
    return ST_OK;
}

/* ---- initialization ---- */
int fmu_enter_initialization(Instance *inst, double start_time) {
    if (fmu_check_mode(inst, MODE_INSTANTIATED, "EnterInitializationMode")) return ST_ERROR;
    if (!isfinite(start_time)) return error(inst, "start time must be finite, got %g", start_time);
    inst->time = inst->t_start = inst->last_successful_time = start_time;
    inst->mode = MODE_INIT;
    return ST_OK;
}

int fmu_exit_initialization(Instance *inst) {
    if (fmu_check_mode(inst, MODE_INIT, "ExitInitializationMode")) return ST_ERROR;
    if (validate(inst) || initial_state(inst)) { inst->mode = MODE_ERROR; return ST_ERROR; }
    if (inst->cosim) {
        if (start_solver(inst)) { inst->mode = MODE_ERROR; return ST_ERROR; }
        inst->mode = MODE_STEP;
    } else {
        inst->mode = MODE_EVENT;
    }
    fmu_logf(inst, ST_OK, "logEvents", "initialized in chart %d at t = %g s", inst->chart, inst->time);
    return ST_OK;
}

int fmu_terminate(Instance *inst) {
    if (fmu_check_mode(inst, MODE_EVENT | MODE_CONT | MODE_STEP, "Terminate"))
        return ST_ERROR;
    inst->mode = MODE_TERMINATED;
    return ST_OK;
}

/* the floor's event indicator: the height while flying, 1 once landed or without floor */
static double floor_indicator(const Instance *inst) {
#if MODEL_EVENT_INDEX >= 0
    return (inst->landed || !setting_int(inst, S_FLOOR)) ? 1.0 : inst->x[MODEL_EVENT_INDEX];
#else
    (void)inst;
    return 1.0;
#endif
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
    case C_INPUT: allowed = MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_CONT | MODE_STEP; break;
    default:
        return error(inst, "%s: %s is not settable (causality %s)", function, v->name,
                     v->causality == C_OUTPUT ? "output" : v->causality == C_INDEPENDENT ? "independent" : "local");
    }
    if (!(inst->mode & allowed))
        return error(inst, "%s: %s cannot be set in %s", function, v->name, mode_name(inst->mode));
    return ST_OK;
}

int fmu_get_float64(Instance *inst, const unsigned *vr, size_t n, double *value) {
    if (fmu_check_mode(inst, MODES_GET, "GetFloat64/GetReal")) return ST_ERROR;
    if (n > 0 && (!vr || !value)) return error(inst, "GetReal: null pointer for %zu values", n);
    if (inst->mode == MODE_INIT) {
        for (size_t i = 0; i < n; i++)
            if (vr[i] < FMU_NVARS && ((fmu_vars[vr[i]].kind >= K_STATE && fmu_vars[vr[i]].kind <= K_OUTPUT)
                                      || fmu_vars[vr[i]].kind == K_EVENT)) {
                if (validate(inst) || initial_state(inst)) return ST_ERROR;
                break;
            }
    }
    for (size_t i = 0; i < n; i++) {
        if (bad_vr(inst, vr[i], T_FLOAT64, "GetReal")) return ST_ERROR;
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
        case K_SETTING:
            value[i] = v->index == S_T_LANDING ? inst->t_landing : inst->real[vr[i]];
            break;
        case K_EVENT: value[i] = floor_indicator(inst); break;
        default: value[i] = inst->real[vr[i]];
        }
    }
    return ST_OK;
}

int fmu_set_float64(Instance *inst, const unsigned *vr, size_t n, const double *value) {
    if (fmu_check_mode(inst, MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_CONT | MODE_STEP, "SetReal"))
        return ST_ERROR;
    if (n > 0 && (!vr || !value)) return error(inst, "SetReal: null pointer for %zu values", n);
    for (size_t i = 0; i < n; i++) {
        if (bad_vr(inst, vr[i], T_FLOAT64, "SetReal")) return ST_ERROR;
        const FmuVar *v = &fmu_vars[vr[i]];
        if (settable(inst, v, "SetReal")) return ST_ERROR;
        if (check_value(inst, v, value[i], "SetReal: ")) return ST_ERROR;
    }
    for (size_t i = 0; i < n; i++) {
        const FmuVar *v = &fmu_vars[vr[i]];
        if (v->kind == K_INPUT) {
            if (inst->u[v->index] != value[i]) {
                inst->u[v->index] = value[i];
                inst->derived_valid = 0;
                if (inst->cosim && inst->solver_ready) solver_reset_state(&inst->solver, inst->time, inst->x);
            }
        } else {
            inst->real[vr[i]] = value[i];
            if (v->kind == K_SETTING && v->index == S_RTOL) inst->rtol_user_set = 1;
        }
    }
    return ST_OK;
}

int fmu_importer_tolerance(Instance *inst, double tolerance) {
    if (!inst->cosim || inst->rtol_user_set) return ST_OK;
    if (!(tolerance > 0) || !isfinite(tolerance))
        return error(inst, "the importer's tolerance must be > 0, got %g", tolerance);
    for (int vr = 0; vr < FMU_NVARS; vr++)
        if (fmu_vars[vr].kind == K_SETTING && fmu_vars[vr].index == S_RTOL) inst->real[vr] = tolerance;
    fmu_logf(inst, ST_OK, "logEvents", "rtol = %g from the importer's tolerance", tolerance);
    return ST_OK;
}

int fmu_get_int(Instance *inst, int type, const unsigned *vr, size_t n, int *value) {
    if (fmu_check_mode(inst, MODES_GET, "GetBoolean/GetInteger")) return ST_ERROR;
    if (n > 0 && (!vr || !value)) return error(inst, "GetBoolean/GetInteger: null pointer for %zu values", n);
    for (size_t i = 0; i < n; i++) {
        if (bad_vr(inst, vr[i], type, "GetBoolean/GetInteger")) return ST_ERROR;
        const FmuVar *v = &fmu_vars[vr[i]];
        value[i] = v->kind != K_SETTING ? inst->ival[vr[i]] : v->index == S_CHART ? inst->chart
                   : v->index == S_LANDED ? inst->landed : inst->ival[vr[i]];
    }
    return ST_OK;
}

int fmu_set_int(Instance *inst, int type, const unsigned *vr, size_t n, const int *value) {
    if (fmu_check_mode(inst, MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_CONT | MODE_STEP, "SetBoolean/SetInteger"))
        return ST_ERROR;
    if (n > 0 && (!vr || !value)) return error(inst, "SetBoolean/SetInteger: null pointer for %zu values", n);
    for (size_t i = 0; i < n; i++) {
        if (bad_vr(inst, vr[i], type, "SetBoolean/SetInteger")) return ST_ERROR;
        if (settable(inst, &fmu_vars[vr[i]], "SetBoolean/SetInteger")) return ST_ERROR;
    }
    for (size_t i = 0; i < n; i++) inst->ival[vr[i]] = type == T_BOOLEAN ? (value[i] != 0) : value[i];
    return ST_OK;
}

static const char *string_value(const FmuVar *v, int code) {
    if (v->index == S_SOLVER) return (code >= 0 && code < FMU_N_SOLVERS) ? fmu_solver_names[code] : "";
#if FMU_HAS_LAMINAR
    if (v->index == S_LAMINAR) return (code >= 0 && code < FMU_N_LAMINAR) ? fmu_laminar_names[code] : "";
#endif
    return "";
}

int fmu_get_string(Instance *inst, const unsigned *vr, size_t n, const char **value) {
    if (fmu_check_mode(inst, MODES_GET, "GetString")) return ST_ERROR;
    if (n > 0 && (!vr || !value)) return error(inst, "GetString: null pointer for %zu values", n);
    for (size_t i = 0; i < n; i++) {
        if (bad_vr(inst, vr[i], T_STRING, "GetString")) return ST_ERROR;
        value[i] = string_value(&fmu_vars[vr[i]], inst->ival[vr[i]]);
    }
    return ST_OK;
}

int fmu_set_string(Instance *inst, const unsigned *vr, size_t n, const char *const *value) {
    if (fmu_check_mode(inst, MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_CONT | MODE_STEP, "SetString"))
        return ST_ERROR;
    if (n > 0 && (!vr || !value)) return error(inst, "SetString: null pointer for %zu values", n);
    int codes[FMU_NVARS];
    if (n > FMU_NVARS) return error(inst, "SetString: %zu values for %d variables", n, FMU_NVARS);
    for (size_t i = 0; i < n; i++) {
        if (bad_vr(inst, vr[i], T_STRING, "SetString")) return ST_ERROR;
        const FmuVar *v = &fmu_vars[vr[i]];
        if (settable(inst, v, "SetString")) return ST_ERROR;
        if (!value[i]) return error(inst, "SetString: null string for %s", v->name);
        codes[i] = -1;
        if (v->index == S_SOLVER) {
            for (int c = 0; c < FMU_N_SOLVERS; c++)
                if (strcmp(value[i], fmu_solver_names[c]) == 0) codes[i] = c;
            if (codes[i] < 0)
                return error(inst, "SetString: unknown solver '%s'; valid: auto, ROW23, DOPRI54", value[i]);
        }
#if FMU_HAS_LAMINAR
        if (v->index == S_LAMINAR) {
            for (int c = 0; c < FMU_N_LAMINAR; c++)
                if (strcmp(value[i], fmu_laminar_names[c]) == 0) codes[i] = c;
            if (codes[i] < 0)
                return error(inst, "SetString: unknown laminar form '%s'; valid: invariant, paper", value[i]);
        }
#endif
    }
    for (size_t i = 0; i < n; i++) inst->ival[vr[i]] = codes[i];
    return ST_OK;
}

/* ---- Model Exchange ---- */
int fmu_set_time(Instance *inst, double t) {
    if (inst && inst->cosim) return wrong_interface(inst, "SetTime");
    if (fmu_check_mode(inst, MODE_EVENT | MODE_CONT, "SetTime")) return ST_ERROR;
    if (!isfinite(t)) return error(inst, "SetTime: time must be finite, got %g", t);
    inst->time = t;
    inst->derived_valid = 0;
    return ST_OK;
}

int fmu_set_states(Instance *inst, const double *x, size_t n) {
    if (inst && inst->cosim) return wrong_interface(inst, "SetContinuousStates");
    if (fmu_check_mode(inst, MODE_CONT | MODE_EVENT, "SetContinuousStates")) return ST_ERROR;
    if (n != MODEL_NX) return error(inst, "SetContinuousStates: expected %d states, got %zu", MODEL_NX, n);
    if (!x) return error(inst, "SetContinuousStates: null pointer");
    for (size_t i = 0; i < n; i++)
        if (!isfinite(x[i])) return error(inst, "SetContinuousStates: state %zu is not finite (%g)", i, x[i]);
    if (!inst->landed) memcpy(inst->x, x, sizeof inst->x);
    inst->derived_valid = 0;
    return ST_OK;
}

int fmu_get_states(Instance *inst, double *x, size_t n) {
    if (inst && inst->cosim) return wrong_interface(inst, "GetContinuousStates");
    if (fmu_check_mode(inst, MODES_GET & ~MODE_INIT, "GetContinuousStates")) return ST_ERROR;
    if (n != MODEL_NX) return error(inst, "GetContinuousStates: expected %d states, got %zu", MODEL_NX, n);
    if (!x) return error(inst, "GetContinuousStates: null pointer");
    memcpy(x, inst->x, sizeof inst->x);
    return ST_OK;
}

int fmu_get_derivatives(Instance *inst, double *dx, size_t n) {
    if (inst && inst->cosim) return wrong_interface(inst, "GetDerivatives");
    if (fmu_check_mode(inst, MODES_GET & ~MODE_INIT, "GetDerivatives")) return ST_ERROR;
    if (n != MODEL_NX) return error(inst, "GetDerivatives: expected %d states, got %zu", MODEL_NX, n);
    if (!dx) return error(inst, "GetDerivatives: null pointer");
    if (update_derived(inst)) return ST_ERROR;
    memcpy(dx, inst->xdot, sizeof inst->xdot);
    return ST_OK;
}

int fmu_get_event_indicators(Instance *inst, double *g, size_t n) {
    if (inst && inst->cosim) return wrong_interface(inst, "GetEventIndicators");
    if (fmu_check_mode(inst, MODES_GET, "GetEventIndicators")) return ST_ERROR;
    if (n != FMU_NEVENT) return error(inst, "GetEventIndicators: expected %d indicators, got %zu", FMU_NEVENT, n);
    if (n == 0) return ST_OK;
    if (!g) return error(inst, "GetEventIndicators: null pointer");
    if (inst->mode == MODE_INIT && initial_state(inst)) return ST_ERROR;
    g[0] = floor_indicator(inst);
    return ST_OK;
}

int fmu_get_nominals(Instance *inst, double *nominals, size_t n) {
    if (inst && inst->cosim) return wrong_interface(inst, "GetNominalsOfContinuousStates");
    if (fmu_check_mode(inst, MODE_INSTANTIATED | MODES_GET, "GetNominalsOfContinuousStates")) return ST_ERROR;
    if (n != MODEL_NX) return error(inst, "GetNominalsOfContinuousStates: expected %d, got %zu", MODEL_NX, n);
    if (!nominals) return error(inst, "GetNominalsOfContinuousStates: null pointer");
    memcpy(nominals, fmu_nominals, sizeof(double) * MODEL_NX);
    return ST_OK;
}

int fmu_completed_integrator_step(Instance *inst, int *enter_event_mode, int *terminate) {
    if (inst && inst->cosim) return wrong_interface(inst, "CompletedIntegratorStep");
    if (fmu_check_mode(inst, MODE_CONT, "CompletedIntegratorStep")) return ST_ERROR;
    *terminate = 0;
    *enter_event_mode = 0;
#if MODEL_NCHART > 1
    if (!inst->landed && fabs(cos(inst->x[MODEL_THETA_INDEX])) > MODEL_SWITCH_THRESHOLD) *enter_event_mode = 1;
#endif
    return ST_OK;
}

int fmu_update_discrete_states(Instance *inst, int *states_changed, int *terminate) {
    if (inst && inst->cosim) return wrong_interface(inst, "NewDiscreteStates/UpdateDiscreteStates");
    if (fmu_check_mode(inst, MODE_EVENT, "NewDiscreteStates/UpdateDiscreteStates")) return ST_ERROR;
    *states_changed = 0;
    *terminate = 0;
    if (!inst->landed && setting_int(inst, S_FLOOR) && MODEL_EVENT_INDEX >= 0 &&
        inst->x[MODEL_EVENT_INDEX] <= 0 && inst->time > inst->t_start) {
        inst->landed = 1;
        inst->t_landing = inst->time;
        inst->derived_valid = 0;
        *states_changed = 1;
        fmu_logf(inst, ST_OK, "logEvents", "landed at t = %.17g s", inst->time);
        if (setting_int(inst, S_TERMINATE)) { *terminate = 1; inst->terminated = 1; }
    }
    if (!inst->landed) {
        int r = model_chart_update(&inst->chart, inst->x);
        if (r < 0) return error(inst, "chart change failed at t = %.17g s", inst->time);
        if (r > 0) {
            *states_changed = 1;
            inst->derived_valid = 0;
            fmu_logf(inst, ST_OK, "logEvents", "chart changed to %d at t = %.17g s", inst->chart, inst->time);
        }
    }
    return ST_OK;
}

/* ---- Co-Simulation ---- */
int fmu_do_step(Instance *inst, double t, double h, int *terminate, int *returned_early) {
    *terminate = 0;
    *returned_early = 0;
    if (!inst->cosim) return wrong_interface(inst, "DoStep");
    if (fmu_check_mode(inst, MODE_STEP, "DoStep")) return ST_ERROR;
    if (!isfinite(t) || !isfinite(h) || !(h > 0))
        return error(inst, "DoStep: step size must be positive and finite (t = %g, h = %g)", t, h);
    if (fabs(t - inst->time) > 1e-9 * fmax(1.0, fabs(t)))
        return error(inst, "DoStep: communication point %.17g s differs from the FMU's time %.17g s", t, inst->time);
    if (inst->terminated) return error(inst, "DoStep: the simulation has terminated (landed at %.17g s)",
                                       inst->last_successful_time);
    double target = t + h;
    inst->derived_valid = 0;
    if (inst->landed) {
        inst->time = inst->last_successful_time = target;
        return ST_OK;
    }
    SolverStatus st = solver_advance(&inst->solver, target);
    inst->chart = inst->ctx.chart;
    memcpy(inst->x, inst->solver.x, sizeof inst->x);
    inst->time = inst->solver.t;
    if (st == SOLVER_ERROR) {
        inst->last_successful_time = inst->solver.t;
        inst->mode = MODE_ERROR;
        return error(inst, "DoStep: solver %s failed: %s", solver_method_name(inst->solver.current),
                     solver_message(&inst->solver));
    }
    if (st == SOLVER_EVENT) {
        inst->landed = 1;
        inst->t_landing = inst->time;
        inst->last_successful_time = inst->time;
        fmu_logf(inst, ST_OK, "logEvents", "landed at t = %.17g s", inst->time);
        if (setting_int(inst, S_TERMINATE)) {
            inst->terminated = *terminate = 1;
            return inst->fmi_version == 2 ? ST_DISCARD : ST_OK;
        }
        if (inst->fmi_version == 3 && inst->early_return_allowed) {
            *returned_early = 1;
            return ST_OK;
        }
        inst->time = target;   /* at rest on the floor until the end of the step */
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
    if (fmu_check_mode(inst, MODE_INIT | MODE_EVENT | MODE_CONT | MODE_STEP | MODE_TERMINATED,
                       "GetDirectionalDerivative"))
        return ST_ERROR;
    if (inst->mode == MODE_INIT && initial_state(inst)) return ST_ERROR;   /* at the initial state */
    if ((n_unknown && (!unknowns || !sens)) || (n_known && (!knowns || !seed)))
        return error(inst, "GetDirectionalDerivative: null pointer");
    for (size_t j = 0; j < n_known; j++) {
        int is_state, idx;
        if (seed_slot(inst, knowns[j], &is_state, &idx)) return ST_ERROR;
        if (is_state) sx[idx] += seed[j]; else su[idx] += seed[j];
    }
    if (inst->landed) memset(out, 0, sizeof out);
    else if (fmu_model_directional(inst->chart, inst->time, inst->x, inst->u, inst->p, sx, su, out, out + MODEL_NX))
        return error(inst, "GetDirectionalDerivative: evaluation failed");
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
    if (fmu_check_mode(inst, MODE_INIT | MODE_EVENT | MODE_CONT | MODE_STEP | MODE_TERMINATED,
                       "GetAdjointDerivative"))
        return ST_ERROR;
    if (inst->mode == MODE_INIT && initial_state(inst)) return ST_ERROR;
    if ((n_unknown && (!unknowns || !seed)) || (n_known && (!knowns || !sens)))
        return error(inst, "GetAdjointDerivative: null pointer");
    for (size_t i = 0; i < n_unknown; i++) {
        int idx;
        if (unknown_slot(inst, unknowns[i], &idx)) return ST_ERROR;
        bar[idx] += seed[i];
    }
    if (inst->landed) { memset(bx, 0, sizeof bx); memset(bu, 0, sizeof bu); }
    else if (fmu_model_adjoint(inst->chart, inst->time, inst->x, inst->u, inst->p, bar, bar + MODEL_NX, bx, bu))
        return error(inst, "GetAdjointDerivative: evaluation failed");
    for (size_t j = 0; j < n_known; j++) {
        int is_state, idx;
        if (seed_slot(inst, knowns[j], &is_state, &idx)) return ST_ERROR;
        sens[j] = is_state ? bx[idx] : bu[idx];
    }
    return ST_OK;
}

/* ---- FMU state: a copy of the instance's state part ---- */
typedef struct {
    unsigned magic;
    unsigned size;
    Instance data;
} StateBlob;

void *fmu_get_state(Instance *inst) {
    StateBlob *blob = (StateBlob *)malloc(sizeof(StateBlob));
    if (!blob) { error(inst, "GetFMUState: out of memory"); return NULL; }
    blob->magic = STATE_MAGIC;
    blob->size = (unsigned)sizeof(Instance);
    blob->data = *inst;
    return blob;
}

int fmu_set_state(Instance *inst, const void *state) {
    const StateBlob *blob = (const StateBlob *)state;
    if (!blob || blob->magic != STATE_MAGIC || blob->size != sizeof(Instance))
        return error(inst, "SetFMUState: not an FMU state of this FMU");
    Instance keep = *inst;
    *inst = blob->data;
    /* identity and callbacks stay the instance's own */
    inst->fmi_version = keep.fmi_version;
    inst->cosim = keep.cosim;
    inst->logging_on = keep.logging_on;
    inst->early_return_allowed = keep.early_return_allowed;
    memcpy(inst->name, keep.name, sizeof inst->name);
    inst->log = keep.log;
    inst->env = keep.env;
    inst->logger = keep.logger;
    bind_solver(inst);
    return ST_OK;
}

size_t fmu_serialized_size(void) { return sizeof(StateBlob); }

int fmu_serialize(Instance *inst, const void *state, char *buffer, size_t size) {
    if (!state || !buffer) return error(inst, "SerializeFMUState: null pointer");
    if (size < sizeof(StateBlob)) return error(inst, "SerializeFMUState: buffer of %zu bytes < %zu", size, sizeof(StateBlob));
    memcpy(buffer, state, sizeof(StateBlob));
    return ST_OK;
}

void *fmu_deserialize(Instance *inst, const char *buffer, size_t size, void *reuse) {
    StateBlob header;
    if (!buffer || size != sizeof(StateBlob)) {
        error(inst, "DeSerializeFMUState: expected %zu bytes, got %zu", sizeof(StateBlob), size);
        return NULL;
    }
    memcpy(&header, buffer, offsetof(StateBlob, data));
    if (header.magic != STATE_MAGIC || header.size != sizeof(Instance)) {
        error(inst, "DeSerializeFMUState: not a serialized state of this FMU");
        return NULL;
    }
    StateBlob *blob = reuse ? (StateBlob *)reuse : (StateBlob *)malloc(sizeof(StateBlob));
    if (!blob) { error(inst, "DeSerializeFMUState: out of memory"); return NULL; }
    memcpy(blob, buffer, sizeof(StateBlob));
    return blob;
}
