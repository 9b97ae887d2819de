/* Embedded ODE solvers: DOPRI54 (Dormand-Prince 5(4), FSAL, PI step control,
 * 4th-order dense output), ROW23 (Shampine & Reichelt's ode23s with an
 * analytic Jacobian), RODAS4 (Hairer & Wanner's stiffly accurate, L-stable
 * Rosenbrock method of order 4(3) with 3rd-order dense output) and AUTO
 * (DOPRI54 with Hairer's stiffness test, switching to ROW23 -- RODAS4 at
 * rtol < 1e-5 -- and back). With `interpolate` set, the solver steps across
 * output times and returns the dense output there (co-simulation: a
 * communication point costs no step). One implementation serves the Python
 * toolkit and the Co-Simulation FMUs. No allocation: all work arrays live in
 * the Solver struct. The method names, their enum order (SOLVER_*) and the
 * statistics (STAT_*) come from the generated shared_lists.h. SI units (time in s).
 * The driver (one step-size controller, output times, events, the step hook,
 * stiffness switching) is solver.c; the methods, each as data and three
 * functions in one table, are solver_methods.c. */
#ifndef BEERMAT_SOLVER_H
#define BEERMAT_SOLVER_H

#include "namespace.h"   /* the FMU's own names for its internal symbols (generated) */

#include "shared_lists.h"
#include "state_io.h"

typedef int SolverMethod;          /* SOLVER_AUTO, SOLVER_ROW23, SOLVER_DOPRI54, SOLVER_RODAS4 */

typedef enum {
    SOLVER_OK = 0,          /* reached the target time */
    SOLVER_EVENT = 1,       /* stopped at a state event (root of the event function) */
    SOLVER_ERROR = -1       /* failure; solver_message() says what and when */
} SolverStatus;

typedef struct {
    int n;                         /* number of states (<= SOLVER_MAX_N) */
    void *ctx;                     /* passed to every callback */
    /* dx = f(t, x); return 0 on success */
    int (*rhs)(void *ctx, double t, const double *x, double *dx);
    /* J = df/dx (dense, column-major n x n, every entry written) and T = df/dt (zeroed before the call) */
    int (*jac)(void *ctx, double t, const double *x, double *J, double *T);
    /* columns of J that may be non-zero (others are structurally zero); NULL: all */
    const int *active;
    int n_active;
    /* after each accepted step: may re-express x (return 1), keep it (0) or fail (<0); may be NULL */
    int (*step_hook)(void *ctx, double t, double *x);
    /* state event: a root where it falls from > 0 to <= 0; may be NULL */
    double (*event)(void *ctx, double t, const double *x);
    /* each state's typical size (> 0): the error test's absolute tolerance of state i is
     * atol * nominal[i], as CVODE's under FMPy; NULL: all 1 */
    const double *nominal;
    /* optional (NULL: the general code): W = I - hd J (dense, column-major on the active block) and its
     * LU without row swaps, in place, with inv_diag = 1 / U's diagonal; 0, or 1 when a pivot is 0, not
     * finite, or so small that it needs a row swap (the general factorisation with partial pivoting
     * then factors W again) */
    int (*lu_factor)(const double *J, double hd, double *W, double *inv_diag);
    /* with lu_factor's W: out = scale W^{-1} b over all n states (W's passive columns are identity
     * columns, its passive rows -hd J[passive, active]) */
    void (*lu_solve)(const double *W, const double *inv_diag, const double *J, double hd,
                     const double *b, double scale, double *out);
    /* J's entries that may be non-zero (column-major indices, in the active columns): the only ones the
     * finiteness check reads (the callback writes the others as exact zeros); NULL: all of the active
     * columns */
    const int *jac_nonzeros;
    int n_jac_nonzeros;
} OdeProblem;

