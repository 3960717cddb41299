/* FMI 2.0 co-simulation glue shared by every native FMU of the project.
 *
 * Implements the FMI 2.0 C API on top of one model unit (model.h): the instance
 * state machine of the standard (section 4.2.4; a call in a state where the standard
 * does not allow it returns fmi2Error and logs why), value access by value reference
 * (unknown references, writes to outputs and to fixed parameters after
 * initialization: fmi2Error), range checks from the FMU contract (an invalid
 * parameter fails fmi2ExitInitializationMode with fmi2Error; an invalid input makes
 * fmi2DoStep return fmi2Discard with the state unchanged), atomic steps, and the FMU
 * state: get/set/free and a versioned, checksummed serialization that refuses a
 * truncated, corrupted, foreign or inconsistent blob with fmi2Error.
 *
 * Logging goes through the importer's callback, only when logging is on, in the
 * standard's status categories. There is no global mutable state: every instance owns
 * its memory (allocated with the importer's allocateMemory), so instances are
 * independent and may run on different threads.
 *
 * Reference: Modelica Association, Functional Mock-up Interface for Model Exchange and
 * Co-Simulation, version 2.0.4 (2022), chapters 2 and 4. */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_api.h"
#include "model.h"
#include "sha256.h"

#define MSG_LEN 1024
#define INSTANCE_TAG 0x474d4649u   /* "GMFI": marks a live instance of this library */
#define SNAPSHOT_TAG 0x474d5354u   /* "GMST": marks an FMU state of this library */
/* 2: the variable table has Integer outputs (contact_state), kept as whole doubles in values[] */
#define STATE_FORMAT_VERSION 2u
#define GUID_FIELD 40

/* States of the standard's co-simulation state machine (bit flags for the allowed sets). */
enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT = 1 << 1,
    ST_STEP_COMPLETE = 1 << 2,
    ST_STEP_FAILED = 1 << 3,
    ST_TERMINATED = 1 << 4,
    ST_ERROR = 1 << 5,
    ST_FATAL = 1 << 6
};
#define ST_ANY_LIVE (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
#define ST_READABLE (ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)

/* Log categories (the standard's recommended status categories), as in modelDescription.xml. */
enum { CAT_WARNING, CAT_DISCARD, CAT_ERROR, CAT_FATAL, CAT_ALL, N_CATEGORIES };
static const char *const category_names[N_CATEGORIES] = {
    "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll"};

typedef struct {
    uint32_t tag;
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocate;
    fmi2CallbackFreeMemory release;
    fmi2ComponentEnvironment env;
    char *name;
    int logging_on;
    int category_on[N_CATEGORIES];
    int machine;            /* one of ST_* */
    double time;            /* current communication point [s] */
    double start_time;
    int initialized;        /* the model state x is valid (after fmi2ExitInitializationMode) */
    int init_stale;         /* outputs in initialization mode do not reflect the last set */
    int warned;             /* the model's input warning was logged */
    double *values;         /* one per variable, by value reference */
    double *fixed;          /* the values at initialization (parameters are fixed) */
    double *scratch;        /* values of a step in progress */
    double *x, *x_new;      /* model state, and the state of a step in progress */
    size_t nx;
    double *prepared_for;   /* the values the model was last prepared for (parameters) */
    Model *model;
    int prepared;           /* the model is prepared for the parameters in `prepared_for` */
} Instance;

/* An FMU state: one allocation, the arrays follow the header. */
typedef struct {
    uint32_t tag;
    int machine, initialized, warned;
    double time, start_time;
    double *values, *fixed, *x;
} Snapshot;

/* ------------------------------------------------------------------ logging */
static void log_message(const Instance *in, fmi2Status status, const char *fmt, ...) {
    int cat;
    char raw[MSG_LEN], clean[MSG_LEN];
    size_t i, j;
    va_list ap;
    if (in == NULL || !in->logging_on || in->logger == NULL) return;
    cat = status == fmi2Warning ? CAT_WARNING : status == fmi2Discard ? CAT_DISCARD
        : status == fmi2Error ? CAT_ERROR : status == fmi2Fatal ? CAT_FATAL : CAT_ALL;
    if (!in->category_on[cat] && !in->category_on[CAT_ALL]) return;
    va_start(ap, fmt);
    vsnprintf(raw, sizeof raw, fmt, ap);
    va_end(ap);
    /* The importer treats the message as a format string in which '%' and '#' are special
     * (FMI 2.0 section 2.1.5): write them as text. */
    for (i = 0, j = 0; raw[i] != '\0' && j + 8 < sizeof clean; i++) {
        if (raw[i] == '%' || raw[i] == '#') {
            const char *w = raw[i] == '%' ? " percent" : " no.";
            size_t k;
            for (k = 0; w[k] != '\0'; k++) clean[j++] = w[k];
        } else {
            clean[j++] = raw[i];
        }
    }
    clean[j] = '\0';
    in->logger(in->env, in->name, status, category_names[cat], clean);
}

