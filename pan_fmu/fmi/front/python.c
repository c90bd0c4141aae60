/*
 * python.c: Python in any host. PythonFMU's Linux binary is not linked to libpython: it runs
 * only in a process that already has Python. When the host process has none, the front starts
 * one before loading PythonFMU's binary: it loads the libpython of the Python that built the FMU
 * (or the one named by PAN_FMU_PYTHON) with RTLD_GLOBAL, checks its version against the one the
 * FMU was built with, sets that Python's executable as the program name (so Python's own
 * start-up reads its pyvenv.cfg and uses that environment's site-packages), ignores the host's
 * PYTHON* variables, reads paths as UTF-8 whatever the locale, initialises Python without
 * installing signal handlers in the host, checks that sys.prefix is the environment asked for
 * and that NumPy and SciPy import, and releases the GIL. PythonFMU then finds a running
 * interpreter and never finalises it. In a Python host nothing of this happens. Search order and
 * messages: see choose_python() and load_libpython(); the start-up is serialised process-wide,
 * see process_lock().
 */

#define _GNU_SOURCE
#include "python.h"

#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <unistd.h>

#include "paths.h"

/* PYTHON_RECORD (the record of the Python the FMU was built with, in resources/) is given by
 * pan_fmu.fmi.build, which writes it */
#ifndef PYTHON_RECORD
#error "compile with -DPYTHON_RECORD=... (pan_fmu.fmi.build.compile_front)"
#endif
/* the CPython minor versions 3.OLDEST to 3.NEWEST the FMUs run on (their models are pure
 * Python), given by pan_fmu.fmi.build */
#if !defined(PYTHON_OLDEST) || !defined(PYTHON_NEWEST)
#error "compile with -DPYTHON_OLDEST=... -DPYTHON_NEWEST=... (pan_fmu.fmi.build.compile_front)"
#endif

typedef struct {
    char executable[PATH_MAX];  /* the Python whose environment the FMU uses */
    char origin[64];            /* where that choice came from, for messages */
    char prefix[PATH_MAX];      /* the sys.prefix it must get: a venv folder or an installation */
    char built[16];             /* major.minor the FMU was built with */
    char version[16];           /* major.minor of the chosen Python; "" if it cannot be told */
    char libpython[PATH_MAX];   /* the library that was loaded */
} PythonChoice;

/* A path of the build record as a path: a relative one names a file of the FMU's resources (the
 * Python a self-contained FMU carries). */
static void recorded_path(const char* resources, char* path, size_t size)
{
    if (path[0] == '/' || path[0] == '\0') return;
    char relative[PATH_MAX];
    snprintf(relative, sizeof(relative), "%s", path);
    snprintf(path, size, "%s/%s", resources, relative);
}

/* Whether version ("3.12", "3.12.1 (main, ...)") is a CPython the FMUs run on. */
static int supported(const char* version)
{
    int major = 0, minor = 0;
    return sscanf(version, "%d.%d", &major, &minor) == 2 && major == 3 && minor >= PYTHON_OLDEST
           && minor <= PYTHON_NEWEST;
}

/* Whether two versions have the same major.minor. */
static int same_minor(const char* a, const char* b)
{
    int a_major = 0, a_minor = 0, b_major = 0, b_minor = 0;
    return sscanf(a, "%d.%d", &a_major, &a_minor) == 2 && sscanf(b, "%d.%d", &b_major, &b_minor) == 2
           && a_major == b_major && a_minor == b_minor;
}

/* major.minor of "3.12.1..." into out ("" if it is none). */
static void minor_of(const char* version, char* out, size_t size)
{
    int major = 0, minor = 0;
    if (sscanf(version, "%d.%d", &major, &minor) == 2) snprintf(out, size, "%d.%d", major, minor);
    else out[0] = '\0';
}

/* The version of the chosen Python without running it: the build record's for the recorded
 * Python; else a virtual environment's pyvenv.cfg (version, or version_info); else the name
 * of the real executable (python3.12); "" if none tells. */
