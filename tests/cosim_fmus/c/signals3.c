/*
 * Test FMU (FMI 3.0 co-simulation): sources and sampled copies of its types, built by the
 * tests (tests/cosim_c_fmus.py) with the system C compiler against FMPy's FMI 3.0 headers.
 *
 * Each step from t over h sets the outputs from the inputs as they were at t (no direct
 * feedthrough): x_copy = x_in, f_copy = f_in, n_copy = n_in, small_copy = small_in,
 * big_copy = big_in, flag_copy = flag_in, text_copy = text_in, mode_copy = mode_in; and the
 * sources: x = gain (t + h), n = steps made, big = 2^64 - 1 - steps, flag = steps odd,
 * text = "step <steps>", mode = 1 + steps mod 3. A step over discard_time stops there: the
 * sources are those of discard_time, the answer is fmi3Discard with lastSuccessfulTime =
 * discard_time. A step that ends at or after terminate_time asks to end the run
 * (terminateSimulation). Every step logs "step <steps>" (category logEvents) when
 * debug logging is on.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

enum {
    VR_TIME, VR_X_IN, VR_X, VR_X_COPY, VR_F_IN, VR_F_COPY, VR_N_IN, VR_N, VR_N_COPY,
    VR_SMALL_IN, VR_SMALL_COPY, VR_BIG_IN, VR_BIG, VR_BIG_COPY, VR_FLAG_IN, VR_FLAG,
    VR_FLAG_COPY, VR_TEXT_IN, VR_TEXT, VR_TEXT_COPY, VR_MODE_IN, VR_MODE, VR_MODE_COPY,
    VR_DISCARD_TIME, VR_TERMINATE_TIME, VR_GAIN, VR_COUNT
};

#define TEXT 64

typedef struct {
    fmi3Float64 time, x_in, x, x_copy, discard_time, terminate_time, gain;
    fmi3Float32 f_in, f_copy;
    fmi3Int32 n_in, n, n_copy;
    fmi3Int8 small_in, small_copy;
    fmi3UInt64 big_in, big, big_copy;
    fmi3Boolean flag_in, flag, flag_copy, logging;
    char text_in[TEXT], text[TEXT], text_copy[TEXT];
    fmi3Int64 mode_in, mode, mode_copy;
    long steps;
    char name[TEXT];
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
} Model;

static void sources(Model* m, fmi3Float64 t)
{
    m->x = m->gain * t;
    m->n = (fmi3Int32)m->steps;
    m->big = UINT64_MAX - (fmi3UInt64)m->steps;
    m->flag = m->steps % 2 == 1;
    snprintf(m->text, TEXT, "step %ld", m->steps);
    m->mode = 1 + m->steps % 3;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)eventModeUsed;
    (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    Model* m = calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->x_in = 0.5; m->f_in = 0.25f; m->n_in = 7; m->small_in = -3; m->big_in = 1;
    m->flag_in = fmi3True; strcpy(m->text_in, "start"); m->mode_in = 2;
    m->discard_time = 1e30; m->terminate_time = 1e30; m->gain = 1.0;
    m->logging = loggingOn;
    m->environment = instanceEnvironment;
    m->log = logMessage;
    snprintf(m->name, TEXT, "%s", instanceName);
    return m;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t n,
                               const fmi3String categories[])
{
    (void)n; (void)categories;
    ((Model*)instance)->logging = loggingOn;
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    Model* m = instance;
    m->time = startTime;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Model* m = instance;
    m->x_copy = m->x_in; m->f_copy = m->f_in; m->n_copy = m->n_in;
    m->small_copy = m->small_in; m->big_copy = m->big_in; m->flag_copy = m->flag_in;
    strcpy(m->text_copy, m->text_in); m->mode_copy = m->mode_in;
    sources(m, m->time);
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) { (void)instance; return fmi3OK; }

#define GETTER(NAME, TYPE, CASES)                                                        \
    fmi3Status fmi3Get##NAME(fmi3Instance instance, const fmi3ValueReference vr[],       \
                             size_t nvr, TYPE values[], size_t nValues)                   \
    {                                                                                     \
        Model* m = instance;                                                              \
        if (nValues != nvr) return fmi3Error;                                             \
        for (size_t i = 0; i < nvr; ++i) {                                                \
            switch (vr[i]) { CASES default: return fmi3Error; }                           \
        }                                                                                 \
        return fmi3OK;                                                                    \
    }

#define SETTER(NAME, TYPE, CASES)                                                        \
    fmi3Status fmi3Set##NAME(fmi3Instance instance, const fmi3ValueReference vr[],       \
                             size_t nvr, const TYPE values[], size_t nValues)             \
    {                                                                                     \
        Model* m = instance;                                                              \
        if (nValues != nvr) return fmi3Error;                                             \
        for (size_t i = 0; i < nvr; ++i) {                                                \
            switch (vr[i]) { CASES default: return fmi3Error; }                           \
        }                                                                                 \
        return fmi3OK;                                                                    \
    }

#define GET(VR, FIELD) case VR: values[i] = m->FIELD; break;
#define PUT(VR, FIELD) case VR: m->FIELD = values[i]; break;

GETTER(Float64, fmi3Float64, GET(VR_TIME, time) GET(VR_X_IN, x_in) GET(VR_X, x)
       GET(VR_X_COPY, x_copy) GET(VR_DISCARD_TIME, discard_time)
       GET(VR_TERMINATE_TIME, terminate_time) GET(VR_GAIN, gain))
SETTER(Float64, fmi3Float64, PUT(VR_X_IN, x_in) PUT(VR_DISCARD_TIME, discard_time)
       PUT(VR_TERMINATE_TIME, terminate_time) PUT(VR_GAIN, gain))
GETTER(Float32, fmi3Float32, GET(VR_F_IN, f_in) GET(VR_F_COPY, f_copy))
SETTER(Float32, fmi3Float32, PUT(VR_F_IN, f_in))
GETTER(Int32, fmi3Int32, GET(VR_N_IN, n_in) GET(VR_N, n) GET(VR_N_COPY, n_copy))
SETTER(Int32, fmi3Int32, PUT(VR_N_IN, n_in))
GETTER(Int8, fmi3Int8, GET(VR_SMALL_IN, small_in) GET(VR_SMALL_COPY, small_copy))
SETTER(Int8, fmi3Int8, PUT(VR_SMALL_IN, small_in))
GETTER(UInt64, fmi3UInt64, GET(VR_BIG_IN, big_in) GET(VR_BIG, big) GET(VR_BIG_COPY, big_copy))
SETTER(UInt64, fmi3UInt64, PUT(VR_BIG_IN, big_in))
GETTER(Int64, fmi3Int64, GET(VR_MODE_IN, mode_in) GET(VR_MODE, mode)
       GET(VR_MODE_COPY, mode_copy))
SETTER(Int64, fmi3Int64, PUT(VR_MODE_IN, mode_in))
GETTER(Boolean, fmi3Boolean, GET(VR_FLAG_IN, flag_in) GET(VR_FLAG, flag)
       GET(VR_FLAG_COPY, flag_copy))
SETTER(Boolean, fmi3Boolean, PUT(VR_FLAG_IN, flag_in))
GETTER(String, fmi3String, GET(VR_TEXT_IN, text_in) GET(VR_TEXT, text)
       GET(VR_TEXT_COPY, text_copy))

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t nValues)
{
    Model* m = instance;
    if (nValues != nvr) return fmi3Error;
    for (size_t i = 0; i < nvr; ++i) {
        if (vr[i] != VR_TEXT_IN || !values[i]) return fmi3Error;
        snprintf(m->text_in, TEXT, "%s", values[i]);
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation,
                      fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    Model* m = instance;
    fmi3Float64 end = currentCommunicationPoint + communicationStepSize;
    *eventHandlingNeeded = fmi3False;
    *earlyReturn = fmi3False;
    m->x_copy = m->x_in; m->f_copy = m->f_in; m->n_copy = m->n_in;
    m->small_copy = m->small_in; m->big_copy = m->big_in; m->flag_copy = m->flag_in;
    strcpy(m->text_copy, m->text_in); m->mode_copy = m->mode_in;
    m->steps += 1;
    if (m->logging && m->log) {
        char message[TEXT];
        snprintf(message, TEXT, "step %ld", m->steps);
        m->log(m->environment, fmi3OK, "logEvents", message);
    }
    if (end > m->discard_time) {
        m->time = m->discard_time;
        sources(m, m->time);
        *terminateSimulation = fmi3True;
        *lastSuccessfulTime = m->time;
        return fmi3Discard;
    }
    m->time = end;
    sources(m, end);
    *terminateSimulation = end >= m->terminate_time;
    *lastSuccessfulTime = end;
    return fmi3OK;
}