static const char *state_name(int machine) {
    switch (machine) {
    case ST_INSTANTIATED: return "instantiated";
    case ST_INIT: return "initializationMode";
    case ST_STEP_COMPLETE: return "stepComplete";
    case ST_STEP_FAILED: return "stepFailed";
    case ST_TERMINATED: return "terminated";
    case ST_ERROR: return "error";
    default: return "fatal";
    }
}

/* fmi2Error into the error state, with a logged message. */
static fmi2Status fail(Instance *in, const char *fmt, const char *arg) {
    log_message(in, fmi2Error, fmt, arg);
    if (in->machine != ST_FATAL) in->machine = ST_ERROR;
    return fmi2Error;
}

/* The instance behind c if c is one, and the call is allowed in its state. */
static Instance *checked(fmi2Component c, const char *function, int allowed) {
    Instance *in = (Instance *)c;
    if (in == NULL || in->tag != INSTANCE_TAG) return NULL;
    if (!(in->machine & allowed)) {
        log_message(in, fmi2Error, "%s is not allowed in state %s (FMI 2.0 co-simulation state machine)",
                    function, state_name(in->machine));
        if (in->machine != ST_FATAL) in->machine = ST_ERROR;
        return NULL;
    }
    return in;
}

/* ------------------------------------------------------------------ helpers */
static void *alloc(const Instance *in, size_t n, size_t size) { return in->allocate(n == 0 ? 1 : n, size); }

static void *model_calloc(size_t n, size_t size) { return calloc(n == 0 ? 1 : n, size); }

static int range_problem(const FmuVariable *v, double value, char *msg, size_t len) {
    int bad = !isfinite(value) || (v->lo_open ? value <= v->lo : value < v->lo)
              || (v->hi_open ? value >= v->hi : value > v->hi);
    if (!bad) return 0;
    snprintf(msg, len, "%s %s=%.17g %s is outside the allowed range %s%.6g, %.6g%s %s",
             v->kind == VAR_INPUT ? "input" : "parameter", v->name, value, v->unit, v->lo_open ? "(" : "[", v->lo,
             v->hi, v->hi_open ? ")" : "]", v->unit);
    return 1;
}

static int check_kind(const double *values, VarKind kind, char *msg, size_t len) {
    size_t i;
    for (i = 0; i < fmu_n_variables; i++)
        if (fmu_variables[i].kind == kind && range_problem(&fmu_variables[i], values[i], msg, len)) return 1;
    return 0;
}

static int all_finite(const double *a, size_t n) {
    size_t i;
    for (i = 0; i < n; i++)
        if (!isfinite(a[i])) return 0;
    return 1;
}

static int parameters_equal(const double *a, const double *b) {
    size_t i;
    for (i = 0; i < fmu_n_variables; i++)
        if (fmu_variables[i].kind == VAR_PARAMETER && memcmp(&a[i], &b[i], sizeof(double)) != 0) return 0;
    return 1;
}

static void set_starts(Instance *in) {
    size_t i;
    for (i = 0; i < fmu_n_variables; i++) in->values[i] = fmu_variables[i].kind == VAR_OUTPUT ? 0.0 : fmu_variables[i].start;
}

/* The model prepared for the parameters in `values` (re-prepared only when they changed). */
static int ensure_prepared(Instance *in, const double *values, char *msg, size_t len) {
    if (in->prepared && parameters_equal(in->prepared_for, values)) return 0;
    in->prepared = 0;
    if (check_kind(values, VAR_PARAMETER, msg, len)) return 1;
    if (model_prepare(in->model, values, msg, len) != 0) return 1;
    memcpy(in->prepared_for, values, fmu_n_variables * sizeof(double));
    in->prepared = 1;
    return 0;
}

/* Parameters and inputs checked, model prepared for `values`, x0 and outputs computed into
 * `out` (a values array). 0 on success, else the reason in msg. */
static int initialize_into(Instance *in, const double *values, double *x0, double *out, char *msg, size_t len) {
    if (ensure_prepared(in, values, msg, len) || check_kind(values, VAR_INPUT, msg, len)) return 1;
    if (model_check_inputs(in->model, values, msg, len) != 0) return 1;
    if (model_initial_state(in->model, values, x0, msg, len) != 0) return 1;
    memcpy(out, values, fmu_n_variables * sizeof(double));
    model_outputs(in->model, values, x0, out);
    if (!all_finite(x0, in->nx) || !all_finite(out, fmu_n_variables)) {
        snprintf(msg, len, "the initial state is not finite");
        return 1;
    }
    return 0;
}

/* Decode a file: URI (RFC 8089) into a local path; NULL if it is not one. */
static char *resource_path(const Instance *in, const char *uri) {
    const char *p;
    char *out;
    size_t n, i, j;
    if (uri == NULL || strncmp(uri, "file:", 5) != 0) return NULL;
    p = uri + 5;
    if (strncmp(p, "///", 3) == 0) p += 2;
    else if (strncmp(p, "//localhost/", 12) == 0) p += 11;
    else if (strncmp(p, "//", 2) == 0) return NULL;   /* a remote host */
    n = strlen(p);
    if (n > 4096) return NULL;
    out = (char *)alloc(in, n + 1, 1);
    if (out == NULL) return NULL;
    for (i = 0, j = 0; i < n; i++) {
        if (p[i] == '%' && i + 2 < n + 1 && p[i + 1] != '\0' && p[i + 2] != '\0') {
            char hex[3] = {p[i + 1], p[i + 2], '\0'};
            char *end;
            long v = strtol(hex, &end, 16);
            if (*end != '\0' || v <= 0) {
                in->release(out);
                return NULL;
            }
            out[j++] = (char)v;
            i += 2;
        } else {
            out[j++] = p[i];
        }
    }
    out[j] = '\0';
#if defined(_WIN32)
    if (j >= 3 && out[0] == '/' && out[2] == ':') memmove(out, out + 1, j);   /* /C:/... -> C:/... */
#endif
    return out;
}

