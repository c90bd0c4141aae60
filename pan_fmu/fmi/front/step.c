/*
 * step.c: steps without PythonFMU's call. PythonFMU's fmi2DoStep calls the slave's do_step by
 * name, which puts the time on the grid, checks and copies every input, steps the block, checks
 * every output and writes it: Python that cost as much as the cheaper blocks' own step. With the
 * memory table the front takes the slave's step plan (BlockSlave.front_plan: where each input
 * and output lives) and answers fmi2DoStep itself: it puts (t, h) on the grid as the slave
 * would, checks in C that every input element is finite, calls the slave's front_step, which
 * steps the block on copies of the inputs and returns its outputs, checks in C that every output
 * element is finite and writes them in place. What is not the common case goes to the slave's
 * Python: an input with a NaN or Inf (the slave's checked step), an output that is not finite or
 * not a float, an int or a float64 / int64 array of the variable's shape (front_write). The
 * messages the step logged reach the host with their statuses, as through PythonFMU (see
 * native_step()).
 */

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "front.h"

/* Release a step plan (with the GIL held; py NULL: a Python that has stopped keeps the
 * objects). */
void native_release(NativeStep* native, const PythonAPI* py)
{
    void* objects[] = {native->front_step, native->checked_step, native->front_write,
                       native->front_messages, native->queue, native->names};
    for (size_t i = 0; py != NULL && i < sizeof(objects) / sizeof(objects[0]); ++i)
        py->DecRef(objects[i]);
    free(native->plan);
    free(native->stage);
    free(native);
}

/* The step plan of a slave (slave.front_plan() and its front_* methods), or NULL: the steps
 * then go through PythonFMU. With the GIL held. */
NativeStep* native_plan(const PythonAPI* py, void* slave)
{
    NativeStep* native = (NativeStep*)calloc(1, sizeof(NativeStep));
    void* method = py->Attribute(slave, "front_plan");
    void* plan = method != NULL ? py->CallObject(method, NULL) : NULL;
    py->DecRef(method);
    void* bytes = plan != NULL && plan != py->None ? py->TupleItem(plan, 0) : NULL; /* borrowed */
    void* names = bytes != NULL ? py->TupleItem(plan, 1) : NULL;                    /* borrowed */
    char* data = NULL;
    ssize_t size = 0;
    int ok = native != NULL && names != NULL && py->AsBytes(bytes, &data, &size) == 0
             && size % (ssize_t)sizeof(StepEntry) == 0;
    if (ok) {
        native->count = (size_t)size / sizeof(StepEntry);
        native->plan = (StepEntry*)malloc((size_t)size + 1);
        ok = native->plan != NULL;
    }
    size_t elements = 0;
    for (size_t i = 0; ok && i < native->count; ++i) { /* inputs first, then outputs */
        StepEntry* entry = &native->plan[i];
        memcpy(entry, data + i * sizeof(StepEntry), sizeof(StepEntry));
        if (entry->kind == STEP_INPUT) native->inputs = i + 1;
        else elements += (size_t)entry->count;
        ok = entry->count >= 0 && entry->ndim >= 0 && entry->ndim <= 2
             && (entry->kind == STEP_INPUT ? native->inputs == i + 1
                                           : entry->kind == STEP_REAL || entry->kind == STEP_INTEGER);
    }
    if (ok) {
        native->stage = (uint64_t*)malloc((elements + 1) * sizeof(uint64_t));
        py->IncRef(names);
        native->names = names;
        native->front_step = py->Attribute(slave, "front_step");
        native->checked_step = py->Attribute(slave, "checked_step");
        native->front_write = py->Attribute(slave, "front_write");
        native->front_messages = py->Attribute(slave, "front_messages");
        native->queue = py->Attribute(slave, "log_queue");
        ok = native->stage != NULL && native->front_step && native->checked_step
             && native->front_write && native->front_messages && native->queue
             && py->ListSize(native->queue) >= 0
             && py->TupleSize(names) == (ssize_t)(native->count - native->inputs);
    }
    py->DecRef(plan);
    py->Clear();
    if (!ok && native != NULL) {
        native_release(native, py);
        native = NULL;
    }
    return native;
}

