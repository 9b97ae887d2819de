/* Loads an FMU's shipped binary (dlopen / LoadLibrary, as an importing tool does) and runs it:
 * a Co-Simulation flight, a Model Exchange loop (explicit Euler) and bad input, printing every
 * result and every logged message, so that the results on each platform can be compared.
 *
 * Build with -DFMI_VERSION=2 or 3 and -I<the FMU's sources/>. Usage:
 *   fmu_loader LIBRARY TOKEN NX NEVENT VR_M VR_LIST
 * VR_LIST: comma-separated value references of the Float64 variables to print; VR_M: the mass,
 * set to -1 to check the rejection. Output lines: "cs|me|bad <name> <value>" and "log ...". */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
typedef HMODULE library;
static library open_library(const char *path) { return LoadLibraryA(path); }
static void *symbol(library lib, const char *name) {
    FARPROC f = GetProcAddress(lib, name);
    void *p;
    memcpy(&p, &f, sizeof p);
    return p;
}
#else
#include <dlfcn.h>
typedef void *library;
static library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *symbol(library lib, const char *name) { return dlsym(lib, name); }
#endif

#if FMI_VERSION == 2
#include "fmi2FunctionTypes.h"
#define PREFIX "fmi2"
#else
#include "fmi3FunctionTypes.h"
#define PREFIX "fmi3"
#endif

static library lib;
static void *get(const char *name) {
    void *p = symbol(lib, name);
    if (!p) {
        printf("missing %s\n", name);
        exit(3);
    }
    return p;
}
#define LOAD(name) name##TYPE *name; do { void *p_ = get(#name); memcpy(&name, &p_, sizeof p_); } while (0)

static unsigned vrs[256];
static int n_vrs = 0;

static void parse_vrs(const char *list) {
    const char *s = list;
    while (*s && n_vrs < 256) {
        vrs[n_vrs++] = (unsigned)strtoul(s, (char **)&s, 10);
        if (*s == ',') s++;
    }
}

#if FMI_VERSION == 2
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name;
    va_list ap;
    va_start(ap, message);
    printf("log %d %s ", (int)status, category);
    vprintf(message, ap);
    printf("\n");
    va_end(ap);
}
#else
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    printf("log %d %s %s\n", (int)status, category, message);
}
#endif

