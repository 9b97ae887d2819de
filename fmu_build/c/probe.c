/* The generated functions of a model one by one, for checking them against the model's CasADi
 * description (beermat_fmi.fmu_build.verify, loaded with ctypes). Compiled with the model's generated
 * sources (<id>_casadi.c, <id>_model.c, <id>_fmu.c), never into an FMU. */
#include "model.h"
#include "fmu_model.h"

#if defined(_WIN32)
#define PROBE_EXPORT __declspec(dllexport)
#else
#define PROBE_EXPORT __attribute__((visibility("default")))
#endif

PROBE_EXPORT int bm_probe_sizes(int *sizes) {
    sizes[0] = MODEL_NX; sizes[1] = MODEL_NU; sizes[2] = MODEL_NP; sizes[3] = MODEL_NY;
    sizes[4] = MODEL_NCHART; sizes[5] = MODEL_NEVENT; sizes[6] = FMU_NIC;
    return 0;
}

PROBE_EXPORT int bm_probe_rhs(int chart, double t, const double *x, const double *u, const double *p, double *xdot) {
    return model_rhs(chart, t, x, u, p, xdot);
}

PROBE_EXPORT int bm_probe_jac(int chart, double t, const double *x, const double *u, const double *p, double *J,
                              double *T) {
    return model_jac(chart, t, x, u, p, J, T);
}

PROBE_EXPORT int bm_probe_outputs(int chart, double t, const double *x, const double *u, const double *p, double *y) {
    return model_outputs(chart, t, x, u, p, y);
}

PROBE_EXPORT int bm_probe_events(int chart, double t, const double *x, const double *u, const double *p, double *g,
                                 double *gdot) {
    return model_events(chart, t, x, u, p, g, gdot);
}

PROBE_EXPORT int bm_probe_reset(int event, int chart, double t, const double *x, const double *u, const double *p,
                                double *x_new, double *stop) {
    return model_reset(event, chart, t, x, u, p, x_new, stop);
}

PROBE_EXPORT int bm_probe_chart_update(int *chart, double *x) {
    return model_chart_update(chart, x);
}

PROBE_EXPORT int bm_probe_directional(int chart, double t, const double *x, const double *u, const double *p,
                                      const double *sx, const double *su, double *dxdot, double *dy) {
    return fmu_model_directional(chart, t, x, u, p, sx, su, dxdot, dy);
}

PROBE_EXPORT int bm_probe_adjoint(int chart, double t, const double *x, const double *u, const double *p,
                                  const double *bxdot, const double *by, double *bx, double *bu) {
    return fmu_model_adjoint(chart, t, x, u, p, bxdot, by, bx, bu);
}

PROBE_EXPORT int bm_probe_initial_state(const double *ic, const double *p, int *chart, double *x) {
    return fmu_model_initial_state(ic, p, chart, x);
}
