//! The `smal` command line: parses the arguments, runs, maps errors to an exit status.

fn main() -> std::process::ExitCode {
    smal::cli::main()
}
