/*
 * host.c: a plain FMI 2.0 co-simulation host, as C and C++ tools load FMUs (dlopen, no Python).
 *
 *   host [--cycles N] [--instances K] [--threads] [--timing FILE] [--first FILE] SPEC...
 *
 * Each SPEC file describes one run of one FMU:
 *
 *   dir <unpacked FMU folder>
 *   id <modelIdentifier>
 *   guid <guid>
 *   time kh|acc          (t = t0 + k h, or t += h as Ecos and many masters count)
 *   step <h>
 *   steps <n>
 *   real <vr> <value>    (a parameter set before initialisation; any number of lines)
 *   inputs <count> <vr>...
 *   outputs <count> <vr>...
 *   row <value>...       (the inputs of one step, one line per step, before fmi2DoStep)
 *
 * For every cycle, the host loads each FMU's binary, instantiates K instances of it, runs them
 * side by side, prints "<spec> <instance> <k> <output>..." (%.17g) after each step, frees them
 * and dlcloses the binary. It exits 0 when every call returned fmi2OK, else 1. With --timing,
 * it also writes "<spec> <instance> <k> <ns>" to FILE for each step: the monotonic-clock time of
 * that step's fmi2SetReal, fmi2DoStep and fmi2GetReal. With --first, it writes "<spec> <ns>" to
 * FILE for each spec and cycle: the time from its dlopen to the return of its first fmi2DoStep.
 * With --threads, the SPECs of a cycle run at once, each in a thread of its own, and their first
 * fmi2Instantiate calls start at the same instant (a barrier), as a parallel master starts its
 * FMUs.
 */

#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

#define MAX_VARS 512
#define MAX_INSTANCES 8

typedef struct {
    char dir[4096], id[256], guid[256];
    int accumulate, steps, n_in, n_out, n_params;
    double h;
    fmi2ValueReference in[MAX_VARS], out[MAX_VARS], param[MAX_VARS];
    double param_value[MAX_VARS];
    double* rows;
} Spec;

static int failures = 0; /* atomically incremented */

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    if (status == fmi2OK) return;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s] %s (%d): ", name, category ? category : "", (int)status);
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}

static void check(fmi2Status status, const char* call)
{
    if (status != fmi2OK) {
        fprintf(stderr, "%s returned %d\n", call, (int)status);
        __atomic_add_fetch(&failures, 1, __ATOMIC_SEQ_CST);
    }
}

static void bad(const char* file, const char* key)
{
    fprintf(stderr, "%s: cannot read the value of %s\n", file, key);
    exit(2);
}

static void read_spec(const char* file, Spec* s)
{
    FILE* f = fopen(file, "r");
    if (f == NULL) { perror(file); exit(2); }
    memset(s, 0, sizeof(*s));
    char key[32];
    int row = 0;
    while (fscanf(f, "%31s", key) == 1) {
        if (!strcmp(key, "dir")) { if (fscanf(f, " %4095[^\n]", s->dir) != 1) bad(file, key); }
        else if (!strcmp(key, "id")) { if (fscanf(f, "%255s", s->id) != 1) bad(file, key); }
        else if (!strcmp(key, "guid")) { if (fscanf(f, "%255s", s->guid) != 1) bad(file, key); }
        else if (!strcmp(key, "time")) {
            char mode[8];
            if (fscanf(f, "%7s", mode) != 1) bad(file, key);
            s->accumulate = !strcmp(mode, "acc");
        }
        else if (!strcmp(key, "step")) { if (fscanf(f, "%lf", &s->h) != 1) bad(file, key); }
        else if (!strcmp(key, "steps")) { if (fscanf(f, "%d", &s->steps) != 1) bad(file, key); }
        else if (!strcmp(key, "real")) {
            if (fscanf(f, "%u %lf", &s->param[s->n_params], &s->param_value[s->n_params]) != 2)
                exit(2);
            ++s->n_params;
        }
        else if (!strcmp(key, "inputs") || !strcmp(key, "outputs")) {
            int* n = key[0] == 'i' ? &s->n_in : &s->n_out;
            fmi2ValueReference* vr = key[0] == 'i' ? s->in : s->out;
            if (fscanf(f, "%d", n) != 1) bad(file, key);
            for (int i = 0; i < *n; ++i) if (fscanf(f, "%u", &vr[i]) != 1) bad(file, key);
        }
        else if (!strcmp(key, "row")) {
            if (s->rows == NULL) s->rows = calloc((size_t)s->steps * (s->n_in + 1), sizeof(double));
            if (row >= s->steps) { fprintf(stderr, "%s: more rows than steps\n", file); exit(2); }
            for (int i = 0; i < s->n_in; ++i)
                if (fscanf(f, "%lf", &s->rows[(size_t)row * s->n_in + i]) != 1) bad(file, key);
            ++row;
        }
        else { fprintf(stderr, "%s: unknown key %s\n", file, key); exit(2); }
    }
    fclose(f);
    if (row < s->steps) { fprintf(stderr, "%s: %d rows for %d steps\n", file, row, s->steps); exit(2); }
}

