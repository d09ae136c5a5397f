//! The `ferret` command line.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = ferret::cli::Cli::parse();
    ferret::cli::init_logging(cli.verbose);
    match ferret::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line naming the file, field or name that was wrong; exit code 2 (bad input).
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
