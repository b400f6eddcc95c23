/*
 * seamflow_plugin.h — the C ABI of seamflow plugin libraries, version 1.
 *
 * This header mirrors core/src/plugin/abi.rs exactly (a test compiles it and compares every
 * size and offset with the Rust definitions). A plugin is a shared library that exports
 *
 *     SF_EXPORT const SfPluginDecl *seamflow_plugin_v1(void);
 *
 * returning a pointer to a static declaration (or NULL if it cannot initialise). Load it with
 * `seamflow run --plugin libmyplugin.so` or `plugins: ["libmyplugin.so"]` in a graph file.
 * A complete example: core/tests/c_plugin/plugin.c (build with
 * `cc -shared -fPIC -I core/include plugin.c -o libmyplugin.so`).
 *
 * VERSIONING
 *   The entry symbol's name and signature and `abi_version` being the FIRST field of
 *   SfPluginDecl are frozen. The host reads abi_version first and refuses the library unless it
 *   equals its own SF_ABI_VERSION; every other change to this file bumps SF_ABI_VERSION.
 *   `core_version` must be semver-compatible with the host's seamflow-core (same major; for 0.x
 *   the same minor): set it to SF_CORE_VERSION from this header. `compiler` is informational
 *   (SF_COMPILER gives a sensible value).
 *
 * MEMORY
 *   Nothing is ever freed across the boundary. The input cloud is borrowed for the duration of
 *   run(). Results go back through the SfOutput callbacks, which copy what they are given before
 *   returning: the plugin keeps ownership of its buffers. Error messages go through SfError.set,
 *   which copies the string. Plugin state lives behind the opaque handle that only destroy()
 *   frees. All strings are NUL-terminated UTF-8.
 *
 * A STAGE'S CONTRACT
 *   One input port `cloud`, one output port `cloud`.
 *   - If run() calls emit_points (first, at most once), the output has those positions and
 *     nothing else from the input: only the normals and scalars emitted afterwards.
 *   - Otherwise the output is the input cloud (positions, normals, colours, scalars kept), with
 *     emitted normals replacing its normals and emitted scalars added (or replacing an input
 *     scalar of the same name).
 *   - Emitted normals and scalars have one value per output point; each scalar name once per
 *     run; emitted positions must be finite. A refusing callback returns SF_ERR and records why;
 *     the run then fails with that reason.
 *   - run() returns SF_OK or SF_ERR (after err->set(err->ctx, "why")). A nonzero status or any
 *     message set fails the stage.
 *
 * THREADS
 *   create/destroy may be called from any thread, concurrently for different handles; handles
 *   must not be thread-affine. run() is called concurrently on one handle only if the stage
 *   sets SF_STAGE_THREAD_SAFE; otherwise the host serialises it. Call the callbacks only on the
 *   thread that called run()/create(), before returning. Internal threads are fine.
 *
 * EXCEPTIONS
 *   Nothing may unwind across the boundary: C++ plugins must catch every exception in each
 *   entry point and report it through err->set.
 *
 * LIFETIME
 *   The host never unloads a plugin library once loaded.
 */
#ifndef SEAMFLOW_PLUGIN_H
#define SEAMFLOW_PLUGIN_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define SF_ABI_VERSION 1u
#define SF_CORE_VERSION "0.1.0"
#define SF_ENTRY_SYMBOL "seamflow_plugin_v1"

#define SF_OK 0
#define SF_ERR 1

/* Stage flag: run() may be called concurrently on one handle. */
#define SF_STAGE_THREAD_SAFE 1u

#if defined(_WIN32)
#define SF_EXPORT __declspec(dllexport)
#else
#define SF_EXPORT __attribute__((visibility("default")))
#endif

#if defined(__clang__)
#define SF_COMPILER "clang " __clang_version__
#elif defined(__GNUC__) && defined(__cplusplus)
#define SF_COMPILER "g++ " __VERSION__
#elif defined(__GNUC__)
#define SF_COMPILER "gcc " __VERSION__
#elif defined(_MSC_VER)
#define SF_COMPILER "msvc"
#else
#define SF_COMPILER "unknown C compiler"
#endif

/* Host callback that receives an error message (the first one set is kept). */
typedef struct SfError {
    void *ctx;
    void (*set)(void *ctx, const char *msg);
} SfError;

/* A named per-point scalar of the input cloud: `len` floats. */
typedef struct SfScalarView {
    const char *name;
    const float *values;
} SfScalarView;

/* The input cloud, borrowed for the duration of run(). */
typedef struct SfCloudView {
    size_t len;                  /* number of points */
    const float *xyz;            /* 3*len floats, x y z interleaved */
    const float *normals;        /* 3*len floats or NULL (not necessarily unit or oriented) */
    const uint8_t *rgb;          /* 3*len bytes or NULL */
    const SfScalarView *scalars; /* scalar_count entries */
    size_t scalar_count;
} SfCloudView;

/* Host callbacks that receive a stage's results; each copies what it is given. */
typedef struct SfOutput {
    void *ctx;
    /* New positions: n points, 3*n floats. First and at most once. */
    int32_t (*emit_points)(void *ctx, const float *xyz, size_t n);
    /* Normals: n must equal the output point count. */
    int32_t (*emit_normals)(void *ctx, const float *xyz, size_t n);
    /* A named scalar: n must equal the output point count. */
    int32_t (*emit_scalar)(void *ctx, const char *name, const float *values, size_t n);
    /* A warning for the run log. */
    void (*warn)(void *ctx, const char *msg);
    /* A named number with a unit ("" for none) for the run report. */
    void (*metric)(void *ctx, const char *name, double value, const char *unit);
} SfOutput;

/* Make a stage instance from a JSON object holding every declared parameter (defaults filled
 * in, types checked). Store the handle (may be NULL) in *handle and return SF_OK, or call
 * err->set and return SF_ERR. */
typedef int32_t (*SfCreateFn)(const char *params_json, void **handle, const SfError *err);
/* Free a handle made by create (exactly once per successful create). */
typedef void (*SfDestroyFn)(void *handle);
/* Process one cloud. */
typedef int32_t (*SfRunFn)(void *handle, const SfCloudView *cloud, const SfOutput *out,
                           const SfError *err);

/* One stage kind. */
typedef struct SfStageDecl {
    const char *name;        /* name in graph files: [A-Za-z_][A-Za-z0-9_]*, unique */
    const char *doc;         /* one-line documentation */
    /* JSON array: [{"name":"k","ty":"usize","default":16,"unit":"","doc":"..."}]; ty one of
     * f64 usize u64 i64 bool String Vec<f64> Option<f64> (others are not checked). */
    const char *params_json;
    uint32_t flags;          /* SF_STAGE_THREAD_SAFE or 0 */
    SfCreateFn create;
    SfDestroyFn destroy;     /* may be NULL when handles own nothing */
    SfRunFn run;
} SfStageDecl;

/* What a plugin library declares. */
typedef struct SfPluginDecl {
    uint32_t abi_version;        /* SF_ABI_VERSION; must stay the first field */
    const char *core_version;    /* SF_CORE_VERSION */
    const char *compiler;        /* SF_COMPILER */
    const char *name;            /* the plugin's name */
    const char *version;         /* the plugin's own version */
    const SfStageDecl *stages;
    size_t stage_count;
} SfPluginDecl;

typedef const SfPluginDecl *(*SfEntryFn)(void);

#ifdef __cplusplus
}
#endif

#endif /* SEAMFLOW_PLUGIN_H */
