/* The model interface: implemented by the generated <model>_model.c of each
 * model (from its CasADi Functions), used by the solver glue and the FMI layer.
 * States x, inputs u, parameters p, outputs y; chart = coordinate chart
 * (always 0 for a model without charts). SI units. */
#ifndef BEERMAT_MODEL_H
#define BEERMAT_MODEL_H

#include "namespace.h"   /* the FMU's own names for its internal symbols (generated) */

/* MODEL_NX, MODEL_NU, MODEL_NP, MODEL_NY, MODEL_NCHART, MODEL_NEVENT,
 * MODEL_STOP_EVENT (index of the terminal event indicator, or -1),
 * MODEL_CHART_EVENT (index of the chart-boundary indicator, or -1),
 * MODEL_RESET_MASK (bit i set: event indicator i resets the state where it falls through 0) */
#include "model_config.h"

/* the mode of the equations: chart * MODEL_NVARIANT + the variant chosen in p (-1 if invalid) */
int model_mode(int chart, const double *p);
/* dx/dt; returns 0 on success */
int model_rhs(int chart, double t, const double *x, const double *u, const double *p, double *xdot);
/* J = df/dx (dense, column-major, written in full) and T = df/dt */
int model_jac(int chart, double t, const double *x, const double *u, const double *p,
              double *J, double *T);
/* rate = (df/du) du: how xdot moves with the inputs' rates du (interpolated inputs) */
int model_rhs_input_rate(int chart, double t, const double *x, const double *u, const double *p,
                         const double *du, double *rate);
/* outputs y */
int model_outputs(int chart, double t, const double *x, const double *u, const double *p, double *y);
/* the event indicators g (MODEL_NEVENT of them) and their time derivatives gdot (gdot may be NULL) */
int model_events(int chart, double t, const double *x, const double *u, const double *p,
                 double *g, double *gdot);
/* the state reset of event indicator `event` at (t, x): x_new, and *stop > 0 if the motion stops
 * after it; 1 if the indicator has a reset, 0 if not, -1 on error */
int model_reset(int event, int chart, double t, const double *x, const double *u, const double *p,
                double *x_new, double *stop);
/* re-express x in a better chart if the current one nears its pole: 1 if changed, 0 if not, -1 on error */
int model_chart_update(int *chart, double *x);

/* columns of J that may be non-zero */
extern const int model_jac_active[];
extern const int model_n_jac_active;
/* each state's typical size (> 0): scales the embedded solvers' absolute tolerance */
extern const double model_nominals[MODEL_NX];

#endif
