/* A plain C FMI 2.0 co-simulation host for the native HelicalGearPair FMU: no Python,
 * no FMI library, only the platform's loader (dlopen, or LoadLibrary on Windows). It shows
 * that the FMU's binary stands on its own.
 *
 *     host <extracted FMU directory> [model identifier] [--stack-kib N]
 *
 * Loads binaries/linux64/<model identifier>.so (binaries/win64/<model identifier>.dll when
 * built for Windows; default HelicalGearPair, the outputs read below have the same names in
 * HelicalGearPair3D), resolves the fmi2 functions, reads the GUID and the value references
 * of theta1, omega1 and F_mesh from modelDescription.xml (as any importer would, instead of
 * hard-coding them), runs the paper case with the FMU's start values for 1 s at a 1 ms
 * communication step, and prints the final theta1, omega1 and F_mesh. Exit status 0 only
 * if every call returned fmi2OK and the outputs are finite. The last line of stdout is one
 * JSON object with the wall time of the stepping loop and the real-time factor (simulated
 * time / wall-clock time, the project's convention: > 1 is faster than real time).
 *
 * --stack-kib N (POSIX only) runs all of it on a thread with a stack of N KiB
 * (pthread_attr_setstacksize), as an importer's worker thread with a small stack would: the
 * FMU's calls must fit.
 *
 * Build: cc -std=c99 -O2 -pthread host.c -ldl -o host
 *        x86_64-w64-mingw32-gcc -std=c99 -O2 host.c -o host.exe */
#if defined(_WIN32)
#include <windows.h>
#else
#define _XOPEN_SOURCE 700   /* POSIX 2008: realpath, clock_gettime */
#include <dlfcn.h>
#include <pthread.h>
#endif

#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* The FMI 2.0 types the host needs (FMI 2.0.4, 2.1.2-2.1.5), declared here so that the
 * host depends on no header of the FMU. */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
    const fmi2CallbackLogger logger;
    void *(*const allocateMemory)(size_t, size_t);
    void (*const freeMemory)(void *);
    void (*const stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    const fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef const char *(*GetVersionFn)(void);
typedef fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                                     fmi2Boolean, fmi2Boolean);
typedef void (*FreeInstance)(fmi2Component);
typedef fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*ComponentCall)(fmi2Component);
typedef fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
typedef fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);

#define STOP_TIME 1.0     /* s */
#define STEP 1e-3         /* s, communication step */

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%s] %s (status %d): %s\n", category, instance, (int)status, message);
}

/* The platform's part: the library's place and loader, a monotonic clock, absolute paths. */
#if defined(_WIN32)
#define PLATFORM_FOLDER "win64"
#define LIBRARY_SUFFIX ".dll"
#ifndef PATH_MAX
#define PATH_MAX MAX_PATH
#endif
typedef HMODULE Library;

static Library open_library(const char *path) { return LoadLibraryA(path); }

static void *library_symbol(Library lib, const char *name) {
    FARPROC f = GetProcAddress(lib, name);
    void *p = NULL;
    if (f != NULL) memcpy(&p, &f, sizeof p);   /* a function's address, copied as bits */
    return p;
}

static void close_library(Library lib) { FreeLibrary(lib); }

static void report_load_error(const char *path) {
    fprintf(stderr, "host: LoadLibrary(%s) failed: error %lu\n", path, (unsigned long)GetLastError());
}

static double now_s(void) {
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
}

static int absolute_path(const char *path, char *out) { return _fullpath(out, path, PATH_MAX) != NULL; }
#else
#define PLATFORM_FOLDER "linux64"
#define LIBRARY_SUFFIX ".so"
typedef void *Library;

static Library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }

static void *library_symbol(Library lib, const char *name) { return dlsym(lib, name); }

static void close_library(Library lib) { dlclose(lib); }

static void report_load_error(const char *path) { fprintf(stderr, "host: dlopen(%s) failed: %s\n", path, dlerror()); }

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int absolute_path(const char *path, char *out) { return realpath(path, out) != NULL; }
#endif

static char *read_text(const char *path) {
    FILE *f = fopen(path, "rb");
    char *text;
    long n;
    if (f == NULL) return NULL;
    if (fseek(f, 0, SEEK_END) != 0 || (n = ftell(f)) < 0 || fseek(f, 0, SEEK_SET) != 0) {
        fclose(f);
        return NULL;
    }
    text = (char *)malloc((size_t)n + 1);
    if (text != NULL && fread(text, 1, (size_t)n, f) != (size_t)n) {
        free(text);
        text = NULL;
    }
    if (text != NULL) text[n] = '\0';
    fclose(f);
    return text;
}

