//! Whole-process figures: the built `elevib` command run as a user runs
//! it, the cases alternating round after round, each run's CPU (user +
//! system, from the children's resource usage) and wall time; the table
//! gives the median and minimum over the rounds. `whole` runs the single
//! runs (`ELEVIB_BENCH_ROUNDS`, default 5), `sweep` the 1 000-run campaign
//! of `samples/sweep-1000.json` (default 1 round, ≈ 1.5 min each). With
//! `ELEVIB_BENCH_BEFORE=/path/to/elevib` (another build, e.g. from a git
//! worktree of an earlier commit) every case also runs that build,
//! alternating with this one, and the table sets the two side by side.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// One case: its name and the command's arguments (`{out}` is replaced by
/// a path in the case's scratch folder).
struct Case {
    name: &'static str,
    args: &'static [&'static str],
}

const SINGLE_RUNS: [Case; 5] = [
    Case {
        name: "default `simulate --no-record`",
        args: &["simulate", "--no-record", "--quiet"],
    },
    Case {
        name: "default, JSON file",
        args: &["simulate", "-o", "{out}/run.mcap", "--force", "--quiet"],
    },
    Case {
        name: "default, packed file",
        args: &[
            "simulate",
            "-o",
            "{out}/run.mcap",
            "--force",
            "--encoding",
            "packed",
            "--quiet",
        ],
    },
    Case {
        name: "process mode `--no-record`",
        args: &[
            "simulate",
            "--no-record",
            "--set",
            "stats.mode=process",
            "--quiet",
        ],
    },
    Case {
        name: "default + 10⁴ Monte Carlo `--no-record`",
        args: &[
            "simulate",
            "--no-record",
            "--set",
            "montecarlo.samples=10000",
            "--quiet",
        ],
    },
];

const SWEEP: [Case; 1] = [Case {
    name: "`samples/sweep-1000.json`, packed",
    args: &[
        "campaign",
        "samples/sweep-1000.json",
        "-o",
        "{out}/sweep",
        "--quiet",
    ],
}];

/// The resource usage of the waited-for children so far.
fn children_usage() -> libc::rusage {
    // SAFETY: getrusage fills the struct it is given.
    unsafe {
        let mut u: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_CHILDREN, &mut u);
        u
    }
}

/// CPU (user + system) of the waited-for children so far.
fn children_cpu() -> Duration {
    let usage = children_usage();
    let tv = |t: libc::timeval| Duration::new(t.tv_sec as u64, t.tv_usec as u32 * 1000);
    tv(usage.ru_utime) + tv(usage.ru_stime)
}

/// Largest resident set of any waited-for child so far (bytes).
fn children_peak_rss() -> u64 {
    children_usage().ru_maxrss as u64 * 1024
}

/// Bytes of the files under `dir`.
fn size_of(dir: &Path) -> u64 {
    std::fs::read_dir(dir).map_or(0, |entries| {
        entries
            .flatten()
            .map(|e| match e.metadata() {
                Ok(m) if m.is_dir() => size_of(&e.path()),
                Ok(m) => m.len(),
                Err(_) => 0,
            })
            .sum()
    })
}

/// One run of a case by the command at `binary` into an emptied `out`
/// (a campaign resumes in a folder it finds): (CPU, wall).
fn run_once(binary: &Path, case: &Case, out: &Path) -> (Duration, Duration) {
    let _ = std::fs::remove_dir_all(out);
    std::fs::create_dir_all(out).expect("case folder");
    let args: Vec<String> = case
        .args
        .iter()
        .map(|a| a.replace("{out}", &out.display().to_string()))
        .collect();
    let before = children_cpu();
    let start = Instant::now();
    let status = Command::new(binary)
        .args(&args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::null())
        .status()
        .expect("start elevib");
    let wall = start.elapsed();
    assert!(status.success(), "{}: {status}", case.name);
    (children_cpu() - before, wall)
}

fn rounds(default: usize) -> usize {
    std::env::var("ELEVIB_BENCH_ROUNDS")
        .ok()
        .and_then(|r| r.parse().ok())
        .filter(|&r| r > 0)
        .unwrap_or(default)
}

/// Median and minimum.
fn spread(mut v: Vec<Duration>) -> (Duration, Duration) {
    v.sort();
    (v[v.len() / 2], v[0])
}

/// The builds to run: an earlier one (`ELEVIB_BENCH_BEFORE`) and this one.
fn builds() -> Vec<(&'static str, PathBuf)> {
    let this = ("this build", PathBuf::from(env!("CARGO_BIN_EXE_elevib")));
    match std::env::var_os("ELEVIB_BENCH_BEFORE") {
        Some(before) => vec![("before", PathBuf::from(before)), this],
        None => vec![this],
    }
}

fn table(title: &str, cases: &[Case], rounds: usize) {
    let scratch = tempfile::tempdir().expect("scratch folder");
    let builds = builds();
    // one folder and one list of times per case and build
    let runs: Vec<(usize, usize, PathBuf)> = (0..cases.len())
        .flat_map(|c| (0..builds.len()).map(move |b| (c, b)))
        .map(|(c, b)| (c, b, scratch.path().join(format!("{c}-{b}"))))
        .collect();
    let mut times: Vec<Vec<(Duration, Duration)>> = vec![Vec::new(); runs.len()];
    for _ in 0..rounds {
        for ((c, b, dir), t) in runs.iter().zip(times.iter_mut()) {
            t.push(run_once(&builds[*b].1, &cases[*c], dir));
        }
    }
    println!("\n## {title} ({rounds} alternating rounds)\n");
    println!("| case | build | CPU median (ms) | CPU min (ms) | wall median (ms) | written (B) |");
    println!("|---|---|---|---|---|---|");
    for ((c, b, dir), t) in runs.iter().zip(times) {
        let (cpu, cpu_min) = spread(t.iter().map(|x| x.0).collect());
        let (wall, _) = spread(t.iter().map(|x| x.1).collect());
        let ms = |d: Duration| format!("{:.1}", d.as_secs_f64() * 1e3);
        println!(
            "| {} | {} | {} | {} | {} | {} |",
            cases[*c].name,
            builds[*b].0,
            ms(cpu),
            ms(cpu_min),
            ms(wall),
            size_of(dir)
        );
    }
    println!(
        "\nLargest resident set of any run so far: {:.0} MB",
        children_peak_rss() as f64 / 1e6
    );
}

/// The single runs of docs/performance.md's whole-process table.
pub fn single_runs() {
    table("Whole process: single runs", &SINGLE_RUNS, rounds(5));
}

/// The 1 000-run sweep (≤ 60 s on 2 cores and ≤ 1.5 GB is the target).
pub fn sweep() {
    table("Whole process: the 1 000-run sweep", &SWEEP, rounds(1));
}
