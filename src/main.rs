//! The `elevib` command: parse, dispatch, print `Error: …` once, exit.
//! Exit codes: 0 success, 1 error, 2 bad arguments (clap), 130 interrupted
//! (SIGINT/SIGTERM), and a closed stdout ends the process quietly as other
//! Unix tools do (SIGPIPE).

mod cli;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    // Rust ignores SIGPIPE, so `elevib … | head -1` would fail with a
    // "Broken pipe" panic in println!; the default disposition ends the
    // process silently instead, as for any Unix filter.
    // SAFETY: setting a signal's disposition to the default before any
    // thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // Ctrl-C or a scheduler's SIGTERM: remove this run's temporaries and
    // locks, then exit like a shell's interrupted command.
    let _ = ctrlc::set_handler(|| {
        elevib::output::remove_own_files();
        std::process::exit(130);
    });
    elevib::memory::keep_freed_memory();
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {}", cli::error_chain(&e));
            ExitCode::from(1)
        }
    }
}
