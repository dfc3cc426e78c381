/* GranuCond's FMU entry library (binaries/linux64/GranuCond.so): a loader with no Python symbols.
 *
 * pythonfmu's export library needs a running CPython in the process and does not link libpython,
 * so a host without one (a C host, the FMI Compliance Checker) could not even dlopen it
 * (`undefined symbol: _Py_NoneStruct`), and without PYTHONPATH its interpreter did not find the
 * build's numpy/scipy/numba. At the first fmi2Instantiate this library
 *   1. uses the interpreter already in the process when there is one (a Python host such as
 *      fmpy: Py_IsInitialized found by dlsym(RTLD_DEFAULT) and true);
 *   2. otherwise dlopen()s (RTLD_GLOBAL) the libpython recorded at build in
 *      resources/granucond_python.txt (or $GRANUCOND_PYTHON_LIB), starts it with the recorded home
 *      ($GRANUCOND_PYTHONHOME) and adds the recorded site-packages ($GRANUCOND_PYTHON_SITE, ':'
 *      separated) with site.addsitedir, then releases the GIL;
 *   3. dlopen()s the patched pythonfmu library beside it (GranuCond_pythonfmu.so) and resolves
 *      every fmi2 function once; each call is then one indirect jump with the wrapper's own
 *      component pointer (no wrapping).
 * When something is missing, fmi2Instantiate logs through the host's logger a message naming the
 * path it tried and the variable that overrides it, and returns NULL; it never aborts (the paths
 * are checked before Py_InitializeEx, which aborts the process on a wrong home).
 *
 * The interpreter this library starts is never finalized: Py_FinalizeEx at process exit (from
 * _dl_fini) ran while the DEM's numba/OpenMP worker threads and the freed instance's objects still
 * existed and crashed the host (fmu_src/wrapper/README.md, "The crash at exit"); the operating
 * system reclaims the memory at exit. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <wchar.h>

#include "fmi2Functions.h"

#define WRAPPER_SUFFIX "_pythonfmu.so" /* the wrapper: <this library's name>_pythonfmu.so */
#define RECORD_NAME "granucond_python.txt"
#define MSG 8192

/* the wrapper's functions, resolved once (X: every fmi2 function taking a component) */
#define FMI2_CALLS(X)                                                                             \
    X(SetDebugLogging) X(SetupExperiment) X(EnterInitializationMode) X(ExitInitializationMode)    \
    X(Terminate) X(Reset) X(GetReal) X(GetInteger) X(GetBoolean) X(GetString) X(SetReal)         \
    X(SetInteger) X(SetBoolean) X(SetString) X(GetFMUstate) X(SetFMUstate) X(FreeFMUstate)       \
    X(SerializedFMUstateSize) X(SerializeFMUstate) X(DeSerializeFMUstate)                        \
    X(GetDirectionalDerivative) X(SetRealInputDerivatives) X(GetRealOutputDerivatives)           \
    X(DoStep) X(CancelStep) X(GetStatus) X(GetRealStatus) X(GetIntegerStatus)                    \
    X(GetBooleanStatus) X(GetStringStatus)

static struct {
    fmi2InstantiateTYPE* Instantiate;
    fmi2FreeInstanceTYPE* FreeInstance;
#define FIELD(f) fmi2##f##TYPE* f;
    FMI2_CALLS(FIELD)
#undef FIELD
} W;

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
static int loaded; /* 1: W is complete */

typedef struct {
    char library[4096], home[4096], executable[4096], site[16384], version[32];
    int home_from_env;
} Record;

