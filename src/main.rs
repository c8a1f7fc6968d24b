//! The `sfpview` binary: parse, run a subcommand or open the window, print one `error:` line
//! on failure.

use clap::Parser as _;
use std::process::ExitCode;

fn main() -> ExitCode {
    // The shared pool's threads under their own name: otherwise they take the name of the
    // thread that first used the pool (in the window, the loader's), and a profile or
    // `/proc` reads the refinement's rays as the loading's. Only fails when a pool exists
    // already, which nothing has made yet.
    let _ = rayon::ThreadPoolBuilder::new()
        .thread_name(|i| format!("sfpview-pool-{i}"))
        .build_global();
    let cli = sfpview::cli::Cli::parse();
    sfpview::memory::set_override(cli.memory_limit);
    let result = match cli.command {
        Some(command) => sfpview::cli::run(command),
        None => window(cli.path, &cli.window),
    };
    match result {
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

/// `sfpview [PATH]`: the window on PATH or the bundled sample.
#[cfg(feature = "gui")]
fn window(path: Option<std::path::PathBuf>, args: &sfpview::cli::WindowArgs) -> anyhow::Result<()> {
    sfpview::app::run_from_args(path, args)
}

/// `sfpview [PATH]` in a build without the `gui` feature: a clear error.
#[cfg(not(feature = "gui"))]
fn window(path: Option<std::path::PathBuf>, args: &sfpview::cli::WindowArgs) -> anyhow::Result<()> {
    let _ = (path, args);
    anyhow::bail!(
        "this sfpview was built without the GUI (feature `gui`); rebuild with default features, or use `sfpview info`, `render`, `probe` or `bench`"
    )
}
