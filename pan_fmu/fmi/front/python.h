/*
 * python.h: Python in a host process that may have none (python.c). Nothing here depends on an
 * FMI version: any front starts Python and reaches its C API through these.
 */
#ifndef PAN_FMU_PYTHON_H
#define PAN_FMU_PYTHON_H

#include <stddef.h>
#include <sys/types.h>
#include <wchar.h>

#define MESSAGE_SIZE 4096

/* Python's Py_buffer (the buffer protocol, stable since Python 3.0) and the head of every
 * object, as the front reads them without Python's headers */
typedef struct PyBufferView {
    void* buf;
    void* obj;
    ssize_t len;
    ssize_t itemsize;
    int readonly;
    int ndim;
    char* format;
    ssize_t* shape;
    ssize_t* strides;
    ssize_t* suboffsets;
    void* internal;
} PyBufferView;

typedef struct {
    ssize_t refcnt;
    void* type;
} PyObjectHead;

enum { BUFFER_C_CONTIGUOUS_FORMAT = 0x0038 | 0x0004 }; /* PyBUF_C_CONTIGUOUS | PyBUF_FORMAT */

/* Python's C API, resolved in the loaded libpython by python_bootstrap(), or in the process
 * once Python runs by running_python() (legacy configuration API: every function is exported
 * by CPython 3.8-3.13, no Python headers needed to build the front) */
typedef struct PythonAPI {
    int (*IsInitialized)(void);
    const char* (*GetVersion)(void);
    wchar_t* (*DecodeLocale)(const char*, size_t*);
    void (*SetProgramName)(const wchar_t*);
    void (*InitializeEx)(int);
    void* (*SaveThread)(void);
    void* (*ImportModule)(const char*);
    void* (*SysGetObject)(const char*);
    const char* (*AsUTF8)(void*);
    void (*Fetch)(void**, void**, void**);
    void* (*Str)(void*);
    void (*DecRef)(void*);
    int* IgnoreEnvironment;
    int* UTF8Mode;
    /* used once Python runs, by the variables and steps of a front */
    int (*GILEnsure)(void);
    void (*GILRelease)(int);
    void* (*DictItem)(void*, const char*);
    void* (*Attribute)(void*, const char*);
    void* (*CallObject)(void*, void*);
    void* (*Call2)(void*, ...);
    int (*AsBytes)(void*, char**, ssize_t*);
    void* (*TupleItem)(void*, ssize_t);
    ssize_t (*TupleSize)(void*);
    ssize_t (*ListSize)(void*);
    void* (*ListItem)(void*, ssize_t);
    long (*AsLong)(void*);
    void* (*Float)(double);
    void (*IncRef)(void*);
    void (*Clear)(void);
    void* (*Occurred)(void);
    void* (*GetAttr)(void*, void*);
    long long (*AsLongLong)(void*);
    double (*AsDouble)(void*);
    int (*GetBuffer)(void*, struct PyBufferView*, int);
    void (*ReleaseBuffer)(struct PyBufferView*);
    void* None;
    void* FloatType;
    void* LongType;
} PythonAPI;

/* Start Python in a host that has none, for the FMU whose resources folder is given. Returns 1
 * when Python is running (already, or now), 0 with a message in error; the outcome is
 * remembered by this binary. The fronts of any number of FMUs, of any build, may call it at once
 * from threads of their own: the start-up is serialised process-wide (process_lock()). The
 * caller serialises the calls of its own binary. */
int python_bootstrap(const char* resources, char* error, size_t size);

/* The lock of every front of every build in the process (see python.c), for the start-up and
 * for each instantiation, which imports the FMU's modules: the descriptor to pass to
 * process_unlock(), or -1 where /proc cannot be opened (the caller then has only its own
 * binary's lock). Not reentrant. */
int process_lock(void);
void process_unlock(int lock);

/* Python's C API in this process, for a Python that runs (the host's, or the one
 * python_bootstrap() started); NULL when it does not. The caller serialises the calls. */
const PythonAPI* running_python(void);

/* The text of the pending Python exception, which is cleared (the GIL is held). */
void exception_text(const PythonAPI* api, char* out, size_t size);

#endif
