//! The C ABI between seamflow and a plugin library (version [`SF_ABI_VERSION`]).
//!
//! Mirrored exactly by `core/include/seamflow_plugin.h`, so a plugin written in C or C++ (say,
//! one wrapping existing PCL code) loads the same way as one written in Rust with
//! [`crate::declare_plugin!`]. Nothing Rust-specific crosses the boundary: no `String`, `Box`,
//! `Vec`, trait object or `TypeId` (their layouts are not stable between separately compiled
//! libraries, which is why bevy dropped its libloading plugins), only `#[repr(C)]` structs, raw
//! pointers with lengths, NUL-terminated UTF-8 strings and `extern "C"` function pointers.
//!
//! # Entry point
//! A plugin library exports one symbol, [`SF_ENTRY_SYMBOL`] (`seamflow_plugin_v1`):
//! `const SfPluginDecl *seamflow_plugin_v1(void)`. It returns a pointer to a declaration that
//! stays valid, unchanged, for as long as the library is loaded (a static), or NULL if the
//! plugin cannot initialise.
//!
//! # Versioning
//! - The entry symbol's name and signature, and `abi_version` being the *first* field of
//!   [`SfPluginDecl`], are frozen forever. The host reads `abi_version` first and reads nothing
//!   else unless it equals its own [`SF_ABI_VERSION`]; any change to any struct or function
//!   signature in this file bumps [`SF_ABI_VERSION`]. A mismatch is refused with a message
//!   naming the library and both versions (never undefined behaviour).
//! - `core_version` (the seamflow-core version the plugin was built against, or the version of
//!   the header a C plugin includes) must be semver-compatible with the host's core, in Cargo's
//!   sense: the same major version, and for `0.x` the same minor version. The ABI alone would
//!   allow more, but the semantics behind it (units, the cloud contract, parameter conventions)
//!   are versioned by the core's release, so `0.1.x` plugins load into any `0.1.y` host and a
//!   `0.2` host refuses them.
//! - `compiler` (`rustc 1.95.0 (...)`, `gcc 12.2.0`, ...) is informational: across a C ABI a
//!   compiler difference is harmless. The host reports it next to its own.
//!
//! # Memory
//! Nothing is ever freed on the other side of the boundary. The host passes the input cloud as
//! borrowed pointers valid only during `run`. Everything a plugin produces (points, normals,
//! scalars, warnings, metrics, error messages) goes back through host callbacks that *copy* the
//! data before returning, so the plugin keeps ownership of its buffers and may free or reuse them
//! right after the call. Plugin state lives behind an opaque handle that only the plugin's
//! `destroy` frees.
//!
//! # Strings
//! Every `const char *` is NUL-terminated UTF-8. Strings in the declaration are static. Strings
//! passed to callbacks are copied by the host during the call.
//!
//! # A stage's contract
//! Every plugin stage has one input port `cloud` and one output port `cloud`.
//! - If `run` calls `emit_points`, the output cloud has those positions and nothing else from the
//!   input (point correspondence is lost): only the normals and scalars emitted afterwards.
//!   `emit_points` must come first and at most once.
//! - Otherwise the output is the input cloud (positions, normals, colours, scalars shared, not
//!   copied) with the emitted normals replacing its normals and each emitted scalar added (or
//!   replacing an input scalar of the same name).
//! - Emitted normals and scalars must have exactly one value per output point; a scalar name may
//!   be emitted once per run. Emitted positions must be finite. A callback that refuses its
//!   input returns [`SF_ERR`], records why, and the run fails with that reason whatever `run`
//!   returns afterwards.
//! - `run` returns [`SF_OK`] or [`SF_ERR`]; on failure it should call `err->set` with a message.
//!   A nonzero status, or any message set, fails the stage.
//!
//! # Threads
//! - `create` and `destroy` may be called from any thread, concurrently for different handles.
//! - A handle may be used from a different thread than the one that created it (handles are
//!   not thread-affine).
//! - `run` is called concurrently on the same handle only if the stage declares
//!   [`SF_STAGE_THREAD_SAFE`]; otherwise the host serialises calls on one handle with a mutex.
//! - The callbacks in [`SfOutput`] and [`SfError`] must be called only on the thread that called
//!   `run` (or `create`), before it returns. A plugin may use its own threads internally.
//!
//! # Panics and exceptions
//! Nothing may unwind across the boundary. The Rust SDK catches panics in every shim
//! ([`std::panic::catch_unwind`]) and turns them into errors (a plugin built with
//! `panic = "abort"` cannot be caught and aborts the process). C++ plugins must catch every
//! exception inside each entry point.
//!
//! # Lifetime
//! The host keeps the library loaded while any stage or factory from it exists, and in fact never
//! unloads it: a plugin's own threads (a rayon pool, say) and thread-local destructors may still
//! run the library's code after its last stage is gone.

use std::ffi::{c_char, c_void};

/// The layout version of everything in this file. Bump on any change.
pub const SF_ABI_VERSION: u32 = 1;

/// The exported entry point's name (frozen; the version lives in `abi_version`).
pub const SF_ENTRY_SYMBOL: &str = "seamflow_plugin_v1";

/// Success.
pub const SF_OK: i32 = 0;
/// Failure; the reason goes through [`SfError::set`] or was recorded by a refusing callback.
pub const SF_ERR: i32 = 1;

/// Stage flag: `run` may be called concurrently on one handle.
pub const SF_STAGE_THREAD_SAFE: u32 = 1;

