/* Finding and starting a Python for a stretcher-fmi FMU in a native host (part of the loader,
compiled with fmu_loader.c by orchestrator/cosim/native_loader.py; docs/design.md §8).

The interpreter is searched in this order; the first suitable one is taken:
  1. STRETCHER_FMI_PYTHON: a python executable, or the folder of an installation or venv
     (then its bin/python3). When set, it is the only candidate: a wrong one is reported,
     never silently replaced by another.
  2. the interpreter that built the FMU (recorded path), if it still exists;
  3. python3, then python3.13 ... python3.10, each looked up through PATH in order.
Suitable = a CPython whose minor version this FMU serves (SFMI_PY_SERVED; not a free-threaded
"3.13t" build, whose object header differs, nor another implementation), a shared build
(its libpython file exists) and numpy importable. Each candidate is asked once, by running
it (`-E -c`, no PYTHON* variables, the working folder not on sys.path): it prints its
version, libpython, home (sys.base_prefix) and the folder numpy would be imported from
(importlib's find_spec: found, not imported, since the import costs 0.1-0.3 s and happens in
the started interpreter anyway). Running it is the one way that is right for venvs, conda,
distribution layouts and user site-packages alike; it costs one child process per candidate
(about 0.1 s), once per host process. A numpy that is found but does not import is reported
after the start (no other candidate is tried then: one process holds one interpreter).

The chosen libpython is loaded RTLD_GLOBAL and started with PYTHONHOME = its home, PYTHONPATH
= the numpy folder and PYTHONDONTWRITEBYTECODE = 1 set for the start only (the host's own
values are put back afterwards, as are the host's handlers of SIGINT, SIGPIPE and SIGXFSZ).
No Python header is used: PyConfig's layout differs between minor versions, so the config is
an opaque buffer initialised by that libpython itself and filled from those variables. Then
numpy is imported once in the started interpreter. Every failure is one message through the
host's logger naming what to install, and the caller returns NULL from fmi2Instantiate.
*/
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "fmu_loader.h"
#include "sfmi_loader_config.h"

extern char** environ;

typedef struct { int type; const char* func; const char* err_msg; int exitcode; } Status;
typedef struct { char exe[1024], version[16], libpython[1024], home[2048], numpy[1024]; } Candidate;

#define INSTALL "install CPython " SFMI_PY_SERVED_TEXT " (a shared build) with numpy and put it first on " \
                "PATH, or name its python in STRETCHER_FMI_PYTHON"

static const char PROBE[] =
    "import os, sys\n"
    "sys.path = [p for p in sys.path if p and os.path.abspath(p) != os.getcwd()]\n"
    "import sysconfig\n"
    "impl = getattr(getattr(sys, 'implementation', None), 'name', 'cpython')\n"
    "v = '%d.%d' % sys.version_info[:2] + ('t' if sysconfig.get_config_var('Py_GIL_DISABLED') else '')\n"
    "sys.stdout.write((v if impl == 'cpython' else impl + ' ' + v) + '\\n'); sys.stdout.flush()\n"
    "lib = os.path.join(sysconfig.get_config_var('LIBDIR') or '', sysconfig.get_config_var('INSTSONAME') or '')\n"
    "print(lib if sysconfig.get_config_var('Py_ENABLE_SHARED') and os.path.isfile(lib) else '')\n"
    "print(sys.base_prefix if sys.base_prefix == sys.base_exec_prefix else sys.base_prefix + ':' + sys.base_exec_prefix)\n"
    "import importlib.util\n"
    "spec = importlib.util.find_spec('numpy')\n"
    "print(os.path.dirname(os.path.dirname(os.path.abspath(spec.origin))) if spec and spec.origin else '')\n"
    "print('found' if spec and spec.origin else \"No module named 'numpy'\")\n";

static int served(const char* version)
{
    char list[] = SFMI_PY_SERVED, *rest;
    for (char* v = strtok_r(list, " ", &rest); v; v = strtok_r(NULL, " ", &rest))
        if (strcmp(v, version) == 0) return 1;
    return 0;
}

