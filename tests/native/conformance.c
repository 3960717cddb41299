/* FMI 2.0 co-simulation conformance and bad-input driver for the native FMUs.
 *
 * Compiled together with one FMU's own sources (its extracted sources/ folder:
 * fmi2_glue.c sha256.c dense.c <unit>.c fmu_config.c) into one executable, normally
 * under AddressSanitizer and UndefinedBehaviorSanitizer with -fno-sanitize-recover=all,
 * so that any out-of-bounds access, leak or undefined behaviour in the FMU aborts the
 * run (tests/test_fmu_native_c.py builds and runs it). No dlopen: the fmi2 functions
 * and the generated variable table (fmu_config.c) are linked in directly, which also
 * lets the driver forge serialized FMU states with a valid checksum (sha256.c).
 *
 *     conformance <extracted FMU directory> <scratch directory> [--known-bugs]
 *
 * Prints one line per check ("ok   N ..." or "FAIL N ...") and exits 1 at the first
 * failure. The model is recognised from fmu_model_name: the gear pair gets the full set
 * of checks, the component FMUs (InductionMotor, TorsionalSpringDamper, InertiaLoad)
 * the generic ones (state machine, value access, a NaN input, FMU state round trips,
 * logging). --known-bugs adds the checks of bugs that were reported but not yet fixed
 * (they may crash the process; see known_bugs()).
 *
 * Tolerances: every comparison of results is bit-identity (memcmp of the doubles);
 * the FMU is deterministic and the same calls must give the same bits. The only
 * timing bound is that refused over-long steps return in well under a second
 * (QUICK_S below).
 *
 * Reference: Modelica Association, Functional Mock-up Interface for Model Exchange and
 * Co-Simulation 2.0.4 (2022): 2.1.5 (logger, memory callbacks), 2.1.8 (FMU state),
 * 4.2.4 (co-simulation state machine). */
#define _XOPEN_SOURCE 700   /* POSIX 2008 with realpath() */

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "fmi2_api.h"
#include "model.h"
#include "sha256.h"

/* A refused step must return in "well under a second": 0.1 s leaves the sanitizers
 * and a loaded machine plenty of room while a step that did the work (2e6 internal
 * steps or more) takes seconds. */
#define QUICK_S 0.1
#define H 1e-3            /* communication step of the reference runs [s] */

/* The serialized FMU state as fmi2_glue.c documents it (see "Serialized layout"):
 * "GMFS", u32 version, u32 n_variables, u32 n_states, u32 machine, u32 flags,
 * char guid[40], f64 time, f64 start_time, f64 values[nv], f64 fixed[nv], f64 x[nx],
 * SHA-256 of all preceding bytes. The offsets let the driver corrupt chosen fields. */
#define OFF_VERSION 4
#define OFF_NV 8
#define OFF_NX 12
#define OFF_MACHINE 16
#define OFF_FLAGS 20
#define OFF_GUID 24
#define GUID_FIELD 40
#define OFF_TIME 64
#define OFF_VALUES 80
#define OFF_FIXED(nv) (OFF_VALUES + 8 * (nv))
#define OFF_X(nv) (OFF_VALUES + 16 * (nv))
/* The glue's state machine flags (its ST_* enum), for forged states. */
enum { M_INSTANTIATED = 1, M_INIT = 2, M_STEP_COMPLETE = 4, M_STEP_FAILED = 8, M_TERMINATED = 16, M_ERROR = 32,
       M_FATAL = 64 };

/* ------------------------------------------------------------------ checks */
static int n_checks;
static int soft_mode, soft_failures;   /* --known-bugs: report every check, fail at the end */

static void check_at(int line, int ok, const char *fmt, ...) {
    va_list ap;
    n_checks++;
    printf("%s %3d  ", ok ? "ok  " : "FAIL", n_checks);
    va_start(ap, fmt);
    vprintf(fmt, ap);
    va_end(ap);
    if (!ok) printf("   [conformance.c:%d]", line);
    printf("\n");
    fflush(stdout);   /* a sanitizer abort must not lose the lines before it */
    if (!ok && soft_mode) soft_failures++;
    else if (!ok) exit(1);
}
#define CHECK(ok, ...) check_at(__LINE__, (ok), __VA_ARGS__)

static void section(const char *title) {
    printf("-- %s\n", title);
    fflush(stdout);
}

static void die(const char *what) {
    printf("FAIL      driver setup: %s (%s)\n", what, strerror(errno));
    exit(1);
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int same_bits(const double *a, const double *b, size_t n) { return memcmp(a, b, n * sizeof(double)) == 0; }

/* ------------------------------------------------------------------ memory callbacks */
/* Counting allocator: every block the FMU takes through the importer's functions must
 * be given back by fmi2FreeInstance / fmi2FreeFMUstate (LeakSanitizer covers the rest). */
static pthread_mutex_t mem_lock = PTHREAD_MUTEX_INITIALIZER;
static long mem_live, mem_total;
static long bad_messages;   /* messages with '%' or a wrong instance name, any instance */

static void *counting_calloc(size_t n, size_t size) {
    void *p = calloc(n, size);
    if (p != NULL) {
        pthread_mutex_lock(&mem_lock);
        mem_live++;
        mem_total++;
        pthread_mutex_unlock(&mem_lock);
    }
    return p;
}

static void counting_free(void *p) {
    if (p == NULL) return;
    pthread_mutex_lock(&mem_lock);
    mem_live--;
    pthread_mutex_unlock(&mem_lock);
    free(p);
}

/* ------------------------------------------------------------------ logger */
/* One Log per instance (it is the instance's componentEnvironment), so instances on
 * different threads never share one. It records what the FMU reported. */
#define LOG_MAGIC 0x4c4f4721u
typedef struct Log {
    fmi2CallbackFunctions cb;    /* the callbacks given to fmi2Instantiate (env = this Log) */
    unsigned magic;
    int count;                   /* calls of the logger */
    int bad_text;                /* messages with '%' (the FMU must escape it, FMI 2.0 2.1.5) */
    int bad_instance;            /* calls with an instance name other than the instance's */
    const char *expect_name;     /* the instance name, when known */
    fmi2Status status;           /* of the last message */
    char category[64];
    char message[1200];
} Log;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    Log *log = (Log *)env;
    if (log == NULL || log->magic != LOG_MAGIC) {
        /* The environment pointer is the one we passed; anything else is an FMU bug. */
        printf("FAIL      logger called with a foreign componentEnvironment\n");
        fflush(stdout);
        exit(1);
    }
    log->count++;
    log->status = status;
    snprintf(log->category, sizeof log->category, "%s", category != NULL ? category : "(null)");
    snprintf(log->message, sizeof log->message, "%s", message != NULL ? message : "(null)");
    if (message != NULL && strchr(message, '%') != NULL) log->bad_text++;
    if (log->expect_name != NULL && (instance == NULL || strcmp(instance, log->expect_name) != 0)) log->bad_instance++;
    if (log->bad_text > 0 || log->bad_instance > 0) {   /* over all instances, checked at the end */
        pthread_mutex_lock(&mem_lock);
        bad_messages++;
        pthread_mutex_unlock(&mem_lock);
    }
}

/* A Log initialised in its definition (the callback struct has const members). */
#define DECLARE_LOG(v) Log v = {{logger, counting_calloc, counting_free, NULL, &v}, LOG_MAGIC, 0, 0, 0, NULL, \
                                fmi2OK, "", ""}

/* Did the last call log an error whose text contains `needle`? */
static int logged(const Log *log, int count_before, fmi2Status status, const char *needle) {
    return log->count > count_before && log->status == status && strstr(log->message, needle) != NULL;
}

/* ------------------------------------------------------------------ the FMU under test */
static const char *resource_uri;   /* file: URI of <fmu>/resources */
static const char *scratch_dir;
static int is_gear;                /* the HelicalGearPair: its resources and its specific checks */
static size_t NV;                  /* number of variables */
static fmi2ValueReference *ALL;    /* 0 .. NV-1 */
static fmi2ValueReference REALS[256], INTS[256];   /* the Real and the Integer variables */
static size_t N_REAL, N_INT;

static int vr_of(const char *name) {
    size_t i;
    for (i = 0; i < NV; i++)
        if (strcmp(fmu_variables[i].name, name) == 0) return (int)i;
    return -1;
}

static fmi2ValueReference must_vr(const char *name) {
    int v = vr_of(name);
    if (v < 0) {
        printf("FAIL      %s has no variable %s\n", fmu_model_name, name);
        exit(1);
    }
    return (fmi2ValueReference)v;
}

static fmi2ValueReference first_of(VarKind kind) {
    size_t i;
    for (i = 0; i < NV; i++)
        if (fmu_variables[i].kind == kind) return (fmi2ValueReference)i;
    printf("FAIL      %s has no variable of kind %d\n", fmu_model_name, (int)kind);
    exit(1);
}

static fmi2Component instantiate_as(Log *log, const char *name, int logging_on) {
    log->expect_name = name;
    return fmi2Instantiate(name, fmi2CoSimulation, fmu_guid, resource_uri, &log->cb, fmi2False,
                           logging_on ? fmi2True : fmi2False);
}

static fmi2Component instantiate(Log *log, const char *name) {
    fmi2Component c = instantiate_as(log, name, 1);
    if (c == NULL) {
        printf("FAIL      fmi2Instantiate(%s) returned NULL: %s\n", name, log->message);
        exit(1);
    }
    return c;
}

/* The input the reference runs drive the model with (a nonzero, valid value, so that
 * the outputs move), and its value. */
static fmi2ValueReference drive_vr;
static double drive_value;

static void choose_drive(void) {
    if (strcmp(fmu_model_name, "HelicalGearPair") == 0) { drive_vr = must_vr("T1"); drive_value = 1000.0; }
    else if (strcmp(fmu_model_name, "InductionMotor") == 0) { drive_vr = must_vr("tau"); drive_value = 500.0; }
    else if (strcmp(fmu_model_name, "TorsionalSpringDamper") == 0) { drive_vr = must_vr("phi_a"); drive_value = 1e-3; }
    else if (strcmp(fmu_model_name, "InertiaLoad") == 0) { drive_vr = must_vr("tau"); drive_value = 300.0; }
    else { printf("FAIL      unknown model %s\n", fmu_model_name); exit(1); }
}

/* The gear pair's shafts (the sections "shafts"): while shaft_start is 1, initialize_with()
 * starts every instance with both shafts and the far ends at the operating point
 * (set_shafts); far_start holds those far ends (phi_in, w_in, phi_out, w_out). */
static int shaft_start;
static double far_start[4];
static int set_shafts(fmi2Component c);

/* setup + enter + exit with OK, optionally setting one value in initialization mode. */
static void initialize_with(fmi2Component c, int vr, double v) {
    fmi2ValueReference r = (fmi2ValueReference)vr;
    if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK
        || fmi2EnterInitializationMode(c) != fmi2OK || (shaft_start && !set_shafts(c))
        || (vr >= 0 && fmi2SetReal(c, &r, 1, &v) != fmi2OK) || fmi2ExitInitializationMode(c) != fmi2OK) {
        printf("FAIL      initialization of a valid instance failed\n");
        exit(1);
    }
}

static void initialize(fmi2Component c) { initialize_with(c, -1, 0.0); }

