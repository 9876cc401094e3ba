//! The `swarf` binary.

fn main() {
    // Die quietly when the reader of our output goes away (`swarf … | head`), as Unix
    // tools do, instead of panicking in println!.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    std::process::exit(swarf::cli::main());
}
