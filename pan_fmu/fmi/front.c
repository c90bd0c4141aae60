/*
 * front.c: the native front of every pan-fmu FMU, in front of PythonFMU's binary.
 *
 * It is installed by pan_fmu.fmi.build as binaries/<platform>/<modelIdentifier>.so; PythonFMU's
 * own binary is shipped beside it as pythonfmu-export.so and loaded by it once per process. The
 * front does three things PythonFMU 0.7's binary does not:
 *
 * 1. Python in any host. PythonFMU's Linux binary is not linked to libpython: it runs only in a
 *    process that already has Python. When the host process has none, the front starts one
 *    before loading PythonFMU's binary: it loads the libpython of the Python that built the FMU
 *    (or the one named by PAN_FMU_PYTHON) with RTLD_GLOBAL, checks its version against the one
 *    the FMU was built with, sets that Python's executable as the program name (so Python's own
 *    start-up reads its pyvenv.cfg and uses that environment's site-packages), ignores the host's
 *    PYTHON* variables, reads paths as UTF-8 whatever the locale, initialises Python without
 *    installing signal handlers in the host, checks that sys.prefix is the environment asked for and that NumPy and SciPy import, and releases
 *    the GIL. PythonFMU then finds a running interpreter and never finalises it. In a Python host
 *    nothing of this happens. Search order and messages: see python_bootstrap().
 * 2. Statuses. PythonFMU returns fmi2OK from every call whose Python method returned, and
 *    fmi2Fatal (after destroying the Python instance) from one that raised. The front returns,
 *    for a call the inner binary answered with fmi2OK, the worst status the slave logged during
 *    that call (Fmi2Slave.log with Fmi2Status.warning or Fmi2Status.error). The inner instance
 *    always logs; the front passes fmi2OK-level messages on only when the host turned logging
 *    on, warnings and errors always. After an fmi2Fatal the instance refuses every call but
 *    fmi2FreeInstance with fmi2Error instead of calling into a destroyed instance.
 * 3. Resource locations. PythonFMU decodes only "%20" of the file URI; the front decodes every
 *    percent escape (and takes a URI a host did not encode as it is), so unpack folders with
 *    non-ASCII characters, '%' or spaces work.
 * 4. Exit. PythonFMU's binary frees a static twice when the process exits (see
 *    release_python_state()); the front keeps that from happening.
 * 5. Variables without Python. PythonFMU answers every fmi2Get/SetReal and Integer with a call
 *    into the Python slave (the GIL, lists of Python numbers, the slave's lookup), several us
 *    of a step that is often not much longer. Right after each fmi2Instantiate and fmi2Reset
 *    the front asks the slave where its variables live (pan_fmu.fmi.slave.claim_native)
 *    and answers those calls from that table, in place, when every value reference of the call
 *    has an entry; any other call goes to PythonFMU as before (see MEMORY_ACCESS).
 * 6. Steps without PythonFMU's call. PythonFMU's fmi2DoStep calls the slave's do_step by name,
 *    which puts the time on the grid, checks and copies every input, steps the block, checks
 *    every output and writes it: Python that cost as much as the cheaper blocks' own step.
 *    With the memory table the front takes the slave's step plan (BlockSlave.front_plan:
 *    where each input and output lives) and answers fmi2DoStep itself: it puts (t, h) on the
 *    grid as the slave would, checks in C that every input element is finite, calls the
 *    slave's front_step, which steps the block on copies of the inputs and returns its
 *    outputs, checks in C that every output element is finite and writes them in place. What
 *    is not the common case goes to the slave's Python: an input with a NaN or Inf (the
 *    slave's checked step), an output that is not finite or not a float, an int or a float64
 *    / int64 array of the variable's shape (front_write). The messages the step logged reach
 *    the host with their statuses, as through PythonFMU (see native_step()).
 */

#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <wchar.h>

#include "fmi2Functions.h"

/* INNER_NAME (PythonFMU's binary beside the front) and PYTHON_RECORD (the record of the Python
 * the FMU was built with, in resources/) are given by pan_fmu.fmi.build, which writes both */
#if !defined(INNER_NAME) || !defined(PYTHON_RECORD)
#error "compile with -DINNER_NAME=... -DPYTHON_RECORD=... (pan_fmu.fmi.build.compile_front)"
#endif
#define MESSAGE_SIZE 4096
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

/* What the front holds to make a slave's steps (section 6); the objects are new references */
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

