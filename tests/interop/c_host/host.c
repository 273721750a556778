/* A minimal FMI 2.0 co-simulation host in plain C, as a C/C++ tool loads an FMU: dlopen the binary,
 * instantiate with the extracted resources folder, step with constant inputs, print the outputs.
 *
 * usage: host [-p LIBPYTHON] BINARY RESOURCE_URI GUID STEPS STEP_SIZE NIN (VR VALUE)*NIN NOUT VR*NOUT
 *   -p LIBPYTHON  dlopen this library with RTLD_GLOBAL before the FMU (what LD_PRELOAD does)
 * Prints one line per communication point (t0 and after every step): the time, then the outputs, as %.17g
 * (which reads back bit for bit). Exit status: 0 ok, 2 usage, 3 dlopen/dlsym failed, 4 fmi2Instantiate
 * returned NULL, 5 a call returned a status other than fmi2OK.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <unistd.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list args;
    (void)env;
    fprintf(stderr, "%s [%d] %s: ", instance ? instance : "?", (int)status, category ? category : "");
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static void *symbol(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "dlsym %s: %s\n", name, dlerror());
        exit(3);
    }
    return f;
}

#define CHECK(call)                                                         \
    do {                                                                    \
        fmi2Status s_ = (call);                                             \
        if (s_ != fmi2OK) {                                                 \
            fprintf(stderr, "%s returned status %d\n", #call, (int)s_);     \
            return 5;                                                       \
        }                                                                   \
    } while (0)

int main(int argc, char **argv) {
    int a = 1;
    if (argc > 2 && strcmp(argv[1], "-p") == 0) {
        if (!dlopen(argv[2], RTLD_NOW | RTLD_GLOBAL)) {
            fprintf(stderr, "dlopen %s: %s\n", argv[2], dlerror());
            return 3;
        }
        a = 3;
    }
    if (argc - a < 6) {
        fprintf(stderr, "usage: %s [-p LIBPYTHON] BINARY RESOURCE_URI GUID STEPS STEP_SIZE NIN (VR VALUE)* NOUT VR*\n",
                argv[0]);
        return 2;
    }
    const char *binary = argv[a], *resources = argv[a + 1], *guid = argv[a + 2];
    int steps = atoi(argv[a + 3]);
    double h = atof(argv[a + 4]);
    int nin = atoi(argv[a + 5]), k = a + 6;
    if (argc < k + 2 * nin + 1) return 2;
    fmi2ValueReference *vin = calloc(nin + 1, sizeof *vin);
    fmi2Real *uin = calloc(nin + 1, sizeof *uin);
    for (int i = 0; i < nin; i++, k += 2) {
        vin[i] = (fmi2ValueReference)strtoul(argv[k], NULL, 10);
        uin[i] = atof(argv[k + 1]);
    }
    int nout = atoi(argv[k++]);
    if (argc < k + nout) return 2;
    fmi2ValueReference *vout = calloc(nout + 1, sizeof *vout);
    fmi2Real *y = calloc(nout + 1, sizeof *y);
    for (int i = 0; i < nout; i++) vout[i] = (fmi2ValueReference)strtoul(argv[k + i], NULL, 10);

    void *lib = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen %s: %s\n", binary, dlerror());
        return 3;
    }
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)symbol(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)symbol(lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter = (fmi2EnterInitializationModeTYPE *)symbol(lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_init = (fmi2ExitInitializationModeTYPE *)symbol(lib, "fmi2ExitInitializationMode");
    fmi2SetRealTYPE *set_real = (fmi2SetRealTYPE *)symbol(lib, "fmi2SetReal");
    fmi2GetRealTYPE *get_real = (fmi2GetRealTYPE *)symbol(lib, "fmi2GetReal");
    fmi2DoStepTYPE *do_step = (fmi2DoStepTYPE *)symbol(lib, "fmi2DoStep");
    fmi2TerminateTYPE *terminate = (fmi2TerminateTYPE *)symbol(lib, "fmi2Terminate");
    fmi2FreeInstanceTYPE *free_instance = (fmi2FreeInstanceTYPE *)symbol(lib, "fmi2FreeInstance");

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("host", fmi2CoSimulation, guid, resources, &callbacks, fmi2False, fmi2True);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate returned NULL\n");
        return 4;
    }
    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    if (nin) CHECK(set_real(c, vin, nin, uin));
    CHECK(enter(c));
    CHECK(exit_init(c));
    for (int n = 0; n <= steps; n++) {
        double t = n * h; /* t0 + n h, never accumulated */
        if (n > 0) {
            if (nin) CHECK(set_real(c, vin, nin, uin));
            CHECK(do_step(c, (n - 1) * h, h, fmi2True));
        }
        if (nout) CHECK(get_real(c, vout, nout, y));
        printf("%.17g", t);
        for (int i = 0; i < nout; i++) printf(",%.17g", y[i]);
        printf("\n");
    }
    CHECK(terminate(c));
    free_instance(c);
    /* End without the C library's exit handlers: at a normal exit the embedded interpreter is still alive,
       and the destructor of numpy's bundled libgfortran aborts the process with "free(): corrupted unsorted
       chunks" (measured: 30 of 30 runs from a plain shell, and now and then under pytest), after every FMI
       call has returned. docs/interop.md. */
    fflush(stdout);
    fflush(stderr);
    _exit(0);
}
