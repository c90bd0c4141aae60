/*
 * stepper.c: the communication steps of pan_fmu.cosim.master, in C.
 *
 * The master's loop over the steps (set the inputs, step, get the outputs, record the buses)
 * makes three to five FMI calls per FMU and step, each a few microseconds of Python around a
 * call that the FMUs' native front answers in well under one. This file makes the same calls,
 * in the same order, on the same buffers, so that a run gives the same bits whichever of the
 * two makes them (pan_fmu.cosim.stepper compiles it, the master falls back to its Python loop
 * where it cannot). It is a plain C host: it calls the FMU's functions with the GIL released,
 * as any host in C does; an FMU that runs Python (PythonFMU) takes the GIL itself.
 *
 * One call runs the steps k = first .. last - 1 of a run and records row k + 1 of each. A call
 * whose status is worse than fmi2Warning stops it: the failure names the step, the member and
 * the call; the rows up to the failing step's own stay recorded.
 */

#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "fmi2Functions.h"

/* One FMU of the system: its functions and the buffers of pan_fmu.cosim.master._Slave.bind */
typedef struct {
    fmi2Component component;
    fmi2SetRealTYPE* set_real;
    fmi2DoStepTYPE* do_step;
    fmi2GetRealTYPE* get_real;
    fmi2GetIntegerTYPE* get_integer;
    fmi2GetBooleanTYPE* get_boolean;
    size_t n_in;                     /* connected inputs */
    const fmi2ValueReference* in_vr;
    const ptrdiff_t* in_sources;     /* bus column each input reads */
    fmi2Real* in_values;
    size_t n_out;                    /* real outputs: bus columns real_slot .. + n_out */
    const fmi2ValueReference* out_vr;
    fmi2Real* out_values;
    size_t real_slot;
    size_t n_int;                    /* integers: discrete columns int_slot .. + n_int */
    const fmi2ValueReference* int_vr;
    fmi2Integer* int_values;
    size_t int_slot;
    size_t n_bool;                   /* booleans: discrete columns bool_slot .. + n_bool */
    const fmi2ValueReference* bool_vr;
    fmi2Boolean* bool_values;
    size_t bool_slot;
} Member;

/* The calls, numbered as pan_fmu.cosim.stepper.CALLS names them */
enum { SET_REAL, DO_STEP, GET_REAL, GET_INTEGER, GET_BOOLEAN };

typedef struct {
    long step;   /* k of the failed call */
    long member; /* its index in the members */
    int call;    /* one of the enum above */
    int status;  /* its fmi2Status */
} Failure;

typedef struct {
    double* bus;        /* the real bus */
    int64_t* discrete;  /* the discrete bus: integers and booleans */
    size_t n_bus, n_discrete;
    double* times;      /* the recorder's rows */
    double* reals;
    int64_t* discretes;
} Buses;

#define CHECK(call_id, expression)                                           \
    do {                                                                     \
        fmi2Status status_ = (expression);                                   \
        if (status_ > fmi2Warning) {                                         \
            failure->call = (call_id);                                       \
            failure->status = (int)status_;                                  \
            return 0;                                                        \
        }                                                                    \
    } while (0)

static int set_inputs(const Member* m, const double* bus, Failure* failure)
{
    if (m->n_in == 0) return 1;
    for (size_t i = 0; i < m->n_in; ++i) m->in_values[i] = bus[m->in_sources[i]];
    CHECK(SET_REAL, m->set_real(m->component, m->in_vr, m->n_in, m->in_values));
    return 1;
}

static int get_outputs(const Member* m, Buses* b, Failure* failure)
{
    if (m->n_out) CHECK(GET_REAL, m->get_real(m->component, m->out_vr, m->n_out, m->out_values));
    if (m->n_int)
        CHECK(GET_INTEGER, m->get_integer(m->component, m->int_vr, m->n_int, m->int_values));
    if (m->n_bool)
        CHECK(GET_BOOLEAN, m->get_boolean(m->component, m->bool_vr, m->n_bool, m->bool_values));
    for (size_t i = 0; i < m->n_out; ++i) b->bus[m->real_slot + i] = m->out_values[i];
    for (size_t i = 0; i < m->n_int; ++i) b->discrete[m->int_slot + i] = m->int_values[i];
    for (size_t i = 0; i < m->n_bool; ++i) b->discrete[m->bool_slot + i] = m->bool_values[i];
    return 1;
}

static int step(const Member* m, double time, double h, Failure* failure)
{
    CHECK(DO_STEP, m->do_step(m->component, time, h, fmi2True));
    return 1;
}

/* Steps first .. last - 1 of members (in the order of the master's sweep), Gauss-Seidel or
 * Jacobi; 1 when all succeeded, else 0 with *failure filled. */
int pan_cosim_steps(const Member* members, long n_members, int gauss_seidel, double t0,
                    double h, long first, long last, Buses* b, Failure* failure)
{
    for (long k = first; k < last; ++k) {
        double time = t0 + (double)k * h;
        failure->step = k;
        for (long i = 0; i < n_members; ++i) {
            failure->member = i;
            const Member* m = &members[i];
            if (!set_inputs(m, b->bus, failure) || !step(m, time, h, failure)) return 0;
            if (gauss_seidel && !get_outputs(m, b, failure)) return 0;
        }
        for (long i = 0; !gauss_seidel && i < n_members; ++i) {
            failure->member = i;
            if (!get_outputs(&members[i], b, failure)) return 0;
        }
        long row = k + 1;
        b->times[row] = t0 + (double)row * h;
        if (b->n_bus) memcpy(b->reals + row * b->n_bus, b->bus, b->n_bus * sizeof(double));
        if (b->n_discrete)
            memcpy(b->discretes + row * b->n_discrete, b->discrete,
                   b->n_discrete * sizeof(int64_t));
    }
    return 1;
}
