//! `sfpview bench`: CSV files and PNG charts of speed against accuracy.
//!
//! * `bench charts` — every speed/accuracy CSV and chart in one run: viewing methods × zoom ×
//!   view, illumination's dials, the four refinement interactions, how cost scales, and the
//!   paper's Table 1 (see [`super::charts`]).
//! * `bench refine` — the four interactions of the progressive refiner alone, from scratch and
//!   accelerated: `refine.csv` and `refine.png` (see [`super::bench_refine`]).

use clap::Subcommand;

/// The `sfpview bench` subcommands.
#[derive(Debug, Subcommand)]
pub enum BenchArgs {
    /// Speed against accuracy: writes interp.csv/.png (viewing methods × zoom × view),
    /// illum.csv/.png (hit density, light-buffer reduction, layer, back), refine.csv/.png
    /// (the four interactions), scaling.csv/.png (cost against volume and view size) and
    /// table1.csv/.md (each technique against the one it replaces); errors are Eq. 1 mean
    /// and 99th-percentile pixel error against `--interp reference --illum back`.
    Charts(super::charts::ChartsArgs),
    /// Progressive refinement: error against time of the four interactions, from scratch and
    /// accelerated; writes refine.csv and refine.png.
    Refine(super::bench_refine::RefineBenchArgs),
    /// How fast the program answers, stage by stage (load, model, render, the interactions,
    /// memory) on generated scenes P1–P3 or a stack; writes perf.csv.
    Perf(super::bench_perf::PerfArgs),
}

/// Run `sfpview bench`.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    match args {
        BenchArgs::Charts(a) => super::charts::run(a),
        BenchArgs::Refine(a) => super::bench_refine::run(a),
        BenchArgs::Perf(a) => super::bench_perf::run(a),
    }
}