static int is_file(const char* p)
{
    struct stat st;
    return stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

static int is_dir(const char* p)
{
    struct stat st;
    return stat(p, &st) == 0 && S_ISDIR(st.st_mode);
}

/* fmuResourceLocation (file:///a/b%20c/resources, file:/a/b or a plain path) as a path */
static void uri_to_path(const char* uri, char* out, size_t n)
{
    const char* s = uri ? uri : "";
    if (strncmp(s, "file://", 7) == 0) {
        s += 7;
        if (strncmp(s, "localhost/", 10) == 0) s += 9;
    } else if (strncmp(s, "file:", 5) == 0) {
        s += 5;
    }
    size_t k = 0;
    for (; *s && k + 1 < n; ++s) {
        unsigned v;
        if (s[0] == '%' && s[1] && s[2] && sscanf(s + 1, "%2x", &v) == 1) {
            out[k++] = (char)v;
            s += 2;
        } else {
            out[k++] = *s;
        }
    }
    out[k] = 0;
    while (k > 1 && out[k - 1] == '/') out[--k] = 0;
}

/* resources/granucond_python.txt: key=value lines (library, home, executable, site, version),
 * '#' comments;
 * then the environment overrides. 0, or -1 with msg set. */
static int read_record(const char* resources, Record* r, char* msg)
{
    char path[4200];
    memset(r, 0, sizeof *r);
    snprintf(path, sizeof path, "%s/%s", resources, RECORD_NAME);
    FILE* f = fopen(path, "r");
    if (f) {
        char line[16384];
        while (fgets(line, sizeof line, f)) {
            line[strcspn(line, "\r\n")] = 0;
            char* eq = strchr(line, '=');
            if (line[0] == '#' || !eq) continue;
            *eq = 0;
            const char* v = eq + 1;
            if (!strcmp(line, "library")) snprintf(r->library, sizeof r->library, "%s", v);
            else if (!strcmp(line, "home")) snprintf(r->home, sizeof r->home, "%s", v);
            else if (!strcmp(line, "site")) snprintf(r->site, sizeof r->site, "%s", v);
            else if (!strcmp(line, "version")) snprintf(r->version, sizeof r->version, "%s", v);
            else if (!strcmp(line, "executable"))
                snprintf(r->executable, sizeof r->executable, "%s", v);
        }
        fclose(f);
    }
    const char* e;
    if ((e = getenv("GRANUCOND_PYTHON_LIB")) && *e) snprintf(r->library, sizeof r->library, "%s", e);
    if ((e = getenv("GRANUCOND_PYTHONHOME")) && *e) {
        snprintf(r->home, sizeof r->home, "%s", e);
        r->home_from_env = 1;
    }
    if ((e = getenv("GRANUCOND_PYTHON_SITE"))) snprintf(r->site, sizeof r->site, "%s", e);
    if (!r->library[0]) {
        snprintf(msg, MSG, "GranuCond: no Python for the FMU: %s is missing or names no library, "
                 "and GRANUCOND_PYTHON_LIB is not set (the path of a shared libpython3.x.so)", path);
        return -1;
    }
    return 0;
}

typedef int IsInitializedF(void);
typedef void InitializeExF(int);
typedef void* SaveThreadF(void);
typedef wchar_t* DecodeLocaleF(const char*, size_t*);
typedef void SetWideF(const wchar_t*);
typedef void* DecodeFSF(const char*);
typedef void DecRefF(void*);

typedef int SysSetF(const char*, void*);
typedef int RunF(const char*);

/* site.addsitedir(d) for each ':'-separated d of site, those folders (and what their .pth files
 * add) put first on sys.path, before the standard ones (the GIL held); 0 or -1 */
static int add_site_dirs(void* py, const char* site, char* msg)
{
    DecodeFSF* decode = (DecodeFSF*)dlsym(py, "PyUnicode_DecodeFSDefault");
    SysSetF* sys_set = (SysSetF*)dlsym(py, "PySys_SetObject");
    RunF* run = (RunF*)dlsym(py, "PyRun_SimpleString");
    DecRefF* decref = (DecRefF*)dlsym(py, "Py_DecRef");
    if (!decode || !sys_set || !run || !decref) {
        snprintf(msg, MSG, "GranuCond: the loaded libpython lacks the C API the FMU needs");
        return -1;
    }
    void* s = decode(site); /* handed over through sys: no quoting of paths in Python source */
    if (!s || sys_set("_granucond_site", s) != 0) {
        snprintf(msg, MSG, "GranuCond: cannot pass the site-packages to the FMU's Python");
        return -1;
    }
    decref(s);
    if (run("import site, sys\n"
            "before = list(sys.path)\n"
            "for d in sys.__dict__.pop('_granucond_site').split(':'):\n"
            "    if d:\n"
            "        site.addsitedir(d)\n"
            "sys.path[:] = [p for p in sys.path if p not in before] + before\n"
            "del before, d\n") != 0) {
        snprintf(msg, MSG, "GranuCond: site.addsitedir(%s) failed in the FMU's Python (its "
                 "traceback is on stderr)", site);
        return -1;
    }
    return 0;
}

/* the interpreter of the process, or the recorded one started here; 0 or -1 with msg */
static int ensure_python(const char* resources, char* msg)
{
    IsInitializedF* is_init = (IsInitializedF*)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_init && is_init()) return 0; /* a Python host (fmpy): its interpreter runs the FMU */
    Record r;
    if (read_record(resources, &r, msg) != 0) return -1;
    void* py = RTLD_DEFAULT;
    if (!is_init) { /* no libpython in the process: load the recorded one for all to see */
        if (!is_file(r.library)) {
            snprintf(msg, MSG, "GranuCond: no Python for the FMU: the libpython %s "
                     "($GRANUCOND_PYTHON_LIB, else recorded at build in resources/%s) is not a "
                     "file; set GRANUCOND_PYTHON_LIB to a shared libpython3.x.so", r.library,
                     RECORD_NAME);
            return -1;
        }
        py = dlopen(r.library, RTLD_NOW | RTLD_GLOBAL);
        if (!py) {
            snprintf(msg, MSG, "GranuCond: cannot load the libpython %s "
                     "(GRANUCOND_PYTHON_LIB): %s", r.library, dlerror());
            return -1;
        }
    }
    char os_py[4200];
    snprintf(os_py, sizeof os_py, "%s/lib/python%s/os.py", r.home, r.version);
    if (!r.home[0] || !r.version[0] || !is_file(os_py)) {
        snprintf(msg, MSG, "GranuCond: no Python standard library for the FMU: %s is not a file "
                 "($GRANUCOND_PYTHONHOME, else recorded at build in resources/%s); set "
                 "GRANUCOND_PYTHONHOME to the prefix of the Python whose libpython it loads (%s)",
                 os_py, RECORD_NAME, r.library);
        return -1;
    }
    char buf[16384];
    snprintf(buf, sizeof buf, "%s", r.site);
    for (char* d = strtok(buf, ":"); d; d = strtok(NULL, ":")) {
        if (!is_dir(d)) {
            snprintf(msg, MSG, "GranuCond: the site-packages %s ($GRANUCOND_PYTHON_SITE, else "
                     "recorded at build in resources/%s; with numpy, scipy and numba) is not a "
                     "folder; set GRANUCOND_PYTHON_SITE to the ':'-separated site-packages "
                     "folders", d, RECORD_NAME);
            return -1;
        }
    }
    is_init = (IsInitializedF*)dlsym(py, "Py_IsInitialized");
    InitializeExF* init = (InitializeExF*)dlsym(py, "Py_InitializeEx");
    SaveThreadF* save = (SaveThreadF*)dlsym(py, "PyEval_SaveThread");
    DecodeLocaleF* decode = (DecodeLocaleF*)dlsym(py, "Py_DecodeLocale");
    SetWideF* set_program = (SetWideF*)dlsym(py, "Py_SetProgramName"); /* <= 3.12 */
    SetWideF* set_home = (SetWideF*)dlsym(py, "Py_SetPythonHome");      /* <= 3.12 */
    if (!is_init || !init || !save || !decode) {
        snprintf(msg, MSG, "GranuCond: %s is not a usable libpython (no Py_InitializeEx)",
                 r.library);
        return -1;
    }
    /* the strings are kept: Python reads them for its whole life */
    if (!r.home_from_env && is_file(r.executable) && set_program) {
        /* as that executable: Python finds its pyvenv.cfg, so a virtual environment is one
         * (its site-packages, not the base interpreter's, unless the venv includes them) */
        set_program(decode(r.executable, NULL));
    } else if (set_home) {
        set_home(decode(r.home, NULL));
    } else {
        setenv("PYTHONHOME", r.home, 1); /* Python >= 3.13 has neither */
    }
    /* unbuffered sys.stdout/stderr: this interpreter is never finalized, so what a buffer held
     * at exit would be lost (Py_UnbufferedStdioFlag up to 3.12, PYTHONUNBUFFERED after) */
    int* unbuffered = (int*)dlsym(py, "Py_UnbufferedStdioFlag");
    if (unbuffered) *unbuffered = 1;
    else setenv("PYTHONUNBUFFERED", "1", 1);
    init(0); /* 0: the host's signal handlers stay */
    int rc = add_site_dirs(py, r.site, msg);
    save(); /* release the GIL: pythonfmu takes it per call (PyGILState_Ensure) */
    return rc;
}