typedef struct {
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
} Front;

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
static void* inner_library = NULL;

/* ---------------------------------------------------------------------------------------------
 * small helpers
 */

static int is_file(const char* path)
{
    struct stat info;
    return stat(path, &info) == 0 && S_ISREG(info.st_mode);
}

static int is_dir(const char* path)
{
    struct stat info;
    return stat(path, &info) == 0 && S_ISDIR(info.st_mode);
}

/* dirname of path into out (no trailing slash; "/" stays "/") */
static void parent_of(const char* path, char* out, size_t size)
{
    snprintf(out, size, "%s", path);
    char* slash = strrchr(out, '/');
    if (slash == NULL) snprintf(out, size, ".");
    else if (slash == out) out[1] = '\0';
    else *slash = '\0';
}

static int hex_digit(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* A file URI (file:///a/b%C3%A9, file:/a/b) as a path, its escapes decoded if decode is set; 0
 * if it is not one. A '%' not followed by two hex digits is kept as it is. */
static int uri_to_path(const char* uri, int decode, char* out, size_t size)
{
    const char* p = uri;
    if (strncmp(p, "file://", 7) == 0) {
        p += 7;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
    } else if (strncmp(p, "file:", 5) == 0) {
        p += 5;
    } else {
        return 0;
    }
    size_t n = 0;
    for (; *p != '\0' && n + 1 < size; ++p) {
        int high = decode && p[0] == '%' ? hex_digit(p[1]) : -1;
        int low = high >= 0 ? hex_digit(p[2]) : -1;
        if (low >= 0) {
            out[n++] = (char)(high * 16 + low);
            p += 2;
        } else {
            out[n++] = *p;
        }
    }
    out[n] = '\0';
    return *p == '\0' && out[0] == '/';
}

/* The resources folder of a resource URI: the decoded path, or for a host that does not encode
 * the URI (a folder with a literal "%41" in its name), the path as written. */
static int resource_folder(const char* uri, char* out, size_t size)
{
    for (int decode = 1; decode >= 0; --decode) {
        if (!uri_to_path(uri, decode, out, size)) return 0;
        size_t length = strlen(out);
        while (length > 1 && out[length - 1] == '/') out[--length] = '\0';
        if (is_dir(out)) return 1;
    }
    return 0;
}

/* Read "key = value" (spaces optional) from a small text file into value; 0 if absent. */
static int read_record(const char* file, const char* key, char* value, size_t size)
{
    FILE* f = fopen(file, "r");
    if (f == NULL) return 0;
    char line[PATH_MAX + 64];
    size_t klen = strlen(key);
    int found = 0;
    while (!found && fgets(line, sizeof(line), f) != NULL) {
        line[strcspn(line, "\r\n")] = '\0';
        if (strncmp(line, key, klen) != 0) continue;
        const char* p = line + klen;
        while (*p == ' ') ++p;
        if (*p++ != '=') continue;
        while (*p == ' ') ++p;
        snprintf(value, size, "%s", p);
        found = 1;
    }
    fclose(f);
    return found;
}

/* ---------------------------------------------------------------------------------------------
 * 1. Python in a host without one
 */

typedef struct {
    char executable[PATH_MAX];  /* the Python whose environment the FMU uses */
    char origin[64];            /* where that choice came from, for messages */
    char prefix[PATH_MAX];      /* the sys.prefix it must get: a venv folder or an installation */
    char version[16];           /* major.minor the FMU was built with */
    char libpython[PATH_MAX];   /* the library that was loaded */
} PythonChoice;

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
    /* used once Python runs, by sections 5 and 6 */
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

static int python_api(void* library, PythonAPI* api)
{
#define RESOLVE(field, name) \
    if ((*(void**)&api->field = dlsym(library, name)) == NULL) return 0
    RESOLVE(IsInitialized, "Py_IsInitialized");
    RESOLVE(GetVersion, "Py_GetVersion");
    RESOLVE(DecodeLocale, "Py_DecodeLocale");
    RESOLVE(SetProgramName, "Py_SetProgramName");
    RESOLVE(InitializeEx, "Py_InitializeEx");
    RESOLVE(SaveThread, "PyEval_SaveThread");
    RESOLVE(ImportModule, "PyImport_ImportModule");
    RESOLVE(SysGetObject, "PySys_GetObject");
    RESOLVE(AsUTF8, "PyUnicode_AsUTF8");
    RESOLVE(Fetch, "PyErr_Fetch");
    RESOLVE(Str, "PyObject_Str");
    RESOLVE(DecRef, "Py_DecRef");
    RESOLVE(IgnoreEnvironment, "Py_IgnoreEnvironmentFlag");
    RESOLVE(UTF8Mode, "Py_UTF8Mode");
    RESOLVE(GILEnsure, "PyGILState_Ensure");
    RESOLVE(GILRelease, "PyGILState_Release");
    RESOLVE(DictItem, "PyDict_GetItemString");
    RESOLVE(Attribute, "PyObject_GetAttrString");
    RESOLVE(CallObject, "PyObject_CallObject");
    RESOLVE(Call2, "PyObject_CallFunctionObjArgs");
    RESOLVE(AsBytes, "PyBytes_AsStringAndSize");
    RESOLVE(TupleItem, "PyTuple_GetItem");
    RESOLVE(TupleSize, "PyTuple_Size");
    RESOLVE(ListSize, "PyList_Size");
    RESOLVE(ListItem, "PyList_GetItem");
    RESOLVE(AsLong, "PyLong_AsLong");
    RESOLVE(Float, "PyFloat_FromDouble");
    RESOLVE(IncRef, "Py_IncRef");
    RESOLVE(Clear, "PyErr_Clear");
    RESOLVE(Occurred, "PyErr_Occurred");
    RESOLVE(GetAttr, "PyObject_GetAttr");
    RESOLVE(AsLongLong, "PyLong_AsLongLong");
    RESOLVE(AsDouble, "PyFloat_AsDouble");
    RESOLVE(GetBuffer, "PyObject_GetBuffer");
    RESOLVE(ReleaseBuffer, "PyBuffer_Release");
    RESOLVE(None, "_Py_NoneStruct");
    RESOLVE(FloatType, "PyFloat_Type");
    RESOLVE(LongType, "PyLong_Type");
#undef RESOLVE
    return 1;
}

/* Choose the Python: PAN_FMU_PYTHON (an executable, or a venv or installation folder), else the
 * one recorded at build time. Fills executable, origin, prefix. */
static int choose_python(const char* resources, PythonChoice* py, char* error, size_t size)
{
    char record[PATH_MAX + 32];
    snprintf(record, sizeof(record), "%s/%s", resources, PYTHON_RECORD);
    if (!read_record(record, "version", py->version, sizeof(py->version))) {
        snprintf(error, size, "cannot read the Python version from %s", record);
        return 0;
    }
    const char* named = getenv("PAN_FMU_PYTHON");
    if (named != NULL && named[0] != '\0') {
        snprintf(py->origin, sizeof(py->origin), "PAN_FMU_PYTHON");
        if (is_dir(named)) {
            snprintf(py->executable, sizeof(py->executable), "%s/bin/python%s", named,
                     py->version);
            if (!is_file(py->executable))
                snprintf(py->executable, sizeof(py->executable), "%s/bin/python3", named);
        } else {
            snprintf(py->executable, sizeof(py->executable), "%s", named);
        }
    } else {
        snprintf(py->origin, sizeof(py->origin), "the build record %s", PYTHON_RECORD);
        if (!read_record(record, "executable", py->executable, sizeof(py->executable))) {
            snprintf(error, size, "cannot read the Python executable from %s", record);
            return 0;
        }
    }
    if (!is_file(py->executable) || access(py->executable, X_OK) != 0) {
        snprintf(error, size,
                 "Python %s (from %s) does not exist or is not executable; set PAN_FMU_PYTHON "
                 "to a Python %s executable or environment that has NumPy and SciPy",
                 py->executable, py->origin, py->version);
        return 0;
    }
    /* a virtual environment: <prefix>/bin/python with <prefix>/pyvenv.cfg */
    char bin[PATH_MAX], top[PATH_MAX], cfg[PATH_MAX + 16];
    parent_of(py->executable, bin, sizeof(bin));
    parent_of(bin, top, sizeof(top));
    snprintf(cfg, sizeof(cfg), "%s/pyvenv.cfg", top);
    if (!is_file(cfg)) { /* an installation: the prefix of the real executable */
        char real[PATH_MAX];
        if (realpath(py->executable, real) == NULL) snprintf(real, sizeof(real), "%s", py->executable);
        parent_of(real, bin, sizeof(bin));
        parent_of(bin, top, sizeof(top));
    }
    if (realpath(top, py->prefix) == NULL) snprintf(py->prefix, sizeof(py->prefix), "%s", top);
    return 1;
}

/* The base installation of the chosen Python: pyvenv.cfg's home/.., else its own prefix. */
static void base_prefix(const PythonChoice* py, char* out, size_t size)
{
    char cfg[PATH_MAX + 16], home[PATH_MAX];
    snprintf(cfg, sizeof(cfg), "%s/pyvenv.cfg", py->prefix);
    if (read_record(cfg, "home", home, sizeof(home))) { /* home = <base>/bin */
        parent_of(home, out, size);
    } else {
        snprintf(out, size, "%s", py->prefix);
    }
}

/* Load the chosen Python's libpython globally: PAN_FMU_LIBPYTHON, else the recorded library
 * (when the Python is the recorded one), else <base>/lib[/x86_64-linux-gnu]/libpython<v>.so.1.0 */
static void* load_libpython(const char* resources, PythonChoice* py, char* error, size_t size)
{
    char candidates[4][PATH_MAX];
    int count = 0;
    const char* named = getenv("PAN_FMU_LIBPYTHON");
    if (named != NULL && named[0] != '\0') {
        snprintf(candidates[count++], PATH_MAX, "%s", named);
    } else {
        char record[PATH_MAX + 32], recorded[PATH_MAX], base[PATH_MAX];
        snprintf(record, sizeof(record), "%s/%s", resources, PYTHON_RECORD);
        const char* env = getenv("PAN_FMU_PYTHON");
        if ((env == NULL || env[0] == '\0')
            && read_record(record, "libpython", recorded, sizeof(recorded)))
            snprintf(candidates[count++], PATH_MAX, "%s", recorded);
        base_prefix(py, base, sizeof(base));
        snprintf(candidates[count++], PATH_MAX, "%s/lib/libpython%s.so.1.0", base, py->version);
        snprintf(candidates[count++], PATH_MAX, "%s/lib/x86_64-linux-gnu/libpython%s.so.1.0", base,
                 py->version);
    }
    size_t used = (size_t)snprintf(error, size, "no usable libpython%s for %s (from %s); tried:",
                                   py->version, py->executable, py->origin);
    for (int i = 0; i < count; ++i) {
        void* library = is_file(candidates[i]) ? dlopen(candidates[i], RTLD_NOW | RTLD_GLOBAL) : NULL;
        if (library != NULL) {
            snprintf(py->libpython, sizeof(py->libpython), "%s", candidates[i]);
            return library;
        }
        if (used < size)
            used += (size_t)snprintf(error + used, size - used, " %s (%s)", candidates[i],
                                     is_file(candidates[i]) ? dlerror() : "not found");
    }
    if (used < size)
        snprintf(error + used, size - used, "; set PAN_FMU_LIBPYTHON to the library's path");
    return NULL;
}

/* The text of the pending Python exception (the GIL is held). */
static void exception_text(const PythonAPI* api, char* out, size_t size)
{
    void *type = NULL, *value = NULL, *traceback = NULL;
    api->Fetch(&type, &value, &traceback);
    void* name = type ? api->Attribute(type, "__name__") : NULL;
    const char* type_name = name ? api->AsUTF8(name) : NULL;
    void* text = value ? api->Str(value) : NULL;
    const char* utf8 = text ? api->AsUTF8(text) : NULL;
    snprintf(out, size, "%s: %s", type_name ? type_name : "exception", utf8 ? utf8 : "");
    api->DecRef(name); /* Py_DecRef takes NULL */
    api->DecRef(text);
    api->DecRef(type);
    api->DecRef(value);
    api->DecRef(traceback);
    api->Clear(); /* what str() or the name may have raised */
}

/* Start Python in a host that has none. Returns 1 when Python is running (already, or now),
 * 0 with a message in error. Called under load_lock; a failure is remembered. */
static int python_bootstrap(const char* resources, char* error, size_t size)
{
    static int state = 0; /* 0 not tried, 1 running, -1 failed */
    static char failure[MESSAGE_SIZE];
    if (state == 1) return 1;
    if (state == -1) {
        snprintf(error, size, "%s", failure);
        return 0;
    }
    void* running = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (running != NULL && ((int (*)(void))running)()) {
        state = 1; /* a Python host: nothing to do */
        return 1;
    }
    PythonChoice py;
    memset(&py, 0, sizeof(py));
    PythonAPI api;
    void* library = NULL;
    if (!choose_python(resources, &py, failure, sizeof(failure))) goto failed;
    library = load_libpython(resources, &py, failure, sizeof(failure));
    if (library == NULL) goto failed;
    if (!python_api(library, &api)) {
        snprintf(failure, sizeof(failure), "%s lacks Python's C API (%s)", py.libpython, dlerror());
        goto failed;
    }
    const char* version = api.GetVersion();
    size_t vlen = strlen(py.version);
    if (strncmp(version, py.version, vlen) != 0 || version[vlen] != '.') {
        snprintf(failure, sizeof(failure),
                 "%s is Python %.20s; this FMU was built for Python %s (set PAN_FMU_PYTHON to a "
                 "Python %s)", py.libpython, version, py.version, py.version);
        goto failed;
    }
    if (api.IsInitialized()) { /* libpython was loaded but not started by the host */
        state = 1;
        return 1;
    }
    wchar_t* program = api.DecodeLocale(py.executable, NULL);
    if (program == NULL) {
        snprintf(failure, sizeof(failure), "cannot decode the path %s", py.executable);
        goto failed;
    }
    api.SetProgramName(program); /* kept: Python keeps the pointer */
    *api.IgnoreEnvironment = 1;  /* PYTHONHOME, PYTHONPATH of the host do not redirect it */
    *api.UTF8Mode = 1;           /* paths are UTF-8 whatever the host's locale (often "C") */
    api.InitializeEx(0);         /* 0: no signal handlers in the host */
    char message[MESSAGE_SIZE];
    void* prefix_object = api.SysGetObject("prefix");
    const char* prefix = prefix_object ? api.AsUTF8(prefix_object) : NULL;
    char real[PATH_MAX];
    if (prefix == NULL || realpath(prefix, real) == NULL || strcmp(real, py.prefix) != 0) {
        snprintf(failure, sizeof(failure),
                 "Python started from %s (from %s) has sys.prefix %s, not %s: its environment "
                 "was not found", py.executable, py.origin, prefix ? prefix : "?", py.prefix);
        api.SaveThread();
        goto failed;
    }
    const char* needed[] = {"numpy", "scipy"};
    for (int i = 0; i < 2; ++i) {
        void* module = api.ImportModule(needed[i]);
        if (module == NULL) {
            exception_text(&api, message, sizeof(message));
            snprintf(failure, sizeof(failure),
                     "Python %s (sys.prefix %s, from %s) cannot import %s: %s", py.executable,
                     py.prefix, py.origin, needed[i], message);
            api.SaveThread();
            goto failed;
        }
        api.DecRef(module);
    }
    api.SaveThread(); /* release the GIL: PythonFMU takes it for every call */
    state = 1;
    return 1;
failed:
    /* libpython, if loaded (or started), stays: unloading a library that ran code is unsafe */
    state = -1;
    snprintf(error, size, "%s", failure);
    return 0;
}

/* ---------------------------------------------------------------------------------------------
 * the inner binary
 */

static int load_inner(char* error, size_t size)
{
    if (inner_library != NULL) return 1;
    Dl_info info;
    char path[PATH_MAX];
    if (dladdr((void*)&load_inner, &info) == 0 || info.dli_fname == NULL) {
        snprintf(error, size, "cannot locate this FMU's binary");
        return 0;
    }
    parent_of(info.dli_fname, path, sizeof(path));
    size_t used = strlen(path);
    snprintf(path + used, sizeof(path) - used, "/%s", INNER_NAME);
    inner_library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (inner_library == NULL) {
        snprintf(error, size, "cannot load %s: %s", path, dlerror());
        return 0;
    }
    return 1;
}

static void* inner_symbol(const char* name)
{
    return inner_library ? dlsym(inner_library, name) : NULL;
}

#define INNER(name) ((name##TYPE*)inner_symbol(#name))

/* PythonFMU keeps a static std::shared_ptr to an object that starts and stops Python, and resets
 * it from a library destructor that runs at process exit after the static's own destructor: a
 * use after free that corrupts the heap and aborts many hosts at exit. No instance holds that
 * object, and with Python already running it does nothing, so the front releases it (PythonFMU's
 * exported finalizePythonInterpreter) right after each fmi2Instantiate: at exit there is nothing
 * left to release twice. Called under load_lock. */
static void release_python_state(void)
{
    void (*release)(void) = (void (*)(void))inner_symbol("finalizePythonInterpreter");
    if (release != NULL) release();
}

/* ---------------------------------------------------------------------------------------------
 * 5. variables without Python
 */

/* Python's C API in this process, for a Python that runs (the host's, or the one
 * python_bootstrap() started); NULL when it does not. Called under load_lock. */
static const PythonAPI* running_python(void)
{
    static PythonAPI api;
    static int resolved = 0; /* 1 resolved, -1 not all of it found */
    if (resolved == 0) resolved = python_api(RTLD_DEFAULT, &api) ? 1 : -1;
    return resolved == 1 && api.IsInitialized() ? &api : NULL;
}

/* Release a step plan (with the GIL held; py NULL: a Python that has stopped keeps the
 * objects). */
static void native_release(NativeStep* native, const PythonAPI* py)
{
    void* objects[] = {native->front_step, native->checked_step, native->front_write,
                       native->front_messages, native->queue, native->names};
    for (size_t i = 0; py != NULL && i < sizeof(objects) / sizeof(objects[0]); ++i)
        py->DecRef(objects[i]);
    free(native->plan);
    free(native->stage);
    free(native);
}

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

/* The step plan of a slave (slave.front_plan() and its front_* methods), or NULL: the steps
 * then go through PythonFMU. With the GIL held. */
static NativeStep* native_plan(const PythonAPI* py, void* slave)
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

/* Bind (keep) or throw away the memory table and the step plan of the slave last constructed
 * on this thread, taken from the slave module (pan_fmu.fmi.slave.claim_native) if that module
 * is imported, never importing it; any failure leaves the calls to PythonFMU. Called right
 * before PythonFMU's fmi2Instantiate or fmi2Reset, to throw away what an earlier slave left,
 * and right after it, to keep what the slave it constructed offers. Called under load_lock. */
static void native_bind(Front* front, int keep)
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
static void native_free(Front* front)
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
    static int name(const Front* f, const fmi2ValueReference vr[], size_t n, value_type v[]) \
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

/* ---------------------------------------------------------------------------------------------
 * 2. statuses
 */

static void front_logger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                         fmi2String category, fmi2String message, ...)
{
    Front* front = (Front*)env;
    if (status > front->worst) front->worst = status;
    if (front->host->logger != NULL && (front->loggingOn || status != fmi2OK)) {
        front->host->logger(front->host->componentEnvironment, instanceName, status, category,
                            "%s", message);
    }
}

static fmi2Status merged(Front* front, fmi2Status status)
{
    if (status == fmi2Fatal) front->fatal = fmi2True;
    if (status == fmi2OK && (front->worst == fmi2Warning || front->worst == fmi2Error)) {
        return front->worst;
    }
    return status;
}

static fmi2Status refused(Front* front, const char* call)
{
    if (front->host->logger != NULL) {
        front->host->logger(front->host->componentEnvironment, front->name, fmi2Error,
                            "logStatusError", "%s refused: the instance failed fatally before",
                            call);
    }
    return fmi2Error;
}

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

/* ---------------------------------------------------------------------------------------------
 * 6. steps without PythonFMU's call
 */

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

/* fmi2DoStep by the step plan (section 6). The slave's Python raising is fatal, as in
 * PythonFMU. */
static fmi2Status native_step(Front* front, fmi2Real t, fmi2Real h)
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

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char* fmi2GetVersion(void) { return fmi2Version; }

static void host_log(const fmi2CallbackFunctions* functions, fmi2String instanceName,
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

static void remove_alias(Front* front)
{
    if (front->alias[0] == '\0') return;
    char link[PATH_MAX + 16];
    snprintf(link, sizeof(link), "%s/resources", front->alias);
    unlink(link);
    rmdir(front->alias);
    front->alias[0] = '\0';
}

static void front_free(Front* front)
{
    remove_alias(front);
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
    /* the path as PythonFMU reads a URI: it only strips "file://" and turns "%20" into a space,
     * so a path with a literal "%20" goes through a symbolic link without one */
    char location[PATH_MAX + 8];
    snprintf(location, sizeof(location), "file://%s", resources);
    if (strstr(resources, "%20") != NULL) {
        const char* tmp = getenv("TMPDIR");
        snprintf(front->alias, sizeof(front->alias), "%s/pan_fmu_XXXXXX",
                 tmp && tmp[0] == '/' && strstr(tmp, "%20") == NULL ? tmp : "/tmp");
        if (mkdtemp(front->alias) == NULL) {
            host_log(functions, instanceName, "cannot make a folder in %s for %s", front->alias,
                     resources);
            front_free(front);
            return NULL;
        }
        snprintf(location, sizeof(location), "file://%s/resources", front->alias);
        if (symlink(resources, location + 7) != 0) {
            host_log(functions, instanceName, "cannot link %s to %s", location + 7, resources);
            front_free(front);
            return NULL;
        }
    }
    pthread_mutex_lock(&load_lock);
    native_bind(front, 0); /* what an earlier slave of this thread left is not the new one's */
    front->inner = inner(instanceName, fmuType, fmuGUID, location, &front->callbacks, visible,
                         fmi2True);
    release_python_state();
    if (front->inner != NULL) native_bind(front, 1);
    pthread_mutex_unlock(&load_lock);
    if (front->inner == NULL) {
        front_free(front);
        return NULL;
    }
    return front;
}

void fmi2FreeInstance(fmi2Component c)
{
    Front* front = (Front*)c;
    fmi2FreeInstanceTYPE* inner = INNER(fmi2FreeInstance);
    if (front == NULL) return;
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

/* A getter or setter answered from the memory table when it can be (memory), else forwarded. */
#define FORWARD_UNLESS(memory, name, params, args)                                      \
    fmi2Status name params                                                              \
    {                                                                                   \
        if (ALIVE(c) && memory((Front*)c, vr, nvr, v)) return fmi2OK;                   \
        FORWARD_BODY(name, args)                                                        \
    }

/* PythonFMU's reset constructs a new Python slave: the old table goes, the new one is read. */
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
    front->worst = fmi2OK;
    fmi2Status status = merged(front, inner(C));
    if (status <= fmi2Warning) native_bind(front, 1);
    pthread_mutex_unlock(&load_lock);
    return status;
}

/* The start of the grid of native steps, as the slave's setup_experiment sets its own. */
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    if (ALIVE(c)) {
        ((Front*)c)->start_time = startTime;
        ((Front*)c)->has_grid = fmi2False;
    }
    FORWARD_BODY(fmi2SetupExperiment,
                 (C, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime))
}
FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (C))
FORWARD(fmi2ExitInitializationMode, (fmi2Component c), (C))
FORWARD(fmi2Terminate, (fmi2Component c), (C))
FORWARD_UNLESS(memory_get_real, fmi2GetReal,
               (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real v[]),
               (C, vr, nvr, v))
