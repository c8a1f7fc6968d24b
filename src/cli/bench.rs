//! `sfpview bench`.

use clap::Args;

/// Arguments of `sfpview bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {}

/// Run `sfpview bench`.
pub fn run(_args: &BenchArgs) -> anyhow::Result<()> {
    anyhow::bail!("`sfpview bench` is not implemented yet")
}