/* Every variable's value into out[vr]: the Reals through fmi2GetReal, the Integers through
 * fmi2GetInteger (as doubles). 1 if both calls returned fmi2OK. */
static int get_values(fmi2Component c, double *out) {
    double reals[256];
    fmi2Integer ints[256];
    size_t i;
    if (N_REAL > 0 && fmi2GetReal(c, REALS, N_REAL, reals) != fmi2OK) return 0;
    if (N_INT > 0 && fmi2GetInteger(c, INTS, N_INT, ints) != fmi2OK) return 0;
    for (i = 0; i < N_REAL; i++) out[REALS[i]] = reals[i];
    for (i = 0; i < N_INT; i++) out[INTS[i]] = (double)ints[i];
    return 1;
}

static void get_all(fmi2Component c, double *out) {
    if (!get_values(c, out)) {
        printf("FAIL      fmi2GetReal/fmi2GetInteger of all variables failed\n");
        exit(1);
    }
}

/* n steps of H from step index k0 with the drive input set first; all fmi2OK? */
static int run(fmi2Component c, int k0, int n, double drive) {
    int k;
    if (fmi2SetReal(c, &drive_vr, 1, &drive) != fmi2OK) return 0;
    for (k = k0; k < k0 + n; k++)
        if (fmi2DoStep(c, k * H, H, fmi2False) != fmi2OK) return 0;
    return 1;
}

/* A fresh instance initialised with the start values (or with one value `vr` = `v`
 * set in initialization mode, vr >= 0) and run for n steps: its values. */
static void reference_with(int vr, double v, int n, double drive, double *out) {
    DECLARE_LOG(log);
    fmi2Component c = instantiate(&log, "reference");
    initialize_with(c, vr, v);
    if (!run(c, 0, n, drive)) {
        printf("FAIL      the reference run failed: %s\n", log.message);
        exit(1);
    }
    get_all(c, out);
    fmi2FreeInstance(c);
}

static void reference(int n, double drive, double *out) { reference_with(-1, 0.0, n, drive, out); }

/* Outputs only (a rejected step may leave an input at the rejected value). */
static int outputs_equal(const double *a, const double *b) {
    size_t i;
    for (i = 0; i < NV; i++)
        if (fmu_variables[i].kind == VAR_OUTPUT && memcmp(&a[i], &b[i], sizeof(double)) != 0) return 0;
    return 1;
}

static double last_successful_time(fmi2Component c) {
    double t = NAN;
    if (fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &t) != fmi2OK) return NAN;
    return t;
}

/* ------------------------------------------------------------------ files */
static unsigned char *read_all(const char *path, size_t *size) {
    FILE *f = fopen(path, "rb");
    unsigned char *d;
    long n;
    if (f == NULL || fseek(f, 0, SEEK_END) != 0 || (n = ftell(f)) < 0 || fseek(f, 0, SEEK_SET) != 0) die(path);
    d = (unsigned char *)malloc((size_t)n + 1);
    if (d == NULL || fread(d, 1, (size_t)n, f) != (size_t)n) die(path);
    fclose(f);
    *size = (size_t)n;
    return d;
}

static void write_all(const char *path, const unsigned char *d, size_t n) {
    FILE *f = fopen(path, "wb");
    if (f == NULL || (n > 0 && fwrite(d, 1, n, f) != n) || fclose(f) != 0) die(path);
}

/* A file: URI of an absolute directory, percent-encoding everything but unreserved
 * characters and '/' (RFC 3986, RFC 8089). The caller frees it. */
