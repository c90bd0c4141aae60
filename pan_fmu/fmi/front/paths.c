/*
 * paths.c: files, the build record and resource URIs. PythonFMU decodes only "%20" of the file
 * URI; the front decodes every percent escape (and takes a URI a host did not encode as it is),
 * so unpack folders with non-ASCII characters, '%' or spaces work.
 */

#define _GNU_SOURCE
#include "paths.h"

#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

int is_file(const char* path)
{
    struct stat info;
    return stat(path, &info) == 0 && S_ISREG(info.st_mode);
}

int is_dir(const char* path)
{
    struct stat info;
    return stat(path, &info) == 0 && S_ISDIR(info.st_mode);
}

void parent_of(const char* path, char* out, size_t size)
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

int resource_folder(const char* uri, char* out, size_t size)
{
    for (int decode = 1; decode >= 0; --decode) {
        if (!uri_to_path(uri, decode, out, size)) return 0;
        size_t length = strlen(out);
        while (length > 1 && out[length - 1] == '/') out[--length] = '\0';
        if (is_dir(out)) return 1;
    }
    return 0;
}

int read_record(const char* file, const char* key, char* value, size_t size)
{
    FILE* f = fopen(file, "r");
    if (f == NULL) return -1;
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

void record_problem(int result, const char* file, const char* key, char* out, size_t size)
{
    if (result < 0) snprintf(out, size, "%s: %s", file, strerror(errno));
    else snprintf(out, size, "%s has no line %s=...", file, key);
}

int inner_location(const char* resources, char* alias, size_t alias_size, char* location,
                   size_t size, char* error, size_t error_size)
{
    alias[0] = '\0';
    snprintf(location, size, "file://%s", resources);
    if (strstr(resources, "%20") == NULL) return 1;
    const char* tmp = getenv("TMPDIR");
    snprintf(alias, alias_size, "%s/pan_fmu_XXXXXX",
             tmp && tmp[0] == '/' && strstr(tmp, "%20") == NULL ? tmp : "/tmp");
    if (mkdtemp(alias) == NULL) {
        snprintf(error, error_size, "cannot make a folder in %s for %s", alias, resources);
        alias[0] = '\0';
        return 0;
    }
    snprintf(location, size, "file://%s/resources", alias);
    if (symlink(resources, location + 7) != 0) {
        snprintf(error, error_size, "cannot link %s to %s", location + 7, resources);
        return 0;
    }
    return 1;
}

void remove_alias(char* alias)
{
    if (alias[0] == '\0') return;
    char link[PATH_MAX + 16];
    snprintf(link, sizeof(link), "%s/resources", alias);
    unlink(link);
    rmdir(alias);
    alias[0] = '\0';
}
