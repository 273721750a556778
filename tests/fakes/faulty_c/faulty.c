/* An FMI 2.0 co-simulation FMU in C that fails on purpose, in the ways only native code can.
 *
 * y = its own time; u is an input it ignores. From the step that starts at (within half a step of) a
 * non-negative time parameter on:
 *   - hang_at:  doStep never returns (a busy loop without system calls: no signal reaches Python code);
 *   - crash_at: doStep writes through a null pointer (SIGSEGV);
 *   - error_at: doStep returns fmi2Error after logging why.
 * hang_in_init > 0: fmi2ExitInitializationMode never returns. Before hanging it logs one message with its
 * process id, so a test knows it is stuck, and where.
 */
#include <stdio.h>
#include <unistd.h>

#define FAKE_ONLY_REAL
#include "fmi2_fake.h"

#define MODEL_GUID "{5b0e8f0a-7d4c-4c1e-9a57-faulty000001}"
enum { VR_y, VR_u, VR_hang_at, VR_crash_at, VR_error_at, VR_hang_in_init, VR_COUNT };
static const double REAL_START[VR_COUNT] = {0.0, 0.0, -1.0, -1.0, -1.0, 0.0};

typedef struct {
    FakeHead head;
    double real[VR_COUNT];
} Instance;

#define LOG(inst, status, ...) FAKE_LOG(&(inst)->head, (status), __VA_ARGS__)

static void hang(Instance *inst, const char *where) {
    LOG(inst, fmi2Warning, "%s: hanging in %s at t = %g s (pid %d)", inst->head.instanceName, where, inst->real[VR_y], (int)getpid());
    for (volatile unsigned long spin = 0;; spin++) {
    }
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)resources; (void)visible; (void)loggingOn;
    Instance *inst = fake_instantiate(sizeof(Instance), instanceName, fmuType, guid, MODEL_GUID, functions, 0);
    if (!inst) return NULL;
    memcpy(inst->real, REAL_START, sizeof inst->real);
    return inst;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real startTime,
                               fmi2Boolean stopDefined, fmi2Real stopTime) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stopTime;
    ((Instance *)c)->real[VR_y] = startTime;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = c;
    if (inst->real[VR_hang_in_init] > 0) hang(inst, "fmi2ExitInitializationMode");
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *inst = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= VR_COUNT) return fmi2Error;
        value[i] = inst->real[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *inst = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= VR_COUNT || vr[i] == VR_y) return fmi2Error;
        inst->real[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior) {
    Instance *inst = c;
    (void)noPrior;
    if (at_or_after(t, inst->real[VR_hang_at], h)) hang(inst, "fmi2DoStep");
    if (at_or_after(t, inst->real[VR_crash_at], h)) {
        volatile int *nowhere = NULL;
        *nowhere = 1;
    }
    if (at_or_after(t, inst->real[VR_error_at], h)) {
        LOG(inst, fmi2Error, "%s: deliberate error at t = %g s", inst->head.instanceName, t);
        return fmi2Error;
    }
    inst->real[VR_y] = t + h;
    return fmi2OK;
}

/* -- statuses: none (it never ends the simulation itself) ------------------------------------------- */
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) { (void)s; (void)v; (void)c; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { (void)s; (void)v; (void)c; return fmi2Discard; }
