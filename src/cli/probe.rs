//! `sfpview probe`.

use clap::Args;

/// Arguments of `sfpview probe`.
#[derive(Debug, Args)]
pub struct ProbeArgs {}

/// Run `sfpview probe`.
pub fn run(_args: &ProbeArgs) -> anyhow::Result<()> {
    anyhow::bail!("`sfpview probe` is not implemented yet")
}