/* ------------------------------------------------------------------ FMI: common */
FMI2_EXPORT const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_EXPORT const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                           const fmi2String categories[]) {
    Instance *in = checked(c, "fmi2SetDebugLogging", ST_ANY_LIVE);
    size_t i;
    int k, on[N_CATEGORIES];
    if (in == NULL) return fmi2Error;
    if (nCategories > 0 && categories == NULL) return fail(in, "fmi2SetDebugLogging: categories is NULL%s", "");
    for (k = 0; k < N_CATEGORIES; k++) on[k] = nCategories == 0;
    for (i = 0; i < nCategories; i++) {
        int found = 0;
        for (k = 0; k < N_CATEGORIES; k++)
            if (categories[i] != NULL && strcmp(categories[i], category_names[k]) == 0) on[k] = found = 1;
        if (!found) {
            log_message(in, fmi2Error, "fmi2SetDebugLogging: unknown log category %s; allowed: logStatusWarning, "
                        "logStatusDiscard, logStatusError, logStatusFatal, logAll",
                        categories[i] == NULL ? "(null)" : categories[i]);
            return fmi2Error;
        }
    }
    in->logging_on = loggingOn ? 1 : 0;
    for (k = 0; k < N_CATEGORIES; k++) in->category_on[k] = on[k];
    return fmi2OK;
}

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance probe, *in;
    char msg[MSG_LEN];
    char *dir;
    ModelAllocator ma;
    size_t nv = fmu_n_variables, len;
    int k;
    (void)visible;
    if (functions == NULL) return NULL;
    memset(&probe, 0, sizeof probe);
    probe.tag = INSTANCE_TAG;
    probe.logger = functions->logger;
    probe.env = functions->componentEnvironment;
    probe.name = (char *)(instanceName != NULL ? instanceName : "?");
    probe.logging_on = loggingOn ? 1 : 0;
    for (k = 0; k < N_CATEGORIES; k++) probe.category_on[k] = 1;
    if (instanceName == NULL || instanceName[0] == '\0') {
        log_message(&probe, fmi2Error, "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        log_message(&probe, fmi2Error, "fmi2Instantiate: %s supports co-simulation only (fmuType=%d)",
                    fmu_model_name, (int)fmuType);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, fmu_guid) != 0) {
        log_message(&probe, fmi2Error, "fmi2Instantiate: GUID %s does not match this FMU's %s (another build?)",
                    fmuGUID == NULL ? "(null)" : fmuGUID, fmu_guid);
        return NULL;
    }
    /* The importer's memory functions, or the C library's where an importer leaves them out. */
    probe.allocate = functions->allocateMemory != NULL ? functions->allocateMemory : calloc;
    probe.release = functions->freeMemory != NULL ? functions->freeMemory : free;
    in = (Instance *)alloc(&probe, 1, sizeof(Instance));
    if (in == NULL) return NULL;
    *in = probe;
    len = strlen(instanceName);
    in->name = (char *)alloc(in, len + 1, 1);
    in->nx = model_n_states();
    in->values = (double *)alloc(in, nv, sizeof(double));
    in->fixed = (double *)alloc(in, nv, sizeof(double));
    in->prepared_for = (double *)alloc(in, nv, sizeof(double));
    in->scratch = (double *)alloc(in, nv, sizeof(double));
    in->x = (double *)alloc(in, in->nx, sizeof(double));
    in->x_new = (double *)alloc(in, in->nx, sizeof(double));
    if (in->name == NULL || in->values == NULL || in->fixed == NULL || in->prepared_for == NULL || in->scratch == NULL || in->x == NULL
        || in->x_new == NULL) {
        log_message(&probe, fmi2Fatal, "fmi2Instantiate: out of memory");
        fmi2FreeInstance(in);
        return NULL;
    }
    memcpy(in->name, instanceName, len + 1);
    dir = resource_path(in, fmuResourceLocation);
    ma.calloc_fn = model_calloc;
    ma.free_fn = free;
    msg[0] = '\0';
    in->model = model_new(dir, &ma, msg, sizeof msg);
    if (dir != NULL) in->release(dir);
    if (in->model == NULL) {
        log_message(in, fmi2Error, "fmi2Instantiate: %s (resource location %s)", msg,
                    fmuResourceLocation == NULL ? "(null)" : fmuResourceLocation);
        fmi2FreeInstance(in);
        return NULL;
    }
    set_starts(in);
    in->machine = ST_INSTANTIATED;
    return in;
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component c) {
    Instance *in = (Instance *)c;
    fmi2CallbackFreeMemory release;
    if (in == NULL || in->tag != INSTANCE_TAG) return;
    release = in->release;
    if (in->model != NULL) model_free(in->model);
    if (in->name != NULL) release(in->name);
    if (in->values != NULL) release(in->values);
    if (in->fixed != NULL) release(in->fixed);
    if (in->prepared_for != NULL) release(in->prepared_for);
    if (in->scratch != NULL) release(in->scratch);
    if (in->x != NULL) release(in->x);
    if (in->x_new != NULL) release(in->x_new);
    in->tag = 0;
    release(in);
}

FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                           fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *in = checked(c, "fmi2SetupExperiment", ST_INSTANTIATED);
    (void)toleranceDefined; (void)tolerance;
    if (in == NULL) return fmi2Error;
    if (!isfinite(startTime)) return fail(in, "fmi2SetupExperiment: startTime is not finite%s", "");
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime))
        return fail(in, "fmi2SetupExperiment: stopTime must be finite and >= startTime%s", "");
    in->start_time = in->time = startTime;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *in = checked(c, "fmi2EnterInitializationMode", ST_INSTANTIATED);
    if (in == NULL) return fmi2Error;
    in->machine = ST_INIT;
    in->init_stale = 1;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *in = checked(c, "fmi2ExitInitializationMode", ST_INIT);
    char msg[MSG_LEN];
    if (in == NULL) return fmi2Error;
    msg[0] = '\0';
    if (initialize_into(in, in->values, in->x, in->scratch, msg, sizeof msg) != 0) {
        in->initialized = 0;
        return fail(in, "fmi2ExitInitializationMode: initialization failed: %s", msg);
    }
    memcpy(in->values, in->scratch, fmu_n_variables * sizeof(double));
    memcpy(in->fixed, in->values, fmu_n_variables * sizeof(double));
    in->time = in->start_time;
    in->initialized = 1;
    in->init_stale = 0;
    in->machine = ST_STEP_COMPLETE;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *in = checked(c, "fmi2Terminate", ST_STEP_COMPLETE | ST_STEP_FAILED);
    if (in == NULL) return fmi2Error;
    in->machine = ST_TERMINATED;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c) {
    Instance *in = checked(c, "fmi2Reset", ST_ANY_LIVE);
    if (in == NULL) return fmi2Error;
    set_starts(in);
    memset(in->x, 0, in->nx * sizeof(double));
    in->time = in->start_time = 0.0;
    in->initialized = in->warned = 0;
    in->machine = ST_INSTANTIATED;
    return fmi2OK;
}

/* ------------------------------------------------------------------ values */
/* Outputs in initialization mode show the start state of the values set so far;
 * problems are reported by fmi2ExitInitializationMode. */
static void refresh_init_outputs(Instance *in) {
    char msg[MSG_LEN];
    if (in->machine == ST_INIT && in->init_stale) {
        in->init_stale = 0;
        if (initialize_into(in, in->values, in->x_new, in->scratch, msg, sizeof msg) == 0)
            memcpy(in->values, in->scratch, fmu_n_variables * sizeof(double));
    }
}