/* the wrapper beside this library, every function resolved; 0 or -1 with msg */
static int load_wrapper(char* msg)
{
    Dl_info info;
    char path[4200];
    if (!dladdr((void*)&load_wrapper, &info) || !info.dli_fname) {
        snprintf(msg, MSG, "GranuCond: cannot find the folder of GranuCond.so (dladdr)");
        return -1;
    }
    /* <folder>/<model>.so -> <folder>/<model>_pythonfmu.so */
    snprintf(path, sizeof path, "%s", info.dli_fname);
    size_t k = strlen(path);
    if (k > 3 && strcmp(path + k - 3, ".so") == 0) path[k - 3] = 0;
    strncat(path, WRAPPER_SUFFIX, sizeof path - strlen(path) - 1);
    void* lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        snprintf(msg, MSG, "GranuCond: cannot load the FMU's pythonfmu library %s: %s", path,
                 dlerror());
        return -1;
    }
    W.Instantiate = (fmi2InstantiateTYPE*)dlsym(lib, "fmi2Instantiate");
    W.FreeInstance = (fmi2FreeInstanceTYPE*)dlsym(lib, "fmi2FreeInstance");
    int ok = W.Instantiate && W.FreeInstance;
#define RESOLVE(f) W.f = (fmi2##f##TYPE*)dlsym(lib, "fmi2" #f); ok = ok && W.f;
    FMI2_CALLS(RESOLVE)