/// The type of the exported entry point.
pub type SfEntryFn = unsafe extern "C" fn() -> *const SfPluginDecl;

/// What a plugin library declares.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct SfPluginDecl {
    /// Must be the first field in every ABI version (see the module docs).
    pub abi_version: u32,
    /// seamflow-core version built against, e.g. `"0.1.0"`.
    pub core_version: *const c_char,
    /// Compiler that built the plugin, e.g. `"rustc 1.95.0 (59807616e 2026-04-14)"`.
    pub compiler: *const c_char,
    /// The plugin's name (for messages and `seamflow stages`).
    pub name: *const c_char,
    /// The plugin's own version.
    pub version: *const c_char,
    /// `stage_count` stage declarations.
    pub stages: *const SfStageDecl,
    pub stage_count: usize,
}

/// One stage kind a plugin provides.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct SfStageDecl {
    /// The stage's name in graph files (`[A-Za-z_][A-Za-z0-9_]*`), unique in the whole program.
    pub name: *const c_char,
    /// One-line documentation.
    pub doc: *const c_char,
    /// A JSON array of parameters: `[{"name": "k", "ty": "usize", "default": 16, "unit": "",
    /// "doc": "..."}]` (`unit` and `doc` may be omitted). `ty` is one of `f64`, `usize`, `u64`,
    /// `i64`, `bool`, `String`, `Vec<f64>`, `Option<f64>` for the host to check values against
    /// (any other string is passed through unchecked).
    pub params_json: *const c_char,
    /// [`SF_STAGE_THREAD_SAFE`] or 0.
    pub flags: u32,
    pub create: Option<SfCreateFn>,
    /// May be NULL when the handle owns nothing.
    pub destroy: Option<SfDestroyFn>,
    pub run: Option<SfRunFn>,
}

/// Make a stage instance. `params_json` is a JSON object holding every declared parameter
/// (defaults filled in, types checked by the host). On success store the handle (which may be
/// NULL) in `*handle` and return [`SF_OK`]; otherwise call `err->set` and return [`SF_ERR`].
pub type SfCreateFn = unsafe extern "C" fn(
    params_json: *const c_char,
    handle: *mut *mut c_void,
    err: *const SfError,
) -> i32;

/// Free a handle made by `create` (called exactly once per successful `create`).
pub type SfDestroyFn = unsafe extern "C" fn(handle: *mut c_void);

/// Process one cloud; results go through `out`, a failure's reason through `err`.
pub type SfRunFn = unsafe extern "C" fn(
    handle: *mut c_void,
    cloud: *const SfCloudView,
    out: *const SfOutput,
    err: *const SfError,
) -> i32;

/// The input cloud, borrowed for the duration of `run`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct SfCloudView {
    /// Number of points.
    pub len: usize,
    /// `3 * len` floats, x y z interleaved.
    pub xyz: *const f32,
    /// `3 * len` floats, or NULL when the cloud has no normals (not necessarily unit, not
    /// oriented).
    pub normals: *const f32,
    /// `3 * len` bytes r g b, or NULL.
    pub rgb: *const u8,
    /// `scalar_count` named per-point scalars.
    pub scalars: *const SfScalarView,
    pub scalar_count: usize,
}

/// A named per-point scalar of the input cloud: `len` floats.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct SfScalarView {
    pub name: *const c_char,
    pub values: *const f32,
}

/// Host callbacks that receive a stage's results. Each copies what it is given.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct SfOutput {
    pub ctx: *mut c_void,
    /// New positions: `n` points, `3 * n` floats. First and at most once.
    pub emit_points: unsafe extern "C" fn(ctx: *mut c_void, xyz: *const f32, n: usize) -> i32,
    /// Normals: `n` must equal the output point count.
    pub emit_normals: unsafe extern "C" fn(ctx: *mut c_void, xyz: *const f32, n: usize) -> i32,
    /// A named scalar: `n` must equal the output point count.
    pub emit_scalar: unsafe extern "C" fn(
        ctx: *mut c_void,
        name: *const c_char,
        values: *const f32,
        n: usize,
    ) -> i32,
    /// A warning for the run log.
    pub warn: unsafe extern "C" fn(ctx: *mut c_void, msg: *const c_char),
    /// A named number with a unit (`""` for none) for the run report.
    pub metric: unsafe extern "C" fn(
        ctx: *mut c_void,
        name: *const c_char,
        value: f64,
        unit: *const c_char,
    ),
}

/// Host callback that receives an error message (the first one set is kept).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct SfError {
    pub ctx: *mut c_void,
    pub set: unsafe extern "C" fn(ctx: *mut c_void, msg: *const c_char),
}

// Positions and normals cross as `xyz` float triples, borrowed straight from the cloud's
// `Point3<f32>` / `Vector3<f32>` arrays (nalgebra: `#[repr(C)]` over `[[f32; 3]; 1]`).
const _: () = {
    assert!(size_of::<nalgebra::Point3<f32>>() == 3 * size_of::<f32>());
    assert!(align_of::<nalgebra::Point3<f32>>() == align_of::<f32>());
    assert!(size_of::<nalgebra::Vector3<f32>>() == 3 * size_of::<f32>());
    assert!(align_of::<nalgebra::Vector3<f32>>() == align_of::<f32>());
    assert!(size_of::<[u8; 3]>() == 3);
};
