/*
 * fmi2.c: the FMI 2.0 functions of the native front of every pan-fmu FMU, in front of PythonFMU's
 * binary.
 *
 * It is installed by pan_fmu.fmi.build as binaries/<platform>/<modelIdentifier>.so; PythonFMU's
 * own binary is shipped beside it as pythonfmu-export.so and loaded by it once per process. The
 * front does what PythonFMU 0.7's binary does not, each job in a file of its own:
 *
 * 1. Python in any host: it starts Python in a host that has none (python.c).
 * 2. Statuses: the worst status the slave logged is the call's; after an fmi2Fatal every call is
 *    refused (status.c).
 * 3. Resource locations: every percent escape of the URI is decoded (paths.c).
 * 4. Exit: PythonFMU's binary no longer frees a static twice at exit (inner.c).
 * 5. Variables without Python: the getters and setters of Reals and Integers are answered from
 *    the slave's memory table, in place (memory.c).
 * 6. Steps without PythonFMU's call: fmi2DoStep by the slave's step plan (step.c).
 *
 * What is not answered here goes to PythonFMU's function of the same name (FORWARD).
 */

#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "front.h"
#include "paths.h"

/* serialises the start-up, the inner binary's instantiation and the claims of the slave's table
 * in this binary */
static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;

/* Forward a call that returns fmi2Status, merging what the slave logged meanwhile. */
#define FORWARD_BODY(name, args)                                                        \
    {                                                                                   \
        Front* front = (Front*)c;                                                       \
        name##TYPE* inner = INNER(name);                                                \
        if (front == NULL || inner == NULL) return fmi2Error;                           \
        if (front->fatal) return refused(front, #name);                                 \
        front->worst = fmi2OK;                                                          \
        return merged(front, inner args);                                               \
    }
#define FORWARD(name, params, args) fmi2Status name params FORWARD_BODY(name, args)

/* A front (a component) that has not failed fatally */
#define ALIVE(c) ((c) != NULL && !((Front*)(c))->fatal)

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char* fmi2GetVersion(void) { return fmi2Version; }

static void front_free(Front* front)
{
    remove_alias(front->alias);
    free(front->name);
    free(front);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions* functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    if (functions == NULL) return NULL;
    if (instanceName == NULL) instanceName = "";
    char resources[PATH_MAX];
    if (fmuResourceLocation == NULL
        || !resource_folder(fmuResourceLocation, resources, sizeof(resources))) {
        host_log(functions, instanceName, "fmuResourceLocation is no file URI of a folder: %s",
                 fmuResourceLocation ? fmuResourceLocation : "(null)");
        return NULL;
    }
    char error[MESSAGE_SIZE];
    pthread_mutex_lock(&load_lock);
    int ready = python_bootstrap(resources, error, sizeof(error)) && load_inner(error, sizeof(error));
    pthread_mutex_unlock(&load_lock);
    fmi2InstantiateTYPE* inner = ready ? INNER(fmi2Instantiate) : NULL;
    if (inner == NULL) {
        host_log(functions, instanceName, "%s", ready ? "fmi2Instantiate not found" : error);
        return NULL;
    }
    Front* front = (Front*)calloc(1, sizeof(Front));
    if (front == NULL || (front->name = strdup(instanceName)) == NULL) {
        free(front);
        return NULL;
    }
    front->host = functions;
    front->callbacks = *functions;
    front->callbacks.logger = front_logger;
    front->callbacks.componentEnvironment = front;
    front->loggingOn = loggingOn;
    char location[PATH_MAX + 8];
    if (!inner_location(resources, front->alias, sizeof(front->alias), location,
                        sizeof(location), error, sizeof(error))) {
        host_log(functions, instanceName, "%s", error);
        front_free(front);
        return NULL;
    }
    pthread_mutex_lock(&load_lock);
    int lock = process_lock(); /* the slave's modules are imported: one FMU at a time */
    native_bind(front, 0); /* what an earlier slave of this thread left is not the new one's */
    front->inner = inner(instanceName, fmuType, fmuGUID, location, &front->callbacks, visible,
                         fmi2True);
    release_python_state();
    if (front->inner != NULL) native_bind(front, 1);
    process_unlock(lock);
    pthread_mutex_unlock(&load_lock);
    if (front->inner == NULL) {
        front_free(front);
        return NULL;
    }
    front->state = STATE_INSTANTIATED;
    instance_made(front);
    return front;
}

/* An instance freed already, or not made here, is left alone (calls.c). */
void fmi2FreeInstance(fmi2Component c)
{
    Front* front = (Front*)c;
    fmi2FreeInstanceTYPE* inner = INNER(fmi2FreeInstance);
    if (front == NULL || !instance_freed(front)) return;
    if (inner != NULL) inner(front->inner);
    native_free(front);
    front_free(front);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)nCategories;
    (void)categories;
    if (c == NULL) return fmi2Error;
    ((Front*)c)->loggingOn = loggingOn;
    return fmi2OK;
}