#undef RESOLVE
    if (!ok) {
        snprintf(msg, MSG, "GranuCond: %s lacks an FMI 2.0 function", path);
        return -1;
    }
    return 0;
}

/* the message as the logger's printf format, each '%' doubled (as the slave's messages): right
 * in a host that formats it and in one that prints it as it is */
static void log_error(const fmi2CallbackFunctions* f, fmi2String name, const char* msg)
{
    char fmt[2 * MSG];
    size_t k = 0;
    for (const char* s = msg; *s && k + 2 < sizeof fmt; ++s) {
        if (*s == '%') fmt[k++] = '%';
        fmt[k++] = *s;
    }
    fmt[k] = 0;
    if (f && f->logger) f->logger(f->componentEnvironment, name ? name : "", fmi2Error,
                                  "logStatusError", fmt);
    else fprintf(stderr, "%s\n", msg);
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions* functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    char msg[MSG] = "", resources[4096];
    uri_to_path(fmuResourceLocation, resources, sizeof resources);
    pthread_mutex_lock(&load_lock);
    int ok = loaded || (ensure_python(resources, msg) == 0 && load_wrapper(msg) == 0);
    loaded = ok;
    pthread_mutex_unlock(&load_lock);
    if (!ok) {
        log_error(functions, instanceName, msg);
        return NULL;
    }
    return W.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, functions, visible,
                         loggingOn);
}

void fmi2FreeInstance(fmi2Component c)
{
    if (c && loaded) W.FreeInstance(c);
}

/* every other function: the wrapper's, with its component; fmi2Error for none (never loaded) */
#define FWD(f, params, args)                                                                      \
    fmi2Status fmi2##f params                                                                     \
    {                                                                                             \
        return (c && loaded) ? W.f args : fmi2Error;                                              \
    }

FWD(SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]),
    (c, on, n, cat))
FWD(SetupExperiment, (fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                      fmi2Boolean stopDef, fmi2Real t1), (c, tolDef, tol, t0, stopDef, t1))
FWD(EnterInitializationMode, (fmi2Component c), (c))
FWD(ExitInitializationMode, (fmi2Component c), (c))
FWD(Terminate, (fmi2Component c), (c))
FWD(Reset, (fmi2Component c), (c))
FWD(GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]),
    (c, vr, n, v))
FWD(GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]),
    (c, vr, n, v))
FWD(GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]),
    (c, vr, n, v))
FWD(GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]),
    (c, vr, n, v))
FWD(SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]),
    (c, vr, n, v))
FWD(SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                 const fmi2Integer v[]), (c, vr, n, v))
FWD(SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                 const fmi2Boolean v[]), (c, vr, n, v))
FWD(SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]),
    (c, vr, n, v))
FWD(GetFMUstate, (fmi2Component c, fmi2FMUstate* s), (c, s))
FWD(SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))
FWD(FreeFMUstate, (fmi2Component c, fmi2FMUstate* s), (c, s))
FWD(SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t* n), (c, s, n))
FWD(SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n), (c, s, b, n))
FWD(DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate* s),
    (c, b, n, s))
FWD(GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu,
                               const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                               fmi2Real dz[]), (c, u, nu, z, nz, dv, dz))
FWD(SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                              const fmi2Integer order[], const fmi2Real v[]), (c, vr, n, order, v))
FWD(GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                               const fmi2Integer order[], fmi2Real v[]), (c, vr, n, order, v))
FWD(DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior), (c, t, h, noPrior))
FWD(CancelStep, (fmi2Component c), (c))
FWD(GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status* v), (c, k, v))
FWD(GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real* v), (c, k, v))
FWD(GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer* v), (c, k, v))
FWD(GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean* v), (c, k, v))
FWD(GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String* v), (c, k, v))
