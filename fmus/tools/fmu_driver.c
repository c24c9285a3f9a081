/* Minimal FMI 2.0 CS importer in C for the lifecycle (leak) check and the C-side step benchmark.
 *
 *   fmu_driver SO GUID lifecycle N_OUTER N_STEPS H [r:VR=VALUE | i:VR=VALUE | o:VR]...
 *   fmu_driver SO GUID bench     N_SAMPLES N_STEPS H [...]
 *
 * lifecycle: N_OUTER times: instantiate, setup, init (set the r:/i: values), N_STEPS doSteps, get/set/free and
 *            serialise an FMU state, reset, re-initialise, N_STEPS doSteps, terminate, free.
 *            Run it under valgrind; it exits non-zero on any unexpected status.
 * bench:     one instance; N_SAMPLES samples (each after reset + init, untimed) of N_STEPS x
 *            (fmi2DoStep, which also computes the outputs, + fmi2GetReal of the o: outputs), printing "sample_us <mean microseconds per step>" per sample.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2FunctionTypes.h"

#define MAX_VALUES 512 /* values or outputs per kind (the 3D plant FMUs have 100-170 outputs) */

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2GetFMUstateTYPE *get_state;
    fmi2SetFMUstateTYPE *set_state;
    fmi2FreeFMUstateTYPE *free_state;
    fmi2SerializedFMUstateSizeTYPE *ser_size;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
} Api;

static fmi2ValueReference rvr[MAX_VALUES], ivr[MAX_VALUES], ovr[MAX_VALUES];
static fmi2Real rval[MAX_VALUES];
static fmi2Integer ival[MAX_VALUES];
static size_t nr, ni, no;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    if (status >= fmi2Warning) fprintf(stderr, "[%s] %s: %s\n", category, name, message);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

#define CHECK(call)                                                                        \
    do {                                                                                   \
        fmi2Status st_ = (call);                                                           \
        if (st_ != fmi2OK) {                                                               \
            fprintf(stderr, "fmu_driver: %s returned %d (line %d)\n", #call, st_, __LINE__); \
            exit(2);                                                                       \
        }                                                                                  \
    } while (0)

static void *sym(void *lib, const char *name) {
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "fmu_driver: missing symbol %s\n", name);
        exit(3);
    }
    return p;
}

