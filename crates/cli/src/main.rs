//! `lidarcal`: calibrate the lidars of a robot against each other. This binary parses flags,
//! calls the pipeline library (`lidarcal-pipeline`) and prints; it computes nothing itself.

use clap::{CommandFactory, FromArgMatches};
use lidarcal::{message, Cli};

/// mimalloc keeps freed memory mapped and reuses it: each scan's and each bag message's
/// buffers (megabytes, allocated and freed at the scan rate) cost page faults with the
/// system allocator, which returns large blocks to the kernel on every free (measured: half
/// of the time of decoding a bag went to page faults).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;
use std::process::ExitCode;

/// `mi_option_purge_delay` in mimalloc's `mi_option_t` (v2 and v3 alike: index 15); the
/// bindings name only some of the options.
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

fn main() -> ExitCode {
    // A closed pipe (`lidarcal ... | head`) ends the program quietly, as for any Unix tool,
    // instead of a panic on the next print.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // Freed memory stays with the process (its peak is unchanged): by default mimalloc
    // returns it to the kernel 10 ms after a free, and the odometry, which frees a scan's
    // megabyte buffers at the scan rate, then spent 15% of its time in the kernel clearing the
    // pages it got back (`perf`: clear_page under mimalloc's fresh-page allocation).
    // SAFETY: sets an option of the allocator, which reads it when it next purges.
    unsafe {
        libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1);
    }
    let matches = Cli::command().get_matches();
    let cli = match Cli::from_arg_matches(&matches) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    let result = lidarcal::run(cli, &matches);
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", message(&e));
            ExitCode::FAILURE
        }
    }
}
