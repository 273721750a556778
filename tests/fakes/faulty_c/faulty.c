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
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2Functions.h"

#define MODEL_GUID "{5b0e8f0a-7d4c-4c1e-9a57-faulty000001}"
enum { VR_y, VR_u, VR_hang_at, VR_crash_at, VR_error_at, VR_hang_in_init, VR_COUNT };
static const double REAL_START[VR_COUNT] = {0.0, 0.0, -1.0, -1.0, -1.0, 0.0};

typedef struct {
    const fmi2CallbackFunctions *functions;
    char *instanceName;
    double real[VR_COUNT];
} Instance;

#define LOG(inst, status, ...) \
    (inst)->functions->logger((inst)->functions->componentEnvironment, (inst)->instanceName, (status), "logAll", __VA_ARGS__)

static int at_or_after(double t, double mark, double h) { return mark >= 0 && t >= mark - 0.5 * h; }

static void hang(Instance *inst, const char *where) {
    LOG(inst, fmi2Warning, "%s: hanging in %s at t = %g s (pid %d)", inst->instanceName, where, inst->real[VR_y], (int)getpid());
    for (volatile unsigned long spin = 0;; spin++) {
    }
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)resources; (void)visible; (void)loggingOn;
    if (!functions || !functions->logger || fmuType != fmi2CoSimulation || !guid || strcmp(guid, MODEL_GUID) != 0)
        return NULL;
    Instance *inst = calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    inst->functions = functions;
    inst->instanceName = strdup(instanceName ? instanceName : "");
    memcpy(inst->real, REAL_START, sizeof inst->real);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = c;
    if (!inst) return;
    free(inst->instanceName);
    free(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real startTime,
                               fmi2Boolean stopDefined, fmi2Real stopTime) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stopTime;
    ((Instance *)c)->real[VR_y] = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = c;
    if (inst->real[VR_hang_in_init] > 0) hang(inst, "fmi2ExitInitializationMode");
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { (void)c; return fmi2Error; }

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
        LOG(inst, fmi2Error, "%s: deliberate error at t = %g s", inst->instanceName, t);
        return fmi2Error;
    }
    inst->real[VR_y] = t + h;
    return fmi2OK;
}

/* -- not supported --------------------------------------------------------------------------------- */
#define UNSUPPORTED(...) { (void)c; return fmi2Error; }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { (void)vr; (void)n; (void)v; UNSUPPORTED() }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { (void)vr; (void)n; (void)v; UNSUPPORTED() }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { (void)vr; (void)n; (void)v; UNSUPPORTED() }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { (void)vr; (void)v; if (n == 0) return fmi2OK; UNSUPPORTED() }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { (void)vr; (void)v; if (n == 0) return fmi2OK; UNSUPPORTED() }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { (void)vr; (void)v; if (n == 0) return fmi2OK; UNSUPPORTED() }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; UNSUPPORTED() }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; UNSUPPORTED() }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; UNSUPPORTED() }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { (void)s; (void)n; UNSUPPORTED() }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { (void)s; (void)b; (void)n; UNSUPPORTED() }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { (void)b; (void)n; (void)s; UNSUPPORTED() }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
                                        size_t nz, const fmi2Real du[], fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz; UNSUPPORTED()
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]) {
    (void)vr; (void)n; (void)o; (void)v; UNSUPPORTED()
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]) {
    (void)vr; (void)n; (void)o; (void)v; UNSUPPORTED()
}
fmi2Status fmi2CancelStep(fmi2Component c) { UNSUPPORTED() }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { (void)s; (void)v; (void)c; return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) { (void)s; (void)v; (void)c; return fmi2Discard; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { (void)s; (void)v; (void)c; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { (void)s; (void)v; (void)c; return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { (void)s; (void)v; (void)c; return fmi2Discard; }