static char *file_uri(const char *dir) {
    static const char hex[] = "0123456789ABCDEF";
    size_t n = strlen(dir), i, j = 0;
    char *u = (char *)malloc(8 + 3 * n + 1);
    if (u == NULL) die("out of memory");
    memcpy(u, "file://", 7);
    j = 7;
    for (i = 0; i < n; i++) {
        unsigned char ch = (unsigned char)dir[i];
        if ((ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') || ch == '/'
            || ch == '-' || ch == '_' || ch == '.' || ch == '~') {
            u[j++] = (char)ch;
        } else {
            u[j++] = '%';
            u[j++] = hex[ch >> 4];
            u[j++] = hex[ch & 15];
        }
    }
    u[j] = '\0';
    return u;
}

/* ------------------------------------------------------------------ sections */
static void api_basics(void) {
    section("API basics");
    CHECK(strcmp(fmi2GetVersion(), "2.0") == 0, "fmi2GetVersion() is \"2.0\"");
    CHECK(strcmp(fmi2GetTypesPlatform(), "default") == 0, "fmi2GetTypesPlatform() is \"default\"");
    CHECK(fmi2DoStep(NULL, 0.0, H, fmi2False) == fmi2Error && fmi2GetReal(NULL, ALL, 1, NULL) == fmi2Error,
          "calls with a NULL instance return fmi2Error (no crash)");
    fmi2FreeInstance(NULL);
    CHECK(1, "fmi2FreeInstance(NULL) is harmless");
}

static void instantiation(void) {
    DECLARE_LOG(log);
    DECLARE_LOG(quiet);
    char guid[128];
    fmi2Component c;
    int before;
    section("fmi2Instantiate: arguments");
    snprintf(guid, sizeof guid, "%s", fmu_guid);
    guid[1] = guid[1] == 'a' ? 'b' : 'a';   /* the GUID of "another build" */
    log.expect_name = "g";
    before = log.count;
    c = fmi2Instantiate("g", fmi2CoSimulation, guid, resource_uri, &log.cb, fmi2False, fmi2True);
    CHECK(c == NULL && logged(&log, before, fmi2Error, "GUID"), "a GUID mismatch: NULL, logged (%s)", log.message);
    before = log.count;
    c = fmi2Instantiate("g", fmi2CoSimulation, NULL, resource_uri, &log.cb, fmi2False, fmi2True);
    CHECK(c == NULL && logged(&log, before, fmi2Error, "GUID"), "a NULL GUID: NULL, logged");
    before = log.count;
    c = fmi2Instantiate("g", fmi2ModelExchange, fmu_guid, resource_uri, &log.cb, fmi2False, fmi2True);
    CHECK(c == NULL && logged(&log, before, fmi2Error, "co-simulation"), "fmuType fmi2ModelExchange: NULL, logged");
    log.expect_name = NULL;
    before = log.count;
    c = fmi2Instantiate("", fmi2CoSimulation, fmu_guid, resource_uri, &log.cb, fmi2False, fmi2True);
    CHECK(c == NULL && logged(&log, before, fmi2Error, "instanceName"), "an empty instanceName: NULL, logged");
    c = fmi2Instantiate(NULL, fmi2CoSimulation, fmu_guid, resource_uri, &log.cb, fmi2False, fmi2True);
    CHECK(c == NULL, "a NULL instanceName: NULL");
    c = fmi2Instantiate("g", fmi2CoSimulation, fmu_guid, resource_uri, NULL, fmi2False, fmi2True);
    CHECK(c == NULL, "NULL callback functions: NULL (no crash)");
    CHECK(log.bad_instance == 0, "every message named the instance");
    /* loggingOn = false: not one callback call, even for the refused instantiations. */
    quiet.expect_name = "q";
    c = fmi2Instantiate("q", fmi2CoSimulation, guid, resource_uri, &quiet.cb, fmi2False, fmi2False);
    CHECK(c == NULL && quiet.count == 0, "a GUID mismatch with loggingOn = false: NULL, no logger call");
}

/* A fresh instance brought to a given state machine state. */
enum { TO_INSTANTIATED, TO_INIT, TO_STEP_COMPLETE, TO_TERMINATED };
static fmi2Component fresh_in(Log *log, int where) {
    fmi2Component c = instantiate(log, "sm");
    if (where >= TO_INIT) {
        fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
        fmi2EnterInitializationMode(c);
    }
    if (where >= TO_STEP_COMPLETE && fmi2ExitInitializationMode(c) != fmi2OK) {
        printf("FAIL      initialization failed: %s\n", log->message);
        exit(1);
    }
    if (where >= TO_STEP_COMPLETE) run(c, 0, 2, drive_value);
    if (where >= TO_TERMINATED) fmi2Terminate(c);
    return c;
}

/* fmi2Error with a logged message naming `fn`, and the instance then in the error
 * state (FMI 2.0 4.2.4: a call the state machine does not allow is an error), from
 * which fmi2Reset brings it back to instantiated. */
static void wrong_state(int where, const char *fn, const char *what) {
    DECLARE_LOG(log);
    fmi2Component c = fresh_in(&log, where);
    fmi2ValueReference vr = drive_vr;
    double v = drive_value, out;
    fmi2Status st = fmi2OK;
    int before = log.count;
    if (strcmp(fn, "fmi2DoStep") == 0) st = fmi2DoStep(c, where >= TO_STEP_COMPLETE ? 2 * H : 0.0, H, fmi2False);
    else if (strcmp(fn, "fmi2SetupExperiment") == 0) st = fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    else if (strcmp(fn, "fmi2EnterInitializationMode") == 0) st = fmi2EnterInitializationMode(c);
    else if (strcmp(fn, "fmi2ExitInitializationMode") == 0) st = fmi2ExitInitializationMode(c);
    else if (strcmp(fn, "fmi2SetReal") == 0) st = fmi2SetReal(c, &vr, 1, &v);
    else if (strcmp(fn, "fmi2GetReal") == 0) st = fmi2GetReal(c, &vr, 1, &out);
    else if (strcmp(fn, "fmi2Terminate") == 0) st = fmi2Terminate(c);
    else if (strcmp(fn, "fmi2CancelStep") == 0) st = fmi2CancelStep(c);
    CHECK(st == fmi2Error && logged(&log, before, fmi2Error, fn), "%s %s: fmi2Error, logged", fn, what);
    CHECK(fmi2DoStep(c, 0.0, H, fmi2False) == fmi2Error, "  ... and the instance is in the error state");
    CHECK(fmi2Reset(c) == fmi2OK, "  ... from which fmi2Reset recovers it");
    initialize(c);
    CHECK(run(c, 0, 2, drive_value), "  ... and it initializes and steps again");
    fmi2FreeInstance(c);
}

static void state_machine(void) {
    DECLARE_LOG(log);
    fmi2Component c;
    double v[2];
    int i;
    fmi2Boolean b;
    section("co-simulation state machine (FMI 2.0 4.2.4)");
    wrong_state(TO_INSTANTIATED, "fmi2DoStep", "before initialization");
    wrong_state(TO_INIT, "fmi2DoStep", "in initialization mode");
    wrong_state(TO_INIT, "fmi2SetupExperiment", "after fmi2EnterInitializationMode");
    wrong_state(TO_INIT, "fmi2EnterInitializationMode", "twice");
    wrong_state(TO_STEP_COMPLETE, "fmi2ExitInitializationMode", "twice");
    wrong_state(TO_STEP_COMPLETE, "fmi2SetupExperiment", "after initialization");
    wrong_state(TO_INSTANTIATED, "fmi2GetReal", "before fmi2EnterInitializationMode");
    wrong_state(TO_INSTANTIATED, "fmi2Terminate", "before initialization");
    wrong_state(TO_TERMINATED, "fmi2SetReal", "after fmi2Terminate");
    wrong_state(TO_TERMINATED, "fmi2DoStep", "after fmi2Terminate");
    wrong_state(TO_STEP_COMPLETE, "fmi2CancelStep", "(steps are never asynchronous)");

    c = fresh_in(&log, TO_TERMINATED);
    CHECK(fmi2GetReal(c, ALL, 2, v) == fmi2OK, "fmi2GetReal after fmi2Terminate is allowed");
    CHECK(fmi2Reset(c) == fmi2OK, "fmi2Reset after fmi2Terminate");
    fmi2FreeInstance(c);

    c = fresh_in(&log, TO_STEP_COMPLETE);
    /* (the status is read before CHECK: argument evaluation order is unspecified) */
    i = fmi2GetRealStatus(c, fmi2LastSuccessfulTime, v) == fmi2OK;
    CHECK(i && v[0] == H + H, "fmi2GetRealStatus(fmi2LastSuccessfulTime) is the time after 2 steps (%.17g s)", v[0]);
    CHECK(fmi2GetBooleanStatus(c, fmi2Terminated, &b) == fmi2OK && b == fmi2False,
          "fmi2GetBooleanStatus(fmi2Terminated) is false");
    CHECK(fmi2GetStatus(c, fmi2DoStepStatus, NULL) == fmi2Discard, "fmi2GetStatus: fmi2Discard (no async steps)");
    {
        fmi2Integer iv = 0;
        fmi2Boolean bv = 0;
        fmi2String sv = NULL;
        CHECK(fmi2GetInteger(c, ALL, 0, &iv) == fmi2OK && fmi2SetBoolean(c, ALL, 0, &bv) == fmi2OK
              && fmi2GetString(c, ALL, 0, &sv) == fmi2OK,
              "Integer/Boolean/String access with nvr = 0: fmi2OK (nothing to do)");
        for (i = 0; i < 3; i++) {
            fmi2Component d = fresh_in(&log, TO_STEP_COMPLETE);
            int before = log.count;
            fmi2Status st = i == 0 ? fmi2GetInteger(d, ALL, 1, &iv) : i == 1 ? fmi2SetBoolean(d, ALL, 1, &bv)
                                                                             : fmi2GetString(d, ALL, 1, &sv);
            CHECK(st == fmi2Error && logged(&log, before, fmi2Error, i == 0 ? "no Integer variable"
                                                                              : "no variable of this type"),
                  "%s of value reference 0 (a Real): fmi2Error, logged",
                  i == 0 ? "fmi2GetInteger" : i == 1 ? "fmi2SetBoolean" : "fmi2GetString");
            fmi2FreeInstance(d);
        }
    }
    {
        fmi2Integer order = 1;
        double dv = 0.0;
        fmi2Component d = fresh_in(&log, TO_STEP_COMPLETE);
        CHECK(fmi2SetRealInputDerivatives(d, &drive_vr, 1, &order, &dv) == fmi2Error,
              "fmi2SetRealInputDerivatives: fmi2Error (canInterpolateInputs=false)");
        fmi2FreeInstance(d);
        d = fresh_in(&log, TO_STEP_COMPLETE);
        CHECK(fmi2GetDirectionalDerivative(d, ALL, 1, ALL, 1, &dv, &dv) == fmi2Error,
              "fmi2GetDirectionalDerivative: fmi2Error (providesDirectionalDerivative=false)");
        fmi2FreeInstance(d);
    }
    fmi2FreeInstance(c);
}

static void value_access(void) {
    DECLARE_LOG(log);
    fmi2Component c;
    fmi2ValueReference bad[2] = {0, 0}, out_vr = first_of(VAR_OUTPUT), par_vr = first_of(VAR_PARAMETER);
    double v[2] = {0.0, 0.0}, all[256], all2[256];
    size_t i;
    int before;
    section("value access");
    if (NV > 256) die("too many variables for the driver");
    c = fresh_in(&log, TO_INIT);
    get_all(c, all);
    for (i = 0; i < NV; i++)
        if (fmu_variables[i].kind != VAR_OUTPUT && memcmp(&all[i], &fmu_variables[i].start, sizeof(double)) != 0)
            break;
    CHECK(i == NV, "in initialization mode every input and parameter has its start value (bit-identical)");
    for (i = 0; i < NV; i++)
        if (!isfinite(all[i])) break;
    CHECK(i == NV, "... and the outputs of the start state are finite");
    bad[1] = (fmi2ValueReference)NV;
    before = log.count;
    CHECK(fmi2GetReal(c, bad, 2, v) == fmi2Error && logged(&log, before, fmi2Error, "value reference"),
          "fmi2GetReal of value reference %u (unknown): fmi2Error, logged (%s)", (unsigned)NV, log.message);
    fmi2FreeInstance(c);

    c = fresh_in(&log, TO_INIT);
    bad[0] = drive_vr;
    bad[1] = 0xFFFFFFFFu;
    v[0] = drive_value * 2.0;
    before = log.count;
    CHECK(fmi2SetReal(c, bad, 2, v) == fmi2Error && logged(&log, before, fmi2Error, "value reference"),
          "fmi2SetReal of value reference 4294967295 (unknown): fmi2Error, logged");
    CHECK(fmi2GetReal(c, &drive_vr, 1, v) == fmi2OK && v[0] == fmu_variables[drive_vr].start,
          "... and the valid entry of that refused call was not applied (all or nothing)");
    fmi2FreeInstance(c);

    c = fresh_in(&log, TO_INIT);
    v[0] = 1.0;
    before = log.count;
    CHECK(fmi2SetReal(c, &out_vr, 1, v) == fmi2Error && logged(&log, before, fmi2Error, "output"),
          "fmi2SetReal of the output %s in initialization mode: fmi2Error, logged", fmu_variables[out_vr].name);
    fmi2FreeInstance(c);
    c = fresh_in(&log, TO_STEP_COMPLETE);
    before = log.count;
    CHECK(fmi2SetReal(c, &out_vr, 1, v) == fmi2Error && logged(&log, before, fmi2Error, "output"),
          "fmi2SetReal of the output %s after initialization: fmi2Error, logged", fmu_variables[out_vr].name);
    fmi2FreeInstance(c);

    c = fresh_in(&log, TO_STEP_COMPLETE);
    get_all(c, all);
    v[0] = fmu_variables[par_vr].start;   /* even the same value: the parameter is fixed */
    before = log.count;
    CHECK(fmi2SetReal(c, &par_vr, 1, v) == fmi2Error && logged(&log, before, fmi2Error, "fixed"),
          "fmi2SetReal of the fixed parameter %s after initialization: fmi2Error, logged (%s)",
          fmu_variables[par_vr].name, log.message);
    get_all(c, all2);
    CHECK(same_bits(all, all2, NV), "... and nothing changed (bit-identical values)");
    fmi2FreeInstance(c);

    c = fresh_in(&log, TO_STEP_COMPLETE);
    CHECK(fmi2SetReal(c, NULL, 0, NULL) == fmi2OK && fmi2GetReal(c, NULL, 0, NULL) == fmi2OK,
          "fmi2SetReal/fmi2GetReal with nvr = 0 and NULL arrays: fmi2OK");
    CHECK(fmi2GetReal(c, NULL, 1, v) == fmi2Error, "fmi2GetReal with nvr = 1 and vr = NULL: fmi2Error (no crash)");
    fmi2FreeInstance(c);
}

/* fmi2ExitInitializationMode must refuse a parameter (or start input) value. */
static void refuse_init(const char *name, double value, const char *needle) {
    DECLARE_LOG(log);
    fmi2Component c = fresh_in(&log, TO_INIT);
    fmi2ValueReference vr = must_vr(name);
    int before;
    CHECK(fmi2SetReal(c, &vr, 1, &value) == fmi2OK, "setting %s = %g in initialization mode is accepted", name, value);
    before = log.count;
    CHECK(fmi2ExitInitializationMode(c) == fmi2Error && logged(&log, before, fmi2Error, needle),
          "  ... and fmi2ExitInitializationMode refuses it: fmi2Error, logged (%s)", log.message);
    CHECK(fmi2Reset(c) == fmi2OK, "  ... fmi2Reset, then the start values initialize");
    initialize(c);
    fmi2FreeInstance(c);
}

static void accept_init(const char *name, double value) {
    DECLARE_LOG(log);
    fmi2Component c = fresh_in(&log, TO_INIT);
    fmi2ValueReference vr = must_vr(name);
    CHECK(fmi2SetReal(c, &vr, 1, &value) == fmi2OK && fmi2ExitInitializationMode(c) == fmi2OK
          && run(c, 0, 2, drive_value), "%s = %g (allowed) initializes and steps", name, value);
    fmi2FreeInstance(c);
}

static void invalid_parameters(void) {
    const char *par = fmu_variables[first_of(VAR_PARAMETER)].name;
    section("invalid parameters: fmi2ExitInitializationMode returns fmi2Error");
    refuse_init(par, NAN, par);
    if (!is_gear) {
        refuse_init(par, -1.0, par);
        if (vr_of("input_extrapolation") >= 0) {   /* the rotors: 0 (held) or 1 (extrapolated) only */
            refuse_init("input_extrapolation", 0.5, "input_extrapolation");
            refuse_init("input_extrapolation", 2.0, "input_extrapolation");
            accept_init("input_extrapolation", 1.0);
        }
        return;
    }
    refuse_init("mu", -1.0, "mu");
    refuse_init("mu", 0.31, "mu");           /* above the mesh table's range [0, 0.3] */
    refuse_init("m1", NAN, "m1");
    refuse_init("m1", 0.0, "m1");            /* open bound: a mass must be > 0 */
    refuse_init("k_bearing", INFINITY, "k_bearing");
    refuse_init("max_internal_step", 0.0, "max_internal_step");
    refuse_init("max_internal_step", 1.5, "max_internal_step");
    refuse_init("T1", NAN, "T1");
    refuse_init("T1", 10001.0, "T1");        /* the build's torque limit is 10000 N.m */
    refuse_init("backlash", -1e-5, "backlash");
    refuse_init("backlash", 0.2, "backlash"); /* the contract's range is [0, 0.1] m */
    accept_init("backlash", 0.0);            /* no backlash: coast contact as soon as the approach is negative */
    accept_init("T1", -1000.0);              /* the coast flanks carry a negative pinion torque */
    accept_init("mu", 0.3);                  /* the table's last mu is allowed */
    accept_init("mu", 0.0);
}

static unsigned char *serialize(fmi2Component c, fmi2FMUstate s, size_t *n);

/* A rejected input at step time: fmi2Discard, outputs and time unchanged; then the
 * instance is in stepFailed, where fmi2SetReal and fmi2DoStep are errors (FMI 2.0
 * 4.2.4), and fmi2SetFMUstate of an earlier state brings it back. The continued run
 * must be bit-identical to one that never saw the bad value. */
static void bad_input(fmi2ValueReference vr, double bad, int mode, const double *ref_after) {
    DECLARE_LOG(log);
    fmi2Component c = instantiate(&log, "bad-input");
    fmi2FMUstate s = NULL, p = NULL;
    double before_vals[256], after_vals[256], t0;
    unsigned char *blob_before, *blob_after;
    size_t n, x_at = OFF_X(NV), x_len = 8 * model_n_states();
    int before;
    initialize(c);
    run(c, 0, 5, drive_value);
    CHECK(fmi2GetFMUstate(c, &s) == fmi2OK, "%s = %g: took the FMU state at t = 5 ms", fmu_variables[vr].name, bad);
    CHECK(fmi2SetReal(c, &vr, 1, &bad) == fmi2OK, "  ... fmi2SetReal of the bad value is accepted (checked by the step)");
    get_all(c, before_vals);
    t0 = last_successful_time(c);
    fmi2GetFMUstate(c, &p);
    blob_before = serialize(c, p, &n);
    before = log.count;
    CHECK(fmi2DoStep(c, 5 * H, H, fmi2False) == fmi2Discard && logged(&log, before, fmi2Discard, fmu_variables[vr].name),
          "  ... fmi2DoStep: fmi2Discard, logged (%s)", log.message);
    get_all(c, after_vals);
    CHECK(outputs_equal(before_vals, after_vals) && last_successful_time(c) == t0,
          "  ... the outputs and the time are unchanged (bit-identical)");
    /* The state vector itself (not all of it is an output): compare the serialized time
     * and x of the FMU states before and after the refused step. */
    fmi2GetFMUstate(c, &p);
    blob_after = serialize(c, p, &n);
    CHECK(memcmp(blob_before + OFF_TIME, blob_after + OFF_TIME, 8) == 0
          && memcmp(blob_before + x_at, blob_after + x_at, x_len) == 0,
          "  ... and so is the state vector x (%lu doubles, bit-identical in the serialized state)",
          (unsigned long)model_n_states());
    free(blob_before);
    free(blob_after);
    fmi2FreeFMUstate(c, &p);
    if (mode == 0) {
        CHECK(fmi2SetReal(c, &drive_vr, 1, &drive_value) == fmi2Error, "  ... fmi2SetReal in stepFailed: fmi2Error");
    } else {
        CHECK(fmi2DoStep(c, 5 * H, H, fmi2False) == fmi2Error, "  ... fmi2DoStep in stepFailed: fmi2Error");
    }
    CHECK(fmi2SetFMUstate(c, s) == fmi2OK, "  ... fmi2SetFMUstate of the earlier state: fmi2OK");
    CHECK(run(c, 5, 5, drive_value), "  ... and the instance continues");
    get_all(c, after_vals);
    CHECK(same_bits(after_vals, ref_after, NV), "  ... bit-identically to a run that never saw the bad value");
    fmi2FreeFMUstate(c, &s);
    fmi2FreeInstance(c);
}

static void bad_inputs(void) {
    double ref[256];
    size_t i;
    int mode = 0;
    section("bad inputs at step time: fmi2Discard, state unchanged, recover with fmi2SetFMUstate");
    reference(10, drive_value, ref);
    for (i = 0; i < NV; i++)
        if (fmu_variables[i].kind == VAR_INPUT) bad_input((fmi2ValueReference)i, NAN, (mode++) % 2, ref);
    if (is_gear) {
        fmi2ValueReference t1 = must_vr("T1");
        bad_input(t1, INFINITY, 0, ref);
        bad_input(t1, -INFINITY, 1, ref);
        bad_input(t1, 10000.5, 0, ref);      /* |T1| > 10000 N.m, the build's limit */
        bad_input(t1, -10001.0, 1, ref);
    }
}

/* Step arguments the FMU must refuse with fmi2Discard. */
static void bad_step(double t, double h, const char *what) {
    DECLARE_LOG(log);
    fmi2Component c = instantiate(&log, "bad-step");
    double a[256], b[256], t0;
    int before;
    initialize(c);
    run(c, 0, 3, drive_value);
    get_all(c, a);
    t0 = last_successful_time(c);
    before = log.count;
    CHECK(fmi2DoStep(c, t, h, fmi2False) == fmi2Discard && logged(&log, before, fmi2Discard, "discarded"),
          "fmi2DoStep(t = %g, h = %g), %s: fmi2Discard, logged", t, h, what);
    get_all(c, b);
    CHECK(same_bits(a, b, NV) && last_successful_time(c) == t0, "  ... values and time unchanged (bit-identical)");
    CHECK(fmi2Terminate(c) == fmi2OK, "  ... fmi2Terminate in stepFailed: fmi2OK");
    fmi2FreeInstance(c);
}

static void step_arguments(void) {
    DECLARE_LOG(log);
    fmi2Component c;
    double v[256];
    fmi2Status st;
    size_t i;
    section("step arguments");
    bad_step(3 * H, 0.0, "zero step size");
    bad_step(3 * H, -H, "negative step size");
    bad_step(3 * H, NAN, "NaN step size");
    bad_step(3 * H, INFINITY, "infinite step size");
    bad_step(4 * H, H, "currentCommunicationPoint ahead of the FMU's time");
    bad_step(2 * H, H, "currentCommunicationPoint behind the FMU's time");
    bad_step(NAN, H, "NaN currentCommunicationPoint");
    /* The glue accepts a communication point within 1e-9 (relative to max(1, |t|)) of
     * its time: importers accumulate t += h with round-off. */
    c = instantiate(&log, "jitter");
    initialize(c);
    CHECK(fmi2DoStep(c, 1e-12, H, fmi2False) == fmi2OK, "fmi2DoStep at t = 1e-12 s (round-off of t = 0): fmi2OK");
    fmi2FreeInstance(c);
    /* A tiny positive step is valid; it must not produce anything non-finite. */
    c = instantiate(&log, "tiny");
    initialize(c);
    st = fmi2DoStep(c, 0.0, 1e-300, fmi2False);
    get_all(c, v);
    for (i = 0; i < NV; i++)
        if (!isfinite(v[i])) break;
    CHECK((st == fmi2OK || st == fmi2Discard) && i == NV, "fmi2DoStep with h = 1e-300 s: status %d, values finite",
          (int)st);
    fmi2FreeInstance(c);
}

/* A step that would need more than MODEL_MAX_SUBSTEPS internal steps must be refused
 * before doing the work. */
static void refused_quickly(const char *param, double value, double h, const char *what) {
    DECLARE_LOG(log);
    fmi2Component c = instantiate(&log, "bounded");
    double t0, dt;
    fmi2Status st;
    int before;
    if (param != NULL) initialize_with(c, (int)must_vr(param), value);
    else initialize(c);
    before = log.count;
    t0 = now_s();
    st = fmi2DoStep(c, 0.0, h, fmi2False);
    dt = now_s() - t0;
    CHECK(st == fmi2Discard && logged(&log, before, fmi2Discard, "internal steps"),
          "%s: fmi2Discard, logged (%s)", what, log.message);
    CHECK(dt < QUICK_S, "  ... returned after %.2g s (< %g s)", dt, QUICK_S);
    fmi2FreeInstance(c);
}

static void work_bounds(void) {
    if (vr_of("max_internal_step") < 0) return;
    section("bounded work per fmi2DoStep (MODEL_MAX_SUBSTEPS = 2,000,000)");
    refused_quickly(NULL, 0.0, 1000.0, "a 1000 s communication step");
    if (is_gear) {   /* the gear pair's contract bounds max_internal_step to [1e-8, 1] s */
        refused_quickly("max_internal_step", 1e-8, 1.0, "max_internal_step = 1e-8 s (the lower bound) with a 1 s step");
        refuse_init("max_internal_step", 1e-11, "max_internal_step");
    } else {
        refused_quickly("max_internal_step", 1e-11, 1.0, "max_internal_step = 1e-11 s with a 1 s step");
    }
}

/* ------------------------------------------------------------------ FMU state */
static unsigned char *serialize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    unsigned char *b;
    if (fmi2SerializedFMUstateSize(c, s, n) != fmi2OK) die("fmi2SerializedFMUstateSize failed");
    b = (unsigned char *)malloc(*n);
    if (b == NULL || fmi2SerializeFMUstate(c, s, (fmi2Byte *)b, *n) != fmi2OK) die("fmi2SerializeFMUstate failed");
    return b;
}