int main(int argc, char **argv) {
    if (argc != 7) {
        fprintf(stderr, "usage: fmu_loader LIBRARY TOKEN NX NEVENT VR_M VR_LIST\n");
        return 2;
    }
    lib = open_library(argv[1]);
    if (!lib) {
        printf("cannot load %s\n", argv[1]);
        return 3;
    }
    const char *token = argv[2];
    int nx = atoi(argv[3]), nevent = atoi(argv[4]);
    unsigned vr_m = (unsigned)atoi(argv[5]);
    parse_vrs(argv[6]);
    double x[64], dx[64], g[64], value, minus_one = -1.0;
    if (nx > 64 || nevent > 64) return 2;
    printf("version %s\n", PREFIX);
#if FMI_VERSION == 2
    LOAD(fmi2Instantiate); LOAD(fmi2SetupExperiment); LOAD(fmi2EnterInitializationMode);
    LOAD(fmi2ExitInitializationMode); LOAD(fmi2DoStep); LOAD(fmi2GetReal); LOAD(fmi2SetReal);
    LOAD(fmi2GetRealStatus); LOAD(fmi2Terminate); LOAD(fmi2FreeInstance); LOAD(fmi2NewDiscreteStates);
    LOAD(fmi2EnterContinuousTimeMode); LOAD(fmi2EnterEventMode); LOAD(fmi2GetContinuousStates);
    LOAD(fmi2GetDerivatives); LOAD(fmi2SetTime); LOAD(fmi2SetContinuousStates); LOAD(fmi2GetEventIndicators);
    LOAD(fmi2CompletedIntegratorStep); LOAD(fmi2GetVersion);
    printf("getversion %s\n", fmi2GetVersion());
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    /* Co-Simulation: 0.01 s steps until the FMU stops (the landing) or 2 s */
    fmi2Component c = fmi2Instantiate("cs", fmi2CoSimulation, token, "", &cb, fmi2False, fmi2True);
    if (!c) { printf("instantiate failed\n"); return 1; }
    fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0);
    fmi2EnterInitializationMode(c);
    fmi2ExitInitializationMode(c);
    double t = 0;
    fmi2Status st = fmi2OK;
    while (st == fmi2OK && t < 2.0 - 1e-12) {
        st = fmi2DoStep(c, t, 0.01, fmi2True);
        if (st == fmi2OK) t += 0.01;
        else if (st == fmi2Discard) fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &t);
    }
    printf("cs status %d\ncs t %.17g\n", (int)st, t);
    for (int i = 0; i < n_vrs; i++) {
        fmi2GetReal(c, &vrs[i], 1, &value);
        printf("cs vr%u %.17g\n", vrs[i], value);
    }
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    /* Model Exchange: 300 explicit Euler steps of 2 ms with event handling */
    c = fmi2Instantiate("me", fmi2ModelExchange, token, "", &cb, fmi2False, fmi2True);
    fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0);
    fmi2EnterInitializationMode(c);
    fmi2ExitInitializationMode(c);
    fmi2EventInfo info;
    fmi2NewDiscreteStates(c, &info);
    fmi2EnterContinuousTimeMode(c);
    t = 0;
    int events = 0;
    for (int i = 0; i < 300 && !info.terminateSimulation; i++) {
        fmi2Boolean enter = fmi2False, terminate = fmi2False;
        fmi2GetContinuousStates(c, x, nx);
        fmi2GetDerivatives(c, dx, nx);
        for (int k = 0; k < nx; k++) x[k] += 0.002 * dx[k];
        t += 0.002;
        fmi2SetTime(c, t);
        fmi2SetContinuousStates(c, x, nx);
        fmi2GetEventIndicators(c, g, nevent);
        fmi2CompletedIntegratorStep(c, fmi2True, &enter, &terminate);
        if (enter || (nevent > 0 && g[0] <= 0)) {
            events++;
            fmi2EnterEventMode(c);
            fmi2NewDiscreteStates(c, &info);
            fmi2EnterContinuousTimeMode(c);
        }
    }
    fmi2GetContinuousStates(c, x, nx);
    printf("me t %.17g\nme events %d\n", t, events);
    for (int k = 0; k < nx; k++) printf("me x%d %.17g\n", k, x[k]);
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    /* bad input: a negative mass; a step before initialisation */
    c = fmi2Instantiate("bad", fmi2CoSimulation, token, "", &cb, fmi2False, fmi2True);
    printf("bad set_m %d\n", (int)fmi2SetReal(c, &vr_m, 1, &minus_one));
    printf("bad step_before_init %d\n", (int)fmi2DoStep(c, 0.0, 0.01, fmi2True));
    printf("bad wrong_token %d\n", fmi2Instantiate("x", fmi2CoSimulation, "{nope}", "", &cb, fmi2False, fmi2True) == NULL);
    fmi2FreeInstance(c);
