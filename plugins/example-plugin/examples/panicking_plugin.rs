//! A deliberately faulty plugin for seamflow's loader tests (not an example to copy): its
//! stage panics in `create` or in `run`, and the panic must come back to the host as an error
//! instead of unwinding across the C ABI.

use seamflow_core::plugin::sdk::{CloudOut, CloudPlugin, CloudView, ParamSpec, param};
use serde_json::{Map, Value};

/// Panics where it is told to.
pub struct Panicker;

impl CloudPlugin for Panicker {
    const NAME: &'static str = "Panicker";
    const DOC: &'static str = "Panics in create or run (a test fixture).";

    fn params() -> Vec<ParamSpec> {
        vec![param("at", "String", "run", "", "`create` or `run`")]
    }

    fn create(params: &Map<String, Value>) -> Result<Self, String> {
        if params.get("at").and_then(Value::as_str) == Some("create") {
            panic!("panicking in create, as asked");
        }
        Ok(Panicker)
    }

    fn run(&self, cloud: &CloudView<'_>, _out: &mut CloudOut<'_>) -> Result<(), String> {
        // A real bug's shape: an index past the end.
        let i = cloud.len() + 1;
        let _ = cloud.points()[i];
        Ok(())
    }
}

seamflow_core::declare_plugin! {
    name: "panicking-plugin",
    version: "0.0.0",
    stages: [Panicker],
}