typedef struct {
    OdeProblem prob;
    /* ---- the solver's state: plain numbers, saved and restored by solver_save/solver_load ---- */
    SolverMethod method;           /* as chosen by the user */
    int current;                   /* the method stepping now */
    int stiff_method;              /* the Rosenbrock method auto switches to */
    int interpolate;               /* step across output times, return the dense output there */
    double rtol, atol, h_fixed;
    long max_steps;                /* per solver_advance call */
    double t, h;                   /* current time, proposed step */
    double x[SOLVER_MAX_N], f0[SOLVER_MAX_N];
    int f0_valid, J_valid, W_valid, last_rejected;
    double facold, log_facold;     /* the step-size controller's memory (log_facold derived, not saved) */
    int stiff_count, nonstiff_count, row_checks_ok;
    double t_prev, h_prev;         /* dense output of the last accepted step on [t_prev, t_prev + h_prev] */
    int dense_method;              /* -1: none */
    int dense_pending;             /* cont holds only what the method's complete_dense needs (not saved) */
    double cont[5][SOLVER_MAX_N];
    double J[SOLVER_MAX_N * SOLVER_MAX_N], T[SOLVER_MAX_N];
    double W[SOLVER_MAX_N * SOLVER_MAX_N], W_hd;   /* LU of I - W_hd J */
    int piv[SOLVER_MAX_N];
    double g_prev;
    int dense_rebased;             /* the step hook re-expressed x after the last step */
    int event_pending;             /* a stop event at t found past the last output time */
    double t_out, x_out[SOLVER_MAX_N];   /* the output: the state at the last output time */
    int out_rebased;               /* x_out is in the coordinates before the step hook's change */
    long stats[SOLVER_N_STATS];    /* indexed by STAT_* */
    /* ---- derived from prob ---- */
    int act[SOLVER_MAX_N], passive[SOLVER_MAX_N], n_act, n_pas;
    double abstol[SOLVER_MAX_N];   /* atol * nominal[i]: the absolute tolerance of each state */
    /* ---- derived from W, piv, J and W_hd: what the solves read, by rows, W's exact zeros left out ---- */
    int lu_src[SOLVER_MAX_N];      /* P b: row r is b[lu_src[r]] */
    int lu_end[2 * SOLVER_MAX_N];  /* where the rows end in lu_col/lu_val: L's, U's (last first), the passive ones */
    int lu_col[SOLVER_MAX_N * SOLVER_MAX_N];
    double lu_val[SOLVER_MAX_N * SOLVER_MAX_N];   /* L, U off the diagonal, W_hd J's passive rows */
    double lu_inv_diag[SOLVER_MAX_N];
    int W_static;                  /* W was factored without row swaps and prob.lu_solve solves with it */
    /* ---- scratch ---- */
    double k[7][SOLVER_MAX_N], y1[SOLVER_MAX_N], ytmp[SOLVER_MAX_N];
    double err[SOLVER_MAX_N];      /* error estimate of the last attempted step */
    /* optional log of accepted steps (t after the step, h, method) */
    double *log_t, *log_h;
    int *log_method;
    long log_cap, log_n;
    char msg[256];
} Solver;

/* Set up for x0 at t0. rtol, atol > 0; h_fixed > 0 disables error control
 * (fixed steps, for order tests). Returns 0, or -1 with solver_message(). */
int solver_init(Solver *s, const OdeProblem *prob, SolverMethod method,
                double rtol, double atol, double h_fixed, double t0, const double *x0);

/* Integrate to t_target, or to the first state event before it (located to 1e-10 s or a few
 * ulp of t). The result is (t_out, x_out): t_target or the event time. Without `interpolate`
 * the steps end at t_target exactly and (t, x) = (t_out, x_out); with it, (t, x) may lie past
 * t_out. Fails after max_steps steps in one call. */
SolverStatus solver_advance(Solver *s, double t_target);

/* Replace the state (e.g. after an input change or an event): restarts the method. */
void solver_reset_state(Solver *s, double t, const double *x);

/* State at time t inside the last accepted step (dense output; completes it first if pending). */
int solver_dense(Solver *s, double t, double *x);

/* The solver's state as plain numbers (see state_io.h). */
void solver_save(const Solver *s, StateWriter *w);
/* Set s up for prob from a saved state; every field is validated. 0, or -1 with solver_message(). */
int solver_load(Solver *s, const OdeProblem *prob, StateReader *r);

const char *solver_message(const Solver *s);
const char *solver_method_name(int method);

#endif
