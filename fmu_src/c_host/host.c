/* A plain C FMI 2.0 co-simulation host, no Python in it (built without libpython): loads the
 * FMU's binary (which finds its interpreter by itself), runs instantiate, initialize, n steps,
 * terminate, free, unloads the binary and exits 0; prints the last outputs.
 * Exit 4 when a call fails (instantiate: the FMU logged why on stderr).
 * usage: host UNZIPDIR SCENE VR_SCENE VR_LID_V VR_LID_I VR_T N H V_LID */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env; (void)category;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s status %d] ", name, (int)status);
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

#define LOAD(T, f) T* f = (T*)dlsym(lib, #f); if (!f) { fprintf(stderr, "no %s\n", #f); return 3; }
#define CHECK(call) do { fmi2Status s_ = (call); if (s_ != fmi2OK) { \
    fprintf(stderr, "%s returned %d\n", #call, (int)s_); return 4; } } while (0)

int main(int argc, char** argv)
{
    if (argc != 10) { fprintf(stderr, "usage: see host.c\n"); return 2; }
    char path[4096], uri[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/GranuCond.so", argv[1]);
    snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
    void* lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 3; }
    LOAD(fmi2InstantiateTYPE, fmi2Instantiate) LOAD(fmi2FreeInstanceTYPE, fmi2FreeInstance)
    LOAD(fmi2SetupExperimentTYPE, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode)
    LOAD(fmi2DoStepTYPE, fmi2DoStep) LOAD(fmi2TerminateTYPE, fmi2Terminate)
    LOAD(fmi2SetRealTYPE, fmi2SetReal) LOAD(fmi2GetRealTYPE, fmi2GetReal)
    LOAD(fmi2SetStringTYPE, fmi2SetString)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("bed", fmi2CoSimulation, "", uri, &cb, fmi2False, fmi2True);
    if (!c) { fprintf(stderr, "instantiate failed\n"); return 4; }
    fmi2ValueReference vs = (fmi2ValueReference)atoi(argv[3]), vv = (fmi2ValueReference)atoi(argv[4]);
    fmi2ValueReference out[2] = {(fmi2ValueReference)atoi(argv[5]), (fmi2ValueReference)atoi(argv[6])};
    int n = atoi(argv[7]);
    double h = atof(argv[8]), v = atof(argv[9]), y[2];
    fmi2String scene = argv[2];
    CHECK(fmi2SetString(c, &vs, 1, &scene));
    CHECK(fmi2SetReal(c, &vv, 1, &v));
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));
    double t = 0.0;
    for (int k = 0; k < n; ++k, t += h) CHECK(fmi2DoStep(c, t, h, fmi2True));
    CHECK(fmi2GetReal(c, out, 2, y));
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    dlclose(lib);
    printf("%.17g %.17g\n", y[0], y[1]);
    return 0;
}
