//! The `sfpview` binary: parse, run, print one `error:` line on failure.

use clap::Parser as _;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = sfpview::cli::Cli::parse();
    match sfpview::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            // One line: the whole context chain, joined by ": ".
            let msg = format!("{err:#}").replace('\n', " ");
            #[expect(clippy::print_stderr)] // The one place the program reports an error.
            {
                eprintln!("error: {msg}");
            }
            ExitCode::FAILURE
        }
    }
}
