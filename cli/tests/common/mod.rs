//! What the CLI test binaries share: running the real binary and reading what it printed.

use std::path::Path;
use std::process::{Command, Output};

/// `seamflow ARGS` run in `cwd`.
pub fn seamflow(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_seamflow"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("run seamflow")
}

/// Standard output and standard error as text.
pub fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}
