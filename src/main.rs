//! The `swarf` binary.

fn main() {
    std::process::exit(swarf::cli::main());
}
