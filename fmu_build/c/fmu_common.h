/* The model-independent FMU core shared by the FMI 2.0 and FMI 3.0 wrappers:
 * one instance type, the state machine, variable access, Model Exchange
 * equations, Co-Simulation with the embedded solvers, events, FMU state. */
#ifndef BEERMAT_FMU_COMMON_H
#define BEERMAT_FMU_COMMON_H

#include <stddef.h>

#include "fmu_model.h"
#include "model.h"
#include "model_problem.h"
#include "solver.h"

/* statuses (identical numbering in FMI 2 and FMI 3) */
enum { ST_OK = 0, ST_WARNING = 1, ST_DISCARD = 2, ST_ERROR = 3, ST_FATAL = 4 };

typedef enum {
    MODE_INSTANTIATED = 1 << 0, MODE_INIT = 1 << 1, MODE_EVENT = 1 << 2, MODE_CONT = 1 << 3,
    MODE_STEP = 1 << 4, MODE_TERMINATED = 1 << 5, MODE_ERROR = 1 << 6
} Mode;

#define MODES_AFTER_INIT (MODE_EVENT | MODE_CONT | MODE_STEP | MODE_TERMINATED | MODE_ERROR)
#define MODES_GET (MODE_INIT | MODES_AFTER_INIT)

typedef struct Instance Instance;
typedef void (*LogFn)(Instance *inst, int status, const char *category, const char *message);

struct Instance {
    /* --- identity and callbacks (kept across FMU-state restores) --- */
    int fmi_version, cosim, logging_on, early_return_allowed;
    char name[128];
    LogFn log;
    void *env, *logger;
    /* --- everything below is the FMU state --- */
    int mode;
    double real[FMU_NVARS];     /* values of Float64 settable variables, by value reference */
    int ival[FMU_NVARS];        /* Boolean, Int32 and String (as a code) values */
    double time, t_start;
    double x[MODEL_NX], xdot[MODEL_NX], y[MODEL_NY];
    double p[MODEL_NP > 0 ? MODEL_NP : 1], u[MODEL_NU > 0 ? MODEL_NU : 1];
    int chart, derived_valid, landed, terminated;
    int rtol_user_set;          /* rtol set by SetReal: an importer's tolerance does not override it */
    double last_successful_time, t_landing;
    SolverContext ctx;
    Solver solver;
    int solver_ready;
};

Instance *fmu_instantiate(int fmi_version, int cosim, const char *name, const char *token,
                          LogFn log, void *env, void *logger, int logging_on);
void fmu_free(Instance *inst);
void fmu_logf(Instance *inst, int status, const char *category, const char *fmt, ...);
int fmu_check_mode(Instance *inst, int allowed, const char *function);
int fmu_reset(Instance *inst);

int fmu_enter_initialization(Instance *inst, double start_time);
int fmu_exit_initialization(Instance *inst);
int fmu_terminate(Instance *inst);
/* an importer's tolerance (fmi2SetupExperiment, fmi3EnterInitializationMode) for rtol, unless set explicitly */
int fmu_importer_tolerance(Instance *inst, double tolerance);

int fmu_get_float64(Instance *inst, const unsigned *vr, size_t n, double *value);
int fmu_set_float64(Instance *inst, const unsigned *vr, size_t n, const double *value);
int fmu_get_int(Instance *inst, int type, const unsigned *vr, size_t n, int *value);
int fmu_set_int(Instance *inst, int type, const unsigned *vr, size_t n, const int *value);
int fmu_get_string(Instance *inst, const unsigned *vr, size_t n, const char **value);
int fmu_set_string(Instance *inst, const unsigned *vr, size_t n, const char *const *value);

/* Model Exchange */
int fmu_set_time(Instance *inst, double t);
int fmu_set_states(Instance *inst, const double *x, size_t n);
int fmu_get_states(Instance *inst, double *x, size_t n);
int fmu_get_derivatives(Instance *inst, double *dx, size_t n);
int fmu_get_event_indicators(Instance *inst, double *g, size_t n);
int fmu_get_nominals(Instance *inst, double *nominals, size_t n);
int fmu_completed_integrator_step(Instance *inst, int *enter_event_mode, int *terminate);
int fmu_update_discrete_states(Instance *inst, int *states_changed, int *terminate);

/* Co-Simulation: integrate [t, t + h]; *returned_early and *event_time report a landing */
int fmu_do_step(Instance *inst, double t, double h, int *terminate, int *returned_early);

/* derivatives: unknowns (derivatives, outputs) w.r.t. knowns (states, inputs) */
int fmu_directional(Instance *inst, const unsigned *unknowns, size_t n_unknown,
                    const unsigned *knowns, size_t n_known, const double *seed, double *sens);
int fmu_adjoint(Instance *inst, const unsigned *unknowns, size_t n_unknown,
                const unsigned *knowns, size_t n_known, const double *seed, double *sens);

/* FMU state */
void *fmu_get_state(Instance *inst);
int fmu_set_state(Instance *inst, const void *state);
size_t fmu_serialized_size(void);
int fmu_serialize(Instance *inst, const void *state, char *buffer, size_t size);
/* into reuse (an FMU state of this instance's FMU) if not NULL, else a new one; NULL on failure */
void *fmu_deserialize(Instance *inst, const char *buffer, size_t size, void *reuse);

#endif
