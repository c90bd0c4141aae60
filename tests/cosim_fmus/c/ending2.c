/*
 * Test FMU (FMI 2.0 co-simulation) that ends the run: x = t, n = steps made, y = u of the
 * step's start (sampled). The step that reaches end_time stops there: x = end_time, the answer
 * is fmi2Discard, fmi2LastSuccessfulTime = end_time and fmi2Terminated = true, as the Modelica
 * Reference-FMUs' Stair answers when its counter reaches 10. Built by the tests
 * (tests/cosim_c_fmus.py) against FMPy's FMI 2.0 headers.
 */
#include <stdlib.h>

#include "fmi2Functions.h"

enum { VR_X, VR_N, VR_END_TIME, VR_U, VR_Y };

typedef struct {
    fmi2Real time, x, end_time, u, y;
    fmi2Integer n;
    fmi2Boolean terminated;
} Model;

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                              fmi2String resourceLocation,
                              const fmi2CallbackFunctions* functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    (void)instanceName; (void)guid; (void)resourceLocation; (void)functions; (void)visible;
    (void)loggingOn;
    if (fmuType != fmi2CoSimulation) return NULL;
    Model* m = calloc(1, sizeof(Model));
    if (m) m->end_time = 1e30;
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                               const fmi2String categories[])
{
    (void)c; (void)on; (void)n; (void)categories;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    Model* m = c;
    m->time = m->x = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    Model* m = c;
    for (size_t i = 0; i < nvr; ++i) {
        switch (vr[i]) {
            case VR_X: value[i] = m->x; break;
            case VR_END_TIME: value[i] = m->end_time; break;
            case VR_U: value[i] = m->u; break;
            case VR_Y: value[i] = m->y; break;
            default: return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    Model* m = c;
    for (size_t i = 0; i < nvr; ++i) {
        switch (vr[i]) {
            case VR_END_TIME: m->end_time = value[i]; break;
            case VR_U: m->u = value[i]; break;
            default: return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    Model* m = c;
    for (size_t i = 0; i < nvr; ++i) {
        if (vr[i] != VR_N) return fmi2Error;
        value[i] = m->n;
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    Model* m = c;
    fmi2Real end = currentCommunicationPoint + communicationStepSize;
    if (m->terminated) return fmi2Error;
    m->y = m->u;
    m->n += 1;
    if (end >= m->end_time) {
        m->time = m->x = m->end_time;
        m->terminated = fmi2True;
        return fmi2Discard;
    }
    m->time = m->x = end;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value)
{
    if (s != fmi2LastSuccessfulTime) return fmi2Error;
    *value = ((Model*)c)->time;
    return fmi2OK;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value)
{
    if (s != fmi2Terminated) return fmi2Error;
    *value = ((Model*)c)->terminated;
    return fmi2OK;
}