/* The value of attribute `attr` within the XML element that starts at or before `from`
 * and ends at the next '>': copied into out. 0 if absent. Enough for the flat,
 * generated modelDescription.xml (attribute values contain no '>' there). */
static int attribute(const char *from, const char *attr, char *out, size_t len) {
    const char *end = strchr(from, '>'), *p;
    char key[64];
    size_t n;
    snprintf(key, sizeof key, " %s=\"", attr);
    p = strstr(from, key);
    if (p == NULL || end == NULL || p > end) return 0;
    p += strlen(key);
    n = strcspn(p, "\"");
    if (n + 1 > len) return 0;
    memcpy(out, p, n);
    out[n] = '\0';
    return 1;
}

/* The valueReference of the ScalarVariable named `name`; -1 if there is none. */
static long value_reference(const char *xml, const char *name) {
    char key[128], vr[32];
    const char *p;
    snprintf(key, sizeof key, "<ScalarVariable name=\"%s\"", name);
    p = strstr(xml, key);
    if (p == NULL || !attribute(p, "valueReference", vr, sizeof vr)) return -1;
    return strtol(vr, NULL, 10);
}

/* file: URI of an absolute path (RFC 8089), percent-encoding all but unreserved
 * characters and '/'; a Windows path C:\dir becomes file:///C:/dir. */
static void file_uri(const char *path, char *out, size_t len) {
    static const char hex[] = "0123456789ABCDEF";
    size_t j = 0;
    j += (size_t)snprintf(out, len, path[0] == '/' ? "file://" : "file:///");
    for (; *path != '\0' && j + 4 < len; path++) {
        unsigned char ch = (unsigned char)(*path == '\\' ? '/' : *path);
        if ((ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') || ch == '/'
            || ch == '-' || ch == '_' || ch == '.' || ch == '~' || ch == ':') {
            out[j++] = (char)ch;
        } else {
            out[j++] = '%';
            out[j++] = hex[ch >> 4];
            out[j++] = hex[ch & 15];
        }
    }
    out[j] = '\0';
}

static int failed(const char *what, fmi2Status status) {
    fprintf(stderr, "host: %s returned status %d, expected fmi2OK\n", what, (int)status);
    return 1;
}

static int host(int argc, char **argv) {
    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    char dir[PATH_MAX], path[PATH_MAX + 64], uri[3 * PATH_MAX + 64], guid[128];
    const char *names[3] = {"theta1", "omega1", "F_mesh"};
    fmi2ValueReference vr[3];
    double out[3], t0, wall, rtf;
    char *xml;
    Library lib;
    fmi2Component c;
    fmi2Status st;
    long k, n_steps = (long)(STOP_TIME / STEP + 0.5);
    int i;
    GetVersionFn get_version;
    Instantiate instantiate;
    FreeInstance free_instance;
    SetupExperiment setup;
    ComponentCall enter_init, exit_init, terminate;
    GetReal get_real;
    DoStep do_step;

    if (argc != 2 && argc != 3) {
        fprintf(stderr, "usage: %s <extracted FMU directory> [model identifier]\n", argv[0]);
        return 2;
    }
    if (!absolute_path(argv[1], dir)) {
        fprintf(stderr, "host: no directory %s\n", argv[1]);
        return 1;
    }
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    xml = read_text(path);
    if (xml == NULL || !attribute(strstr(xml, "<fmiModelDescription"), "guid", guid, sizeof guid)) {
        fprintf(stderr, "host: cannot read the GUID from %s\n", path);
        return 1;
    }
    for (i = 0; i < 3; i++) {
        long v = value_reference(xml, names[i]);
        if (v < 0) {
            fprintf(stderr, "host: modelDescription.xml has no variable %s\n", names[i]);
            return 1;
        }
        vr[i] = (fmi2ValueReference)v;
    }
    free(xml);

    snprintf(path, sizeof path, "%s/binaries/" PLATFORM_FOLDER "/%s" LIBRARY_SUFFIX, dir,
             argc == 3 ? argv[2] : "HelicalGearPair");
    lib = open_library(path);
    if (lib == NULL) {
        report_load_error(path);
        return 1;
    }
    /* ISO C has no conversion from void * to a function pointer; POSIX (and Windows for
     * GetProcAddress) guarantees that the address can be used as one, so copy the bits. */
#define RESOLVE(var, name) do { void *sym = library_symbol(lib, name); \
        if (sym == NULL) { fprintf(stderr, "host: the FMU does not export %s\n", name); return 1; } \
        memcpy(&var, &sym, sizeof var); } while (0)
    RESOLVE(get_version, "fmi2GetVersion");
    RESOLVE(instantiate, "fmi2Instantiate");
    RESOLVE(free_instance, "fmi2FreeInstance");
    RESOLVE(setup, "fmi2SetupExperiment");
    RESOLVE(enter_init, "fmi2EnterInitializationMode");
    RESOLVE(exit_init, "fmi2ExitInitializationMode");
    RESOLVE(terminate, "fmi2Terminate");
    RESOLVE(get_real, "fmi2GetReal");
    RESOLVE(do_step, "fmi2DoStep");
#undef RESOLVE
    if (strcmp(get_version(), "2.0") != 0) {
        fprintf(stderr, "host: fmi2GetVersion is %s, not 2.0\n", get_version());
        return 1;
    }

    snprintf(path, sizeof path, "%s/resources", dir);
    file_uri(path, uri, sizeof uri);
    c = instantiate("host", fmi2CoSimulation, guid, uri, &callbacks, 0, 1);
    if (c == NULL) {
        fprintf(stderr, "host: fmi2Instantiate returned NULL\n");
        return 1;
    }
    if ((st = setup(c, 0, 0.0, 0.0, 1, STOP_TIME)) != fmi2OK) return failed("fmi2SetupExperiment", st);
    if ((st = enter_init(c)) != fmi2OK) return failed("fmi2EnterInitializationMode", st);
    if ((st = exit_init(c)) != fmi2OK) return failed("fmi2ExitInitializationMode", st);

    t0 = now_s();
    for (k = 0; k < n_steps; k++) {
        /* t = k h, not t += h: the communication points carry no accumulated round-off */
        if ((st = do_step(c, (double)k * STEP, STEP, 1)) != fmi2OK) {
            fprintf(stderr, "host: at t = %.17g s:\n", (double)k * STEP);
            return failed("fmi2DoStep", st);
        }
    }
    wall = now_s() - t0;

    if ((st = get_real(c, vr, 3, out)) != fmi2OK) return failed("fmi2GetReal", st);
    if ((st = terminate(c)) != fmi2OK) return failed("fmi2Terminate", st);
    free_instance(c);
    close_library(lib);

    for (i = 0; i < 3; i++) printf("%s = %.17g\n", names[i], out[i]);
    for (i = 0; i < 3; i++)
        if (!isfinite(out[i])) {
            fprintf(stderr, "host: %s is not finite\n", names[i]);
            return 1;
        }
    rtf = wall > 0.0 ? STOP_TIME / wall : INFINITY;
    printf("%ld steps of %g s in %.6f s wall time: real-time factor %.1f\n", n_steps, STEP, wall, rtf);
    /* JSON has no inf: a wall time below the clock's resolution gives a null factor */
    if (isfinite(rtf))
        printf("{\"rtf\": %.6g, \"wall_s\": %.6g, \"sim_s\": %g, \"steps\": %ld}\n", rtf, wall, STOP_TIME, n_steps);
    else
        printf("{\"rtf\": null, \"wall_s\": %.6g, \"sim_s\": %g, \"steps\": %ld}\n", wall, STOP_TIME, n_steps);
    return 0;
}

