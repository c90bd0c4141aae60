/*
 * memory.c: variables without Python. PythonFMU answers every fmi2Get/SetReal and Integer with a
 * call into the Python slave (the GIL, lists of Python numbers, the slave's lookup), several us
 * of a step that is often not much longer. Right after each fmi2Instantiate and fmi2Reset the
 * front asks the slave where its variables live (pan_fmu.fmi.slave.claim_native) and answers
 * those calls from that table, in place, when every value reference of the call has an entry;
 * any other call goes to PythonFMU as before (see MEMORY_ACCESS). The slave's step plan comes
 * with the table (step.c).
 */

#include <stdlib.h>
#include <string.h>

#include "front.h"

/* Forget the slave's table and step plan (py: the running Python, with the GIL held; NULL when
 * there is none running). */
static void native_drop(Front* front, const PythonAPI* py)
{
    free(front->memory);
    front->memory = NULL;
    front->memory_count = 0;
    if (front->native != NULL) native_release(front->native, py);
    front->native = NULL;
}


/* Bind (keep) or throw away the memory table and the step plan of the slave last constructed
 * on this thread, taken from the slave module (pan_fmu.fmi.slave.claim_native) if that module
 * is imported, never importing it; any failure leaves the calls to PythonFMU. Called right
 * before PythonFMU's fmi2Instantiate or fmi2Reset, to throw away what an earlier slave left,
 * and right after it, to keep what the slave it constructed offers. Called under the front's lock. */
void native_bind(Front* front, int keep)
{
    const PythonAPI* py = running_python();
    if (py == NULL) {
        native_drop(front, NULL); /* without Python there never was a plan */
        return;
    }
    int gil = py->GILEnsure();
    native_drop(front, py);
    void* modules = py->SysGetObject("modules");                                /* borrowed */
    void* module = modules ? py->DictItem(modules, "pan_fmu.fmi.slave") : NULL; /* borrowed */
    void* claim = module ? py->Attribute(module, "claim_native") : NULL;
    void* claimed = claim ? py->CallObject(claim, NULL) : NULL; /* (version, table, slave) */
    void* version = claimed ? py->TupleItem(claimed, 0) : NULL; /* borrowed */
    void* table = claimed ? py->TupleItem(claimed, 1) : NULL;   /* borrowed */
    void* slave = claimed ? py->TupleItem(claimed, 2) : NULL;   /* borrowed */
    char* data = NULL;
    ssize_t size = 0;
    if (keep && version != NULL && py->AsLong(version) == NATIVE_VERSION && table != NULL
        && py->AsBytes(table, &data, &size) == 0 && size > 0
        && size % (ssize_t)sizeof(MemoryEntry) == 0) {
        front->memory = (MemoryEntry*)malloc((size_t)size);
        if (front->memory != NULL) {
            memcpy(front->memory, data, (size_t)size);
            front->memory_count = (size_t)size / sizeof(MemoryEntry);
            if (slave != NULL && slave != py->None) front->native = native_plan(py, slave);
            front->python = py;
        }
    }
    py->DecRef(claimed); /* Py_DecRef takes NULL */
    py->DecRef(claim);
    py->Clear();
    py->GILRelease(gil);
}

/* native_drop() for fmi2FreeInstance, which runs without the GIL. A Python that has stopped
 * already (a host that frees at exit) keeps the plan's references. */
void native_free(Front* front)
{
    const PythonAPI* py = front->native != NULL ? front->python : NULL;
    if (py == NULL || !py->IsInitialized()) {
        native_drop(front, NULL);
        return;
    }
    int gil = py->GILEnsure();
    native_drop(front, py);
    py->GILRelease(gil);
}

/* Whether every one of vr has a table entry with all the flags of kind. */
static int memory_has(const Front* front, const fmi2ValueReference vr[], size_t nvr, int64_t kind)
{
    if (front->memory == NULL || (vr == NULL && nvr > 0)) return 0;
    for (size_t i = 0; i < nvr; ++i) {
        if (vr[i] >= front->memory_count || (front->memory[vr[i]].kind & kind) != kind) return 0;
    }
    return 1;
}

/* memory_get_real, memory_set_real, memory_get_integer, memory_set_integer: read (write) the
 * elements in place, as the slave's get_real (set_real, ...) would; 0 if the call must go
 * through Python. */
#define MEMORY_ACCESS(name, kind, value_type, element_type, copy)                            \
    int name(const Front* f, const fmi2ValueReference vr[], size_t n, value_type v[])        \
    {                                                                                        \
        if (!memory_has(f, vr, n, kind)) return 0;                                           \
        for (size_t i = 0; i < n; ++i) {                                                     \
            element_type* e = (element_type*)(uintptr_t)f->memory[vr[i]].address;            \
            copy;                                                                            \
        }                                                                                    \
        return 1;                                                                            \
    }

MEMORY_ACCESS(memory_get_real, MEMORY_REAL, fmi2Real, double, v[i] = *e)
MEMORY_ACCESS(memory_set_real, MEMORY_REAL | MEMORY_SETTABLE, const fmi2Real, double, *e = v[i])
MEMORY_ACCESS(memory_get_integer, MEMORY_INTEGER, fmi2Integer, int64_t, v[i] = (fmi2Integer)*e)
MEMORY_ACCESS(memory_set_integer, MEMORY_INTEGER | MEMORY_SETTABLE, const fmi2Integer, int64_t,
              *e = v[i])
