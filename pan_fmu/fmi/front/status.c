/*
 * status.c: statuses. PythonFMU returns fmi2OK from every call whose Python method returned, and
 * fmi2Fatal (after destroying the Python instance) from one that raised. The front returns, for
 * a call the inner binary answered with fmi2OK, the worst status the slave logged during that
 * call (Fmi2Slave.log with Fmi2Status.warning or Fmi2Status.error). The inner instance always
 * logs; the front passes fmi2OK-level messages on only when the host turned logging on,
 * warnings and errors always. After an fmi2Fatal the instance refuses every call but
 * fmi2FreeInstance with fmi2Error instead of calling into a destroyed instance.
 */

#include <stdarg.h>
#include <stdio.h>

#include "front.h"

/* The logger the inner instance gets: it records the worst status of the call and passes the
 * message on to the host's logger. */
void front_logger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                  fmi2String category, fmi2String message, ...)
{
    Front* front = (Front*)env;
    if (status > front->worst) front->worst = status;
    if (front->host->logger != NULL && (front->loggingOn || status != fmi2OK)) {
        front->host->logger(front->host->componentEnvironment, instanceName, status, category,
                            "%s", message);
    }
}

/* The status of a call the inner binary answered with status: the worst the slave logged
 * meanwhile if that is a warning or an error; an fmi2Fatal is remembered. */
fmi2Status merged(Front* front, fmi2Status status)
{
    if (status == fmi2Fatal) front->fatal = fmi2True;
    if (status == fmi2OK && (front->worst == fmi2Warning || front->worst == fmi2Error)) {
        return front->worst;
    }
    return status;
}

/* Log a mistake of the host (fmi2Error) in a call to the instance front. */
void host_mistake(Front* front, const char* format, ...)
{
    if (front->host->logger == NULL) return;
    char message[MESSAGE_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof(message), format, args);
    va_end(args);
    front->host->logger(front->host->componentEnvironment, front->name, fmi2Error,
                        "logStatusError", "%s", message);
}

/* The answer to a call after an fmi2Fatal: fmi2Error, logged. */
fmi2Status refused(Front* front, const char* call)
{
    host_mistake(front, "%s refused: the instance failed fatally before", call);
    return fmi2Error;
}

/* Log an error of the front itself to the host, before there is an instance. */
void host_log(const fmi2CallbackFunctions* functions, fmi2String instanceName,
              const char* format, ...)
{
    if (functions->logger == NULL) return;
    char message[MESSAGE_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof(message), format, args);
    va_end(args);
    functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                      "%s", message);
}
