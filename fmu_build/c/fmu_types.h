/* Types of the generated FMU variable table (fmu_model.h / <model>_fmu.c); the
 * codes of types (T_*), kinds (K_*), causalities (C_*) and settings (S_*) are
 * generated from Python into shared_lists.h. */
#ifndef BEERMAT_FMU_TYPES_H
#define BEERMAT_FMU_TYPES_H

#include "namespace.h"   /* the FMU's own names for its internal symbols (generated) */

#include "shared_lists.h"

typedef struct {
    const char *name;
    int type, kind, index, causality;
    double start;                  /* Float64 start (or the Boolean/Int32 value, or a String's option code) */
    double low, high;
    int has_low, low_open, has_high;
    const char *const *options;    /* String variables: the allowed values; the code is the index */
    int n_options;
    int start_ic;                  /* a state whose start value is settable: its index in ic, else -1 */
} FmuVar;

#endif
