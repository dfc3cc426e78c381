/* A plain C FMI 2.0 co-simulation master for GranuCond.fmu (or any FMU with electrodes floor and
 * lid): load the FMU's shared library, instantiate, initialize, step to stop_time, print the lid
 * current and the bed resistance at each communication point, terminate, free, exit.
 *
 *   unzip -q GranuCond.fmu -d GranuCond
 *   cc -O2 -I"$(python -c 'import fmpy, os; print(os.path.dirname(fmpy.__file__))')/c-code" \
 *      examples/c_host/c_host.c -o c_host -ldl
 *   ./c_host GranuCond [stop_time [step_size]]          (default 0.12 s in steps of 0.01 s)
 *
 * No Python here: the FMU's GranuCond.so finds the interpreter and the packages recorded at its
 * build (resources/granucond_python.txt; GRANUCOND_PYTHON_LIB, GRANUCOND_PYTHONHOME and
 * GRANUCOND_PYTHON_SITE override them), and when it cannot, fmi2Instantiate returns NULL after
 * logging what is missing. See examples/c_host/README.md.
 *
 * Variables are found by name in modelDescription.xml (a plain text search, enough for the
 * XML that pythonfmu writes: each ScalarVariable starts with name="..." valueReference="...").
 * Exit status 0 when every call returned fmi2OK or fmi2Warning, 1 otherwise. */
#include <dlfcn.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *s = malloc(n + 1);
    if (fread(s, 1, n, f) != (size_t)n) { fclose(f); free(s); return NULL; }
    s[n] = 0;
    fclose(f);
    return s;
}

/* the value of attribute `attr` after position `from` in the XML text, copied into out */
static int attribute(const char *from, const char *attr, char *out, size_t size) {
    char key[128];
    snprintf(key, sizeof key, "%s=\"", attr);
    const char *p = strstr(from, key);
    if (!p) return 0;
    p += strlen(key);
    const char *q = strchr(p, '"');
    if (!q || (size_t)(q - p) >= size) return 0;
    memcpy(out, p, q - p);
    out[q - p] = 0;
    return 1;
}

/* the valueReference of the variable called `name`, or -1 */
static long value_reference(const char *xml, const char *name) {
    char key[256], vr[32];
    snprintf(key, sizeof key, "<ScalarVariable name=\"%s\"", name);
    const char *p = strstr(xml, key);
    if (!p || !attribute(p, "valueReference", vr, sizeof vr)) return -1;
    return strtol(vr, NULL, 10);
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%s] %s (status %d): ", instance, category, (int)status);
    va_list ap;
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

#define CHECK(call)                                                           \
    do {                                                                      \
        fmi2Status s_ = (call);                                               \
        if (s_ > fmi2Warning) {                                               \
            fprintf(stderr, "c_host: %s returned status %d\n", #call, s_);    \
            return 1;                                                         \
        }                                                                     \
    } while (0)

#define LOAD(var, type, name)                                                 \
    type var = (type)dlsym(lib, name);                                        \
    if (!var) { fprintf(stderr, "c_host: %s not in the FMU\n", name); return 1; }

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s UNZIPPED_FMU_DIR [stop_time [step_size]]\n", argv[0]);
        return 2;
    }
    double stop = argc > 2 ? atof(argv[2]) : 0.12, h = argc > 3 ? atof(argv[3]) : 0.01;
    char dir[PATH_MAX], path[PATH_MAX + 256], resources[PATH_MAX + 64], guid[128], ident[128];
    if (!realpath(argv[1], dir)) { perror(argv[1]); return 2; }
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    char *xml = read_file(path);
    if (!xml) { perror(path); return 2; }
    if (!attribute(xml, "guid", guid, sizeof guid) ||
        !attribute(strstr(xml, "<CoSimulation"), "modelIdentifier", ident, sizeof ident)) {
        fprintf(stderr, "c_host: no guid or CoSimulation modelIdentifier in %s\n", path);
        return 2;
    }
    long vr_v = value_reference(xml, "lid.voltage"), vr_i = value_reference(xml, "lid.current"),
         vr_r = value_reference(xml, "electric_resistance");
    if (vr_v < 0 || vr_i < 0 || vr_r < 0) {
        fprintf(stderr, "c_host: lid.voltage, lid.current or electric_resistance missing\n");
        return 2;
    }
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, ident);
    /* RTLD_LOCAL, as most FMI hosts: the FMU loads its libpython itself (RTLD_GLOBAL there) */
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "c_host: %s\n", dlerror()); return 1; }
    LOAD(instantiate, fmi2InstantiateTYPE *, "fmi2Instantiate")
    LOAD(setup, fmi2SetupExperimentTYPE *, "fmi2SetupExperiment")
    LOAD(enter_init, fmi2EnterInitializationModeTYPE *, "fmi2EnterInitializationMode")
    LOAD(exit_init, fmi2ExitInitializationModeTYPE *, "fmi2ExitInitializationMode")
    LOAD(do_step, fmi2DoStepTYPE *, "fmi2DoStep")
    LOAD(get_real, fmi2GetRealTYPE *, "fmi2GetReal")
    LOAD(terminate, fmi2TerminateTYPE *, "fmi2Terminate")
    LOAD(free_instance, fmi2FreeInstanceTYPE *, "fmi2FreeInstance")

    snprintf(resources, sizeof resources, "file://%s/resources", dir);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    /* loggingOn: the FMU's errors (with their reasons) reach the logger above, on stderr */
    fmi2Component c = instantiate("bed", fmi2CoSimulation, guid, resources, &cb, fmi2False,
                                  getenv("C_HOST_LOGGING_OFF") ? fmi2False : fmi2True);
    if (!c) { fprintf(stderr, "c_host: fmi2Instantiate failed\n"); return 1; }
    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2True, stop));
    CHECK(enter_init(c));
    CHECK(exit_init(c));
    fmi2ValueReference vrs[3] = {(fmi2ValueReference)vr_v, (fmi2ValueReference)vr_i,
                                 (fmi2ValueReference)vr_r};
    fmi2Real y[3];
    printf("time [s],lid.voltage [V],lid.current [A],electric_resistance [Ohm]\n");
    long n = (long)(stop / h + 0.5);
    for (long k = 0; k <= n; k++) {
        double t = k * h;
        CHECK(get_real(c, vrs, 3, y));
        printf("%.10g,%.17g,%.17g,%.17g\n", t, y[0], y[1], y[2]);
        if (k < n) CHECK(do_step(c, t, h, fmi2True));
    }
    CHECK(terminate(c));
    free_instance(c);
    free(xml);
    return 0;
}
