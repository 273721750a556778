/* A staircase that ends the simulation itself: an FMI 2.0 co-simulation FMU in C (test fake).
 *
 * level = 1 at the start time t0 and one more at every t0 + k period (k = 1, 2, ...); clock = the FMU's own
 * time. A communication step is integrated up to its end, event by event. The event at which level reaches
 * end_level ends the simulation there: doStep stops at that event time, returns fmi2Discard, and then
 * fmi2GetBooleanStatus(fmi2Terminated) is true and fmi2GetRealStatus(fmi2LastSuccessfulTime) is that time, at
 * which the outputs stay readable. With the defaults that is t = 9 s at level 10.
 *
 * The event times are counted (t0 + k period), never accumulated; the FMU's time at the end of a step is the
 * t + h the host passed, so `clock` shows the host's communication points as it computed them.
 */
#include <math.h>
#include <float.h>

#define FAKE_ONLY_REAL
#include "fmi2_fake.h"

#define MODEL_GUID "{0c6f7d52-3b7e-4b8e-9d0b-5a1cca5e0001}"
enum { VR_level, VR_clock, VR_period, VR_end_level, VR_COUNT };
static const double REAL_START[VR_COUNT] = {1.0, 0.0, 1.0, 10.0};

typedef struct {
    FakeHead head;
    double real[VR_COUNT];
    double t0;
    long events;    /* steps of the staircase so far */
    int terminated;
} Instance;

#define LOG(inst, status, ...) FAKE_LOG(&(inst)->head, (status), __VA_ARGS__)

static double next_event(const Instance *inst) { return inst->t0 + (double)(inst->events + 1) * inst->real[VR_period]; }

/* -- common functions ------------------------------------------------------------------------------ */
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)resources; (void)visible; (void)loggingOn;
    Instance *inst = fake_instantiate(sizeof(Instance), name, type, guid, MODEL_GUID, functions, 0);
    if (!inst) return NULL;
    memcpy(inst->real, REAL_START, sizeof inst->real);
    return inst;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    Instance *inst = c;
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    inst->t0 = start;
    inst->real[VR_clock] = start;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = c;
    if (!(inst->real[VR_period] > 0)) {
        LOG(inst, fmi2Error, "%s: period: expected > 0 s, got %g", inst->head.instanceName, inst->real[VR_period]);
        return fmi2Error;
    }
    return fmi2OK;
}

/* -- values ---------------------------------------------------------------------------------------- */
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
        if (vr[i] != VR_period && vr[i] != VR_end_level) {
            LOG(inst, fmi2Error, "%s: value reference %u cannot be set", inst->head.instanceName, vr[i]);
            return fmi2Error;
        }
        inst->real[vr[i]] = value[i];
    }
    return fmi2OK;
}

/* -- stepping -------------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *inst = c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst->terminated) {
        LOG(inst, fmi2Error, "%s: step from t = %g s refused: the simulation has ended", inst->head.instanceName, t);
        return fmi2Error;
    }
    const double end = t + h;
    const double eps = (1.0 + fabs(end)) * DBL_EPSILON * 8;  /* an event at the step's end is in the step */
    while (next_event(inst) <= end + eps) {
        inst->real[VR_clock] = next_event(inst);
        inst->events++;
        inst->real[VR_level] += 1.0;
        if (inst->real[VR_level] >= inst->real[VR_end_level]) {
            inst->terminated = 1;
            LOG(inst, fmi2OK, "%s: level %g reached at t = %g s: the simulation ends", inst->head.instanceName,
                inst->real[VR_level], inst->real[VR_clock]);
            return fmi2Discard;
        }
    }
    inst->real[VR_clock] = end;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = ((Instance *)c)->real[VR_clock];
    return fmi2OK;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (s != fmi2Terminated) return fmi2Discard;
    *value = ((Instance *)c)->terminated ? fmi2True : fmi2False;
    return fmi2OK;
}