static void reseal(unsigned char *b, size_t n) { sha256(b, n - SHA256_DIGEST, b + n - SHA256_DIGEST); }

static void put_u32(unsigned char *p, unsigned v) {
    p[0] = (unsigned char)(v & 0xffu); p[1] = (unsigned char)((v >> 8) & 0xffu);
    p[2] = (unsigned char)((v >> 16) & 0xffu); p[3] = (unsigned char)((v >> 24) & 0xffu);
}

/* Deserialize must refuse (fmi2Error, logged, *FMUstate left NULL). */
static int refused(fmi2Component c, Log *log, const unsigned char *b, size_t n) {
    fmi2FMUstate s = NULL;
    int before = log->count;
    fmi2Status st = fmi2DeSerializeFMUstate(c, (const fmi2Byte *)b, n, &s);
    if (st == fmi2OK) fmi2FreeFMUstate(c, &s);   /* wrongly accepted: do not leak it */
    return st == fmi2Error && s == NULL && logged(log, before, fmi2Error, "fmi2DeSerializeFMUstate");
}

static void fmu_state(void) {
    DECLARE_LOG(log);
    DECLARE_LOG(log2);
    fmi2Component c = instantiate(&log, "state"), d;
    fmi2FMUstate s = NULL, s2 = NULL, r = NULL;
    double a[256], b[256], ref[256], t_snap;
    unsigned char *blob, *blob2, *m;
    size_t n, n2, pos, nv = NV, nx = model_n_states();
    int ok, before;
    section("FMU state: get/set rollback and serialization");
    reference(40, drive_value, ref);
    initialize(c);
    run(c, 0, 20, drive_value);
    t_snap = last_successful_time(c);
    CHECK(fmi2GetFMUstate(c, &s) == fmi2OK && s != NULL, "fmi2GetFMUstate at t = 20 ms");
    run(c, 20, 20, drive_value);
    get_all(c, a);
    CHECK(same_bits(a, ref, NV), "a run with a state taken midway equals the reference run (bit-identical)");
    CHECK(fmi2SetFMUstate(c, s) == fmi2OK && last_successful_time(c) == t_snap,
          "fmi2SetFMUstate rolls back to t = 20 ms");
    CHECK(run(c, 20, 20, drive_value), "  ... and the same 20 steps again");
    get_all(c, b);
    CHECK(same_bits(a, b, NV), "  ... give bit-identical values");
    CHECK(fmi2GetFMUstate(c, &s) == fmi2OK, "fmi2GetFMUstate into an existing state (overwritten in place)");
    CHECK(fmi2FreeFMUstate(c, &s) == fmi2OK && s == NULL, "fmi2FreeFMUstate sets the pointer to NULL");
    CHECK(fmi2SetFMUstate(c, NULL) == fmi2Error, "fmi2SetFMUstate(NULL): fmi2Error");
    fmi2FreeInstance(c);

    /* Serialize -> deserialize into a FRESH instance (never initialized), continue. */
    c = instantiate(&log, "state");
    initialize(c);
    run(c, 0, 20, drive_value);
    fmi2GetFMUstate(c, &s2);
    blob = serialize(c, s2, &n);
    CHECK(n == (size_t)OFF_X(nv) + 8 * nx + SHA256_DIGEST, "the serialized state has %lu bytes (the documented layout)",
          (unsigned long)n);
    {
        unsigned char small[16];
        CHECK(fmi2SerializeFMUstate(c, s2, (fmi2Byte *)small, sizeof small) == fmi2Error,
              "fmi2SerializeFMUstate into a too small buffer: fmi2Error");
    }
    fmi2FreeFMUstate(c, &s2);
    fmi2FreeInstance(c);   /* the source is gone: the blob alone carries the state */
    d = instantiate(&log2, "fresh");
    CHECK(fmi2DeSerializeFMUstate(d, (const fmi2Byte *)blob, n, &r) == fmi2OK && r != NULL,
          "fmi2DeSerializeFMUstate into a fresh instance");
    CHECK(fmi2SetFMUstate(d, r) == fmi2OK && last_successful_time(d) == t_snap, "  ... fmi2SetFMUstate: t = 20 ms");
    CHECK(run(d, 20, 20, drive_value), "  ... it continues");
    get_all(d, b);
    CHECK(same_bits(b, ref, NV), "  ... bit-identically to the uninterrupted run");
    fmi2GetFMUstate(d, &r);
    blob2 = serialize(d, r, &n2);
    c = instantiate(&log, "again");
    initialize(c);
    run(c, 0, 40, drive_value);
    fmi2GetFMUstate(c, &s2);
    m = serialize(c, s2, &n);
    CHECK(n == n2 && memcmp(m, blob2, n) == 0, "  ... and its state serializes to the same bytes as the uninterrupted one");
    free(m);
    free(blob2);
    fmi2FreeFMUstate(c, &s2);
    fmi2FreeInstance(c);

    /* Damaged blobs: always fmi2Error and no state, never a crash. */
    m = (unsigned char *)malloc(n + 1);
    if (m == NULL) die("out of memory");
    CHECK(refused(d, &log2, blob, n - 1) && refused(d, &log2, blob, n / 2) && refused(d, &log2, blob, 0)
          && refused(d, &log2, blob, OFF_VALUES), "a truncated blob (n-1, n/2, 0, header only bytes): fmi2Error");
    memcpy(m, blob, n);
    m[n] = 0;
    CHECK(refused(d, &log2, m, n + 1), "a blob one byte too long: fmi2Error");
    CHECK(refused(d, &log2, NULL, n), "a NULL blob: fmi2Error");
    {
        static const struct { size_t off; const char *what; } at[] = {
            {0, "magic"}, {OFF_VERSION, "format version"}, {OFF_NV, "variable count"}, {OFF_NX, "state count"},
            {OFF_MACHINE, "state machine state"}, {OFF_FLAGS, "flags"}, {OFF_GUID + 1, "GUID"},
            {OFF_GUID + 20, "GUID (middle)"}, {OFF_TIME + 7, "time (sign/exponent byte)"},
            {OFF_VALUES + 3, "first value (mantissa byte)"}};
        size_t k;
        for (k = 0; k < sizeof at / sizeof at[0]; k++) {
            memcpy(m, blob, n);
            m[at[k].off] ^= 0x10;
            CHECK(refused(d, &log2, m, n), "one flipped byte in the %s (offset %lu): fmi2Error (%s)", at[k].what,
                  (unsigned long)at[k].off, log2.message);
        }
        if (nx > 0) {
            memcpy(m, blob, n);
            m[OFF_X(nv) + 8 * nx - 1] ^= 0x10;
            CHECK(refused(d, &log2, m, n), "one flipped byte in the last state double: fmi2Error");
        }
        memcpy(m, blob, n);
        m[n - SHA256_DIGEST] ^= 0x10;
        CHECK(refused(d, &log2, m, n), "one flipped byte in the checksum: fmi2Error (%s)", log2.message);
    }
    ok = 1;
    for (pos = 0; pos < n && ok; pos++) {
        memcpy(m, blob, n);
        m[pos] ^= 0x01;
        ok = refused(d, &log2, m, n);
        memcpy(m, blob, n);
        m[pos] ^= 0x80;
        ok = ok && refused(d, &log2, m, n);
    }
    CHECK(ok, "every one of the %lu bytes flipped (bit 0 and bit 7): fmi2Error%s", (unsigned long)n,
          ok ? "" : " -- accepted at an offset");
    /* Another build: its GUID in the field (resealed, so only the GUID differs). */
    memcpy(m, blob, n);
    m[OFF_GUID + 1] = (unsigned char)(m[OFF_GUID + 1] == 'a' ? 'b' : 'a');
    reseal(m, n);
    before = log2.count;
    CHECK(refused(d, &log2, m, n) && logged(&log2, before, fmi2Error, "another FMU build"),
          "a blob of another build (other GUID, valid checksum): fmi2Error, logged (%s)", log2.message);
    memcpy(m, blob, n);
    put_u32(m + OFF_NX, (unsigned)nx + 1u);
    reseal(m, n);
    CHECK(refused(d, &log2, m, n), "a blob claiming another state count (valid checksum): fmi2Error");
    memcpy(m, blob, n);
    put_u32(m + OFF_VERSION, 1u);   /* format 1: before the Integer outputs */
    reseal(m, n);
    before = log2.count;
    CHECK(refused(d, &log2, m, n) && logged(&log2, before, fmi2Error, "format version 2"),
          "a blob of the former format version 1 (valid checksum): fmi2Error, logged (%s)", log2.message);
    /* After all this the instance (now in the error state) still takes a good state. */
    CHECK(fmi2DeSerializeFMUstate(d, (const fmi2Byte *)blob, n, &r) == fmi2OK && fmi2SetFMUstate(d, r) == fmi2OK
          && run(d, 20, 20, drive_value), "after the refusals the instance takes the good blob and continues");
    get_all(d, b);
    CHECK(same_bits(b, ref, NV), "  ... bit-identically");
    fmi2FreeFMUstate(d, &r);
    fmi2FreeInstance(d);
    free(m);
    free(blob);
}