FMI2_EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *in = checked(c, "fmi2GetReal", ST_READABLE);
    size_t i;
    char msg[MSG_LEN];
    if (in == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return fail(in, "fmi2GetReal: vr or value is NULL%s", "");
    for (i = 0; i < nvr; i++)
        if (vr[i] >= fmu_n_variables || fmu_variables[vr[i]].is_integer) {
            snprintf(msg, sizeof msg, "%u", vr[i]);
            return fail(in, "fmi2GetReal: no Real variable has value reference %s", msg);
        }
    refresh_init_outputs(in);
    for (i = 0; i < nvr; i++) value[i] = in->values[vr[i]];
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[]) {
    Instance *in = checked(c, "fmi2SetReal", ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE);
    size_t i;
    if (in == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return fail(in, "fmi2SetReal: vr or value is NULL%s", "");
    /* Check all before changing any: a refused call changes nothing. */
    for (i = 0; i < nvr; i++) {
        const FmuVariable *v;
        char ref[32];
        if (vr[i] >= fmu_n_variables || fmu_variables[vr[i]].is_integer) {
            snprintf(ref, sizeof ref, "%u", vr[i]);
            return fail(in, "fmi2SetReal: no Real variable has value reference %s", ref);
        }
        v = &fmu_variables[vr[i]];
        if (v->kind == VAR_OUTPUT) return fail(in, "fmi2SetReal: %s is an output and cannot be set", v->name);
        if (v->kind == VAR_PARAMETER && in->machine == ST_STEP_COMPLETE)
            return fail(in, "fmi2SetReal: parameter %s is fixed after initialization", v->name);
    }
    for (i = 0; i < nvr; i++) in->values[vr[i]] = value[i];
    in->init_stale = 1;
    /* Outputs with direct feedthrough follow the inputs at once (the values array stays
     * consistent with the state, which fmi2GetFMUstate relies on). */
    if (in->machine == ST_STEP_COMPLETE && in->initialized) {
        char msg[MSG_LEN];
        if (ensure_prepared(in, in->fixed, msg, sizeof msg) == 0) {
            model_inputs_set(in->model, vr, nvr, in->x);   /* e.g. the inputs' age restarts */
            model_outputs(in->model, in->values, in->x, in->values);
        }
    }
    return fmi2OK;
}

static fmi2Status no_variables(fmi2Component c, const char *function, int allowed, const fmi2ValueReference vr[],
                               size_t nvr) {
    Instance *in = checked(c, function, allowed);
    char ref[32];
    if (in == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    snprintf(ref, sizeof ref, "%u", vr == NULL ? 0u : vr[0]);
    log_message(in, fmi2Error, "%s: %s has no variable of this type (value reference %s)", function,
                fmu_model_name, ref);
    in->machine = ST_ERROR;
    return fmi2Error;
}

#define SETTABLE (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE)
/* Integer variables are outputs whose values the model writes as whole doubles (|v| < 2^31). */
FMI2_EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      fmi2Integer value[]) {
    Instance *in = checked(c, "fmi2GetInteger", ST_READABLE);
    size_t i;
    char ref[32];
    if (in == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return fail(in, "fmi2GetInteger: vr or value is NULL%s", "");
    for (i = 0; i < nvr; i++)
        if (vr[i] >= fmu_n_variables || !fmu_variables[vr[i]].is_integer) {
            snprintf(ref, sizeof ref, "%u", vr[i]);
            return fail(in, "fmi2GetInteger: no Integer variable has value reference %s", ref);
        }
    refresh_init_outputs(in);
    for (i = 0; i < nvr; i++) {
        double v = in->values[vr[i]];
        value[i] = fabs(v) < 2147483647.0 ? (fmi2Integer)v : 0;   /* (NaN compares false) */
    }
    return fmi2OK;
}
FMI2_EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      fmi2Boolean value[]) {
    (void)value;
    return no_variables(c, "fmi2GetBoolean", ST_READABLE, vr, nvr);
}
FMI2_EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     fmi2String value[]) {
    (void)value;
    return no_variables(c, "fmi2GetString", ST_READABLE, vr, nvr);
}
FMI2_EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Integer value[]) {
    size_t i;
    (void)value;
    if (vr != NULL)   /* the Integer variables are outputs */
        for (i = 0; i < nvr; i++)
            if (vr[i] < fmu_n_variables && fmu_variables[vr[i]].is_integer) {
                Instance *in = checked(c, "fmi2SetInteger", SETTABLE);
                return in == NULL ? fmi2Error
                                  : fail(in, "fmi2SetInteger: %s is an output and cannot be set", fmu_variables[vr[i]].name);
            }
    return no_variables(c, "fmi2SetInteger", SETTABLE, vr, nvr);
}
FMI2_EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Boolean value[]) {
    (void)value;
    return no_variables(c, "fmi2SetBoolean", SETTABLE, vr, nvr);
}
FMI2_EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String value[]) {
    (void)value;
    return no_variables(c, "fmi2SetString", SETTABLE, vr, nvr);
}

/* ------------------------------------------------------------------ stepping */
FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *in = checked(c, "fmi2DoStep", ST_STEP_COMPLETE);
    char msg[MSG_LEN];
    const char *warning;
    double t = currentCommunicationPoint, h = communicationStepSize;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (in == NULL) return fmi2Error;
    msg[0] = '\0';
    if (!isfinite(t) || !isfinite(h) || h <= 0.0) {
        snprintf(msg, sizeof msg, "the communication step from t=%.17g s by %.17g s is not a finite, positive step",
                 t, h);
    } else if (fabs(t - in->time) > 1e-9 * (fabs(in->time) > 1.0 ? fabs(in->time) : 1.0)) {
        snprintf(msg, sizeof msg, "currentCommunicationPoint=%.17g s is not the FMU's time %.17g s (a skipped or "
                 "repeated interval; restore an FMU state to go back)", t, in->time);
    } else if (ensure_prepared(in, in->fixed, msg, sizeof msg) == 0
               && check_kind(in->values, VAR_INPUT, msg, sizeof msg) == 0
               && model_check_inputs(in->model, in->values, msg, sizeof msg) == 0) {
        warning = model_input_warning(in->model, in->values);
        if (warning != NULL && !in->warned) {
            in->warned = 1;
            log_message(in, fmi2Warning, "%s", warning);
        }
        if (model_step(in->model, in->values, t, h, in->x, in->x_new, msg, sizeof msg) == 0) {
            int finite = all_finite(in->x_new, in->nx);
            memcpy(in->scratch, in->values, fmu_n_variables * sizeof(double));
            /* the model's outputs are only defined for a finite state */
            if (finite) model_outputs(in->model, in->values, in->x_new, in->scratch);
            if (finite && all_finite(in->scratch, fmu_n_variables)) {
                double *swap = in->x;
                in->x = in->x_new;
                in->x_new = swap;
                memcpy(in->values, in->scratch, fmu_n_variables * sizeof(double));
                in->time = t + h;
                return fmi2OK;
            }
            snprintf(msg, sizeof msg, "the step from t=%.17g s by %.17g s diverged (non-finite state); try a "
                     "smaller max_internal_step", t, h);
        }
    }
    log_message(in, fmi2Discard, "fmi2DoStep discarded, state unchanged: %s", msg);
    in->machine = ST_STEP_FAILED;
    return fmi2Discard;
}

