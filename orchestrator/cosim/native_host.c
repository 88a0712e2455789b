/* A minimal native FMI 2.0 co-simulation host (`stretcher-fmi build --check-host`, tests),
   compiled by orchestrator/cosim/native_loader.py with the machine's C compiler.

   native_host BINARY GUID RESOURCE_URI STEPS STEP_SIZE [VR | VR=VALUE | iVR=VALUE ...]

dlopen()s the FMU binary, fmi2Instantiate with the given resource URI, setup, enter
initialisation mode, sets each VR=VALUE (fmi2SetReal; iVR=VALUE: fmi2SetInteger; every other
variable keeps its start value), exit initialisation mode (logging on), STEPS
fmi2DoStep, then prints one line "vr=value" per value reference asked for, fmi2Terminate,
fmi2FreeInstance and a normal exit (return from main, so atexit handlers and library
destructors run as in any host). Messages the FMU logs go to stderr. Exit 0 only if every
call returned fmi2OK.
*/
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list args;
    (void)env;
    va_start(args, message);
    fprintf(stderr, "[%s status=%d %s] ", instance ? instance : "?", (int)status,
            category ? category : "");
    vfprintf(stderr, message ? message : "", args);
    fputc('\n', stderr);
    va_end(args);
}

#define LOAD(name)                                                                    \
    name##TYPE* name = (name##TYPE*)dlsym(lib, #name);                                \
    if (!name) { fprintf(stderr, "dlsym %s: %s\n", #name, dlerror()); return 3; }

#define CHECK(call)                                                                   \
    if ((call) != fmi2OK) { fprintf(stderr, "%s failed\n", #call); return 4; }

int main(int argc, char** argv)
{
    if (argc < 6) {
        fprintf(stderr, "usage: %s BINARY GUID RESOURCE_URI STEPS STEP_SIZE [VR ...]\n", argv[0]);
        return 2;
    }
    void* lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 3; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2DoStep) LOAD(fmi2GetReal)
    LOAD(fmi2Terminate) LOAD(fmi2FreeInstance) LOAD(fmi2SetReal) LOAD(fmi2SetInteger)

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("native", fmi2CoSimulation, argv[2], argv[3], &cb,
                                      fmi2False, fmi2True);
    if (!c) { fprintf(stderr, "fmi2Instantiate returned NULL\n"); return 5; }
    int steps = atoi(argv[4]);
    double h = atof(argv[5]);
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0))
    CHECK(fmi2EnterInitializationMode(c))
    for (int i = 6; i < argc; i++) {
        char* eq = strchr(argv[i], '=');
        if (!eq) continue;
        int integer = argv[i][0] == 'i';
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[i] + integer, NULL, 10);
        if (integer) {
            fmi2Integer value = atoi(eq + 1);
            CHECK(fmi2SetInteger(c, &vr, 1, &value))
        } else {
            fmi2Real value = atof(eq + 1);
            CHECK(fmi2SetReal(c, &vr, 1, &value))
        }
    }
    CHECK(fmi2ExitInitializationMode(c))
    for (int k = 0; k < steps; k++)
        CHECK(fmi2DoStep(c, k * h, h, fmi2True))
    for (int i = 6; i < argc; i++) {
        if (strchr(argv[i], '=')) continue;
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[i], NULL, 10);
        fmi2Real value;
        CHECK(fmi2GetReal(c, &vr, 1, &value))
        printf("%u=%.17g\n", vr, value);
    }
    CHECK(fmi2Terminate(c))
    fmi2FreeInstance(c);
    fflush(stdout);
    return 0;
}