/* Blobs with a valid checksum whose content is not a state this FMU can be in:
 * refused by the glue's consistency checks (it re-derives the outputs from the state). */
static void forged_states(void) {
    DECLARE_LOG(log);
    fmi2Component c = instantiate(&log, "forge");
    fmi2FMUstate s = NULL;
    unsigned char *blob, *m;
    size_t n, nv = NV, theta1 = must_vr("theta1"), mu = must_vr("mu");
    double nan = NAN, v;
    section("forged FMU states (valid checksum, inconsistent content): fmi2Error");
    initialize(c);
    run(c, 0, 10, drive_value);
    fmi2GetFMUstate(c, &s);
    blob = serialize(c, s, &n);
    fmi2FreeFMUstate(c, &s);
    m = (unsigned char *)malloc(n);
    if (m == NULL) die("out of memory");
#define FORGE(edit, what) do { memcpy(m, blob, n); edit; reseal(m, n); \
        CHECK(refused(c, &log, m, n), "%s: fmi2Error (%s)", what, log.message); } while (0)
    FORGE(put_u32(m + OFF_MACHINE, 0u), "state machine state 0");
    FORGE(put_u32(m + OFF_MACHINE, (unsigned)M_FATAL), "state machine state fatal");
    FORGE(put_u32(m + OFF_FLAGS, 4u), "undefined flag bits");
    FORGE(put_u32(m + OFF_FLAGS, 0u), "stepComplete but not initialized");
    FORGE(memcpy(m + OFF_TIME, &nan, 8), "time NaN");
    FORGE(memcpy(m + OFF_X(nv), &nan, 8), "state x[0] NaN");
    FORGE((memcpy(&v, m + OFF_VALUES + 8 * theta1, 8), v = nextafter(v, 10.0), memcpy(m + OFF_VALUES + 8 * theta1, &v, 8)),
          "output theta1 one ulp off its state");
    FORGE((v = -1.0, memcpy(m + OFF_VALUES + 8 * must_vr("contact_state"), &v, 8)),
          "output contact_state -1 while the state is on the drive flanks");
    FORGE((v = 0.1, memcpy(m + OFF_VALUES + 8 * mu, &v, 8)), "parameter mu in values differs from the fixed one");
    FORGE((v = 0.31, memcpy(m + OFF_VALUES + 8 * mu, &v, 8), memcpy(m + OFF_FIXED(nv) + 8 * mu, &v, 8)),
          "parameter mu = 0.31 (above the table)");
#undef FORGE
    CHECK(fmi2DeSerializeFMUstate(c, (const fmi2Byte *)blob, n, &s) == fmi2OK && fmi2SetFMUstate(c, s) == fmi2OK
          && run(c, 10, 2, drive_value), "the genuine blob is still accepted afterwards");
    fmi2FreeFMUstate(c, &s);
    fmi2FreeInstance(c);
    free(m);
    free(blob);
}

static void reset(void) {
    DECLARE_LOG(log);
    fmi2Component c = instantiate(&log, "reset");
    double first[256], second[256], init_vals[256], ref[256];
    fmi2ValueReference mu;
    size_t i;
    section("fmi2Reset");
    reference(30, drive_value, ref);
    if (is_gear) {   /* a non-default parameter before the first run, to see it reset */
        mu = must_vr("mu");
        initialize_with(c, (int)mu, 0.1);
    } else {
        initialize(c);
    }
    run(c, 0, 30, drive_value * 1.5);
    CHECK(fmi2Reset(c) == fmi2OK, "fmi2Reset after 30 steps with other values");
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmi2EnterInitializationMode(c);
    get_all(c, init_vals);
    for (i = 0; i < NV; i++)
        if (fmu_variables[i].kind != VAR_OUTPUT && memcmp(&init_vals[i], &fmu_variables[i].start, 8) != 0) break;
    CHECK(i == NV, "  ... every input and parameter is back at its start value (bit-identical)");
    CHECK(fmi2ExitInitializationMode(c) == fmi2OK && run(c, 0, 30, drive_value), "  ... initializes and runs again");
    get_all(c, first);
    CHECK(same_bits(first, ref, NV), "  ... bit-identically to a fresh instance");
    CHECK(fmi2Reset(c) == fmi2OK, "a second fmi2Reset");
    initialize(c);
    run(c, 0, 30, drive_value);
    get_all(c, second);
    CHECK(same_bits(first, second, NV), "  ... the second initialization gives the same values as the first");
    fmi2FreeInstance(c);
}

/* ------------------------------------------------------------------ independence, threads */
typedef struct {
    int par;            /* a parameter set in initialization mode (-1: none) */
    double par_value, drive;
    int steps;
    double out[256];
    int ok;
} Job;

static void *job_run(void *arg) {
    Job *j = (Job *)arg;
    DECLARE_LOG(log);
    fmi2Component c = instantiate_as(&log, "thread", 1);
    j->ok = 0;
    if (c == NULL) return NULL;
    fmi2ValueReference par = (fmi2ValueReference)j->par;
    if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK
        && fmi2EnterInitializationMode(c) == fmi2OK
        && (j->par < 0 || fmi2SetReal(c, &par, 1, &j->par_value) == fmi2OK)
        && fmi2ExitInitializationMode(c) == fmi2OK
        && run(c, 0, j->steps, j->drive) && get_values(c, j->out))
        j->ok = 1;
    fmi2FreeInstance(c);
    return NULL;
}