#if defined(_WIN32)
int main(int argc, char **argv) {
    if (argc >= 3 && strcmp(argv[argc - 2], "--stack-kib") == 0) {
        fprintf(stderr, "host: --stack-kib is not supported on this platform\n");
        return 2;
    }
    return host(argc, argv);
}
#else
typedef struct {
    int argc;
    char **argv;
    int status;
} HostRun;

static void *host_thread(void *arg) {
    HostRun *run = (HostRun *)arg;
    run->status = host(run->argc, run->argv);
    return NULL;
}

int main(int argc, char **argv) {
    HostRun run;
    pthread_attr_t attr;
    pthread_t thread;
    long kib;
    if (argc < 3 || strcmp(argv[argc - 2], "--stack-kib") != 0) return host(argc, argv);
    kib = strtol(argv[argc - 1], NULL, 10);
    if (kib < 16 || kib > 1L << 20) {
        fprintf(stderr, "host: --stack-kib %s: allowed 16..1048576\n", argv[argc - 1]);
        return 2;
    }
    run.argc = argc - 2;
    run.argv = argv;
    run.status = 1;
    if (pthread_attr_init(&attr) != 0 || pthread_attr_setstacksize(&attr, (size_t)kib * 1024u) != 0
        || pthread_create(&thread, &attr, host_thread, &run) != 0 || pthread_join(thread, NULL) != 0) {
        fprintf(stderr, "host: cannot run on a thread with a %ld KiB stack\n", kib);
        return 1;
    }
    pthread_attr_destroy(&attr);
    return run.status;
}
#endif