FMI2_EXPORT fmi2Status fmi2CancelStep(fmi2Component c) {
    Instance *in = checked(c, "fmi2CancelStep", 0);   /* steps are never asynchronous */
    (void)in;
    return fmi2Error;
}

FMI2_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                   const fmi2Integer order[], const fmi2Real value[]) {
    Instance *in = checked(c, "fmi2SetRealInputDerivatives", SETTABLE);
    (void)vr; (void)order; (void)value;
    if (in == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return fail(in, "fmi2SetRealInputDerivatives: %s cannot interpolate inputs (canInterpolateInputs=false)",
                fmu_model_name);
}

FMI2_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], fmi2Real value[]) {
    Instance *in = checked(c, "fmi2GetRealOutputDerivatives", ST_READABLE);
    (void)vr; (void)order; (void)value;
    if (in == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return fail(in, "fmi2GetRealOutputDerivatives: %s provides no output derivatives "
                "(maxOutputDerivativeOrder=0)", fmu_model_name);
}

FMI2_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                                    size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                                    size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    Instance *in = checked(c, "fmi2GetDirectionalDerivative", ST_READABLE);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    if (in == NULL) return fmi2Error;
    return fail(in, "fmi2GetDirectionalDerivative: %s provides no directional derivatives "
                "(providesDirectionalDerivative=false)", fmu_model_name);
}

FMI2_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    Instance *in = checked(c, "fmi2GetStatus", ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED);
    (void)s; (void)value;
    if (in == NULL) return fmi2Error;
    return fmi2Discard;   /* no asynchronous steps: no status to report */
}

FMI2_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *in = checked(c, "fmi2GetRealStatus", ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED);
    if (in == NULL) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = in->time;
        return fmi2OK;
    }
    return fmi2Discard;
}

FMI2_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    Instance *in = checked(c, "fmi2GetIntegerStatus", ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED);
    (void)s; (void)value;
    return in == NULL ? fmi2Error : fmi2Discard;
}

FMI2_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *in = checked(c, "fmi2GetBooleanStatus", ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED);
    if (in == NULL) return fmi2Error;
    if (s == fmi2Terminated && value != NULL) {
        *value = fmi2False;   /* the FMU never asks to end the simulation */
        return fmi2OK;
    }
    return fmi2Discard;
}

FMI2_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    Instance *in = checked(c, "fmi2GetStringStatus", ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED);
    (void)s; (void)value;
    return in == NULL ? fmi2Error : fmi2Discard;
}

/* ------------------------------------------------------------------ FMU state */
static Snapshot *snapshot_new(const Instance *in) {
    size_t nv = fmu_n_variables, bytes = sizeof(Snapshot) + (2 * nv + in->nx) * sizeof(double);
    Snapshot *s = (Snapshot *)alloc(in, 1, bytes);
    if (s == NULL) return NULL;
    s->tag = SNAPSHOT_TAG;
    s->values = (double *)(void *)(s + 1);
    s->fixed = s->values + nv;
    s->x = s->fixed + nv;
    return s;
}

static void snapshot_take(const Instance *in, Snapshot *s) {
    s->machine = in->machine;
    s->initialized = in->initialized;
    s->warned = in->warned;
    s->time = in->time;
    s->start_time = in->start_time;
    memcpy(s->values, in->values, fmu_n_variables * sizeof(double));
    memcpy(s->fixed, in->fixed, fmu_n_variables * sizeof(double));
    memcpy(s->x, in->x, in->nx * sizeof(double));
}

/* Is the snapshot a state this FMU can be in? Re-derives what can be re-derived: the
 * model prepared for its parameters, and the outputs of its state. */
static int snapshot_consistent(Instance *in, const Snapshot *s, char *msg, size_t len) {
    switch (s->machine) {   /* exactly one live state (a bit set of two would allow both) */
    case ST_INSTANTIATED: case ST_INIT: case ST_STEP_COMPLETE: case ST_STEP_FAILED: case ST_TERMINATED:
    case ST_ERROR:
        break;
    default:
        snprintf(msg, len, "the state machine state %d is not a valid one", s->machine);
        return 0;
    }
    if (!isfinite(s->time) || !isfinite(s->start_time)) {
        snprintf(msg, len, "the time is not finite");
        return 0;
    }
    if (s->initialized != 0 && s->initialized != 1) {
        snprintf(msg, len, "the initialization flag is malformed");
        return 0;
    }
    if (s->initialized != ((s->machine & (ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED)) != 0)
        && s->machine != ST_ERROR) {
        snprintf(msg, len, "the initialization flag does not match the state %s", state_name(s->machine));
        return 0;
    }
    if (s->initialized) {
        if (!parameters_equal(s->values, s->fixed) || !all_finite(s->x, in->nx)) {
            snprintf(msg, len, "its parameters or its state vector are inconsistent");
            return 0;
        }
        if (ensure_prepared(in, s->fixed, msg, len)) return 0;
        memcpy(in->scratch, s->values, fmu_n_variables * sizeof(double));
        model_outputs(in->model, s->values, s->x, in->scratch);
        if (memcmp(in->scratch, s->values, fmu_n_variables * sizeof(double)) != 0) {
            snprintf(msg, len, "its outputs do not follow from its state vector");
            return 0;
        }
    }
    return 1;
}

