/* What the solver's driver (solver.c) and its methods (solver_methods.c) share: the table of
 * methods and the helpers both use. Not part of the solver's interface (solver.h). */
#ifndef BEERMAT_SOLVER_INTERNAL_H
#define BEERMAT_SOLVER_INTERNAL_H

#include "solver.h"

/* One integration method as data: its orders, its step-size controller's constants and its three
 * functions. The controller (one for all, in solver.c) proposes h_new = h / q with
 *   accepted: q = err^alpha / facold^beta / safety, clamped to [q_min, q_max],
 *   rejected: q = err^alpha / safety, at most q_reject_max,
 * alpha = 1/(error_order + 1) - 0.75 beta (beta > 0: Gustafsson's PI control, Hairer's dopri5). */
typedef struct {
    int order;               /* of the solution (the initial step size) */
    int error_order;         /* of the embedded error estimate */
    int implicit;            /* a Rosenbrock method: needs the Jacobian and factors W = I - h gamma J */
    double safety, beta, q_min, q_max, q_reject_max;
    /* one attempt from (t, x) over h: y1 and err; 0 done, 1 a stage failed (non-finite, singular W:
     * retry with h/4), -1 the right-hand side failed, -2 a non-finite Jacobian */
    int (*attempt)(Solver *s, double h);
    /* the attempt was accepted: its dense output, f0 for the next step, the stiffness test */
    void (*accept)(Solver *s, double h);
    /* x at th in [0, 1] of the last accepted step */
    void (*dense)(const Solver *s, double th, double *x);
    /* a method whose accept leaves its dense output pending (s->dense_pending; NULL: never): the
     * coefficients into cont from what accept kept (cont may be s->cont itself) */
    void (*complete_dense)(const Solver *s, double (*cont)[SOLVER_MAX_N]);
} Method;

/* indexed by SOLVER_*; SOLVER_AUTO is a policy, not a method (its entry is empty) */
extern const Method solver_methods[SOLVER_N_METHODS];

/* the PI controller's memory: the last accepted error norm (at least FACOLD_MIN) and its logarithm */
#define FACOLD_MIN 1e-4
#define LOG_FACOLD_MIN (-9.210340371976184)   /* log(FACOLD_MIN) */
void solver_set_facold(Solver *s, double facold, double log_facold);
/* abstol = atol * nominal: 0, or -1 if a nominal is not > 0 */
int solver_scale_tolerances(Solver *s);
/* the active (structurally non-zero) columns of J and the passive rest */
void solver_partition_active(Solver *s);
int solver_is_rosenbrock(int method);

/* dx = f(t, x): 0 ok, 1 non-finite result, -1 callback error (counts the evaluation) */
int solver_eval_f(Solver *s, double t, const double *x, double *dx);
int solver_all_finite(const double *v, int n);
/* the same over v[index[k]], k < n */
int solver_all_finite_at(const double *v, const int *index, int n);
/* W = I - hd J (on the active block of J) factored with partial pivoting: 0, or -1 if singular */
int solver_factor_W(Solver *s, double hd);
/* the solves' derived arrays (lu_*) from W, piv, J and W_hd */
void solver_derive_lu(Solver *s);
/* J and T at (t, x) (sets J_valid): 0, 1 not finite, -1 the callback failed */
int solver_jacobian(Solver *s);
/* spectral radius of J by power iteration (the stiffness tests: auto's first step, a Rosenbrock method back to
 * DOPRI54), or a bound that lies on the same side of cap (1/s): an upper bound of the estimate below it,
 * or a lower bound of the spectral radius above it */
double solver_spectral_radius(const Solver *s, double cap);

/* stiffness switching: Hairer's test for DOPRI54 (h |lambda| estimate above DOPRI_STIFF_HRHO,
 * STIFF_STEPS times without NONSTIFF_RESET non-stiff steps in between). Hairer's DOPRI5 takes 3.25,
 * just inside the stability region's reach on the negative real axis (3.3). But where a stiff mode is
 * driven by the slow motion, the controller holds DOPRI54's steps well inside it, at every tolerance:
 * a disk with c_dyn = 1e3 flew at h rho(J) = 2.43 (its estimate read 2.4-3.0), one with 5e3 at 3.10
 * (3.08-3.24), and stayed on DOPRI54 at up to 4 and 12 times RODAS4's right-hand sides; near the
 * imaginary axis the region reaches only 1-2.6 (at 90-96 degrees), so a decaying oscillation held there
 * was never seen as stiff. The running test takes 2.0, twice ROW_RELAX_HRHO (the way back, solver.c).
 * An oscillation DOPRI54 follows accurately lies below it: inside the region, |h lambda| > 2 needs a
 * decay rate above a tenth of the frequency. STIFF_HRHO is the test at the start, on h0 times rho(J)
 * from the power iteration. */
#define STIFF_HRHO 3.25
#define DOPRI_STIFF_HRHO 2.0
#define STIFF_STEPS 15
#define NONSTIFF_RESET 6

#endif
