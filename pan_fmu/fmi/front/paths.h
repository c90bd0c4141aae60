/*
 * paths.h: files, the build record and resource URIs (paths.c). Nothing here depends on an FMI
 * version.
 */
#ifndef PAN_FMU_PATHS_H
#define PAN_FMU_PATHS_H

#include <stddef.h>

/* Whether path is a regular file (a folder), following links. */
int is_file(const char* path);
int is_dir(const char* path);

/* dirname of path into out (no trailing slash; "/" stays "/") */
void parent_of(const char* path, char* out, size_t size);

/* The resources folder of a resource URI, decoded (or, for a host that does not encode the URI,
 * as written); 0 if the URI is no file URI of a folder. */
int resource_folder(const char* uri, char* out, size_t size);

/* Read "key = value" (spaces optional) from a small text file into value: 1 if found, 0 if the
 * file has no such line, -1 (errno set) if the file cannot be opened. */
int read_record(const char* file, const char* key, char* value, size_t size);

/* Why a read_record() of file found nothing, into out: the system's reason (errno, of a result
 * -1) or that the key is missing (0). */
void record_problem(int result, const char* file, const char* key, char* out, size_t size);

/* The file URI of the resources folder as PythonFMU's binary reads it (it only strips "file://"
 * and turns "%20" into a space): for a path with a literal "%20", the URI of a symbolic link
 * made in a new folder of TMPDIR or /tmp, whose path is written to alias (else alias is ""). 0,
 * with a message in error, if the link cannot be made. */
int inner_location(const char* resources, char* alias, size_t alias_size, char* location,
                   size_t size, char* error, size_t error_size);

/* Remove the link and the folder of inner_location (nothing if alias is ""). */
void remove_alias(char* alias);

#endif