static int is_executable(const char* path)
{
    struct stat st;
    return stat(path, &st) == 0 && S_ISREG(st.st_mode) && access(path, X_OK) == 0;
}

/* Run the probe; fill c, or write why not into why. 1 = suitable. */
static int probe(Candidate* c, char* why, size_t size)
{
    int fd[2];
    if (pipe(fd) != 0) { snprintf(why, size, "%s: cannot run (%s)", c->exe, strerror(errno)); return 0; }
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, fd[1], 1);
    posix_spawn_file_actions_addclose(&fa, fd[0]);
    posix_spawn_file_actions_addopen(&fa, 2, "/dev/null", O_WRONLY, 0);
    char* argv[] = {c->exe, "-E", "-c", (char*)PROBE, NULL};
    pid_t pid;
    int rc = posix_spawn(&pid, c->exe, &fa, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    close(fd[1]);
    if (rc != 0) {
        close(fd[0]);
        snprintf(why, size, "%s: cannot run (%s)", c->exe, strerror(rc));
        return 0;
    }
    char out[8192];
    size_t n = 0;
    struct timespec t0, t;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (;;) {
        clock_gettime(CLOCK_MONOTONIC, &t);
        int left = 30000 - (int)((t.tv_sec - t0.tv_sec) * 1000 + (t.tv_nsec - t0.tv_nsec) / 1000000);
        struct pollfd p = {fd[0], POLLIN, 0};
        if (left <= 0 || poll(&p, 1, left) <= 0) { kill(pid, SIGKILL); break; }
        ssize_t got = read(fd[0], out + n, sizeof out - 1 - n);
        if (got <= 0) break;
        n += (size_t)got;
    }
    out[n] = '\0';
    close(fd[0]);
    waitpid(pid, NULL, 0);  /* ECHILD if the host ignores SIGCHLD: the output decides */
    char* field[6] = {0};
    char* s = out;
    for (int i = 0; i < 6 && s && *s; i++) {
        char* nl = strchr(s, '\n');
        if (!nl) break;
        *nl = '\0';
        field[i] = s;
        s = nl + 1;
    }
    if (!field[0]) { snprintf(why, size, "%s: not a working Python", c->exe); return 0; }
    snprintf(c->version, sizeof c->version, "%s", field[0]);
    if (!served(c->version)) {
        snprintf(why, size, "%s: Python %s (this FMU serves " SFMI_PY_SERVED_TEXT ")", c->exe, c->version);
        return 0;
    }
    if (!field[4]) { snprintf(why, size, "%s: Python %s did not answer", c->exe, c->version); return 0; }
    if (!field[1][0]) {
        snprintf(why, size, "%s: Python %s is not a shared build (no libpython%s.so)", c->exe, c->version, c->version);
        return 0;
    }
    if (!field[3][0]) {
        snprintf(why, size, "%s: Python %s has no numpy", c->exe, c->version);
        return 0;
    }
    snprintf(c->libpython, sizeof c->libpython, "%s", field[1]);
    snprintf(c->home, sizeof c->home, "%s", field[2]);
    snprintf(c->numpy, sizeof c->numpy, "%s", field[3]);
    return 1;
}

static void add_reason(char* tried, size_t size, const char* why)
{
    size_t len = strlen(tried);
    if (len + 3 < size) snprintf(tried + len, size - len, "%s%s", len ? "; " : "", why);
}

/* Whether exe is not one seen before: the same program (real path) in the same folder (a venv's
   python3 and python3.12 are one interpreter; two venvs of one Python are not). */
static int first_time(char* seen, size_t size, const char* exe)
{
    char key[2200], folder[1024];
    snprintf(folder, sizeof folder, "%s", exe);
    char* slash = strrchr(folder, '/');
    if (slash) *slash = '\0';
    char* real_folder = realpath(folder, NULL);
    char* real_exe = realpath(exe, NULL);
    snprintf(key, sizeof key, "\n%s|%s\n", real_folder ? real_folder : folder, real_exe ? real_exe : exe);
    free(real_folder);
    free(real_exe);
    if (strstr(seen, key)) return 0;
    if (strlen(seen) + strlen(key) < size) strcat(seen, key);
    return 1;
}

