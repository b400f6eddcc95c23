/* Prints the size of every struct in seamflow_plugin.h and the offset of every field, one
 * "name value" per line, for core/tests/plugin_load.rs to compare with the Rust definitions. */
#include <seamflow_plugin.h>

#include <stddef.h>
#include <stdio.h>

#define SIZE(T) printf(#T " %zu\n", sizeof(T))
#define OFF(T, f) printf(#T "." #f " %zu\n", offsetof(T, f))

int main(void) {
    SIZE(SfPluginDecl);
    OFF(SfPluginDecl, abi_version);
    OFF(SfPluginDecl, core_version);
    OFF(SfPluginDecl, compiler);
    OFF(SfPluginDecl, name);
    OFF(SfPluginDecl, version);
    OFF(SfPluginDecl, stages);
    OFF(SfPluginDecl, stage_count);
    SIZE(SfStageDecl);
    OFF(SfStageDecl, name);
    OFF(SfStageDecl, doc);
    OFF(SfStageDecl, params_json);
    OFF(SfStageDecl, flags);
    OFF(SfStageDecl, create);
    OFF(SfStageDecl, destroy);
    OFF(SfStageDecl, run);
    SIZE(SfCloudView);
    OFF(SfCloudView, len);
    OFF(SfCloudView, xyz);
    OFF(SfCloudView, normals);
    OFF(SfCloudView, rgb);
    OFF(SfCloudView, scalars);
    OFF(SfCloudView, scalar_count);
    SIZE(SfScalarView);
    OFF(SfScalarView, name);
    OFF(SfScalarView, values);
    SIZE(SfOutput);
    OFF(SfOutput, ctx);
    OFF(SfOutput, emit_points);
    OFF(SfOutput, emit_normals);
    OFF(SfOutput, emit_scalar);
    OFF(SfOutput, warn);
    OFF(SfOutput, metric);
    SIZE(SfError);
    OFF(SfError, ctx);
    OFF(SfError, set);
    printf("SF_ABI_VERSION %u\n", SF_ABI_VERSION);
    printf("SF_OK %d\n", SF_OK);
    printf("SF_ERR %d\n", SF_ERR);
    printf("SF_STAGE_THREAD_SAFE %u\n", SF_STAGE_THREAD_SAFE);
    printf("SF_CORE_VERSION %s\n", SF_CORE_VERSION);
    printf("SF_ENTRY_SYMBOL %s\n", SF_ENTRY_SYMBOL);
    return 0;
}