#else
    LOAD(fmi3InstantiateCoSimulation); LOAD(fmi3InstantiateModelExchange); LOAD(fmi3EnterInitializationMode);
    LOAD(fmi3ExitInitializationMode); LOAD(fmi3DoStep); LOAD(fmi3GetFloat64); LOAD(fmi3SetFloat64);
    LOAD(fmi3Terminate); LOAD(fmi3FreeInstance); LOAD(fmi3UpdateDiscreteStates); LOAD(fmi3EnterContinuousTimeMode);
    LOAD(fmi3EnterEventMode); LOAD(fmi3GetContinuousStates); LOAD(fmi3GetContinuousStateDerivatives);
    LOAD(fmi3SetTime); LOAD(fmi3SetContinuousStates); LOAD(fmi3GetEventIndicators);
    LOAD(fmi3CompletedIntegratorStep); LOAD(fmi3GetVersion);
    printf("getversion %s\n", fmi3GetVersion());
    fmi3Instance c = fmi3InstantiateCoSimulation("cs", token, "", fmi3False, fmi3True, fmi3False, fmi3False, NULL, 0,
                                                 NULL, logger, NULL);
    if (!c) { printf("instantiate failed\n"); return 1; }
    fmi3EnterInitializationMode(c, fmi3False, 0, 0, fmi3False, 0);
    fmi3ExitInitializationMode(c);
    double t = 0;
    fmi3Status st = fmi3OK;
    fmi3Boolean event, terminate = fmi3False, early;
    while (st == fmi3OK && !terminate && t < 2.0 - 1e-12) {
        double last;
        st = fmi3DoStep(c, t, 0.01, fmi3True, &event, &terminate, &early, &last);
        t = last;
    }
    printf("cs status %d\ncs terminate %d\ncs t %.17g\n", (int)st, (int)terminate, t);
    for (int i = 0; i < n_vrs; i++) {
        fmi3GetFloat64(c, &vrs[i], 1, &value, 1);
        printf("cs vr%u %.17g\n", vrs[i], value);
    }
    fmi3Terminate(c);
    fmi3FreeInstance(c);
    c = fmi3InstantiateModelExchange("me", token, "", fmi3False, fmi3True, NULL, logger);
    fmi3EnterInitializationMode(c, fmi3False, 0, 0, fmi3False, 0);
    fmi3ExitInitializationMode(c);
    fmi3Boolean a, b, stop = fmi3False, e, f;
    fmi3Float64 next;
    fmi3UpdateDiscreteStates(c, &a, &b, &stop, &e, &f, &next);
    fmi3EnterContinuousTimeMode(c);
    t = 0;
    int events = 0;
    for (int i = 0; i < 300 && !stop; i++) {
        fmi3Boolean enter = fmi3False, term = fmi3False;
        fmi3GetContinuousStates(c, x, nx);
        fmi3GetContinuousStateDerivatives(c, dx, nx);
        for (int k = 0; k < nx; k++) x[k] += 0.002 * dx[k];
        t += 0.002;
        fmi3SetTime(c, t);
        fmi3SetContinuousStates(c, x, nx);
        fmi3GetEventIndicators(c, g, nevent);
        fmi3CompletedIntegratorStep(c, fmi3True, &enter, &term);
        if (enter || (nevent > 0 && g[0] <= 0)) {
            events++;
            fmi3EnterEventMode(c);
            fmi3UpdateDiscreteStates(c, &a, &b, &stop, &e, &f, &next);
            fmi3EnterContinuousTimeMode(c);
        }
    }
    fmi3GetContinuousStates(c, x, nx);
    printf("me t %.17g\nme events %d\n", t, events);
    for (int k = 0; k < nx; k++) printf("me x%d %.17g\n", k, x[k]);
    fmi3Terminate(c);
    fmi3FreeInstance(c);
    c = fmi3InstantiateCoSimulation("bad", token, "", fmi3False, fmi3True, fmi3False, fmi3False, NULL, 0, NULL,
                                    logger, NULL);
    printf("bad set_m %d\n", (int)fmi3SetFloat64(c, &vr_m, 1, &minus_one, 1));
    double last;
    printf("bad step_before_init %d\n", (int)fmi3DoStep(c, 0.0, 0.01, fmi3True, &event, &terminate, &early, &last));
    printf("bad wrong_token %d\n", fmi3InstantiateModelExchange("x", "{nope}", "", fmi3False, fmi3True, NULL, logger) == NULL);
    fmi3FreeInstance(c);
#endif
    printf("done\n");
    return 0;
}