/* The first suitable interpreter (1), or 0 with the whole message in msg. */
static int find_python(Candidate* c, char* msg, size_t size)
{
    char tried[3072] = "", why[1280], seen[8192] = "";
    const char* explicit_ = getenv("STRETCHER_FMI_PYTHON");
    if (explicit_ && explicit_[0]) {
        struct stat st;
        if (stat(explicit_, &st) == 0 && S_ISDIR(st.st_mode))
            snprintf(c->exe, sizeof c->exe, "%s/bin/python3", explicit_);
        else
            snprintf(c->exe, sizeof c->exe, "%s", explicit_);
        if (!is_executable(c->exe))
            snprintf(why, sizeof why, "%s: no such python executable", c->exe);
        else if (probe(c, why, sizeof why))
            return 1;
        snprintf(msg, size, "STRETCHER_FMI_PYTHON names no suitable Python (%s); %s", why, INSTALL);
        return 0;
    }
    snprintf(c->exe, sizeof c->exe, "%s", SFMI_PY_BUILT_WITH);
    if (is_executable(c->exe) && first_time(seen, sizeof seen, c->exe)) {
        if (probe(c, why, sizeof why)) return 1;
        add_reason(tried, sizeof tried, why);
    }
    static const char* names[] = {"python3", "python3.13", "python3.12", "python3.11", "python3.10"};
    const char* path = getenv("PATH");
    for (size_t k = 0; path && k < sizeof names / sizeof names[0]; k++) {
        for (const char* d = path; *d;) {
            const char* end = strchr(d, ':');
            size_t len = end ? (size_t)(end - d) : strlen(d);
            if (len && len < 900) {
                snprintf(c->exe, sizeof c->exe, "%.*s/%s", (int)len, d, names[k]);
                if (is_executable(c->exe) && first_time(seen, sizeof seen, c->exe)) {
                    if (probe(c, why, sizeof why)) return 1;
                    add_reason(tried, sizeof tried, why);
                }
            }
            d += len + (end ? 1 : 0);
        }
    }
    snprintf(msg, size, "no suitable Python for this FMU (%s%s); %s", tried[0] ? "tried " : "",
             tried[0] ? tried : "none on PATH, and the one it was built with (" SFMI_PY_BUILT_WITH ") is gone",
             INSTALL);
    return 0;
}

typedef struct { const char* name; char* old; } SavedEnv;

static void set_env(SavedEnv* saved, const char* name, const char* value)
{
    const char* old = getenv(name);
    saved->name = name;
    saved->old = old ? strdup(old) : NULL;
    setenv(name, value, 1);
}

static void restore_env(SavedEnv* saved)
{
    if (saved->old) setenv(saved->name, saved->old, 1);
    else unsetenv(saved->name);
    free(saved->old);
}