#define C (((Front*)c)->inner)

/* A call allowed in states only, forwarded; then the instance is in state next, unless the
 * call failed fatally (an instance stays usable after an fmi2Error). */
#define FORWARD_IN(name, states, next, params, args)                                    \
    fmi2Status name params                                                              \
    {                                                                                   \
        if (ALIVE(c) && !allowed((Front*)c, #name, states)) return fmi2Error;            \
        fmi2Status status = forwarded_##name args;                                      \
        if (ALIVE(c) && status <= fmi2Error) ((Front*)c)->state = (next);               \
        return status;                                                                  \
    }

/* forwarded_<name>: the call forwarded, merging what the slave logged meanwhile */
#define FORWARDED(name, params, args) \
    static fmi2Status forwarded_##name params FORWARD_BODY(name, args)

/* A getter or setter of nvr values of type: its arrays given, allowed in states, answered from
 * the memory table when it can be (memory), else forwarded. */
#define VARIABLES(memory, name, states, type)                                           \
    fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, type v[]) \
    {                                                                                   \
        if (ALIVE(c) && !(given((Front*)c, #name, nvr, vr, v)                            \
                          && allowed((Front*)c, #name, states)))                         \
            return fmi2Error;                                                           \
        if (ALIVE(c) && memory((Front*)c, vr, nvr, v)) return fmi2OK;                   \
        FORWARD_BODY(name, (C, vr, nvr, v))                                             \
    }
#define NO_MEMORY(front, vr, nvr, v) 0

/* PythonFMU's reset constructs a new Python slave: the old table goes, the new one is read;
 * the instance is instantiated again. */
fmi2Status fmi2Reset(fmi2Component c)
{
    Front* front = (Front*)c;
    fmi2ResetTYPE* inner = INNER(fmi2Reset);
    if (front == NULL || inner == NULL) return fmi2Error;
    if (front->fatal) return refused(front, "fmi2Reset");
    pthread_mutex_lock(&load_lock);
    native_bind(front, 0); /* as in fmi2Instantiate: what an earlier slave left goes */
    front->start_time = 0.0; /* the new slave's grid: BlockSlave.__init__ */
    front->has_grid = fmi2False;
    front->stepped = fmi2False;
    front->worst = fmi2OK;
    fmi2Status status = merged(front, inner(C));
    if (status <= fmi2Warning) {
        native_bind(front, 1);
        front->state = STATE_INSTANTIATED;
    }
    pthread_mutex_unlock(&load_lock);
    return status;
}

FORWARDED(fmi2SetupExperiment,
          (fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime,
           fmi2Boolean stopTimeDefined, fmi2Real stopTime),
          (C, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime))

/* The start of the grid of native steps, as the slave's setup_experiment sets its own. */
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    if (ALIVE(c)) {
        if (!allowed((Front*)c, "fmi2SetupExperiment", IN_INSTANTIATED)) return fmi2Error;
        ((Front*)c)->start_time = startTime;
        ((Front*)c)->has_grid = fmi2False;
    }
    return forwarded_fmi2SetupExperiment(c, toleranceDefined, tolerance, startTime,
                                         stopTimeDefined, stopTime);
}

FORWARDED(fmi2EnterInitializationMode, (fmi2Component c), (C))
FORWARDED(fmi2ExitInitializationMode, (fmi2Component c), (C))
FORWARDED(fmi2Terminate, (fmi2Component c), (C))
FORWARD_IN(fmi2EnterInitializationMode, IN_INSTANTIATED, STATE_INITIALIZATION,
           (fmi2Component c), (c))
FORWARD_IN(fmi2ExitInitializationMode, IN_INITIALIZATION, STATE_STEPPING, (fmi2Component c),
           (c))
FORWARD_IN(fmi2Terminate, IN_STEPPING, STATE_TERMINATED, (fmi2Component c), (c))

#define SETTABLE (IN_INSTANTIATED | IN_INITIALIZATION | IN_STEPPING)
VARIABLES(memory_get_real, fmi2GetReal, IN_ANY, fmi2Real)
VARIABLES(memory_get_integer, fmi2GetInteger, IN_ANY, fmi2Integer)
VARIABLES(NO_MEMORY, fmi2GetBoolean, IN_ANY, fmi2Boolean)
VARIABLES(NO_MEMORY, fmi2GetString, IN_ANY, fmi2String)
VARIABLES(memory_set_real, fmi2SetReal, SETTABLE, const fmi2Real)
VARIABLES(memory_set_integer, fmi2SetInteger, SETTABLE, const fmi2Integer)
VARIABLES(NO_MEMORY, fmi2SetBoolean, SETTABLE, const fmi2Boolean)
VARIABLES(NO_MEMORY, fmi2SetString, SETTABLE, const fmi2String)

/* A call whose pointer argument (what) must not be NULL, forwarded. */
#define FORWARD_GIVEN(name, pointer, what, params, args)                                \
    fmi2Status name params                                                              \
    {                                                                                   \
        if (ALIVE(c) && !not_null((Front*)c, #name, pointer, what)) return fmi2Error;    \
        FORWARD_BODY(name, args)                                                        \
    }

FORWARD_GIVEN(fmi2GetFMUstate, s, "the place for the state", (fmi2Component c, fmi2FMUstate* s),
              (C, s))
FORWARD_GIVEN(fmi2SetFMUstate, s, "the state", (fmi2Component c, fmi2FMUstate s), (C, s))
FORWARDED(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate* s), (C, s))

/* Freeing no state (*s NULL) does nothing, as FMI has it. */
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* s)
{
    if (ALIVE(c) && !not_null((Front*)c, "fmi2FreeFMUstate", s, "the state's place"))
        return fmi2Error;
    if (ALIVE(c) && *s == NULL) return fmi2OK;
    return forwarded_fmi2FreeFMUstate(c, s);
}

FORWARDED(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t* size),
          (C, s, size))
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t* size)
{
    if (ALIVE(c) && !(not_null((Front*)c, "fmi2SerializedFMUstateSize", s, "the state")
                      && not_null((Front*)c, "fmi2SerializedFMUstateSize", size, "size")))
        return fmi2Error;
    return forwarded_fmi2SerializedFMUstateSize(c, s, size);
}

FORWARDED(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size),
          (C, s, b, size))
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size)
{
    if (ALIVE(c) && !(not_null((Front*)c, "fmi2SerializeFMUstate", s, "the state")
                      && not_null((Front*)c, "fmi2SerializeFMUstate", size ? b : "", "the bytes")))
        return fmi2Error;
    return forwarded_fmi2SerializeFMUstate(c, s, b, size);
}