static void init(Api *a, fmi2Component c) {
    CHECK(a->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(a->enter_init(c));
    if (nr) CHECK(a->set_real(c, rvr, nr, rval));
    if (ni) CHECK(a->set_integer(c, ivr, ni, ival));
    CHECK(a->exit_init(c));
}

static void run(Api *a, fmi2Component c, int n_steps, double h) {
    fmi2Real out[MAX_VALUES];
    int k;
    for (k = 0; k < n_steps; k++) {
        CHECK(a->do_step(c, k * h, h, fmi2True));
        if (no) CHECK(a->get_real(c, ovr, no, out));
    }
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(int argc, char **argv) {
    Api a;
    void *lib;
    const char *guid, *mode;
    /* fmuResourceLocation: the importer's unpacked resources/ folder (plant FMUs read their robot there) */
    const char *resources = getenv("FMU_RESOURCE_LOCATION") ? getenv("FMU_RESOURCE_LOCATION") : "file:///tmp";
    int n_outer, n_steps, i;
    double h;
    if (argc < 7) {
        fprintf(stderr, "usage: %s SO GUID lifecycle|bench N_OUTER N_STEPS H [r:VR=V i:VR=V o:VR ...]\n", argv[0]);
        return 1;
    }
    guid = argv[2];
    mode = argv[3];
    n_outer = atoi(argv[4]);
    n_steps = atoi(argv[5]);
    h = atof(argv[6]);
    for (i = 7; i < argc; i++) {
        unsigned vr;
        if (argv[i][0] == 'o' && sscanf(argv[i], "o:%u", &vr) == 1 && no < MAX_VALUES) {
            ovr[no++] = vr;
        } else if (argv[i][0] == 'r' && nr < MAX_VALUES) {
            double v;
            if (sscanf(argv[i], "r:%u=%lf", &vr, &v) != 2) return 1;
            rvr[nr] = vr;
            rval[nr++] = v;
        } else if (argv[i][0] == 'i' && ni < MAX_VALUES) {
            int v;
            if (sscanf(argv[i], "i:%u=%d", &vr, &v) != 2) return 1;
            ivr[ni] = vr;
            ival[ni++] = v;
        } else {
            fprintf(stderr, "fmu_driver: bad argument %s\n", argv[i]);
            return 1;
        }
    }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmu_driver: %s\n", dlerror());
        return 3;
    }
    *(void **)&a.instantiate = sym(lib, "fmi2Instantiate");
    *(void **)&a.free_instance = sym(lib, "fmi2FreeInstance");
    *(void **)&a.setup = sym(lib, "fmi2SetupExperiment");
    *(void **)&a.enter_init = sym(lib, "fmi2EnterInitializationMode");
    *(void **)&a.exit_init = sym(lib, "fmi2ExitInitializationMode");
    *(void **)&a.terminate = sym(lib, "fmi2Terminate");
    *(void **)&a.reset = sym(lib, "fmi2Reset");
    *(void **)&a.set_real = sym(lib, "fmi2SetReal");
    *(void **)&a.set_integer = sym(lib, "fmi2SetInteger");
    *(void **)&a.get_real = sym(lib, "fmi2GetReal");
    *(void **)&a.do_step = sym(lib, "fmi2DoStep");
    *(void **)&a.get_state = sym(lib, "fmi2GetFMUstate");
    *(void **)&a.set_state = sym(lib, "fmi2SetFMUstate");
    *(void **)&a.free_state = sym(lib, "fmi2FreeFMUstate");
    *(void **)&a.ser_size = sym(lib, "fmi2SerializedFMUstateSize");
    *(void **)&a.serialize = sym(lib, "fmi2SerializeFMUstate");
    *(void **)&a.deserialize = sym(lib, "fmi2DeSerializeFMUstate");

    if (strcmp(mode, "lifecycle") == 0) {
        for (i = 0; i < n_outer; i++) {
            fmi2FMUstate state = NULL, state2 = NULL;
            size_t size = 0;
            fmi2Byte *buf;
            fmi2Component c = a.instantiate("lifecycle", fmi2CoSimulation, guid, resources, &callbacks,
                                            fmi2False, fmi2False);
            if (!c) {
                fprintf(stderr, "fmu_driver: fmi2Instantiate failed at iteration %d\n", i);
                return 2;
            }
            init(&a, c);
            run(&a, c, n_steps, h);
            CHECK(a.get_state(c, &state));
            CHECK(a.ser_size(c, state, &size));
            buf = (fmi2Byte *)malloc(size);
            CHECK(a.serialize(c, state, buf, size));
            CHECK(a.deserialize(c, buf, size, &state2));
            CHECK(a.set_state(c, state2));
            free(buf);
            CHECK(a.free_state(c, &state));
            CHECK(a.free_state(c, &state2));
            CHECK(a.reset(c));
            init(&a, c);
            run(&a, c, n_steps, h);
            CHECK(a.terminate(c));
            a.free_instance(c);
        }
        printf("lifecycle: %d iterations of %d steps OK\n", n_outer, n_steps);
    } else if (strcmp(mode, "bench") == 0) {
        fmi2Real out[MAX_VALUES];
        fmi2Component c = a.instantiate("bench", fmi2CoSimulation, guid, resources, &callbacks, fmi2False,
                                        fmi2False);
        if (!c) return 2;
        for (i = 0; i < n_outer; i++) {
            int s;
            double t0;
            if (i) CHECK(a.reset(c));
            init(&a, c); /* untimed: each sample restarts from the same initial state */
            t0 = now_s();
            for (s = 0; s < n_steps; s++) {
                CHECK(a.do_step(c, s * h, h, fmi2True));
                if (no) CHECK(a.get_real(c, ovr, no, out));
            }
            printf("sample_us %.6f\n", (now_s() - t0) / n_steps * 1e6);
        }
        CHECK(a.terminate(c));
        a.free_instance(c);
    } else {
        fprintf(stderr, "fmu_driver: unknown mode %s\n", mode);
        return 1;
    }
    dlclose(lib);
    return 0;
}