#define SYM(ret, name, args) ret (*name) args = (ret (*) args)dlsym(RTLD_DEFAULT, #name); \
    if (!name) { sfmi_log(cb, instance, fmi2Error, "%s has no %s", c.libpython, #name); return 0; }

int sfmi_start_python(const fmi2CallbackFunctions* cb, fmi2String instance, int logging_on)
{
    int (*is_initialized)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    const char* (*get_version)(void) = (const char* (*)(void))dlsym(RTLD_DEFAULT, "Py_GetVersion");
    if (is_initialized && get_version) {  /* a Python host: its interpreter serves */
        char version[16];
        const char* v = get_version();
        size_t n = strcspn(v, ". ");
        size_t m = v[n] == '.' ? n + 1 + strcspn(v + n + 1, ". ") : n;
        snprintf(version, sizeof version, "%.*s", (int)(m < 15 ? m : 15), v);
        if (!served(version)) {
            sfmi_log(cb, instance, fmi2Error, "this process runs Python %s; this FMU serves Python "
                     SFMI_PY_SERVED_TEXT " (run it from one of those, or from a native host)", version);
            return 0;
        }
        if (is_initialized()) return 1;
        sfmi_log(cb, instance, fmi2Error, "this process has Python %s loaded but not started", version);
        return 0;
    }
    Candidate c;
    char msg[4096];
    if (!find_python(&c, msg, sizeof msg)) {
        sfmi_log(cb, instance, fmi2Error, "%s", msg);
        return 0;
    }
    if (!dlopen(c.libpython, RTLD_NOW | RTLD_GLOBAL)) {
        sfmi_log(cb, instance, fmi2Error, "cannot load %s (Python %s at %s): %s; %s", c.libpython,
                 c.version, c.exe, dlerror(), INSTALL);
        return 0;
    }
    SYM(void, PyConfig_InitPythonConfig, (void*)) SYM(Status, Py_InitializeFromConfig, (const void*))
    SYM(void, PyConfig_Clear, (void*)) SYM(void*, PyEval_SaveThread, (void))
    SYM(void*, PyImport_ImportModule, (const char*)) SYM(void, PyErr_Fetch, (void**, void**, void**))
    SYM(void*, PyObject_Str, (void*)) SYM(const char*, PyUnicode_AsUTF8, (void*))
    SYM(void, Py_DecRef, (void*)) SYM(void, PyErr_Clear, (void))
    SYM(void*, PyObject_GetAttrString, (void*, const char*))
    static _Alignas(64) unsigned char config[16384];  /* larger than any PyConfig */
    memset(config, 0, sizeof config);
    PyConfig_InitPythonConfig(config);
    SavedEnv saved[3];
    set_env(&saved[0], "PYTHONHOME", c.home);
    set_env(&saved[1], "PYTHONPATH", c.numpy);
    set_env(&saved[2], "PYTHONDONTWRITEBYTECODE", "1");  /* never write __pycache__ into resources/ */
    int sigs[] = {SIGINT, SIGPIPE, SIGXFSZ};
    struct sigaction host_action[3];
    for (int i = 0; i < 3; i++) sigaction(sigs[i], NULL, &host_action[i]);
    Status status = Py_InitializeFromConfig(config);
    for (int i = 0; i < 3; i++) sigaction(sigs[i], &host_action[i], NULL);  /* the host's stay */
    for (int i = 0; i < 3; i++) restore_env(&saved[i]);
    PyConfig_Clear(config);
    if (status.type != 0) {
        sfmi_log(cb, instance, fmi2Error, "Python %s (%s) did not start with home %s (%s%s%s); %s",
                 c.version, c.exe, c.home, status.func ? status.func : "", status.func ? ": " : "",
                 status.err_msg ? status.err_msg : "unknown error", INSTALL);
        return 0;
    }
    void* numpy = PyImport_ImportModule("numpy");
    if (!numpy) {
        void *type = NULL, *value = NULL, *tb = NULL;
        PyErr_Fetch(&type, &value, &tb);
        void* text = value ? PyObject_Str(value) : NULL;
        const char* said = text ? PyUnicode_AsUTF8(text) : NULL;
        sfmi_log(cb, instance, fmi2Error, "Python %s (%s) started but cannot import numpy from %s (%s); %s",
                 c.version, c.exe, c.numpy, said ? said : "unknown error", INSTALL);
        PyErr_Clear();
        PyEval_SaveThread();
        return 0;
    }
    if (logging_on) {
        void* version = PyObject_GetAttrString(numpy, "__version__");
        const char* text = version ? PyUnicode_AsUTF8(version) : NULL;
        sfmi_log(cb, instance, fmi2OK, "Python %s from %s (home %s, numpy %s from %s)", c.version,
                 c.exe, c.home, text ? text : "?", c.numpy);
        if (version) Py_DecRef(version);
        PyErr_Clear();
    }
    Py_DecRef(numpy);
    PyEval_SaveThread();  /* release the GIL: pythonfmu takes it per call, from any thread */
    return 1;
}