/* The text of a (borrowed) str, "" for anything else (the error is cleared by the caller). */
static const char* text_of(const PythonAPI* py, void* object)
{
    const char* text = object != NULL ? py->AsUTF8(object) : NULL;
    return text != NULL ? text : "";
}

/* Python's round() of a finite float, as a float: CPython's own algorithm (half to even, in
 * any rounding mode), and +0 for a zero (Python's round gives an int, which has no sign). */
static double python_round(double x)
{
    double rounded = round(x);
    if (fabs(x - rounded) == 0.5) rounded = 2.0 * round(x / 2.0);
    return rounded == 0.0 ? 0.0 : rounded;
}

/* (t, h) on the grid start + k h0 when both are within 1e-6 h0 of it, h0 the first step size;
 * otherwise as the host gave them: BlockSlave._on_grid, the same operations in the same order
 * (compiled with -ffp-contract=off, so that start + k h0 is rounded twice, as in Python). */
static void on_grid(Front* front, fmi2Real* t, fmi2Real* h)
{
    if (!front->has_grid) {
        front->grid_step = *h;
        front->has_grid = fmi2True;
    }
    double h0 = front->grid_step, tol = 1e-6 * h0;
    if (!(h0 > 0.0 && fabs(*h - h0) <= tol)) return;
    double k = (*t - front->start_time) / h0;
    if (!isfinite(k)) return;
    double grid = front->start_time + python_round(k) * h0;
    if (fabs(grid - *t) <= tol) {
        *t = grid;
        *h = h0;
    }
}

/* Whether every element of every input of the plan is finite. */
static int inputs_finite(const NativeStep* native)
{
    for (size_t i = 0; i < native->inputs; ++i) {
        const double* x = (const double*)(uintptr_t)native->plan[i].address;
        for (int64_t j = 0; j < native->plan[i].count; ++j)
            if (!isfinite(x[j])) return 0;
    }
    return 1;
}

/* The elements of output value into slot: a float, an int, or a C-contiguous buffer of the
 * variable's shape of float64 (Real) or int64 (Integer) elements; a Real's elements finite. 0
 * for anything else: the slave's front_write then writes the outputs (numpy's broadcasting
 * decides the shapes it takes), or finds what is wrong with them. */
static int stage_value(const PythonAPI* py, void* value, const StepEntry* entry, uint64_t* slot)
{
    void* type = ((PyObjectHead*)value)->type;
    if (entry->count == 1 && entry->kind == STEP_REAL && type == py->FloatType) {
        double x = py->AsDouble(value);
        memcpy(slot, &x, sizeof(x));
        return isfinite(x);
    }
    if (entry->count == 1 && entry->kind == STEP_INTEGER && type == py->LongType) {
        long long n = py->AsLongLong(value);
        memcpy(slot, &n, sizeof(n));
        return !(n == -1 && py->Occurred() != NULL);
    }
    PyBufferView view;
    if (py->GetBuffer(value, &view, BUFFER_C_CONTIGUOUS_FORMAT) != 0) return 0;
    const char* format = view.format != NULL ? view.format : "B";
    if (format[0] == '<' || format[0] == '=') ++format;
    int ok = view.itemsize == 8 && view.len == entry->count * 8 && view.ndim == entry->ndim
             && (entry->kind == STEP_REAL ? strcmp(format, "d") == 0
                                          : strcmp(format, "q") == 0 || strcmp(format, "l") == 0);
    for (int d = 0; ok && d < view.ndim; ++d) ok = view.shape[d] == entry->shape[d];
    if (ok) memcpy(slot, view.buf, (size_t)view.len);
    for (int64_t j = 0; ok && entry->kind == STEP_REAL && j < entry->count; ++j) {
        double x;
        memcpy(&x, slot + j, sizeof(x));
        ok = isfinite(x);
    }
    py->ReleaseBuffer(&view);
    return ok;
}

/* Write the block's outputs in place if every one stages (stage_value); 0 if one does not, and
 * nothing is written. With the GIL held. */
