/*
 * front.h: what the files of the FMI 2.0 front share. The front (fmi2.c) stands in front of
 * PythonFMU's binary (inner.c), which it loads once Python runs (python.h); it turns what the
 * slave logs into statuses (status.c), refuses the host's mistakes (calls.c), answers the
 * getters and setters from the slave's memory table (memory.c) and makes the steps by the
 * slave's step plan (step.c).
 */
#ifndef PAN_FMU_FRONT_H
#define PAN_FMU_FRONT_H

#include <limits.h>
#include <stdint.h>

#include "fmi2Functions.h"
#include "python.h"

/* the layout of the memory table and the step plan this front reads: the slave module's
 * NATIVE_VERSION must be the same, else every call goes through PythonFMU (an FMU built by
 * another version of pan_fmu, run in a process that imported this one, or the other way) */
#define NATIVE_VERSION 1

/* One entry of the slave's memory table (pan_fmu.fmi.slave.MEMORY_ENTRY), by value reference */
typedef struct {
    uint64_t address; /* of the float64 (Real) or int64 (Integer) element */
    int64_t kind;     /* MEMORY_* flags below; 0: no entry, the call goes through Python */
} MemoryEntry;

enum { MEMORY_REAL = 1, MEMORY_INTEGER = 2, MEMORY_SETTABLE = 4 };

/* One entry of the slave's step plan (pan_fmu.fmi.slave.STEP_ENTRY): inputs first, then the
 * outputs in the order of the plan's names */
typedef struct {
    uint64_t address; /* of the first float64 (input, Real output) or int64 (Integer output) */
    int64_t count;    /* elements */
    int64_t kind;     /* STEP_* below */
    int64_t ndim;     /* of the variable: 0, 1 or 2 */
    int64_t shape[2]; /* its first ndim dimensions */
} StepEntry;

enum { STEP_INPUT = 1, STEP_REAL = 2, STEP_INTEGER = 3 };

/* What the front holds to make a slave's steps (step.c); the objects are new references */
typedef struct NativeStep {
    void* front_step;     /* slave.front_step(t, h) -> outputs or None */
    void* checked_step;   /* slave.checked_step(t, h): the step with the checks in Python */
    void* front_write;    /* slave.front_write(outputs, t, h) */
    void* front_messages; /* slave.front_messages() -> [(status, category, text), ...] */
    void* queue;          /* slave.log_queue, a list */
    void* names;          /* the outputs' names, a tuple of str */
    StepEntry* plan;
    size_t count, inputs; /* entries, of which inputs */
    uint64_t* stage;      /* one slot per output element: the values, until all are checked */
} NativeStep;

/* The FMI 2.0 co-simulation states the front tracks (calls.c), and masks of them */
enum { STATE_INSTANTIATED, STATE_INITIALIZATION, STATE_STEPPING, STATE_TERMINATED };
enum {
    IN_INSTANTIATED = 1 << STATE_INSTANTIATED,
    IN_INITIALIZATION = 1 << STATE_INITIALIZATION,
    IN_STEPPING = 1 << STATE_STEPPING,
    IN_TERMINATED = 1 << STATE_TERMINATED,
    IN_ANY = IN_INSTANTIATED | IN_INITIALIZATION | IN_STEPPING | IN_TERMINATED,
};

typedef struct Front {
    fmi2Component inner;
    char* name; /* the instance name, for the messages of native steps */
    MemoryEntry* memory; /* the slave's memory table, or NULL: every call goes through Python */
    size_t memory_count;
    struct NativeStep* native; /* the slave's step plan, or NULL: PythonFMU's fmi2DoStep */
    const struct PythonAPI* python; /* the running Python the plan's objects belong to */
    fmi2Real start_time; /* of fmi2SetupExperiment, for the grid */
    fmi2Real grid_step; /* the first step size, once has_grid */
    fmi2Boolean has_grid;
    fmi2Boolean stepped; /* a native step was made: last_time answers fmi2LastSuccessfulTime */
    fmi2Real last_time;
    const fmi2CallbackFunctions* host;
    fmi2CallbackFunctions callbacks; /* passed to the inner binary; outlives every call */
    fmi2Boolean loggingOn;
    fmi2Status worst;
    fmi2Boolean fatal; /* the inner instance was destroyed by PythonFMU */
    char alias[PATH_MAX]; /* a folder holding a link to the resources, or "" */
    int state;            /* STATE_* */
    struct Front* next_live; /* the next live instance of this binary (calls.c) */
} Front;

/* inner.c: PythonFMU's binary, loaded once per process beside the front's own */
int load_inner(char* error, size_t size);
void* inner_symbol(const char* name);
#define INNER(name) ((name##TYPE*)inner_symbol(#name))
void release_python_state(void);

/* status.c: the statuses of the calls, from what the slave logs */
void front_logger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                  fmi2String category, fmi2String message, ...);
fmi2Status merged(Front* front, fmi2Status status);
fmi2Status refused(Front* front, const char* call);
void host_log(const fmi2CallbackFunctions* functions, fmi2String instanceName,
              const char* format, ...);
void host_mistake(Front* front, const char* format, ...);

/* calls.c: the host's mistakes. allowed(), given() and not_null() are 1 when the call may go
 * on, else they log why and are 0. */
int refuse_state(Front* front, const char* call, unsigned states);
int refuse_arrays(Front* front, const char* call, size_t n);
int refuse_null(Front* front, const char* call, const char* what);
static inline int allowed(Front* front, const char* call, unsigned states)
{
    return (states & (1u << front->state)) || refuse_state(front, call, states);
}
static inline int given(Front* front, const char* call, size_t n, const void* a, const void* b)
{
    return n == 0 || (a != NULL && b != NULL) || refuse_arrays(front, call, n);
}
static inline int not_null(Front* front, const char* call, const void* p, const char* what)
{
    return p != NULL || refuse_null(front, call, what);
}
void instance_made(Front* front);
int instance_freed(Front* front); /* 0 if it was not live */

/* memory.c: the slave's memory table and step plan, and the variables without Python */
void native_bind(Front* front, int keep);
void native_free(Front* front);
int memory_get_real(const Front* f, const fmi2ValueReference vr[], size_t n, fmi2Real v[]);
int memory_set_real(const Front* f, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]);
int memory_get_integer(const Front* f, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]);
int memory_set_integer(const Front* f, const fmi2ValueReference vr[], size_t n,
                       const fmi2Integer v[]);

/* step.c: the steps without PythonFMU's call */
NativeStep* native_plan(const PythonAPI* py, void* slave);
void native_release(NativeStep* native, const PythonAPI* py);
fmi2Status native_step(Front* front, fmi2Real t, fmi2Real h);

#endif
