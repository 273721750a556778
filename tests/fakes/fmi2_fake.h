/* What the C test FMUs share (staircase_c, uniform_c, faulty_c): the instance's head, instantiation, and the
 * FMI 2.0 functions they all answer alike (the ones none supports return fmi2Error, the statuses none has
 * fmi2Discard). Each FMU's single source file includes it once and defines the rest; one whose variables are
 * all Real defines FAKE_ONLY_REAL before, for the get and set of the other types.
 */
#ifndef FMI2_FAKE_H
#define FMI2_FAKE_H

#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

/* The first member of every fake's instance: what fmi2FreeInstance and the logging need. */
typedef struct {
    const fmi2CallbackFunctions *functions;
    char *instanceName;
} FakeHead;

#define FAKE_LOG(head, status, ...) \
    (head)->functions->logger((head)->functions->componentEnvironment, (head)->instanceName, (status), "logAll", __VA_ARGS__)

/* A zeroed instance of `size` bytes whose first member is a FakeHead, or NULL: no logger, not co-simulation,
 * or another GUID than `expected` (said through the logger when there is one, if `say` is set). */
static inline void *fake_instantiate(size_t size, fmi2String name, fmi2Type type, fmi2String guid, const char *expected,
                                     const fmi2CallbackFunctions *functions, int say) {
    if (!functions || !functions->logger) return NULL;
    if (type != fmi2CoSimulation || !guid || strcmp(guid, expected) != 0) {
        if (say)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logAll",
                              "%s: expected co-simulation and GUID %s", name, expected);
        return NULL;
    }
    FakeHead *head = calloc(1, size);
    if (!head) return NULL;
    head->functions = functions;
    head->instanceName = strdup(name ? name : "");
    return head;
}

/* a step "at" a time: within half a step of it, so the time grid's rounding does not matter */
static inline int at_or_after(double t, double mark, double h) { return mark >= 0 && t >= mark - 0.5 * h; }

/* Get or set of a type the FMU has no variable of: fine for none, an error (logged) otherwise. */
static inline fmi2Status fake_none(fmi2Component c, size_t nvr, const char *type) {
    if (nvr == 0) return fmi2OK;
    FAKE_LOG((FakeHead *)c, fmi2Error, "%s: it has no %s variable", ((FakeHead *)c)->instanceName, type);
    return fmi2Error;
}

#ifdef FAKE_ONLY_REAL /* a fake whose variables are all Real: no get or set of another type */
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { (void)vr; (void)v; return fake_none(c, n, "Integer"); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { (void)vr; (void)v; return fake_none(c, n, "Boolean"); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { (void)vr; (void)v; return fake_none(c, n, "String"); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { (void)vr; (void)v; return fake_none(c, n, "Integer"); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { (void)vr; (void)v; return fake_none(c, n, "Boolean"); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { (void)vr; (void)v; return fake_none(c, n, "String"); }
#endif

/* -- common functions ------------------------------------------------------------------------------ */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

void fmi2FreeInstance(fmi2Component c) {
    FakeHead *head = c;
    if (!head) return;
    free(head->instanceName);
    free(head);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { (void)c; return fmi2Error; }

/* -- not supported --------------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { (void)c; (void)s; (void)n; return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { (void)c; (void)s; (void)b; (void)n; return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { (void)c; (void)b; (void)n; (void)s; return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
                                        size_t nz, const fmi2Real du[], fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz;
    return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)value;
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)value;
    return fmi2Error;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

/* -- statuses none of them has --------------------------------------------------------------------- */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

#endif
