/* Types of the generated FMU variable table (fmu_model.h / <model>_fmu.c). */
#ifndef BEERMAT_FMU_TYPES_H
#define BEERMAT_FMU_TYPES_H

enum { T_FLOAT64 = 0, T_BOOLEAN = 1, T_STRING = 2, T_INT32 = 3 };
enum { K_TIME = 0, K_PARAM, K_IC, K_INPUT, K_STATE, K_DER, K_OUTPUT, K_SETTING, K_EVENT };
enum { C_INDEPENDENT = 0, C_PARAMETER, C_INPUT, C_OUTPUT, C_LOCAL };
enum { S_RTOL = 0, S_ATOL, S_FLOOR, S_TERMINATE, S_SOLVER, S_LAMINAR, S_CHART, S_T_LANDING, S_LANDED };

typedef struct {
    const char *name;
    int type, kind, index, causality;
    double start;          /* Float64 start (or Boolean/Int32/String code) */
    double low, high;
    int has_low, low_open, has_high;
} FmuVar;

#endif
