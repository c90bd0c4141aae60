/*
 * calls.c: the host's mistakes, answered with fmi2Error and a log message instead of a crash or
 * a silent fmi2OK. FMI calls them errors of the host; the front keeps them from reaching
 * PythonFMU's binary, which would follow a NULL pointer or run a call the FMI 2.0 state machine
 * does not allow:
 *
 * - arrays and pointers: a NULL value-reference or value array for nvr > 0, a NULL FMU state or
 *   a NULL place to write one;
 * - the co-simulation state machine: fmi2SetupExperiment and fmi2EnterInitializationMode when
 *   instantiated only, fmi2ExitInitializationMode in initialization mode only, fmi2DoStep and
 *   fmi2Terminate once initialised and before fmi2Terminate, no setter after fmi2Terminate;
 *   fmi2Reset starts again from the instantiated state. Getters and the FMU state functions
 *   are answered in every state;
 * - instances: fmi2FreeInstance of an instance freed already (or never made by this binary) is
 *   ignored. The front knows its live instances by address: an address that a later
 *   fmi2Instantiate got again is that new instance's.
 */

#include <pthread.h>
#include <stdio.h>
#include <string.h>

#include "front.h"

static const char* const STATE_NAMES[] = {"instantiated", "in initialization mode",
                                          "initialised", "terminated"};

int refuse_state(Front* front, const char* call, unsigned states)
{
    char allowed[128] = "";
    for (unsigned s = 0; s < sizeof(STATE_NAMES) / sizeof(STATE_NAMES[0]); ++s) {
        if (!(states & (1u << s))) continue;
        size_t used = strlen(allowed);
        snprintf(allowed + used, sizeof(allowed) - used, "%s%s", used ? " or " : "",
                 STATE_NAMES[s]);
    }
    host_mistake(front, "%s refused: the instance is %s; %s is allowed when it is %s", call,
                 STATE_NAMES[front->state], call, allowed);
    return 0;
}

int refuse_arrays(Front* front, const char* call, size_t n)
{
    host_mistake(front, "%s refused: a NULL array for %zu value reference%s", call, n,
                 n == 1 ? "" : "s");
    return 0;
}

int refuse_null(Front* front, const char* call, const char* what)
{
    host_mistake(front, "%s refused: %s is NULL", call, what);
    return 0;
}

static pthread_mutex_t live_lock = PTHREAD_MUTEX_INITIALIZER;
static Front* live = NULL; /* the instances of this binary, newest first */

void instance_made(Front* front)
{
    pthread_mutex_lock(&live_lock);
    front->next_live = live;
    live = front;
    pthread_mutex_unlock(&live_lock);
}

int instance_freed(Front* front)
{
    int found = 0;
    pthread_mutex_lock(&live_lock);
    for (Front** p = &live; *p != NULL; p = &(*p)->next_live) {
        if (*p == front) {
            *p = front->next_live;
            found = 1;
            break;
        }
    }
    pthread_mutex_unlock(&live_lock);
    return found;
}
