//! Helpers shared by the process-level tests.

use std::path::Path;
use std::process::{Command, Output};

/// Run the elevib binary in `dir`.
pub fn elevib(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_elevib"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// File names in a folder, sorted.
pub fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}