static void independence(int steps) {
    DECLARE_LOG(la);
    DECLARE_LOG(lb);
    fmi2Component a = instantiate(&la, "a"), b = instantiate(&lb, "b");
    double ref_a[256], ref_b[256], va[256], vb[256];
    Job jobs[4];
    pthread_t th[4];
    int k, i, ok = 1;
    /* b has another input and another parameter (the first one, x 1.1, a valid value for
     * every model): state or a prepared model shared between instances would show. */
    int par = (int)first_of(VAR_PARAMETER);
    double par_b = fmu_variables[par].start * 1.1;
    section("independence of instances");
    reference(steps, drive_value, ref_a);
    reference_with(par, par_b, steps, drive_value * 0.5, ref_b);
    initialize(a);
    initialize_with(b, par, par_b);
    for (k = 0; k < steps && ok; k++)
        ok = run(a, k, 1, drive_value) && run(b, k, 1, drive_value * 0.5);
    get_all(a, va);
    get_all(b, vb);
    CHECK(ok && same_bits(va, ref_a, NV) && same_bits(vb, ref_b, NV),
          "two instances stepped alternately (b: other %s and %s) each equal their run alone (bit-identical)",
          fmu_variables[drive_vr].name, fmu_variables[par].name);
    CHECK(!same_bits(ref_a, ref_b, NV), "  ... (and their results differ, so the check can see cross-talk)");
    fmi2FreeInstance(a);
    fmi2FreeInstance(b);
    for (i = 0; i < 4; i++) {
        jobs[i].par = i % 2 ? par : -1;
        jobs[i].par_value = par_b;
        jobs[i].drive = i % 2 ? drive_value * 0.5 : drive_value;
        jobs[i].steps = steps;
    }
    for (i = 0; i < 4; i++)
        if (pthread_create(&th[i], NULL, job_run, &jobs[i]) != 0) die("pthread_create");
    for (i = 0; i < 4; i++) pthread_join(th[i], NULL);
    for (i = 0; i < 4; i++)
        ok = ok && jobs[i].ok && same_bits(jobs[i].out, i % 2 ? ref_b : ref_a, NV);
    CHECK(ok, "four instances on four concurrent pthreads equal the serial runs (bit-identical)");
}

/* ------------------------------------------------------------------ contact state (gear pair) */
static int contact_state_now(fmi2Component c, fmi2Integer *v) {
    fmi2ValueReference cs = must_vr("contact_state");
    return fmi2GetInteger(c, &cs, 1, v) == fmi2OK;
}

/* The Integer output contact_state through fmi2GetInteger: its value-reference checks and
 * state machine as for the Reals, and its value: the sign of F_mesh, for both flanks. */
static void contact_state_access(void) {
    DECLARE_LOG(log);
    fmi2ValueReference cs = must_vr("contact_state"), t1 = must_vr("T1"), fm = must_vr("F_mesh");
    fmi2ValueReference start[2] = {must_vr("T1"), must_vr("omega1_start")}, unknown = (fmi2ValueReference)NV;
    fmi2Component c;
    fmi2Integer iv = 7;
    double v = 0.0, backward[2] = {-1000.0, -31.56}, f;
    int before, k, ok, seen[3] = {0, 0, 0};
    section("contact_state: an Integer output (fmi2GetInteger)");
    CHECK(fmu_variables[cs].is_integer && fmu_variables[cs].kind == VAR_OUTPUT && N_INT == 1 && INTS[0] == cs,
          "contact_state is an Integer output, the only Integer variable");
    c = fresh_in(&log, TO_INSTANTIATED);
    before = log.count;
    CHECK(fmi2GetInteger(c, &cs, 1, &iv) == fmi2Error && logged(&log, before, fmi2Error, "fmi2GetInteger"),
          "fmi2GetInteger before initialization mode: fmi2Error, logged");
    fmi2FreeInstance(c);
    c = fresh_in(&log, TO_INIT);
    CHECK(contact_state_now(c, &iv) && iv == 1, "in initialization mode (T1 = 1000 N.m): 1, the drive flanks");
    /* (the calls are made before CHECK: its arguments' evaluation order is unspecified) */
    ok = fmi2SetReal(c, start, 2, backward) == fmi2OK && contact_state_now(c, &iv) && iv == -1;
    CHECK(ok, "  ... T1 = -1000 N.m, omega1_start = -31.56 rad/s set: -1, the coast flanks (%d)", (int)iv);
    ok = fmi2ExitInitializationMode(c) == fmi2OK && contact_state_now(c, &iv) && iv == -1
         && fmi2GetReal(c, &fm, 1, &f) == fmi2OK && f < 0.0;
    CHECK(ok, "  ... initialized backward on the coast flanks: -1 and F_mesh = %g N < 0", f);
    CHECK(run(c, 0, 20, -1000.0) && contact_state_now(c, &iv) && iv == -1,
          "  ... driving backward for 20 ms stays on the coast flanks");
    fmi2FreeInstance(c);
#define REFUSED(call, needle, what) do { fmi2Component d_ = fresh_in(&log, TO_STEP_COMPLETE); \
        before = log.count; (void)d_; \
        CHECK((call) == fmi2Error && logged(&log, before, fmi2Error, needle), "%s: fmi2Error, logged (%s)", what, \
              log.message); fmi2FreeInstance(d_); } while (0)
    REFUSED(fmi2GetReal(d_, &cs, 1, &v), "no Real variable", "fmi2GetReal of contact_state");
    REFUSED(fmi2GetInteger(d_, &t1, 1, &iv), "no Integer variable", "fmi2GetInteger of T1 (a Real)");
    REFUSED(fmi2GetInteger(d_, &unknown, 1, &iv), "no Integer variable", "fmi2GetInteger of an unknown reference");
    REFUSED(fmi2GetInteger(d_, &cs, 1, NULL), "NULL", "fmi2GetInteger into NULL");
    REFUSED(fmi2SetInteger(d_, &cs, 1, &iv), "output", "fmi2SetInteger of contact_state");
    REFUSED(fmi2SetReal(d_, &cs, 1, &v), "no Real variable", "fmi2SetReal of contact_state");
#undef REFUSED
    /* The reversing torque of issue 10 (T1 = 1000 + 3000 sin(2 pi 10 t) N.m, T2 at its start):
     * drive, free and coast all occur, and contact_state is the sign of F_mesh at every step. */
    c = instantiate(&log, "reversing");
    initialize(c);
    ok = 1;
    for (k = 0; k < 150 && ok; k++) {
        double torque = 1000.0 + 3000.0 * sin(2.0 * 3.14159265358979323846 * 10.0 * k * H);
        ok = fmi2SetReal(c, &t1, 1, &torque) == fmi2OK && fmi2DoStep(c, k * H, H, fmi2False) == fmi2OK
             && contact_state_now(c, &iv) && fmi2GetReal(c, &fm, 1, &f) == fmi2OK
             && iv == (f > 0.0) - (f < 0.0) && iv >= -1 && iv <= 1;
        if (ok) seen[iv + 1] = 1;
    }
    CHECK(ok, "reversing torque, 150 ms: fmi2OK, contact_state = sign(F_mesh) at every step (%d steps)", k);
    CHECK(seen[0] && seen[1] && seen[2], "  ... with coast (%d), free (%d) and drive (%d) contact", seen[0], seen[1],
          seen[2]);
    fmi2FreeInstance(c);
}

/* ------------------------------------------------------------------ shafts */
/* The shafts the gear pair carries: parameters k_shaft_in, d_shaft_in, k_shaft_out,
 * d_shaft_out (all 0: no shafts, the model as ever), far-end inputs phi_in, w_in, phi_out,
 * w_out, known from the time they were set and moving at their speed: their age (the time
 * since then) is the state vector's x[12], and tau_in, tau_out take the far ends at that age.
 * The values: the drivetrain's shafts (2e4 N.m/rad, 10 N.m.s/rad; 2e5, 100), the far ends
 * at the operating point of the start values (T1 and T2 carried by the shafts, not inputs). */
#define K_IN 2e4
#define D_IN 10.0
#define K_OUT 2e5
#define D_OUT 100.0
static const char *const SHAFT_PARAMETERS[4] = {"k_shaft_in", "d_shaft_in", "k_shaft_out", "d_shaft_out"};
static const char *const FAR_ENDS[4] = {"phi_in", "w_in", "phi_out", "w_out"};

/* In initialization mode: both shafts, T1 = T2 = 0, the input shaft twisted by the start T1
 * (phi_in = T1 / k_in, w_in = omega1_start) and the output shaft by the start T2 against the
 * gear's static equilibrium (read in initialization mode): phi_out = theta2 - T2 / k_out,
 * w_out = omega2. 1 if every call returned fmi2OK. */
static int set_shafts(fmi2Component c) {
    const double par[4] = {K_IN, D_IN, K_OUT, D_OUT}, zero[2] = {0.0, 0.0};
    fmi2ValueReference pv[4], fv[4], tv[2] = {must_vr("T1"), must_vr("T2")};
    fmi2ValueReference gv[2] = {must_vr("theta2"), must_vr("omega2")};
    double g[2], t1 = fmu_variables[tv[0]].start, t2 = fmu_variables[tv[1]].start;
    int i;
    for (i = 0; i < 4; i++) {
        pv[i] = must_vr(SHAFT_PARAMETERS[i]);
        fv[i] = must_vr(FAR_ENDS[i]);
    }
    far_start[0] = t1 / K_IN;
    far_start[1] = fmu_variables[must_vr("omega1_start")].start;
    if (fmi2SetReal(c, pv, 4, par) != fmi2OK || fmi2SetReal(c, tv, 2, zero) != fmi2OK
        || fmi2SetReal(c, fv, 2, far_start) != fmi2OK || fmi2GetReal(c, gv, 2, g) != fmi2OK)
        return 0;
    far_start[2] = g[0] - t2 / K_OUT;
    far_start[3] = g[1];
    return fmi2SetReal(c, fv + 2, 2, far_start + 2) == fmi2OK;
}

static fmi2Component shaft_instance(Log *log, const char *name) {
    fmi2Component c = instantiate(log, name);
    shaft_start = 1;
    initialize(c);
    shaft_start = 0;
    return c;
}

/* n steps of H from step index k0 with the inputs held (the far ends moving at their speed). */
static int run_held(fmi2Component c, int k0, int n) {
    int k;
    for (k = k0; k < k0 + n; k++)
        if (fmi2DoStep(c, k * H, H, fmi2False) != fmi2OK) return 0;
    return 1;
}

static double value_of(fmi2Component c, const char *name) {
    fmi2ValueReference vr = must_vr(name);
    double v = NAN;
    if (fmi2GetReal(c, &vr, 1, &v) != fmi2OK) return NAN;
    return v;
}

/* tau_in, tau_out of the outputs theta1, omega1, theta2, omega2 and the far ends far_start at
 * the age `age` (helical_gear_pair.c model_outputs: the same operations, hence the same bits). */
static void shaft_torques(fmi2Component c, double age, double *tau) {
    double th1 = value_of(c, "theta1"), w1 = value_of(c, "omega1"), th2 = value_of(c, "theta2");
    double w2 = value_of(c, "omega2");
    tau[0] = K_IN * ((far_start[0] + far_start[1] * age) - th1) + D_IN * (far_start[1] - w1);
    tau[1] = K_OUT * (th2 - (far_start[2] + far_start[3] * age)) + D_OUT * (w2 - far_start[3]);
}