FORWARDED(fmi2DeSerializeFMUstate,
          (fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate* s), (C, b, size, s))
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size,
                                   fmi2FMUstate* s)
{
    if (ALIVE(c) && !(not_null((Front*)c, "fmi2DeSerializeFMUstate", size ? b : "", "the bytes")
                      && not_null((Front*)c, "fmi2DeSerializeFMUstate", s,
                                  "the place for the state")))
        return fmi2Error;
    return forwarded_fmi2DeSerializeFMUstate(c, b, size, s);
}

FORWARD(fmi2GetDirectionalDerivative,
        (fmi2Component c, const fmi2ValueReference vu[], size_t nu, const fmi2ValueReference vk[],
         size_t nk, const fmi2Real dvk[], fmi2Real dvu[]),
        (C, vu, nu, vk, nk, dvk, dvu))
FORWARD(fmi2SetRealInputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
         const fmi2Real v[]),
        (C, vr, nvr, order, v))
FORWARD(fmi2GetRealOutputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
         fmi2Real v[]),
        (C, vr, nvr, order, v))

/* A step of a slave that offered its step is made by the front (step.c), once initialised. */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    if (ALIVE(c) && !allowed((Front*)c, "fmi2DoStep", IN_STEPPING)) return fmi2Error;
    if (ALIVE(c) && ((Front*)c)->native != NULL) return native_step((Front*)c, t, h);
    FORWARD_BODY(fmi2DoStep, (C, t, h, noSetPrior))
}

FORWARD(fmi2CancelStep, (fmi2Component c), (C))
FORWARD_GIVEN(fmi2GetStatus, v, "the value's place",
              (fmi2Component c, const fmi2StatusKind s, fmi2Status* v), (C, s, v))

/* After a native step the front knows the last successful time, PythonFMU does not. */
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* v)
{
    if (ALIVE(c) && !not_null((Front*)c, "fmi2GetRealStatus", v, "the value's place"))
        return fmi2Error;
    if (ALIVE(c) && ((Front*)c)->stepped && s == fmi2LastSuccessfulTime) {
        *v = ((Front*)c)->last_time;
        return fmi2OK;
    }
    FORWARD_BODY(fmi2GetRealStatus, (C, s, v))
}

FORWARD_GIVEN(fmi2GetIntegerStatus, v, "the value's place",
              (fmi2Component c, const fmi2StatusKind s, fmi2Integer* v), (C, s, v))
FORWARD_GIVEN(fmi2GetBooleanStatus, v, "the value's place",
              (fmi2Component c, const fmi2StatusKind s, fmi2Boolean* v), (C, s, v))
FORWARD_GIVEN(fmi2GetStringStatus, v, "the value's place",
              (fmi2Component c, const fmi2StatusKind s, fmi2String* v), (C, s, v))