static void version_of(PythonChoice* py, int recorded)
{
    char cfg[PATH_MAX + 16], value[64], real[PATH_MAX];
    py->version[0] = '\0';
    if (recorded) {
        snprintf(py->version, sizeof(py->version), "%s", py->built);
        return;
    }
    snprintf(cfg, sizeof(cfg), "%s/pyvenv.cfg", py->prefix);
    if (read_record(cfg, "version", value, sizeof(value)) > 0
        || read_record(cfg, "version_info", value, sizeof(value)) > 0) {
        minor_of(value, py->version, sizeof(py->version));
        return;
    }
    if (realpath(py->executable, real) != NULL) {
        const char* name = strrchr(real, '/');
        name = name != NULL ? name + 1 : real;
        if (strncmp(name, "python", 6) == 0) minor_of(name + 6, py->version, sizeof(py->version));
    }
}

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
    char problem[PATH_MAX + 64];
    int carried = 0; /* the Python is the one the FMU carries (a self-contained FMU) */
    int found = read_record(record, "version", py->built, sizeof(py->built));
    if (found <= 0) {
        record_problem(found, record, "version", problem, sizeof(problem));
        snprintf(error, size, "cannot read the Python version: %s", problem);
        return 0;
    }
    const char* named = getenv("PAN_FMU_PYTHON");
    if (named != NULL && named[0] != '\0') {
        snprintf(py->origin, sizeof(py->origin), "PAN_FMU_PYTHON");
        if (is_dir(named)) {
            snprintf(py->executable, sizeof(py->executable), "%s/bin/python%s", named,
                     py->built);
            if (!is_file(py->executable))
                snprintf(py->executable, sizeof(py->executable), "%s/bin/python3", named);
        } else {
            snprintf(py->executable, sizeof(py->executable), "%s", named);
        }
    } else {
        snprintf(py->origin, sizeof(py->origin), "the build record %s", PYTHON_RECORD);
        found = read_record(record, "executable", py->executable, sizeof(py->executable));
        if (found <= 0) {
            record_problem(found, record, "executable", problem, sizeof(problem));
            snprintf(error, size, "cannot read the Python executable: %s", problem);
            return 0;
        }
        carried = py->executable[0] != '/';
        if (carried) snprintf(py->origin, sizeof(py->origin), "the Python this FMU carries");
        recorded_path(resources, py->executable, sizeof(py->executable));
    }
    errno = 0; /* the Python an FMU carries is not run, only named: unpacked without its modes */
    if ((!carried && access(py->executable, X_OK) != 0) || !is_file(py->executable)) {
        snprintf(error, size,
                 "Python %s (from %s) does not exist or is not executable (%s); set "
                 "PAN_FMU_PYTHON to a CPython 3.%d to 3.%d executable or environment that has "
                 "NumPy and SciPy",
                 py->executable, py->origin, errno != 0 ? strerror(errno) : "not a file",
                 PYTHON_OLDEST, PYTHON_NEWEST);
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
    version_of(py, named == NULL || named[0] == '\0');
    if (py->version[0] != '\0' && !supported(py->version)) {
        snprintf(error, size,
                 "Python %s (from %s) is Python %s; this FMU needs a CPython 3.%d to 3.%d that has "
                 "NumPy and SciPy (set PAN_FMU_PYTHON to one)", py->executable, py->origin,
                 py->version, PYTHON_OLDEST, PYTHON_NEWEST);
        return 0;
    }
    return 1;
}

/* The base installation of the chosen Python: pyvenv.cfg's home/.., else its own prefix. */
static void base_prefix(const PythonChoice* py, char* out, size_t size)
{
    char cfg[PATH_MAX + 16], home[PATH_MAX];
    snprintf(cfg, sizeof(cfg), "%s/pyvenv.cfg", py->prefix);
    if (read_record(cfg, "home", home, sizeof(home)) > 0) { /* home = <base>/bin */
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
    } else if (py->version[0] == '\0') {
        snprintf(error, size, "cannot tell the version of Python %s (from %s): set "
                 "PAN_FMU_LIBPYTHON to its libpython", py->executable, py->origin);
        return NULL;
    } else {
        char record[PATH_MAX + 32], recorded[PATH_MAX], base[PATH_MAX];
        snprintf(record, sizeof(record), "%s/%s", resources, PYTHON_RECORD);
        const char* env = getenv("PAN_FMU_PYTHON");
        if ((env == NULL || env[0] == '\0')
            && read_record(record, "libpython", recorded, sizeof(recorded)) > 0) {
            recorded_path(resources, recorded, sizeof(recorded));
            snprintf(candidates[count++], PATH_MAX, "%s", recorded);
        }
        base_prefix(py, base, sizeof(base));
        snprintf(candidates[count++], PATH_MAX, "%s/lib/libpython%s.so.1.0", base, py->version);
        snprintf(candidates[count++], PATH_MAX, "%s/lib/x86_64-linux-gnu/libpython%s.so.1.0", base,
                 py->version);
    }
    size_t used = (size_t)snprintf(error, size,
                                   "no usable libpython%s for %s (Python %s, from %s); tried:",
                                   py->version, py->executable, py->version, py->origin);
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
        snprintf(error + used, size - used, "; a Python built without --enable-shared has none; "
                 "set PAN_FMU_LIBPYTHON to the library's path");
    return NULL;
}

void exception_text(const PythonAPI* api, char* out, size_t size)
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

