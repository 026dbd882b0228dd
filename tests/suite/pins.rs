//! Pins: the sha256 of the default run file (JSON and packed), of a
//! process-mode run file and of the default report, as the command line
//! writes them. A change that moves any byte fails here; a change meant to
//! move them runs `scripts/update-pins.sh` and says why in its commit.

use crate::util::{elevib, stderr};

/// `name sha256` lines of tests/pins.txt.
fn pinned() -> Vec<(String, String)> {
    include_str!("../pins.txt")
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            let (name, hash) = l.split_once(' ').expect("name sha256");
            (name.to_string(), hash.trim().to_string())
        })
        .collect()
}

/// The files the pins are of, written as `scripts/update-pins.sh` writes them.
const COMMANDS: [(&str, &[&str]); 3] = [
    (
        "run.mcap",
        &[
            "simulate",
            "-o",
            "run.mcap",
            "--report",
            "report.json",
            "--quiet",
        ],
    ),
    (
        "packed.mcap",
        &[
            "simulate",
            "-o",
            "packed.mcap",
            "--encoding",
            "packed",
            "--quiet",
        ],
    ),
    (
        "process.mcap",
        &[
            "simulate",
            "-o",
            "process.mcap",
            "--set",
            "stats.mode=process",
            "--quiet",
        ],
    ),
];

#[test]
fn run_files_and_the_report_keep_their_pinned_bytes() {
    let dir = tempfile::tempdir().unwrap();
    for (_, args) in COMMANDS {
        let o = elevib(args, dir.path());
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    }
    let pins = pinned();
    assert_eq!(pins.len(), 4, "tests/pins.txt names four files");
    for (name, want) in pins {
        let bytes = std::fs::read(dir.path().join(&name)).unwrap();
        let got = elevib::record::sha256_hex(&bytes);
        assert_eq!(
            got,
            want,
            "{name} changed ({} bytes): if that is meant, run scripts/update-pins.sh and say why in the commit",
            bytes.len()
        );
    }
}
