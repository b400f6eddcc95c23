//! The example plugin once more, as an example target, for the loader tests: `cargo test`
//! builds every example before it runs any test, so `core/tests/plugin_load.rs` and
//! `cli/tests/plugins.rs` find this shared library ready in `target/<profile>/examples/`
//! instead of building the package in a second target directory (which compiled every
//! dependency again: ten minutes of a two-core CI run). Same source, stages and ABI as
//! `libseamflow_example_plugin`.

#[allow(dead_code)]
#[path = "../src/lib.rs"]
mod plugin;
