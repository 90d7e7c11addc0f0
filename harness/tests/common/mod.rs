//! What the integration tests share: the `ctbench` binary and small file helpers.
// Each test crate uses only some of these.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `ctbench` binary of this build.
pub fn ctbench() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ctbench"))
}

/// Runs `ctbench` with `args` to completion.
pub fn run(args: &[&str]) -> Output {
    ctbench().args(args).output().expect("ctbench starts")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Writes `body` to `dir/name` and returns the path.
pub fn write(dir: &Path, name: &str, body: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, body).unwrap();
    path
}
