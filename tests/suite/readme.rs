//! The README's examples, run in order as printed, in one fresh folder
//! (with `samples/` beside them, as in a clone): a new user's first hour.

use std::path::Path;
use std::process::Command;

/// Every `cargo run --release -- …` command of the README's `sh` blocks,
/// continuation lines joined and comments dropped.
fn readme_commands() -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(format!("{}/README.md", env!("CARGO_MANIFEST_DIR")))
        .expect("README.md");
    let mut out = Vec::new();
    let mut in_sh = false;
    let mut pending = String::new();
    for line in text.lines() {
        if line.starts_with("```") {
            in_sh = !in_sh && line.trim() == "```sh";
            continue;
        }
        if !in_sh {
            continue;
        }
        let code = match line.find(" #") {
            Some(i) => &line[..i],
            None => line,
        };
        pending.push_str(code.trim_end().trim_end_matches('\\'));
        pending.push(' ');
        if code.trim_end().ends_with('\\') {
            continue;
        }
        let command = std::mem::take(&mut pending);
        if let Some(rest) = command.trim().strip_prefix("cargo run --release -- ") {
            out.push(rest.split_whitespace().map(str::to_string).collect());
        }
    }
    out
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
}

#[test]
fn the_readme_examples_run_in_sequence_as_printed() {
    let commands = readme_commands();
    // the two commands, the simulate examples, inspect, import, analyse, campaign
    assert!(commands.len() >= 15, "{commands:?}");
    assert_eq!(commands[0], ["simulate", "-o", "run.mcap"]);
    let dir = tempfile::tempdir().unwrap();
    copy_dir(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("samples"),
        &dir.path().join("samples"),
    );
    for args in &commands {
        let o = Command::new(env!("CARGO_BIN_EXE_elevib"))
            .args(args)
            .arg("--quiet")
            .current_dir(dir.path())
            .output()
            .unwrap();
        // `--quiet` is not a flag of every command; run those without it
        let o = if String::from_utf8_lossy(&o.stderr).contains("unexpected argument '--quiet'") {
            Command::new(env!("CARGO_BIN_EXE_elevib"))
                .args(args)
                .current_dir(dir.path())
                .output()
                .unwrap()
        } else {
            o
        };
        assert!(
            o.status.success(),
            "README example `elevib {}` failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr)
        );
    }
    for made in [
        "run.mcap",
        "report.json",
        "survey.mcap",
        "survey-run.mcap",
        "runs/paper/summary.md",
        "run-csv/response_acceleration.csv",
    ] {
        assert!(dir.path().join(made).exists(), "{made}");
    }
    let bytes = |f: &str| std::fs::read(dir.path().join(f)).unwrap();
    assert!(
        bytes("run.json.mcap") == bytes("run.mcap"),
        "packed and back is the JSON run"
    );
    assert!(
        bytes("archive.mcap") == bytes("run.packed.mcap"),
        "a JSON run packed is the packed run"
    );
}