static void snapshot_copy(const Instance *in, Snapshot *dst, const Snapshot *src) {
    dst->machine = src->machine;
    dst->initialized = src->initialized;
    dst->warned = src->warned;
    dst->time = src->time;
    dst->start_time = src->start_time;
    memcpy(dst->values, src->values, fmu_n_variables * sizeof(double));
    memcpy(dst->fixed, src->fixed, fmu_n_variables * sizeof(double));
    memcpy(dst->x, src->x, in->nx * sizeof(double));
}

static void snapshot_restore(Instance *in, const Snapshot *s) {
    in->machine = s->machine;
    in->initialized = s->initialized;
    in->warned = s->warned;
    in->time = s->time;
    in->start_time = s->start_time;
    in->init_stale = 1;
    memcpy(in->values, s->values, fmu_n_variables * sizeof(double));
    memcpy(in->fixed, s->fixed, fmu_n_variables * sizeof(double));
    memcpy(in->x, s->x, in->nx * sizeof(double));
}

FMI2_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *in = checked(c, "fmi2GetFMUstate", ST_ANY_LIVE);
    Snapshot *s;
    if (in == NULL) return fmi2Error;
    if (FMUstate == NULL) return fail(in, "fmi2GetFMUstate: FMUstate is NULL%s", "");
    s = (Snapshot *)*FMUstate;
    if (s != NULL && s->tag != SNAPSHOT_TAG) return fail(in, "fmi2GetFMUstate: *FMUstate is not a state of this FMU%s", "");
    if (s == NULL) {
        s = snapshot_new(in);
        if (s == NULL) return fail(in, "fmi2GetFMUstate: out of memory%s", "");
    }
    snapshot_take(in, s);
    *FMUstate = s;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Instance *in = checked(c, "fmi2SetFMUstate", ST_ANY_LIVE);
    const Snapshot *s = (const Snapshot *)FMUstate;
    char msg[MSG_LEN];
    if (in == NULL) return fmi2Error;
    if (s == NULL || s->tag != SNAPSHOT_TAG) return fail(in, "fmi2SetFMUstate: not a state of this FMU%s", "");
    msg[0] = '\0';
    if (!snapshot_consistent(in, s, msg, sizeof msg)) return fail(in, "fmi2SetFMUstate: state refused: %s", msg);
    snapshot_restore(in, s);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *in = checked(c, "fmi2FreeFMUstate", ST_ANY_LIVE);
    Snapshot *s;
    if (in == NULL) return fmi2Error;
    if (FMUstate == NULL || *FMUstate == NULL) return fmi2OK;
    s = (Snapshot *)*FMUstate;
    if (s->tag != SNAPSHOT_TAG) return fail(in, "fmi2FreeFMUstate: not a state of this FMU%s", "");
    s->tag = 0;
    in->release(s);
    *FMUstate = NULL;
    return fmi2OK;
}

/* Serialized layout (little-endian IEEE 754 doubles on every supported platform):
 *   "GMFS", u32 format version, u32 n_variables, u32 n_states, u32 machine state,
 *   u32 flags (bit 0 initialized, bit 1 warned), char guid[40] (NUL padded),
 *   f64 time, f64 start_time, f64 values[n_variables], f64 fixed[n_variables],
 *   f64 x[n_states], then the SHA-256 of all preceding bytes. */
#define SER_HEADER (4 + 5 * 4 + GUID_FIELD)
static size_t serialized_size(const Instance *in) {
    return SER_HEADER + (2 + 2 * fmu_n_variables + in->nx) * sizeof(double) + SHA256_DIGEST;
}

static void put_u32(unsigned char *p, uint32_t v) {
    p[0] = (unsigned char)(v & 0xff); p[1] = (unsigned char)((v >> 8) & 0xff);
    p[2] = (unsigned char)((v >> 16) & 0xff); p[3] = (unsigned char)((v >> 24) & 0xff);
}

