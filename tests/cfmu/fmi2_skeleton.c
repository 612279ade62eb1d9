/* FMI 2.0 co-simulation skeleton for the test suite's small C FMUs (tests/cfmu).
 *
 * A model file #includes this after defining:
 *   N_REALS                       number of Real variables (value references 0..N_REALS-1)
 *   static const double START[]   their start values
 *   static void model_init(double *r)                 after initialization (derived values)
 *   static void model_outputs(double *r)              outputs from states and inputs (feedthrough)
 *   static void model_step(double *r, double t, double h)  advance the states over [t, t+h]
 * Every other FMI 2.0 function is a stub in a generated file (see tests/cfmu/__init__.py).
 */
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

typedef struct {
    double r[N_REALS];
    double time;
    fmi2CallbackFunctions cb;
    char name[128];
} Instance;

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)c; (void)on; (void)n; (void)cats; return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions* cb, fmi2Boolean visible, fmi2Boolean logging) {
    (void)resources; (void)visible; (void)logging; (void)guid;
    if (type != fmi2CoSimulation) return NULL;
    Instance* inst = (Instance*)calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    memcpy(inst->r, START, sizeof(inst->r));
    inst->cb = *cb;
    strncpy(inst->name, name ? name : "", sizeof(inst->name) - 1);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDef, fmi2Real t1) {
    (void)tolDef; (void)tol; (void)stopDef; (void)t1;
    ((Instance*)c)->time = t0; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance* inst = (Instance*)c; model_init(inst->r); model_outputs(inst->r); return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    Instance* inst = (Instance*)c; memcpy(inst->r, START, sizeof(inst->r)); return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Instance* inst = (Instance*)c;
    model_outputs(inst->r);
    for (size_t i = 0; i < n; i++) { if (vr[i] >= N_REALS) return fmi2Error; v[i] = inst->r[vr[i]]; }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Instance* inst = (Instance*)c;
    for (size_t i = 0; i < n; i++) { if (vr[i] >= N_REALS) return fmi2Error; inst->r[vr[i]] = v[i]; }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    Instance* inst = (Instance*)c;
    model_step(inst->r, t, h);
    inst->time = t + h;
    model_outputs(inst->r);
    return fmi2OK;
}