/* The age x[12] in a serialized FMU state. */
static double serialized_age(fmi2Component c) {
    fmi2FMUstate s = NULL;
    unsigned char *b;
    size_t n;
    double age = NAN;
    if (fmi2GetFMUstate(c, &s) != fmi2OK) return NAN;
    b = serialize(c, s, &n);
    memcpy(&age, b + OFF_X(NV) + 8 * 12, sizeof age);
    free(b);
    fmi2FreeFMUstate(c, &s);
    return age;
}

static void shafts(void) {
    DECLARE_LOG(log);
    fmi2Component c, d;
    fmi2FMUstate s = NULL;
    fmi2ValueReference fv[4], par;
    double a[256], b[256], tau[2], got[2], age, v, saved_drive = drive_value, ref[256], moved[4];
    unsigned char *blob;
    size_t n, i;
    int before, k, ok;
    for (i = 0; i < 4; i++) fv[i] = must_vr(FAR_ENDS[i]);
    section("shafts: invalid shaft parameters (fmi2ExitInitializationMode: fmi2Error)");
    refuse_init("k_shaft_in", -1.0, "k_shaft_in");
    refuse_init("k_shaft_in", 1e10, "k_shaft_in");       /* the range is [0, 1e10) */
    refuse_init("d_shaft_in", NAN, "d_shaft_in");
    refuse_init("k_shaft_out", INFINITY, "k_shaft_out");
    refuse_init("d_shaft_out", 1e8, "d_shaft_out");      /* [0, 1e8) */
    refuse_init("d_shaft_out", -1e-9, "d_shaft_out");
    accept_init("k_shaft_in", 0.0);
    accept_init("k_shaft_out", 2e5);                     /* one shaft, its far end at rest at 0 */
    c = fresh_in(&log, TO_STEP_COMPLETE);
    par = must_vr("k_shaft_in");
    v = 2e4;
    before = log.count;
    CHECK(fmi2SetReal(c, &par, 1, &v) == fmi2Error && logged(&log, before, fmi2Error, "fixed"),
          "fmi2SetReal of k_shaft_in after initialization: fmi2Error, logged (%s)", log.message);
    fmi2FreeInstance(c);

    section("shafts: bad far ends at step time (fmi2Discard, state unchanged, rollback continues)");
    shaft_start = 1;        /* every instance of bad_input with the shafts, T1 = T2 = 0 */
    drive_value = 0.0;
    reference(10, drive_value, ref);
    for (i = 0; i < 4; i++) {
        int angle = i % 2 == 0;
        bad_input(fv[i], INFINITY, 0, ref);
        bad_input(fv[i], -INFINITY, 1, ref);
        bad_input(fv[i], angle ? 1e12 : 1e6, 0, ref);    /* the ranges (-1e12, 1e12) rad, (-1e6, 1e6) rad/s */
        bad_input(fv[i], angle ? -1.5e12 : -2e6, 1, ref);
    }
    shaft_start = 0;
    drive_value = saved_drive;

    section("shafts: the far ends' age (x[12]) and tau_in, tau_out");
    c = shaft_instance(&log, "shafts");
    shaft_torques(c, 0.0, tau);
    got[0] = value_of(c, "tau_in");
    got[1] = value_of(c, "tau_out");
    CHECK(same_bits(got, tau, 2) && fabs(tau[0] - fmu_variables[must_vr("T1")].start) < 1e-9 * fabs(tau[0]),
          "at the start: tau_in = %.17g N.m (the start T1), tau_out = %.17g N.m, of the far ends as set", got[0], got[1]);
    ok = run_held(c, 0, 1);
    shaft_torques(c, H, tau);
    got[0] = value_of(c, "tau_in");
    got[1] = value_of(c, "tau_out");
    CHECK(ok && same_bits(got, tau, 2) && serialized_age(c) == H,
          "one step with the far ends held: their age is H, tau_in and tau_out are at phi + w H (bit-identical)");
    ok = fmi2SetReal(c, fv, 1, far_start) == fmi2OK;   /* phi_in set again (the same value) */
    shaft_torques(c, 0.0, tau);
    got[0] = value_of(c, "tau_in");
    got[1] = value_of(c, "tau_out");
    CHECK(ok && same_bits(got, tau, 2) && serialized_age(c) == 0.0,
          "setting phi_in restarts the age: tau_in, tau_out at the far ends as set (direct feedthrough)");
    fmi2FreeInstance(c);

    c = shaft_instance(&log, "held");
    d = shaft_instance(&log, "set");
    for (i = 0; i < 4; i++) moved[i] = i % 2 == 0 ? far_start[i] + far_start[i + 1] * H : far_start[i];
    ok = run_held(c, 0, 2) && run_held(d, 0, 1) && fmi2SetReal(d, fv, 4, moved) == fmi2OK && run_held(d, 1, 1);
    get_all(c, a);
    get_all(d, b);
    a[must_vr("tau_in")] = b[must_vr("tau_in")];    /* (phi + w H) + w H and phi + w 2H: not the same bits */
    a[must_vr("tau_out")] = b[must_vr("tau_out")];
    CHECK(ok && outputs_equal(a, b),
          "far ends held over two steps = set to phi + w H after the first: the same state (bit-identical outputs)");
    fmi2FreeInstance(c);
    fmi2FreeInstance(d);

    section("shafts: FMU state with the far ends' age");
    c = shaft_instance(&log, "state");
    ok = run_held(c, 0, 5) && fmi2GetFMUstate(c, &s) == fmi2OK;
    blob = serialize(c, s, &n);
    for (age = 0.0, k = 0; k < 5; k++) age += H;
    CHECK(ok && serialized_age(c) == age, "after 5 held steps the serialized x[12] is their age, 5 H");
    ok = run_held(c, 5, 5);
    get_all(c, a);
    fmi2FreeFMUstate(c, &s);
    d = instantiate(&log, "restored");
    fmi2SetupExperiment(d, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    ok = ok && fmi2DeSerializeFMUstate(d, (const fmi2Byte *)blob, n, &s) == fmi2OK && fmi2SetFMUstate(d, s) == fmi2OK;
    CHECK(ok, "the state deserialized into a fresh instance is accepted (its outputs follow from its state)");
    CHECK(run_held(d, 5, 5), "  ... and steps");
    get_all(d, b);
    CHECK(same_bits(a, b, NV), "  ... bit-identically to the run that was not interrupted");
    fmi2FreeFMUstate(d, &s);
    free(blob);
    fmi2FreeInstance(c);
    fmi2FreeInstance(d);

    section("shafts: without shafts the far ends change nothing");
    reference(10, drive_value, ref);
    c = instantiate(&log, "shaftless");
    initialize(c);
    ok = 1;
    for (k = 0; k < 10 && ok; k++) {
        for (i = 0; i < 4; i++) moved[i] = (i % 2 == 0 ? 100.0 : 30.0) * (k + 1.0) * (i < 2 ? 1.0 : -1.0);
        ok = fmi2SetReal(c, fv, 4, moved) == fmi2OK && run(c, k, 1, drive_value);
    }
    get_all(c, a);
    CHECK(ok && outputs_equal(a, ref) && a[must_vr("tau_in")] == 0.0 && a[must_vr("tau_out")] == 0.0
          && serialized_age(c) == 0.0,
          "far ends set at every step: the outputs equal the reference run (bit-identical), tau_in = tau_out = 0, "
          "x[12] stays 0");
    fmi2FreeInstance(c);
}

/* ------------------------------------------------------------------ logging */
static void logging(void) {
    DECLARE_LOG(quiet);
    DECLARE_LOG(log);
    fmi2Component c;
    fmi2ValueReference bad = 0xFFFFu;
    double v = 0.0;
    const char *unknown[1] = {"logBogus"}, *discard_only[1] = {"logStatusDiscard"};
    int before;
    section("logging");
    c = instantiate_as(&quiet, "quiet", 0);
    CHECK(c != NULL, "an instance with loggingOn = false");
    fmi2DoStep(c, 0.0, H, fmi2False);            /* wrong state: error */
    fmi2GetReal(c, &bad, 1, &v);
    fmi2Reset(c);
    initialize(c);
    fmi2DoStep(c, 0.0, 0.0, fmi2False);          /* discard */
    CHECK(quiet.count == 0, "  ... errors and discards made no logger call at all");
    fmi2FreeInstance(c);

    c = instantiate(&log, "loud");
    before = log.count;
    fmi2DoStep(c, 0.0, H, fmi2False);
    CHECK(logged(&log, before, fmi2Error, "fmi2DoStep") && strcmp(log.category, "logStatusError") == 0,
          "loggingOn = true: an error is logged with status fmi2Error in category logStatusError");
    fmi2Reset(c);
    initialize(c);
    before = log.count;
    fmi2DoStep(c, 0.0, 0.0, fmi2False);
    CHECK(logged(&log, before, fmi2Discard, "discarded") && strcmp(log.category, "logStatusDiscard") == 0,
          "  ... a discard with status fmi2Discard in category logStatusDiscard");
    fmi2Reset(c);
    before = log.count;
    CHECK(fmi2SetDebugLogging(c, fmi2True, 1, unknown) == fmi2Error && logged(&log, before, fmi2Error, "logBogus"),
          "fmi2SetDebugLogging with an unknown category: fmi2Error, logged");
    fmi2Reset(c);
    CHECK(fmi2SetDebugLogging(c, fmi2True, 1, discard_only) == fmi2OK, "fmi2SetDebugLogging(logStatusDiscard only)");
    initialize(c);
    before = log.count;
    fmi2GetReal(c, &bad, 1, &v);                 /* an error: not in the enabled category */
    CHECK(log.count == before, "  ... an error is then not logged");
    fmi2Reset(c);
    initialize(c);
    fmi2DoStep(c, 0.0, 0.0, fmi2False);
    CHECK(log.count == before + 1 && log.status == fmi2Discard, "  ... a discard is");
    fmi2Reset(c);
    CHECK(fmi2SetDebugLogging(c, fmi2False, 0, NULL) == fmi2OK, "fmi2SetDebugLogging(loggingOn = false)");
    before = log.count;
    fmi2DoStep(c, 0.0, H, fmi2False);
    CHECK(log.count == before, "  ... then nothing is logged");
    fmi2Reset(c);
    CHECK(fmi2SetDebugLogging(c, fmi2True, 0, NULL) == fmi2OK, "fmi2SetDebugLogging(loggingOn = true, all categories)");
    before = log.count;
    fmi2DoStep(c, 0.0, H, fmi2False);
    CHECK(log.count == before + 1, "  ... then errors are logged again");
    if (is_gear) {   /* T1 < 0 while stepping: the coast flanks carry it, nothing to warn about */
        fmi2ValueReference t1 = must_vr("T1");
        double neg = -1000.0;
        fmi2Reset(c);
        initialize(c);
        fmi2SetReal(c, &t1, 1, &neg);
        before = log.count;
        CHECK(fmi2DoStep(c, 0.0, H, fmi2False) == fmi2OK && fmi2DoStep(c, H, H, fmi2False) == fmi2OK
              && log.count == before, "T1 < 0 while stepping: fmi2OK, nothing logged");
    }
    fmi2FreeInstance(c);
    CHECK(log.bad_text == 0 && quiet.bad_text == 0, "no message contained a '%%' (the FMU escapes them)");
    CHECK(log.bad_instance == 0, "every message named its instance");
}

/* ------------------------------------------------------------------ resources (gear pair) */
static void resources(const char *fmu_dir) {
    DECLARE_LOG(log);
    char path[2 * PATH_MAX + 64], dir[PATH_MAX], *uri;   /* room for any directory plus a file name */
    unsigned char *table, *m;
    size_t n, k;
    fmi2Component c;
    int before;
    section("resources: fmuResourceLocation and resources/mesh_table.bin");
    log.expect_name = "res";
#define INST(loc) fmi2Instantiate("res", fmi2CoSimulation, fmu_guid, (loc), &log.cb, fmi2False, fmi2True)
    before = log.count;
    c = INST(NULL);
    CHECK(c == NULL && logged(&log, before, fmi2Error, "resources"), "no resource location: NULL, logged (%s)",
          log.message);
    {
        static const char *const bad[] = {"", "/not/a/uri", "http://example.org/resources",
                                          "file://otherhost/tmp/resources", "file:///nonexistent/dir/resources",
                                          "file:///tmp/%zz/resources", "file:///tmp/%00/resources"};
        for (k = 0; k < sizeof bad / sizeof bad[0]; k++) {
            before = log.count;
            c = INST(bad[k]);
            CHECK(c == NULL && log.count > before && log.status == fmi2Error,
                  "resource location \"%s\": NULL, logged", bad[k]);
            if (c != NULL) fmi2FreeInstance(c);
        }
    }
    /* Equivalent spellings of the same folder (RFC 8089) are all accepted. */
    snprintf(path, sizeof path, "file:%s", resource_uri + 7);   /* file:/abs/path */
    c = INST(path);
    CHECK(c != NULL, "the file:/path form of the resource location is accepted");
    fmi2FreeInstance(c);
    snprintf(path, sizeof path, "file://localhost%s", resource_uri + 7);
    c = INST(path);
    CHECK(c != NULL, "the file://localhost/path form is accepted");
    fmi2FreeInstance(c);
    snprintf(path, sizeof path, "%s", resource_uri);
    n = strlen(path);
    if (n > 10 && path[n - 1] == 's') {   /* ".../resources" -> ".../resource%73" */
        snprintf(path + n - 1, sizeof path - n + 1, "%%73");
        c = INST(path);
        CHECK(c != NULL, "a percent-encoded character in the location is decoded");
        fmi2FreeInstance(c);
    }

    /* A tampered table: one byte changed anywhere, truncated, extended, or replaced by a
     * self-consistent table (its own SHA-256 recomputed) that is not the one the FMU was
     * built with: all refused at fmi2Instantiate. */
    snprintf(path, sizeof path, "%s/resources/mesh_table.bin", fmu_dir);
    table = read_all(path, &n);
    m = (unsigned char *)malloc(n + 1);
    if (m == NULL) die("out of memory");
    snprintf(dir, sizeof dir, "%s/tampered", scratch_dir);
    if (mkdir(dir, 0700) != 0 && errno != EEXIST) die(dir);
    snprintf(path, sizeof path, "%s/mesh_table.bin", dir);
    uri = file_uri(dir);
    {
        /* the magic, the counts, the flags, the header length, a gear scalar (gear_table.h), the
         * middle, the last table byte, the seal */
        const size_t at[] = {0, 8, 12, 16, 20, 24 + 8 * 3, n / 2, n - SHA256_DIGEST - 1, n - SHA256_DIGEST, n - 1};
        for (k = 0; k < sizeof at / sizeof at[0]; k++) {
            memcpy(m, table, n);
            m[at[k]] ^= 0x04;
            write_all(path, m, n);
            before = log.count;
            c = INST(uri);
            CHECK(c == NULL && logged(&log, before, fmi2Error, "mesh_table.bin"),
                  "mesh_table.bin with byte %lu of %lu changed: NULL, logged (%s)", (unsigned long)at[k],
                  (unsigned long)n, log.message);
        }
    }
    {
        const size_t len[] = {n - 1, n / 2, 40, 0};
        for (k = 0; k < sizeof len / sizeof len[0]; k++) {
            write_all(path, table, len[k]);
            before = log.count;
            c = INST(uri);
            CHECK(c == NULL && log.count > before && log.status == fmi2Error,
                  "mesh_table.bin truncated to %lu bytes: NULL, logged (%s)", (unsigned long)len[k], log.message);
        }
    }
    memcpy(m, table, n);
    m[n] = 0;
    write_all(path, m, n + 1);
    c = INST(uri);
    CHECK(c == NULL, "mesh_table.bin with one byte appended: NULL");
    memcpy(m, table, n);
    m[n / 2] ^= 0x04;
    sha256(m, n - SHA256_DIGEST, m + n - SHA256_DIGEST);
    write_all(path, m, n);
    before = log.count;
    c = INST(uri);
    CHECK(c == NULL && logged(&log, before, fmi2Error, "SHA-256"),
          "a self-consistent but different mesh_table.bin (its SHA-256 recomputed): NULL, logged");
    remove(path);
    c = INST(uri);
    CHECK(c == NULL, "a resources folder without mesh_table.bin: NULL");
    write_all(path, table, n);
    c = INST(uri);
    CHECK(c != NULL, "the untouched table copied to the same folder is accepted (the checks above are real)");
    fmi2FreeInstance(c);
    remove(path);
    rmdir(dir);
#undef INST
    free(uri);
    free(m);
    free(table);
}

/* ------------------------------------------------------------------ known bugs */
/* Bugs found by this driver and reported, not fixed yet in the FMU sources. Run with
 * --known-bugs (tests/test_fmu_native_c.py runs them as a strict xfail). */
static void known_bugs(void) {
    DECLARE_LOG(log);
    fmi2Component c;
    fmi2FMUstate s = NULL, t = NULL;
    unsigned char *blob, *m;
    size_t n;
    fmi2Status st;
    section("fixed bugs (regressions)");
    /* 1. A forged state (valid checksum) whose machine field has two state bits is
     * accepted: the instance is then "instantiated and stepComplete" at once. */
    c = instantiate(&log, "machine");
    initialize(c);
    run(c, 0, 5, drive_value);
    fmi2GetFMUstate(c, &s);
    blob = serialize(c, s, &n);
    m = (unsigned char *)malloc(n);
    if (m == NULL) die("out of memory");
    memcpy(m, blob, n);
    put_u32(m + OFF_MACHINE, (unsigned)(M_INSTANTIATED | M_STEP_COMPLETE));
    reseal(m, n);
    CHECK(refused(c, &log, m, n), "a forged state with two state machine bits (instantiated|stepComplete): fmi2Error");
    /* 2. A refused fmi2DeSerializeFMUstate into an existing state must leave it intact. */
    fmi2GetFMUstate(c, &t);
    memcpy(m, blob, n);
    m[OFF_VALUES + 8 * first_of(VAR_OUTPUT)] ^= 0x01;   /* outputs no longer follow from x */
    reseal(m, n);
    st = fmi2DeSerializeFMUstate(c, (const fmi2Byte *)m, n, &t);
    CHECK(st == fmi2Error && fmi2SetFMUstate(c, t) == fmi2OK,
          "a refused fmi2DeSerializeFMUstate into an existing FMU state leaves that state usable");
    fmi2FreeFMUstate(c, &s);
    fmi2FreeFMUstate(c, &t);
    fmi2FreeInstance(c);
    free(m);
    free(blob);
    /* last: without the fix it crashes the process */
    if (is_gear) {
        /* 3. k_bearing = 1e-300 N/m: the static deflection would be ~1e304 m, the first
         * sub-step overflow to NaN, and lookup() cast NaN to int (read kv[INT_MIN]). The
         * contract now bounds k_bearing to [1e4, 1e13) N/m: initialization refuses it. The
         * NaN guard in contact_lookup() (mesh_contact.h) stays as a second line of defence. */
        fmi2ValueReference kb = must_vr("k_bearing");
        double tiny = 1e-300;
        c = instantiate(&log, "kb");
        st = fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
        if (st == fmi2OK) st = fmi2EnterInitializationMode(c);
        if (st == fmi2OK) st = fmi2SetReal(c, &kb, 1, &tiny);
        if (st == fmi2OK) st = fmi2ExitInitializationMode(c);
        CHECK(st == fmi2Error && strstr(log.message, "k_bearing") != NULL,
              "k_bearing = 1e-300 N/m: fmi2ExitInitializationMode refuses it, naming it (status %d)", (int)st);
        fmi2FreeInstance(c);
    }
}

/* ------------------------------------------------------------------ main */
int main(int argc, char **argv) {
    char dir[PATH_MAX], res[PATH_MAX + 16];
    int known = argc > 3 && strcmp(argv[3], "--known-bugs") == 0;
    size_t i;
    double t0 = now_s();
    if (argc < 3) {
        fprintf(stderr, "usage: %s <extracted FMU directory> <scratch directory> [--known-bugs]\n", argv[0]);
        return 2;
    }
    if (realpath(argv[1], dir) == NULL) die(argv[1]);
    snprintf(res, sizeof res, "%s/resources", dir);   /* the component FMUs ship none; they ignore it */
    resource_uri = file_uri(res);
    scratch_dir = argv[2];
    NV = fmu_n_variables;
    ALL = (fmi2ValueReference *)malloc(NV * sizeof *ALL);
    if (ALL == NULL) die("out of memory");
    for (i = 0; i < NV; i++) ALL[i] = (fmi2ValueReference)i;
    if (NV > 256) die("too many variables for the driver");
    for (i = 0; i < NV; i++) {
        if (fmu_variables[i].is_integer) INTS[N_INT++] = (fmi2ValueReference)i;
        else REALS[N_REAL++] = (fmi2ValueReference)i;
    }
    is_gear = strcmp(fmu_model_name, "HelicalGearPair") == 0;
    choose_drive();
    printf("conformance of %s %s (%lu variables, %lu states)\n", fmu_model_name, fmu_guid, (unsigned long)NV,
           (unsigned long)model_n_states());

    if (known) {
        soft_mode = 1;
        known_bugs();
        printf("%d of %d known-bug checks failed\n", soft_failures, n_checks);
        return soft_failures > 0;
    } else {
        api_basics();
        instantiation();
        if (is_gear) resources(dir);
        state_machine();
        value_access();
        invalid_parameters();
        bad_inputs();
        step_arguments();
        work_bounds();
        fmu_state();
        if (is_gear) forged_states();
        if (is_gear) contact_state_access();
        if (is_gear) shafts();
        reset();
        independence(is_gear ? 60 : 200);
        logging();
    }
    section("memory and messages, over the whole run");
    CHECK(mem_total > 0 && mem_live == 0, "every block allocated through allocateMemory (%ld) was freed", mem_total);
    CHECK(bad_messages == 0, "no message of any instance contained a '%%' or named another instance (%ld did)",
          bad_messages);
    printf("all %d checks passed in %.2f s\n", n_checks, now_s() - t0);
    free(ALL);
    free((void *)resource_uri);
    return 0;
}