static uint32_t get_u32(const unsigned char *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    Instance *in = checked(c, "fmi2SerializedFMUstateSize", ST_ANY_LIVE);
    if (in == NULL) return fmi2Error;
    if (FMUstate == NULL || ((Snapshot *)FMUstate)->tag != SNAPSHOT_TAG || size == NULL)
        return fail(in, "fmi2SerializedFMUstateSize: not a state of this FMU%s", "");
    *size = serialized_size(in);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                             size_t size) {
    Instance *in = checked(c, "fmi2SerializeFMUstate", ST_ANY_LIVE);
    const Snapshot *s = (const Snapshot *)FMUstate;
    unsigned char *p = (unsigned char *)serializedState;
    size_t n, off = 0, nv = fmu_n_variables, glen;
    if (in == NULL) return fmi2Error;
    if (s == NULL || s->tag != SNAPSHOT_TAG) return fail(in, "fmi2SerializeFMUstate: not a state of this FMU%s", "");
    n = serialized_size(in);
    if (p == NULL || size < n) return fail(in, "fmi2SerializeFMUstate: the buffer is smaller than "
                                           "fmi2SerializedFMUstateSize%s", "");
    memcpy(p, "GMFS", 4); off = 4;
    put_u32(p + off, STATE_FORMAT_VERSION); off += 4;
    put_u32(p + off, (uint32_t)nv); off += 4;
    put_u32(p + off, (uint32_t)in->nx); off += 4;
    put_u32(p + off, (uint32_t)s->machine); off += 4;
    put_u32(p + off, (uint32_t)((s->initialized ? 1u : 0u) | (s->warned ? 2u : 0u))); off += 4;
    memset(p + off, 0, GUID_FIELD);
    glen = strlen(fmu_guid);
    memcpy(p + off, fmu_guid, glen < GUID_FIELD ? glen : GUID_FIELD - 1); off += GUID_FIELD;
    memcpy(p + off, &s->time, sizeof(double)); off += sizeof(double);
    memcpy(p + off, &s->start_time, sizeof(double)); off += sizeof(double);
    memcpy(p + off, s->values, nv * sizeof(double)); off += nv * sizeof(double);
    memcpy(p + off, s->fixed, nv * sizeof(double)); off += nv * sizeof(double);
    memcpy(p + off, s->x, in->nx * sizeof(double)); off += in->nx * sizeof(double);
    sha256(p, off, p + off);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                               fmi2FMUstate *FMUstate) {
    Instance *in = checked(c, "fmi2DeSerializeFMUstate", ST_ANY_LIVE);
    const unsigned char *p = (const unsigned char *)serializedState;
    unsigned char digest[SHA256_DIGEST];
    char guid[GUID_FIELD], msg[MSG_LEN];
    size_t n, off, nv = fmu_n_variables;
    uint32_t flags;
    Snapshot *s, *old;
    if (in == NULL) return fmi2Error;
    if (FMUstate == NULL) return fail(in, "fmi2DeSerializeFMUstate: FMUstate is NULL%s", "");
    old = (Snapshot *)*FMUstate;
    if (old != NULL && old->tag != SNAPSHOT_TAG)
        return fail(in, "fmi2DeSerializeFMUstate: *FMUstate is not a state of this FMU%s", "");
    n = serialized_size(in);
    if (p == NULL || size != n) {
        snprintf(msg, sizeof msg, "%lu bytes instead of %lu (truncated or another FMU's)", (unsigned long)size,
                 (unsigned long)n);
        return fail(in, "fmi2DeSerializeFMUstate: state refused: %s", msg);
    }
    if (memcmp(p, "GMFS", 4) != 0 || get_u32(p + 4) != STATE_FORMAT_VERSION)
        return fail(in, "fmi2DeSerializeFMUstate: state refused: %s", "not a gearmodel FMU state of format version 2");
    if (get_u32(p + 8) != nv || get_u32(p + 12) != in->nx)
        return fail(in, "fmi2DeSerializeFMUstate: state refused: %s", "its variable or state counts differ from this FMU's");
    memcpy(guid, p + 24, GUID_FIELD);
    guid[GUID_FIELD - 1] = '\0';
    if (strcmp(guid, fmu_guid) != 0)
        return fail(in, "fmi2DeSerializeFMUstate: state refused: it belongs to another FMU build (GUID %s)", guid);
    sha256(p, n - SHA256_DIGEST, digest);
    if (memcmp(digest, p + n - SHA256_DIGEST, SHA256_DIGEST) != 0)
        return fail(in, "fmi2DeSerializeFMUstate: state refused: %s", "its checksum does not match (corrupted)");
    flags = get_u32(p + 20);
    if (flags > 3u) return fail(in, "fmi2DeSerializeFMUstate: state refused: %s", "malformed flags");
    /* Decoded into a new snapshot: a refused blob must not damage the caller's state. */
    s = snapshot_new(in);
    if (s == NULL) return fail(in, "fmi2DeSerializeFMUstate: out of memory%s", "");
    s->machine = (int)get_u32(p + 16);
    s->initialized = (int)(flags & 1u);
    s->warned = (flags & 2u) ? 1 : 0;
    off = SER_HEADER;
    memcpy(&s->time, p + off, sizeof(double)); off += sizeof(double);
    memcpy(&s->start_time, p + off, sizeof(double)); off += sizeof(double);
    memcpy(s->values, p + off, nv * sizeof(double)); off += nv * sizeof(double);
    memcpy(s->fixed, p + off, nv * sizeof(double)); off += nv * sizeof(double);
    memcpy(s->x, p + off, in->nx * sizeof(double));
    msg[0] = '\0';
    if (!snapshot_consistent(in, s, msg, sizeof msg)) {
        s->tag = 0;
        in->release(s);
        return fail(in, "fmi2DeSerializeFMUstate: state refused: %s", msg);
    }
    if (old != NULL) {   /* the caller's state is reused (FMI 2.0 2.1.8): overwrite it */
        snapshot_copy(in, old, s);
        s->tag = 0;
        in->release(s);
        s = old;
    }
    *FMUstate = s;
    return fmi2OK;
}
