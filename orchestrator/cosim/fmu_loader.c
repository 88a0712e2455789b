/* Native loader of a stretcher-fmi FMU (binaries/linux64/<modelIdentifier>.so).

Compiled by `stretcher-fmi build` (orchestrator/cosim/native_loader.py) together with
fmu_python.c; sfmi_loader_config.h holds the Python minor versions served and the path of the
interpreter that built the FMU. pythonfmu 0.7's own binary sits next to it as
libpythonfmu-export.so and does the FMI work. This file only makes that binary usable from
any FMI 2.0 host, Python or not, on any machine with a suitable Python (docs/design.md §8):

- libpython and the interpreter: pythonfmu's binary does not link libpython (undefined
  symbol _Py_NoneStruct in a non-Python host), and Py_Initialize takes its home from the
  first `python3` on PATH and ends the host process when that fails. If the process has no
  Python yet, fmu_python.c finds one (STRETCHER_FMI_PYTHON, the building interpreter, PATH),
  loads its libpython RTLD_GLOBAL before pythonfmu's binary and starts it; in a Python host
  the running interpreter serves. A failure is logged through the host's logger and
  fmi2Instantiate returns NULL. It is never finalised (as in a Python host, where pythonfmu
  does not finalise either).
- resource URI: pythonfmu strips "file://" and nothing else, then crashes on any other legal
  form; here file:///p, file://localhost/p, file:/p and a plain absolute path become /p
  (percent-decoded); anything else is refused with a message.
- exit: pythonfmu 0.7 releases its interpreter guard (a static std::shared_ptr) twice at
  process exit, first by its static destructor, then by its ELF destructor, which writes into
  freed heap (`free(): corrupted unsorted chunks`, rc 134). An atexit handler registered
  after pythonfmu's binary is loaded runs before both and releases the guard once through
  pythonfmu's own finalizePythonInterpreter, so both later releases find it empty.
Every other FMI function is forwarded unchanged.
*/
#define _GNU_SOURCE
#include <ctype.h>
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2Functions.h"
#include "fmu_loader.h"
#include "sfmi_loader_config.h"

#define F(name) static name##TYPE* real_##name;
#define FMI2_FORWARDED                                                                    \
    F(fmi2SetDebugLogging) F(fmi2Instantiate) F(fmi2FreeInstance) F(fmi2SetupExperiment)   \
    F(fmi2EnterInitializationMode) F(fmi2ExitInitializationMode) F(fmi2Terminate)          \
    F(fmi2Reset) F(fmi2GetReal) F(fmi2GetInteger) F(fmi2GetBoolean) F(fmi2GetString)       \
    F(fmi2SetReal) F(fmi2SetInteger) F(fmi2SetBoolean) F(fmi2SetString)                    \
    F(fmi2GetFMUstate) F(fmi2SetFMUstate) F(fmi2FreeFMUstate)                              \
    F(fmi2SerializedFMUstateSize) F(fmi2SerializeFMUstate) F(fmi2DeSerializeFMUstate)      \
    F(fmi2GetDirectionalDerivative) F(fmi2SetRealInputDerivatives)                         \
    F(fmi2GetRealOutputDerivatives) F(fmi2DoStep) F(fmi2CancelStep) F(fmi2GetStatus)       \
    F(fmi2GetRealStatus) F(fmi2GetIntegerStatus) F(fmi2GetBooleanStatus)                   \
    F(fmi2GetStringStatus)
FMI2_FORWARDED
#undef F

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
static int loaded;  /* 0 not yet, 1 ready, -1 failed (never retried: Python may be half up) */
static void (*finalize_guard)(void);

void sfmi_log(const fmi2CallbackFunctions* cb, fmi2String instance, fmi2Status status,
              const char* fmt, ...)
{
    char msg[4096];
    va_list args;
    va_start(args, fmt);
    vsnprintf(msg, sizeof msg, fmt, args);
    va_end(args);
    const char* category = status == fmi2OK ? "logAll" : "logStatusError";
    if (cb && cb->logger)
        cb->logger(cb->componentEnvironment, instance ? instance : "", status, category, "%s", msg);
    else
        fprintf(stderr, "%s: %s\n", instance ? instance : "FMU", msg);
}

static void release_guard_at_exit(void)
{
    if (finalize_guard) finalize_guard();
}

/* The folder of this library (binaries/linux64), for pythonfmu's binary beside it. */
static int own_folder(char* out, size_t size)
{
    Dl_info info;
    if (!dladdr((void*)&own_folder, &info) || !info.dli_fname) return 0;
    char* real = realpath(info.dli_fname, NULL);
    if (!real) return 0;
    char* slash = strrchr(real, '/');
    int ok = slash && (size_t)(slash - real) < size;
    if (ok) {
        memcpy(out, real, (size_t)(slash - real));
        out[slash - real] = '\0';
    }
    free(real);
    return ok;
}

