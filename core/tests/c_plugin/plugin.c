/*
 * A seamflow plugin written in C against core/include/seamflow_plugin.h, for
 * core/tests/plugin_load.rs. Variants are chosen with -D:
 *   SF_TEST_ABI=N         declare ABI version N (the host must refuse N != 1)
 *   SF_TEST_CORE="x.y.z"  declare core version x.y.z
 *   SF_TEST_NO_ENTRY      export no entry point
 *   SF_TEST_NULL_DECL     the entry point returns NULL
 *   SF_TEST_BAD_JSON      a stage with an invalid params_json
 *
 * Stages:
 *   CShift        (thread-safe) moves every point by dz along z (emit_points), keeps the old z as
 *                 scalar "z0", and passes normals through when the input has them.
 *   CScalarStats  (not thread-safe) per point, the sum of all input scalars ("scalar_sum"), the
 *                 rgb sum ("rgb_sum") if colours exist; metrics "has_normals", "scalars"; a
 *                 warning. Fails if two runs on one handle ever overlap.
 *   CFail         create refuses when "refuse" is true; run always fails with a message.
 *   CBadEmit      emits a scalar of the wrong length.
 */
#define _POSIX_C_SOURCE 200809L /* nanosleep */

#include <seamflow_plugin.h>

#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#ifndef SF_TEST_ABI
#define SF_TEST_ABI SF_ABI_VERSION
#endif
#ifndef SF_TEST_CORE
#define SF_TEST_CORE SF_CORE_VERSION
#endif

static atomic_int live_handles = 0;

/* Handles alive (made by create, not yet destroyed): lets the test check destroy. */
SF_EXPORT int c_test_live_handles(void) { return atomic_load(&live_handles); }

/* The number after "key": in a flat JSON object (enough for this test). */
static int json_number(const char *json, const char *key, double *out) {
    char pat[64];
    snprintf(pat, sizeof pat, "\"%s\":", key);
    const char *p = strstr(json, pat);
    if (!p) return 0;
    *out = strtod(p + strlen(pat), NULL);
    return 1;
}

typedef struct Shift {
    double dz;
} Shift;

static int32_t shift_create(const char *params, void **handle, const SfError *err) {
    Shift *s = malloc(sizeof *s);
    if (!s) {
        err->set(err->ctx, "out of memory");
        return SF_ERR;
    }
    if (!json_number(params, "dz", &s->dz)) {
        free(s);
        err->set(err->ctx, "CShift: no dz in the parameters");
        return SF_ERR;
    }
    atomic_fetch_add(&live_handles, 1);
    *handle = s;
    return SF_OK;
}

static void shift_destroy(void *handle) {
    free(handle);
    atomic_fetch_sub(&live_handles, 1);
}

static int32_t shift_run(void *handle, const SfCloudView *c, const SfOutput *out,
                         const SfError *err) {
    const Shift *s = handle;
    float *xyz = malloc(3 * c->len * sizeof(float));
    float *z0 = malloc(c->len * sizeof(float));
    if (!xyz || !z0) {
        free(xyz);
        free(z0);
        err->set(err->ctx, "out of memory");
        return SF_ERR;
    }
    for (size_t i = 0; i < c->len; i++) {
        xyz[3 * i] = c->xyz[3 * i];
        xyz[3 * i + 1] = c->xyz[3 * i + 1];
        xyz[3 * i + 2] = (float)(c->xyz[3 * i + 2] + s->dz);
        z0[i] = c->xyz[3 * i + 2];
    }
    int32_t st = out->emit_points(out->ctx, xyz, c->len);
    if (st == SF_OK && c->normals) st = out->emit_normals(out->ctx, c->normals, c->len);
    if (st == SF_OK) st = out->emit_scalar(out->ctx, "z0", z0, c->len);
    /* The host copied everything: our buffers are ours to free. */
    free(xyz);
    free(z0);
    return st;
}

static atomic_int inside = 0;

static int32_t stats_create(const char *params, void **handle, const SfError *err) {
    (void)params;
    (void)err;
    *handle = NULL; /* stateless */
    return SF_OK;
}

