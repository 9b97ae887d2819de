/* Embedded ODE solvers: DOPRI54 (Dormand-Prince 5(4), FSAL, PI step control,
 * 4th-order dense output), ROW23 (Shampine & Reichelt's ode23s with an
 * analytic Jacobian) and AUTO (DOPRI54 with Hairer's stiffness test,
 * switching to ROW23 and back). One implementation serves the Python
 * toolkit and the Co-Simulation FMUs. No allocation: all work arrays live in
 * the Solver struct. SI units (time in s). */
#ifndef BEERMAT_SOLVER_H
#define BEERMAT_SOLVER_H

#define SOLVER_MAX_N 16

typedef enum { SOLVER_AUTO = 0, SOLVER_ROW23 = 1, SOLVER_DOPRI54 = 2 } SolverMethod;

typedef enum {
    SOLVER_OK = 0,          /* reached the target time */
    SOLVER_EVENT = 1,       /* stopped at a state event (root of the event function) */
    SOLVER_ERROR = -1       /* failure; message() says what and when */
} SolverStatus;

typedef struct {
    int n;                         /* number of states (<= SOLVER_MAX_N) */
    void *ctx;                     /* passed to every callback */
    /* dx = f(t, x); return 0 on success */
    int (*rhs)(void *ctx, double t, const double *x, double *dx);
    /* J = df/dx (dense, column-major n x n) and T = df/dt (may be NULL: autonomous) */
    int (*jac)(void *ctx, double t, const double *x, double *J, double *T);
    /* columns of J that may be non-zero (others are structurally zero); NULL: all */
    const int *active;
    int n_active;
    /* after each accepted step: may re-express x (return 1), keep it (0) or fail (<0); may be NULL */
    int (*step_hook)(void *ctx, double t, double *x);
    /* state event: a root where it falls from > 0 to <= 0; may be NULL */
    double (*event)(void *ctx, double t, const double *x);
} OdeProblem;

typedef struct {
    long steps, rejected, nfev, njev, nlu, nswitch;
    long steps_dopri, steps_row;
} SolverStats;

typedef struct {
    OdeProblem prob;
    SolverMethod method;           /* as chosen by the user */
    int current;                   /* SOLVER_DOPRI54 or SOLVER_ROW23 now */
    double rtol, atol, h_fixed, h_max;
    long max_steps;                /* per solver_advance call */
    double t, h;                   /* current time, proposed step */
    double x[SOLVER_MAX_N], f0[SOLVER_MAX_N];
    int f0_valid, J_valid, W_valid, last_rejected;
    double facold;
    int stiff_count, nonstiff_count, row_checks_ok;
    /* dense output of the last accepted step on [t_prev, t] */
    double t_prev, h_prev;
    int dense_method;
    double cont[5][SOLVER_MAX_N];
    /* work */
    double k[7][SOLVER_MAX_N], y1[SOLVER_MAX_N], ytmp[SOLVER_MAX_N];
    double J[SOLVER_MAX_N * SOLVER_MAX_N], T[SOLVER_MAX_N];
    double W[SOLVER_MAX_N * SOLVER_MAX_N];
    int piv[SOLVER_MAX_N], act[SOLVER_MAX_N], passive[SOLVER_MAX_N], n_act, n_pas;
    double W_h;
    double g_prev;
    SolverStats stats;
    /* optional log of accepted steps (t after the step, h, method) */
    double *log_t, *log_h;
    int *log_method;
    long log_cap, log_n;
    char msg[256];
} Solver;

/* Set up for x0 at t0. rtol, atol > 0; h_fixed > 0 disables error control
 * (fixed steps, for order tests). Returns 0, or -1 with message(). */
int solver_init(Solver *s, const OdeProblem *prob, SolverMethod method,
                double rtol, double atol, double h_fixed, double t0, const double *x0);

/* Integrate to t_target exactly, or to the first state event before it
 * (then t is the event time to 1e-10 s and x the state there). */
SolverStatus solver_advance(Solver *s, double t_target);

/* Replace the state (e.g. after an input change or an event): restarts the method. */
void solver_reset_state(Solver *s, double t, const double *x);

/* State at time t inside the last accepted step (dense output). */
int solver_dense(const Solver *s, double t, double *x);

const char *solver_message(const Solver *s);
const char *solver_method_name(int method);

#endif
