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

/// The text the README prints as a command's output, up to any "…":
/// every line of its plain block that starts "ride (" (the default run's
/// verdict), and the `# expansion:` and `# warning:` lines after a command
/// in an `sh` block (that command's output), paired with the command.
fn printed_outputs() -> Vec<(Vec<String>, Vec<String>)> {
    let text = std::fs::read_to_string(format!("{}/README.md", env!("CARGO_MANIFEST_DIR")))
        .expect("README.md");
    let fragment = |line: &str| line.split('…').next().unwrap().trim_end().to_string();
    let mut out: Vec<(Vec<String>, Vec<String>)> = Vec::new();
    // the open fence's info string ("sh", "" for a plain block) and a plain
    // block's lines
    let mut fence: Option<String> = None;
    let mut block: Vec<String> = Vec::new();
    let mut pending = String::new();
    for line in text.lines() {
        if let Some(info) = line.strip_prefix("```") {
            match fence.take() {
                Some(open) => {
                    if open.is_empty() && block.first().is_some_and(|l| l.starts_with("ride (")) {
                        let command = ["simulate", "--no-record"].map(String::from).to_vec();
                        out.push((command, block.iter().map(|l| fragment(l)).collect()));
                    }
                    block.clear();
                }
                None => fence = Some(info.trim().to_string()),
            }
            continue;
        }
        let in_sh = fence.as_deref() == Some("sh");
        if fence.as_deref() == Some("") {
            block.push(line.to_string());
            continue;
        }
        if !in_sh {
            continue;
        }
        if let Some(output) = line
            .strip_prefix("# expansion:")
            .map(|rest| format!("expansion:{rest}"))
            .or_else(|| {
                line.strip_prefix("# warning:")
                    .map(|rest| format!("warning:{rest}"))
            })
        {
            out.last_mut()
                .expect("an output follows a command")
                .1
                .push(fragment(&output));
            continue;
        }
        pending.push_str(line.trim_end().trim_end_matches('\\'));
        pending.push(' ');
        if line.trim_end().ends_with('\\') {
            continue;
        }
        let command = std::mem::take(&mut pending);
        if let Some(rest) = command.trim().strip_prefix("cargo run --release -- ") {
            out.push((
                rest.split_whitespace().map(str::to_string).collect(),
                Vec::new(),
            ));
        }
    }
    out.into_iter()
        .filter(|(_, lines)| !lines.is_empty())
        .collect()
}

/// The figures the README prints are the ones the program prints: every
/// output line it shows (to its "…") begins a line of the command's output.
#[test]
fn the_readme_prints_what_the_program_prints() {
    let outputs = printed_outputs();
    assert!(outputs.len() >= 3, "{outputs:?}");
    let dir = tempfile::tempdir().unwrap();
    for (args, lines) in outputs {
        let o = Command::new(env!("CARGO_BIN_EXE_elevib"))
            .args(&args)
            .arg("--quiet")
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(o.status.success(), "{args:?}");
        let printed =
            String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr);
        for line in lines {
            let line = line.trim_start();
            assert!(
                printed.lines().any(|p| p.trim_start().starts_with(line)),
                "README shows `{line}` for `elevib {}`; the program prints:\n{printed}",
                args.join(" ")
            );
        }
    }
}