static int32_t stats_run(void *handle, const SfCloudView *c, const SfOutput *out,
                         const SfError *err) {
    (void)handle;
    if (atomic_fetch_add(&inside, 1) != 0) {
        atomic_fetch_sub(&inside, 1);
        err->set(err->ctx, "CScalarStats: two runs overlapped on one handle");
        return SF_ERR;
    }
    /* Stay inside a moment, so that overlapping calls would be caught. */
    struct timespec ts = {0, 2000000};
    nanosleep(&ts, NULL);
    float *sum = calloc(c->len ? c->len : 1, sizeof(float));
    float *rgb = calloc(c->len ? c->len : 1, sizeof(float));
    int32_t st = SF_OK;
    for (size_t k = 0; k < c->scalar_count; k++)
        for (size_t i = 0; i < c->len; i++) sum[i] += c->scalars[k].values[i];
    st = out->emit_scalar(out->ctx, "scalar_sum", sum, c->len);
    if (st == SF_OK && c->rgb) {
        for (size_t i = 0; i < c->len; i++)
            rgb[i] = (float)c->rgb[3 * i] + c->rgb[3 * i + 1] + c->rgb[3 * i + 2];
        st = out->emit_scalar(out->ctx, "rgb_sum", rgb, c->len);
    }
    out->metric(out->ctx, "has_normals", c->normals ? 1.0 : 0.0, "");
    out->metric(out->ctx, "scalars", (double)c->scalar_count, "count");
    char msg[128];
    snprintf(msg, sizeof msg, "hello from C: %zu points, first scalar %s", c->len,
             c->scalar_count ? c->scalars[0].name : "(none)");
    out->warn(out->ctx, msg);
    free(sum);
    free(rgb);
    atomic_fetch_sub(&inside, 1);
    return st;
}

static int32_t fail_create(const char *params, void **handle, const SfError *err) {
    if (strstr(params, "\"refuse\":true")) {
        err->set(err->ctx, "CFail: refused by C (refuse = true)");
        return SF_ERR;
    }
    *handle = NULL;
    return SF_OK;
}

static int32_t fail_run(void *handle, const SfCloudView *c, const SfOutput *out,
                        const SfError *err) {
    (void)handle;
    (void)out;
    char msg[96];
    snprintf(msg, sizeof msg, "CFail always fails (%zu points seen)", c->len);
    err->set(err->ctx, msg);
    return SF_ERR;
}

static int32_t bad_emit_run(void *handle, const SfCloudView *c, const SfOutput *out,
                            const SfError *err) {
    (void)handle;
    (void)err;
    float v[1] = {0.0f};
    /* One value for a cloud of c->len points: the host must refuse it. */
    if (out->emit_scalar(out->ctx, "bad", v, 1) != SF_OK) return SF_ERR;
    (void)c;
    return SF_OK;
}

static const SfStageDecl stages[] = {
    {"CShift", "Moves every point by dz along z; the old z becomes scalar z0.",
     "[{\"name\":\"dz\",\"ty\":\"f64\",\"default\":1.0,\"unit\":\"mm\",\"doc\":\"shift\"}]",
     SF_STAGE_THREAD_SAFE, shift_create, shift_destroy, shift_run},
    {"CScalarStats", "Sums the input's scalars per point.", "[]", 0, stats_create, NULL,
     stats_run},
    {"CFail", "Always fails.",
#ifdef SF_TEST_BAD_JSON
     "[{\"name\": \"refuse\", \"ty\": \"bool\", \"default\": ",
#else
     "[{\"name\":\"refuse\",\"ty\":\"bool\",\"default\":false}]",
#endif
     0, fail_create, NULL, fail_run},
    {"CBadEmit", "Breaks the output contract.", "[]", 0, stats_create, NULL, bad_emit_run},
};

static const SfPluginDecl decl = {
    SF_TEST_ABI, SF_TEST_CORE, SF_COMPILER, "c-test-plugin", "1.2.3",
    stages, sizeof stages / sizeof stages[0],
};

#ifndef SF_TEST_NO_ENTRY
SF_EXPORT const SfPluginDecl *seamflow_plugin_v1(void) {
#ifdef SF_TEST_NULL_DECL
    (void)&decl;
    return NULL;
#else
    return &decl;
#endif
}
#else
SF_EXPORT const SfPluginDecl *not_the_entry_point(void) { return &decl; }
#endif