static int load_pythonfmu(const fmi2CallbackFunctions* cb, fmi2String instance)
{
    char path[4096];
    if (!own_folder(path, sizeof path - sizeof SFMI_PYTHONFMU_LIB - 1)) {
        sfmi_log(cb, instance, fmi2Error, "cannot find the folder of the FMU binary");
        return 0;
    }
    strcat(path, "/" SFMI_PYTHONFMU_LIB);
    void* lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        sfmi_log(cb, instance, fmi2Error, "cannot load %s: %s", path, dlerror());
        return 0;
    }
#define F(name)                                                                         \
    real_##name = (name##TYPE*)dlsym(lib, #name);                                       \
    if (!real_##name) { sfmi_log(cb, instance, fmi2Error, "%s has no %s", path, #name); return 0; }
    FMI2_FORWARDED
#undef F
    finalize_guard = (void (*)(void))dlsym(lib, "finalizePythonInterpreter");
    atexit(release_guard_at_exit);  /* after pythonfmu's static destructor: runs before it */
    return 1;
}

/* file:///p, file://localhost/p, file:/p or /p -> /p, percent-decoded; 0 if not local. */
static int resource_path(const char* uri, char* out, size_t size)
{
    const char* p = uri;
    if (strncmp(p, "file:", 5) == 0) {
        p += 5;
        if (strncmp(p, "//", 2) == 0) {
            p += 2;
            if (strncmp(p, "localhost/", 10) == 0) p += 9;
            else if (*p != '/') return 0;  /* file://otherhost/... */
        }
    }
    if (*p != '/') return 0;
    size_t k = 0;
    for (; *p && k + 1 < size; p++) {
        if (p[0] == '%' && isxdigit((unsigned char)p[1]) && isxdigit((unsigned char)p[2])) {
            char hex[3] = {p[1], p[2], '\0'};
            out[k++] = (char)strtol(hex, NULL, 16);
            p += 2;
        } else {
            out[k++] = *p;
        }
    }
    out[k] = '\0';
    return *p == '\0';
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions* functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    char path[4096], probe[4096 + 32];
    if (!fmuResourceLocation || !resource_path(fmuResourceLocation, path, sizeof path)) {
        sfmi_log(functions, instanceName, fmi2Error, "fmi2Instantiate: resource location '%s' is not a local "
              "file URI (file:///abs/path)", fmuResourceLocation ? fmuResourceLocation : "(null)");
        return NULL;
    }
    snprintf(probe, sizeof probe, "%s/slavemodule.txt", path);
    if (access(probe, R_OK) != 0) {
        sfmi_log(functions, instanceName, fmi2Error, "fmi2Instantiate: %s is not this FMU's resources folder "
              "(no slavemodule.txt)", path);
        return NULL;
    }
    pthread_mutex_lock(&load_lock);
    int first = !loaded;
    if (first)
        loaded = sfmi_start_python(functions, instanceName, loggingOn) && load_pythonfmu(functions, instanceName) ? 1 : -1;
    int ok = loaded == 1;
    pthread_mutex_unlock(&load_lock);
    if (!ok) {
        if (!first) sfmi_log(functions, instanceName, fmi2Error, "fmi2Instantiate: Python could not be started "
                          "earlier in this process (see the first message)");
        return NULL;
    }
    return real_fmi2Instantiate(instanceName, fmuType, fmuGUID, path, functions, visible, loggingOn);
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

/* Forwarders: a component exists only after a successful fmi2Instantiate, so real_* are set. */
void fmi2FreeInstance(fmi2Component c) { if (real_fmi2FreeInstance) real_fmi2FreeInstance(c); }
#define FWD(name, params, args) \
    fmi2Status name params { return real_##name ? real_##name args : fmi2Error; }
FWD(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]), (c, on, n, cat))
FWD(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1), (c, td, tol, t0, sd, t1))
FWD(fmi2EnterInitializationMode, (fmi2Component c), (c))
FWD(fmi2ExitInitializationMode, (fmi2Component c), (c))
FWD(fmi2Terminate, (fmi2Component c), (c))
FWD(fmi2Reset, (fmi2Component c), (c))
FWD(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]), (c, vr, n, v))
FWD(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (c, vr, n, v))
FWD(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (c, vr, n, v))
FWD(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (c, vr, n, v))
FWD(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]), (c, vr, n, v))
FWD(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (c, vr, n, v))
FWD(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (c, vr, n, v))
FWD(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), (c, vr, n, v))
FWD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate* s), (c, s))
FWD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))
FWD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate* s), (c, s))
FWD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t* n), (c, s, n))
FWD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n), (c, s, b, n))
FWD(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate* s), (c, b, n, s))
FWD(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]), (c, u, nu, z, nz, dv, dz))
FWD(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]), (c, vr, n, o, v))
FWD(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]), (c, vr, n, o, v))
FWD(fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean discard), (c, t, h, discard))
FWD(fmi2CancelStep, (fmi2Component c), (c))
FWD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status* v), (c, k, v))
FWD(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real* v), (c, k, v))
FWD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer* v), (c, k, v))
FWD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean* v), (c, k, v))
FWD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String* v), (c, k, v))
#undef FWD