/* The process-wide lock of the fronts. Hosts load each FMU's binary RTLD_LOCAL, so every FMU has
 * its own statics and its own mutex: two FMUs instantiated at once by two threads would both be
 * inside Py_InitializeEx, or importing the package at once (where Python hands one of them a
 * module half initialised). Every front of every build therefore takes this lock, which belongs
 * to no binary, around the start-up and around each instantiation: an exclusive flock(2) on the
 * process's own /proc folder. Each open of that folder is an open file description of its own,
 * so two threads of one process exclude each other; the folder is the process's (no other
 * process contends), nothing is created or left behind, and the kernel drops the lock if the
 * process dies. */
int process_lock(void)
{
    int lock = open("/proc/self", O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    while (lock >= 0 && flock(lock, LOCK_EX) != 0) {
        if (errno != EINTR) {
            close(lock);
            lock = -1;
        }
    }
    return lock;
}

void process_unlock(int lock)
{
    if (lock >= 0) close(lock); /* the lock goes with the last descriptor of its description */
}

/* Start the chosen Python unless one runs in the process already (the host's, or the one the
 * front of another FMU started); 1 when Python runs, 0 with a message in failure. Called under
 * the start-up lock. */
static int start_python(const char* resources, char* failure, size_t size)
{
    void* running = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (running != NULL && ((int (*)(void))running)()) return 1;
    PythonChoice py;
    memset(&py, 0, sizeof(py));
    PythonAPI api;
    if (!choose_python(resources, &py, failure, size)) return 0;
    void* library = load_libpython(resources, &py, failure, size);
    if (library == NULL) return 0;
    const char* (*get_version)(void) = (const char* (*)(void))dlsym(library, "Py_GetVersion");
    if (get_version == NULL) {
        snprintf(failure, size, "%s is no libpython (it has no Py_GetVersion)", py.libpython);
        return 0;
    }
    const char* version = get_version();
    int shown = (int)strcspn(version, " "); /* "3.12.1", without the build's date and compiler */
    if (shown > 20) shown = 20;
    if (!supported(version)) {
        snprintf(failure, size,
                 "%s is Python %.*s; this FMU needs a CPython 3.%d to 3.%d that has NumPy and "
                 "SciPy (it was built with Python %s)", py.libpython, shown, version,
                 PYTHON_OLDEST, PYTHON_NEWEST, py.built);
        return 0;
    }
    if (py.version[0] != '\0' && !same_minor(version, py.version)) {
        snprintf(failure, size,
                 "%s is Python %.*s, but %s (from %s) is Python %s: set PAN_FMU_LIBPYTHON to "
                 "the libpython of that Python", py.libpython, shown, version, py.executable,
                 py.origin, py.version);
        return 0;
    }
    if (!python_api(library, &api)) {
        snprintf(failure, size, "%s lacks Python's C API (%s)", py.libpython, dlerror());
        return 0;
    }
    if (api.IsInitialized()) return 1; /* libpython was loaded but not started by the host */
    wchar_t* program = api.DecodeLocale(py.executable, NULL);
    if (program == NULL) {
        snprintf(failure, size, "cannot decode the path %s", py.executable);
        return 0;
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
        snprintf(failure, size,
                 "Python started from %s (from %s) has sys.prefix %s, not %s: its environment "
                 "was not found", py.executable, py.origin, prefix ? prefix : "?", py.prefix);
        api.SaveThread();
        return 0;
    }
    const char* needed[] = {"numpy", "scipy"};
    for (int i = 0; i < 2; ++i) {
        void* module = api.ImportModule(needed[i]);
        if (module == NULL) {
            exception_text(&api, message, sizeof(message));
            snprintf(failure, size,
                     "Python %s (sys.prefix %s, from %s) cannot import %s: %s", py.executable,
                     py.prefix, py.origin, needed[i], message);
            api.SaveThread();
            return 0;
        }
        api.DecRef(module);
    }
    api.SaveThread(); /* release the GIL: PythonFMU takes it for every call */
    return 1;
}

/* On a failure, libpython, if loaded (or started), stays: unloading a library that ran code is
 * unsafe. */
int python_bootstrap(const char* resources, char* error, size_t size)
{
    static int state = 0; /* 0 not tried, 1 running, -1 failed */
    static char failure[MESSAGE_SIZE];
    if (state == 0) {
        int lock = process_lock();
        state = start_python(resources, failure, sizeof(failure)) ? 1 : -1;
        process_unlock(lock);
    }
    if (state == -1) snprintf(error, size, "%s", failure);
    return state == 1;
}

const PythonAPI* running_python(void)
{
    static PythonAPI api;
    static int resolved = 0; /* 1 resolved, -1 not all of it found */
    if (resolved == 0) resolved = python_api(RTLD_DEFAULT, &api) ? 1 : -1;
    return resolved == 1 && api.IsInitialized() ? &api : NULL;
}
