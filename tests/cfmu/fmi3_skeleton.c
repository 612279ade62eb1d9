/* FMI 3.0 co-simulation skeleton for the test suite's small C FMUs (tests/cfmu); Float64 scalars only.
 *
 * Same model interface as fmi2_skeleton.c (N_REALS, START, model_init, model_outputs, model_step);
 * value references 1..N_REALS (0 is reserved for time in FMI 3.0 practice: VR k is r[k - 1]).
 */
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"

typedef struct {
    double r[N_REALS];
    double time;
} Instance;

const char* fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cats[]) {
    (void)c; (void)on; (void)n; (void)cats; return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources,
        fmi3Boolean visible, fmi3Boolean logging, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
        const fmi3ValueReference required[], size_t nRequired, fmi3InstanceEnvironment env,
        fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback update) {
    (void)name; (void)token; (void)resources; (void)visible; (void)logging; (void)eventModeUsed;
    (void)earlyReturnAllowed; (void)required; (void)nRequired; (void)env; (void)log; (void)update;
    Instance* inst = (Instance*)calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    memcpy(inst->r, START, sizeof(inst->r));
    return inst;
}
void fmi3FreeInstance(fmi3Instance c) { free(c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 t0,
                                       fmi3Boolean stopDef, fmi3Float64 t1) {
    (void)tolDef; (void)tol; (void)stopDef; (void)t1;
    ((Instance*)c)->time = t0; return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Instance* inst = (Instance*)c; model_init(inst->r); model_outputs(inst->r); return fmi3OK;
}
fmi3Status fmi3EnterStepMode(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) {
    Instance* inst = (Instance*)c; memcpy(inst->r, START, sizeof(inst->r)); return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    Instance* inst = (Instance*)c;
    if (nv != n) return fmi3Error;
    model_outputs(inst->r);
    for (size_t i = 0; i < n; i++) { if (vr[i] < 1 || vr[i] > N_REALS) return fmi3Error; v[i] = inst->r[vr[i] - 1]; }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    Instance* inst = (Instance*)c;
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) { if (vr[i] < 1 || vr[i] > N_REALS) return fmi3Error; inst->r[vr[i] - 1] = v[i]; }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation,
                      fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime) {
    (void)noSetPrior;
    Instance* inst = (Instance*)c;
    model_step(inst->r, t, h);
    inst->time = t + h;
    model_outputs(inst->r);
    *eventHandlingNeeded = fmi3False; *terminateSimulation = fmi3False; *earlyReturn = fmi3False;
    *lastSuccessfulTime = t + h;
    return fmi3OK;
}