FORWARD_UNLESS(memory_get_integer, fmi2GetInteger,
               (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer v[]),
               (C, vr, nvr, v))
FORWARD(fmi2GetBoolean,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean v[]),
        (C, vr, nvr, v))
FORWARD(fmi2GetString,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String v[]),
        (C, vr, nvr, v))
FORWARD_UNLESS(memory_set_real, fmi2SetReal,
               (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real v[]),
               (C, vr, nvr, v))
FORWARD_UNLESS(memory_set_integer, fmi2SetInteger,
               (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                const fmi2Integer v[]),
               (C, vr, nvr, v))
FORWARD(fmi2SetBoolean,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean v[]),
        (C, vr, nvr, v))
FORWARD(fmi2SetString,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String v[]),
        (C, vr, nvr, v))
FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate* s), (C, s))
FORWARD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (C, s))
FORWARD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate* s), (C, s))
FORWARD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t* size),
        (C, s, size))
FORWARD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size),
        (C, s, b, size))
FORWARD(fmi2DeSerializeFMUstate,
        (fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate* s), (C, b, size, s))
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
/* A step of a slave that offered its step is made by the front (section 6). */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    if (ALIVE(c) && ((Front*)c)->native != NULL) return native_step((Front*)c, t, h);
    FORWARD_BODY(fmi2DoStep, (C, t, h, noSetPrior))
}

FORWARD(fmi2CancelStep, (fmi2Component c), (C))
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Status* v), (C, s, v))

/* After a native step the front knows the last successful time, PythonFMU does not. */
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* v)
{
    if (ALIVE(c) && ((Front*)c)->stepped && s == fmi2LastSuccessfulTime && v != NULL) {
        *v = ((Front*)c)->last_time;
        return fmi2OK;
    }
    FORWARD_BODY(fmi2GetRealStatus, (C, s, v))
}

FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Integer* v),
        (C, s, v))

FORWARD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Boolean* v),
        (C, s, v))

FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind s, fmi2String* v),
        (C, s, v))