#define LOAD(lib, name) name##TYPE* name = (name##TYPE*)dlsym(lib, #name); \
    if (name == NULL) { fprintf(stderr, "missing %s\n", #name); exit(3); }

static FILE* timing = NULL;
static FILE* first_step = NULL;
static pthread_barrier_t start_line; /* the threads' first fmi2Instantiate, with --threads */
static int threaded = 0;

static long long now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static void run(int index, const Spec* s, int instances)
{
    long long loaded = now_ns();
    char path[8192];
    snprintf(path, sizeof(path), "%s/binaries/linux64/%s.so", s->dir, s->id);
    void* lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) { fprintf(stderr, "dlopen: %s\n", dlerror()); exit(3); }
    LOAD(lib, fmi2Instantiate) LOAD(lib, fmi2FreeInstance) LOAD(lib, fmi2SetupExperiment)
    LOAD(lib, fmi2EnterInitializationMode) LOAD(lib, fmi2ExitInitializationMode)
    LOAD(lib, fmi2SetReal) LOAD(lib, fmi2GetReal) LOAD(lib, fmi2DoStep) LOAD(lib, fmi2Terminate)

    char uri[8300];
    snprintf(uri, sizeof(uri), "file://%s/resources", s->dir);
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c[MAX_INSTANCES];
    if (threaded) pthread_barrier_wait(&start_line);
    for (int i = 0; i < instances; ++i) {
        char name[300];
        snprintf(name, sizeof(name), "%s_%d", s->id, i);
        c[i] = fmi2Instantiate(name, fmi2CoSimulation, s->guid, uri, &callbacks, fmi2False,
                               fmi2False);
        if (c[i] == NULL) { fprintf(stderr, "fmi2Instantiate failed for %s\n", s->id); exit(4); }
        check(fmi2SetupExperiment(c[i], fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
        check(fmi2EnterInitializationMode(c[i]), "fmi2EnterInitializationMode");
        if (s->n_params)
            check(fmi2SetReal(c[i], s->param, (size_t)s->n_params, s->param_value), "fmi2SetReal");
        check(fmi2ExitInitializationMode(c[i]), "fmi2ExitInitializationMode");
    }
    double out[MAX_VARS];
    char line[MAX_VARS * 26 + 64];
    double t = 0.0;
    for (int k = 0; k < s->steps; ++k) {
        double now = s->accumulate ? t : k * s->h;
        for (int i = 0; i < instances; ++i) {
            long long start = now_ns();
            if (s->n_in)
                check(fmi2SetReal(c[i], s->in, (size_t)s->n_in, &s->rows[(size_t)k * s->n_in]),
                      "fmi2SetReal");
            check(fmi2DoStep(c[i], now, s->h, fmi2True), "fmi2DoStep");
            if (first_step && k == 0 && i == 0)
                fprintf(first_step, "%d %lld\n", index, now_ns() - loaded);
            check(fmi2GetReal(c[i], s->out, (size_t)s->n_out, out), "fmi2GetReal");
            if (timing) fprintf(timing, "%d %d %d %lld\n", index, i, k, now_ns() - start);
            int used = snprintf(line, sizeof(line), "%d %d %d", index, i, k);
            for (int j = 0; j < s->n_out; ++j)
                used += snprintf(line + used, sizeof(line) - (size_t)used, " %.17g", out[j]);
            puts(line); /* one call per line: the lines of threads do not mix */
        }
        t += s->h;
    }
    for (int i = 0; i < instances; ++i) {
        check(fmi2Terminate(c[i]), "fmi2Terminate");
        fmi2FreeInstance(c[i]);
    }
    if (dlclose(lib) != 0) {
        fprintf(stderr, "dlclose: %s\n", dlerror());
        __atomic_add_fetch(&failures, 1, __ATOMIC_SEQ_CST);
    }
}

typedef struct {
    int index, instances;
    const Spec* spec;
} Job;

static void* run_job(void* arg)
{
    const Job* job = (const Job*)arg;
    run(job->index, job->spec, job->instances);
    return NULL;
}

/* One cycle with every spec in a thread of its own, their first fmi2Instantiate at once. */
static void run_threads(const Spec* specs, int count, int instances)
{
    pthread_t* threads = calloc((size_t)count, sizeof(pthread_t));
    Job* jobs = calloc((size_t)count, sizeof(Job));
    pthread_barrier_init(&start_line, NULL, (unsigned)count);
    for (int i = 0; i < count; ++i) {
        jobs[i] = (Job){i, instances, &specs[i]};
        if (pthread_create(&threads[i], NULL, run_job, &jobs[i]) != 0) {
            fprintf(stderr, "pthread_create failed\n");
            exit(3);
        }
    }
    for (int i = 0; i < count; ++i) pthread_join(threads[i], NULL);
    pthread_barrier_destroy(&start_line);
    free(threads);
    free(jobs);
}

int main(int argc, char** argv)
{
    int cycles = 1, instances = 1, first = 1;
    while (first + 1 < argc && argv[first][0] == '-') {
        if (!strcmp(argv[first], "--threads")) {
            threaded = 1;
            first += 1;
            continue;
        }
        if (!strcmp(argv[first], "--cycles")) cycles = atoi(argv[first + 1]);
        else if (!strcmp(argv[first], "--instances")) instances = atoi(argv[first + 1]);
        else if (!strcmp(argv[first], "--timing")) {
            timing = fopen(argv[first + 1], "w");
            if (timing == NULL) { perror(argv[first + 1]); return 2; }
        }
        else if (!strcmp(argv[first], "--first")) {
            first_step = fopen(argv[first + 1], "w");
            if (first_step == NULL) { perror(argv[first + 1]); return 2; }
        }
        else { fprintf(stderr, "unknown option %s\n", argv[first]); return 2; }
        first += 2;
    }
    if (instances < 1 || instances > MAX_INSTANCES || first >= argc) {
        fprintf(stderr, "usage: host [--cycles N] [--instances K] [--threads] [--timing FILE] "
                        "[--first FILE] SPEC...\n");
        return 2;
    }
    int count = argc - first;
    Spec* specs = calloc((size_t)count, sizeof(Spec));
    for (int i = 0; i < count; ++i) read_spec(argv[first + i], &specs[i]);
    for (int cycle = 0; cycle < cycles; ++cycle) {
        if (threaded) run_threads(specs, count, instances);
        else for (int i = 0; i < count; ++i) run(i, &specs[i], instances);
    }
    fflush(stdout);
    if (timing) fclose(timing);
    if (first_step) fclose(first_step);
    return failures ? 1 : 0;
}
