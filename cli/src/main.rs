//! `fbsafe`: the command-line tool of the fbsafe workspace (the library `fbsafe_cli` holds it).

fn main() -> std::process::ExitCode {
    fbsafe_cli::main()
}
