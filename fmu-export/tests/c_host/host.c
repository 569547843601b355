/*
 * A minimal FMI 2.0 Co-Simulation host in C, for the sanitiser and leak
 * checks of tests/c_host_valgrind.rs: it dlopens RotorContact.so (as packed
 * in RotorContact.fmu), binds all 34 functions with dlsym, and runs
 *
 *   1. instantiate -> setup -> enter/exit initialisation -> steps -> outputs;
 *   2. fmi2GetFMUstate / fmi2SetFMUstate: the same trajectory twice, bit for bit;
 *   3. serialise -> deserialise -> restore: the same trajectory again;
 *      corrupted bytes refused; a bad step refused, fmi2Reset, terminate, free;
 *   4. `cycles` instantiate/free cycles, and `full` cycles that also
 *      initialise, step and serialise a state; the heap in use (glibc's
 *      mallinfo2) must be the same after the first 100 (2) cycles and after
 *      the last: nothing accumulates, not even inside the FMU's registry,
 *      where valgrind would count it as reachable;
 *   5. with `dlclose`: unloads the library at the end; with `reload=K`:
 *      K further dlopen / instantiate / free / dlclose rounds, printing the
 *      heap that each round leaves behind.
 *
 *   usage: host <RotorContact.so> <GUID> <cycles> <full> [dlclose | reload=K]
 *
 * Exit status 0 only if every call returned what FMI 2.0 and the crate
 * README promise. Plain C99 with the types of fmi2TypesPlatform.h and
 * fmi2FunctionTypes.h written out (the standard's headers are not vendored).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <malloc.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef const char *(*StrFn)(void);
typedef fmi2Component (*InstantiateFn)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                       const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef void (*FreeInstanceFn)(fmi2Component);
typedef fmi2Status (*SetupFn)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*CompFn)(fmi2Component);
typedef fmi2Status (*GetRealFn)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef fmi2Status (*SetRealFn)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *);
typedef fmi2Status (*GetIntFn)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Integer *);
typedef fmi2Status (*StateFn)(fmi2Component, fmi2FMUstate *);
typedef fmi2Status (*SetStateFn)(fmi2Component, fmi2FMUstate);
typedef fmi2Status (*SizeFn)(fmi2Component, fmi2FMUstate, size_t *);
typedef fmi2Status (*SerializeFn)(fmi2Component, fmi2FMUstate, fmi2Byte *, size_t);
typedef fmi2Status (*DeserializeFn)(fmi2Component, const fmi2Byte *, size_t, fmi2FMUstate *);
typedef fmi2Status (*DoStepFn)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef fmi2Status (*BoolStatusFn)(fmi2Component, fmi2StatusKind, fmi2Boolean *);

static const char *const NAMES[34] = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate",
    "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2GetReal", "fmi2GetInteger",
    "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean",
    "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives",
    "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus",
};

static void *lib;
static void *sym(const char *name) {
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "host: %s not exported: %s\n", name, dlerror());
        exit(2);
    }
    return p;
}

/* What componentEnvironment points to. */
typedef struct {
    long messages, errors;
    char last[1024];
} Log;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    Log *log = (Log *)env;
    va_list ap;
    va_start(ap, message);
    vsnprintf(log->last, sizeof log->last, message, ap);
    va_end(ap);
    log->messages++;
    if (status == fmi2Error) log->errors++;
    (void)instance;
    (void)category;
}