static int write_outputs(const PythonAPI* py, NativeStep* native, void* outputs)
{
    uint64_t* slot = native->stage;
    for (size_t i = native->inputs; i < native->count; ++i) {
        void* name = py->TupleItem(native->names, (ssize_t)(i - native->inputs)); /* borrowed */
        void* value = name != NULL ? py->GetAttr(outputs, name) : NULL;
        int staged = value != NULL && stage_value(py, value, &native->plan[i], slot);
        py->DecRef(value);
        if (!staged) {
            py->Clear();
            return 0;
        }
        slot += native->plan[i].count;
    }
    slot = native->stage;
    for (size_t i = native->inputs; i < native->count; ++i) {
        memcpy((void*)(uintptr_t)native->plan[i].address, slot, (size_t)native->plan[i].count * 8);
        slot += native->plan[i].count;
    }
    return 1;
}

/* Hand the messages the slave logged (front_messages) to front_logger, as PythonFMU's
 * fmi2DoStep hands its log queue to the logger. With the GIL held; 0 if they could not be read. */
static int report_messages(Front* front, const PythonAPI* py)
{
    void* messages = py->CallObject(front->native->front_messages, NULL);
    ssize_t count = messages != NULL ? py->ListSize(messages) : -1;
    for (ssize_t i = 0; i < count; ++i) {
        void* message = py->ListItem(messages, i);                     /* borrowed */
        void* status = message != NULL ? py->TupleItem(message, 0) : NULL;
        long level = status != NULL ? py->AsLong(status) : -1;
        fmi2Status kind = level >= fmi2OK && level <= fmi2Pending ? (fmi2Status)level : fmi2Error;
        const char* category = message != NULL ? text_of(py, py->TupleItem(message, 1)) : "";
        const char* text = message != NULL ? text_of(py, py->TupleItem(message, 2)) : "";
        py->Clear(); /* nothing pending while the host's logger runs */
        front_logger(front, front->name, kind, category, text);
    }
    py->DecRef(messages);
    py->Clear();
    return count >= 0;
}

/* Call a method of the step plan with (t, h), or (outputs, t, h); the result (a new
 * reference), NULL if it raised. */
static void* call_step(const PythonAPI* py, void* method, void* outputs, fmi2Real t, fmi2Real h)
{
    void* start = py->Float(t);
    void* length = py->Float(h);
    void* result = NULL;
    if (start != NULL && length != NULL)
        result = outputs != NULL ? py->Call2(method, outputs, start, length, NULL)
                                 : py->Call2(method, start, length, NULL);
    py->DecRef(start);
    py->DecRef(length);
    return result;
}

/* fmi2DoStep by the step plan (this file). The slave's Python raising is fatal, as in
 * PythonFMU. */
fmi2Status native_step(Front* front, fmi2Real t, fmi2Real h)
{
    const PythonAPI* py = front->python;
    NativeStep* native = front->native;
    fmi2Real grid_t = t, grid_h = h;
    on_grid(front, &grid_t, &grid_h);
    int gil = py->GILEnsure();
    front->worst = fmi2OK;
    void* done = NULL;
    if (inputs_finite(native)) {
        void* outputs = call_step(py, native->front_step, NULL, grid_t, grid_h);
        done = outputs;
        if (outputs != NULL && outputs != py->None && !write_outputs(py, native, outputs)) {
            done = call_step(py, native->front_write, outputs, grid_t, grid_h);
            py->DecRef(outputs);
        }
    } else {
        done = call_step(py, native->checked_step, NULL, grid_t, grid_h);
    }
    char text[MESSAGE_SIZE], message[MESSAGE_SIZE + 64];
    if (done == NULL) exception_text(py, text, sizeof(text)); /* fetched: none is pending */
    py->DecRef(done);
    if (py->ListSize(native->queue) > 0 && !report_messages(front, py)) {
        front_logger(front, front->name, fmi2Error, "logStatusError",
                     "fmi2DoStep: the slave's messages could not be read");
    }
    py->GILRelease(gil);
    fmi2Status status = fmi2OK;
    if (done == NULL) { /* after the messages the step logged before it raised, as PythonFMU */
        snprintf(message, sizeof(message), "fmi2DoStep: the slave raised %s", text);
        front_logger(front, front->name, fmi2Fatal, "logStatusFatal", message);
        status = fmi2Fatal;
    }
    front->stepped = fmi2True;
    front->last_time = t + h;
    return merged(front, status);
}
