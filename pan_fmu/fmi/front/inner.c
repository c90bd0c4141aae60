/*
 * inner.c: PythonFMU's binary, shipped beside the front as INNER_NAME and loaded by it once per
 * process, and the exit: PythonFMU's binary frees a static twice when the process exits (see
 * release_python_state()); the front keeps that from happening.
 */

#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <string.h>

#include "front.h"
#include "paths.h"

/* INNER_NAME (PythonFMU's binary beside the front) is given by pan_fmu.fmi.build, which writes
 * it */
#ifndef INNER_NAME
#error "compile with -DINNER_NAME=... (pan_fmu.fmi.build.compile_front)"
#endif

static void* inner_library = NULL;

/* Load PythonFMU's binary from the folder of the front's (once; called under the front's
 * lock); 0 with a message in error if it cannot be. */
int load_inner(char* error, size_t size)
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

void* inner_symbol(const char* name)
{
    return inner_library ? dlsym(inner_library, name) : NULL;
}

/* PythonFMU keeps a static std::shared_ptr to an object that starts and stops Python, and resets
 * it from a library destructor that runs at process exit after the static's own destructor: a
 * use after free that corrupts the heap and aborts many hosts at exit. No instance holds that
 * object, and with Python already running it does nothing, so the front releases it (PythonFMU's
 * exported finalizePythonInterpreter) right after each fmi2Instantiate: at exit there is nothing
 * left to release twice. Called under the front's lock. */
void release_python_state(void)
{
    void (*release)(void) = (void (*)(void))inner_symbol("finalizePythonInterpreter");
    if (release != NULL) release();
}

