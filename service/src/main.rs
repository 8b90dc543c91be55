//! The `bodyschema` command line: it only parses arguments and wires them to the library.

use clap::Parser;

fn main() -> std::process::ExitCode {
    keep_freed_heap_memory();
    bodyschema::logging::init();
    let cli = bodyschema::cli::Cli::parse();
    match bodyschema::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// glibc gives a heap's free top back to the kernel once it passes 128 KiB, and the next
/// allocation faults the pages in again one by one. The software rasteriser's threads
/// allocate and free that much on every submission: measured with `bench render` on an AMD
/// EPYC (llvmpipe, 80×60 tiles), a fifth of the time went to page faults and `madvise`, and
/// keeping up to 256 MiB took 5 166 views/s to 7 618. The memory stays the process's, for
/// its next allocations.
#[allow(unsafe_code)]
fn keep_freed_heap_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes a glibc malloc setting; it is called before any thread starts.
    unsafe {
        libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
    }
}
