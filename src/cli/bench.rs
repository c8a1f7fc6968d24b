//! `sfpview bench`: one subcommand per measurement.

use clap::Subcommand;

/// The measurements of `sfpview bench`.
#[derive(Debug, Subcommand)]
pub enum BenchArgs {
    /// Progressive refinement: error against time of the four interactions, from scratch and
    /// accelerated (`refine.csv`, `refine.png`).
    Refine(super::bench_refine::RefineBenchArgs),
}

/// Run `sfpview bench`.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    match args {
        BenchArgs::Refine(a) => super::bench_refine::run(a),
    }
}