static int failures;
#define CHECK(cond, ...)                                                         \
    do {                                                                         \
        if (!(cond)) {                                                           \
            fprintf(stderr, "host: line %d: check failed: %s: ", __LINE__, #cond); \
            fprintf(stderr, __VA_ARGS__);                                        \
            fprintf(stderr, "\n");                                               \
            failures++;                                                          \
        }                                                                        \
    } while (0)

/* Value references of the variable table (fmu-export/README.md). */
enum { VR_MU = 2, VR_Y2 = 25, VR_CONTACT = 37, VR_PHI_WHIRL = 40 };
#define N_REAL_OUT 15
static const fmi2ValueReference REAL_OUT[N_REAL_OUT] = {25, 26, 27, 28, 29, 30, 31, 32,
                                                        33, 34, 35, 36, 38, 39, 40};

static InstantiateFn Instantiate;
static FreeInstanceFn FreeInstance;
static SetupFn SetupExperiment;
static CompFn EnterInit, ExitInit, Terminate, Reset;
static GetRealFn GetReal;
static SetRealFn SetReal;
static GetIntFn GetBoolean;
static StateFn GetFMUstate, FreeFMUstate;
static SetStateFn SetFMUstate;
static SizeFn SerializedSize;
static SerializeFn Serialize;
static DeserializeFn Deserialize;
static DoStepFn DoStep;

/* Steps n times by 1 ms from step index k0 (points t = k/1000, as a master
 * that computes t0 + k*dt) and writes the Real outputs after the last step. */
static void run(fmi2Component c, Log *log, int k0, int n, fmi2Real *out) {
    for (int k = k0; k < k0 + n; k++) {
        fmi2Status s = DoStep(c, k / 1000.0, (k + 1) / 1000.0 - k / 1000.0, 1);
        CHECK(s == fmi2OK, "DoStep at %d: %d (%s)", k, s, log->last);
    }
    CHECK(GetReal(c, REAL_OUT, N_REAL_OUT, out) == fmi2OK, "GetReal: %s", log->last);
    for (int i = 0; i < N_REAL_OUT; i++) CHECK(isfinite(out[i]), "output %u = %g", REAL_OUT[i], out[i]);
}

static fmi2Component instantiate(const fmi2CallbackFunctions *cb, const char *guid) {
    return Instantiate("host", fmi2CoSimulation, guid, "file:///tmp/resources", cb, 0, 0);
}

static void initialize(fmi2Component c, Log *log) {
    CHECK(SetupExperiment(c, 0, 0.0, 0.0, 1, 10.0) == fmi2OK, "setup: %s", log->last);
    CHECK(EnterInit(c) == fmi2OK, "enter: %s", log->last);
    const fmi2Real mu = 0.3;
    CHECK(SetReal(c, (const fmi2ValueReference[]){VR_MU}, 1, &mu) == fmi2OK, "SetReal mu: %s", log->last);
    CHECK(ExitInit(c) == fmi2OK, "exit: %s", log->last);
}

/* Saves a state, serialises it into a malloc'd buffer, frees the state. */
static fmi2Byte *serialize(fmi2Component c, Log *log, fmi2FMUstate s, size_t *n) {
    CHECK(SerializedSize(c, s, n) == fmi2OK && *n > 0, "size: %s", log->last);
    fmi2Byte *bytes = malloc(*n);
    CHECK(Serialize(c, s, bytes, *n) == fmi2OK, "serialize: %s", log->last);
    return bytes;
}

static void lifecycle(const char *guid) {
    Log log = {0};
    fmi2CallbackFunctions cb = {logger, NULL, NULL, NULL, &log};
    fmi2Component c = instantiate(&cb, guid);
    CHECK(c != NULL, "instantiate: %s", log.last);
    if (!c) return;
    initialize(c, &log);
    fmi2Real a[N_REAL_OUT], b[N_REAL_OUT], d[N_REAL_OUT];
    run(c, &log, 0, 20, a);
    fmi2Boolean contact = -1;
    CHECK(GetBoolean(c, (const fmi2ValueReference[]){VR_CONTACT}, 1, &contact) == fmi2OK &&
              (contact == 0 || contact == 1),
          "contact = %d", contact);

    /* get/set state: the same 20 steps twice */
    fmi2FMUstate s = NULL;
    CHECK(GetFMUstate(c, &s) == fmi2OK && s != NULL, "GetFMUstate: %s", log.last);
    run(c, &log, 20, 20, a);
    CHECK(SetFMUstate(c, s) == fmi2OK, "SetFMUstate: %s", log.last);
    run(c, &log, 20, 20, b);
    CHECK(memcmp(a, b, sizeof a) == 0, "restored run differs");

    /* serialise, free, deserialise, restore: the same again */
    size_t n = 0;
    fmi2Byte *bytes = serialize(c, &log, s, &n);
    CHECK(FreeFMUstate(c, &s) == fmi2OK && s == NULL, "FreeFMUstate: %s", log.last);
    fmi2FMUstate s2 = NULL;
    CHECK(Deserialize(c, bytes, n, &s2) == fmi2OK && s2 != NULL, "deserialize: %s", log.last);
    CHECK(SetFMUstate(c, s2) == fmi2OK, "SetFMUstate(deserialised): %s", log.last);
    run(c, &log, 20, 20, d);
    CHECK(memcmp(a, d, sizeof a) == 0, "deserialised run differs");

    /* corrupted and truncated bytes are refused */
    fmi2FMUstate s3 = NULL;
    bytes[n / 2] ^= 0x10;
    CHECK(Deserialize(c, bytes, n, &s3) == fmi2Error && s3 == NULL, "corrupt bytes accepted");
    bytes[n / 2] ^= 0x10;
    CHECK(Deserialize(c, bytes, n - 1, &s3) == fmi2Error && s3 == NULL, "truncated bytes accepted");
    free(bytes);

    /* a bad step is refused with a message; reset; again to termination */
    long errors = log.errors;
    CHECK(DoStep(c, 0.04, -1.0, 1) == fmi2Error && log.errors == errors + 1, "h < 0 accepted");
    CHECK(Reset(c) == fmi2OK, "reset: %s", log.last);
    initialize(c, &log);
    run(c, &log, 0, 5, b);
    CHECK(Terminate(c) == fmi2OK, "terminate: %s", log.last);
    CHECK(FreeFMUstate(c, &s2) == fmi2OK, "FreeFMUstate(deserialised): %s", log.last);
    FreeInstance(c);
}

static size_t heap_in_use(void) { return mallinfo2().uordblks; }

/* K rounds of dlopen, instantiate, free, dlclose: what one load of the FMU
 * leaves behind when it is unloaded. */
static void reload(const char *path, const char *guid, long rounds) {
    size_t before = heap_in_use();
    for (long k = 1; k <= rounds; k++) {
        void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
        CHECK(h != NULL, "dlopen: %s", dlerror());
        if (!h) return;
        Log log = {0};
        fmi2CallbackFunctions cb = {logger, NULL, NULL, NULL, &log};
        fmi2Component c = ((InstantiateFn)dlsym(h, "fmi2Instantiate"))(
            "host", fmi2CoSimulation, guid, NULL, &cb, 0, 0);
        CHECK(c != NULL, "instantiate after reload: %s", log.last);
        ((FreeInstanceFn)dlsym(h, "fmi2FreeInstance"))(c);
        CHECK(dlclose(h) == 0, "dlclose: %s", dlerror());
        printf("host: reload %ld: heap in use %+ld bytes\n", k, (long)(heap_in_use() - before));
    }
}

int main(int argc, char **argv) {
    if (argc < 5) {
        fprintf(stderr, "usage: %s <RotorContact.so> <GUID> <cycles> <full> [dlclose]\n", argv[0]);
        return 2;
    }
    const char *guid = argv[2];
    long cycles = atol(argv[3]), full = atol(argv[4]);
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "host: dlopen: %s\n", dlerror());
        return 2;
    }
    for (int i = 0; i < 34; i++) sym(NAMES[i]);
    CHECK(strcmp(((StrFn)sym("fmi2GetVersion"))(), "2.0") == 0, "version");
    CHECK(strcmp(((StrFn)sym("fmi2GetTypesPlatform"))(), "default") == 0, "types platform");
    Instantiate = (InstantiateFn)sym("fmi2Instantiate");
    FreeInstance = (FreeInstanceFn)sym("fmi2FreeInstance");
    SetupExperiment = (SetupFn)sym("fmi2SetupExperiment");
    EnterInit = (CompFn)sym("fmi2EnterInitializationMode");
    ExitInit = (CompFn)sym("fmi2ExitInitializationMode");
    Terminate = (CompFn)sym("fmi2Terminate");
    Reset = (CompFn)sym("fmi2Reset");
    GetReal = (GetRealFn)sym("fmi2GetReal");
    SetReal = (SetRealFn)sym("fmi2SetReal");
    GetBoolean = (GetIntFn)sym("fmi2GetBoolean");
    GetFMUstate = (StateFn)sym("fmi2GetFMUstate");
    FreeFMUstate = (StateFn)sym("fmi2FreeFMUstate");
    SetFMUstate = (SetStateFn)sym("fmi2SetFMUstate");
    SerializedSize = (SizeFn)sym("fmi2SerializedFMUstateSize");
    Serialize = (SerializeFn)sym("fmi2SerializeFMUstate");
    Deserialize = (DeserializeFn)sym("fmi2DeSerializeFMUstate");
    DoStep = (DoStepFn)sym("fmi2DoStep");

    lifecycle(guid);

    /* NULL callbacks and a wrong GUID: NULL, no crash */
    Log log = {0};
    fmi2CallbackFunctions cb = {logger, NULL, NULL, NULL, &log};
    CHECK(Instantiate("host", fmi2CoSimulation, guid, NULL, NULL, 0, 0) == NULL, "NULL callbacks");
    CHECK(Instantiate("host", fmi2CoSimulation, "{wrong}", NULL, &cb, 0, 0) == NULL && log.errors == 1,
          "wrong GUID");

    size_t heap_early = 0, heap_full_early = 0;
    for (long i = 0; i < cycles; i++) {
        fmi2Component c = instantiate(&cb, guid);
        CHECK(c != NULL, "cycle %ld: %s", i, log.last);
        FreeInstance(c);
        if (i == 99) heap_early = heap_in_use();
    }
    if (cycles > 100)
        CHECK(heap_in_use() == heap_early, "heap in use after 100 cycles: %zu bytes, after %ld: %zu",
              heap_early, cycles, heap_in_use());
    for (long i = 0; i < full; i++) {
        fmi2Component c = instantiate(&cb, guid);
        CHECK(c != NULL, "full cycle %ld: %s", i, log.last);
        initialize(c, &log);
        fmi2Real out[N_REAL_OUT];
        run(c, &log, 0, 2, out);
        fmi2FMUstate s = NULL;
        CHECK(GetFMUstate(c, &s) == fmi2OK, "GetFMUstate: %s", log.last);
        size_t n = 0;
        free(serialize(c, &log, s, &n));
        if (i % 2 == 0) CHECK(FreeFMUstate(c, &s) == fmi2OK, "FreeFMUstate: %s", log.last);
        /* odd cycles leave the state to fmi2FreeInstance */
        FreeInstance(c);
        if (i == 1) heap_full_early = heap_in_use();
        if (getenv("HOST_TRACE")) printf("full %ld: %zu\n", i, heap_in_use());
    }
    if (full > 2)
        CHECK(heap_in_use() == heap_full_early, "heap in use after 2 full cycles: %zu bytes, after %ld: %zu",
              heap_full_early, full, heap_in_use());
    if (argc > 5 && strcmp(argv[5], "dlclose") == 0) CHECK(dlclose(lib) == 0, "dlclose: %s", dlerror());
    if (argc > 5 && strncmp(argv[5], "reload=", 7) == 0) {
        CHECK(dlclose(lib) == 0, "dlclose: %s", dlerror());
        reload(argv[1], guid, atol(argv[5] + 7));
    }
    printf("host: %s: lifecycle ok, %ld instantiate/free cycles, %ld full cycles, %d failures\n",
           failures ? "FAILED" : "ok", cycles, full, failures);
    return failures ? 1 : 0;
}
