//! What the command-line integration tests share.

use std::path::Path;
use std::process::{Command, Output};

/// Runs the `trainer` binary with `args` in `cwd` and waits for it.
pub fn trainer(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_trainer"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("the trainer binary runs")
}
