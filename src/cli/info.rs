//! `sfpview info`.

use clap::Args;

/// Arguments of `sfpview info`.
#[derive(Debug, Args)]
pub struct InfoArgs {}

/// Run `sfpview info`.
pub fn run(_args: &InfoArgs) -> anyhow::Result<()> {
    anyhow::bail!("`sfpview info` is not implemented yet")
}
