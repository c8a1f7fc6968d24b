//! `sfpview bench`: CSV files and PNG charts of speed against accuracy.
//!
//! * `bench charts` — every speed/accuracy CSV and chart in one run: viewing methods × zoom ×
//!   view, illumination's dials, the four refinement interactions, how cost scales, and the
//!   paper's Table 1 (see [`super::charts`]).
//! * `bench refine` — the four interactions of the progressive refiner alone, from scratch and
//!   accelerated: `refine.csv` and `refine.png` (see [`super::bench_refine`]).

use anyhow::Context as _;
use clap::Subcommand;
use std::time::{Duration, Instant};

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

/// Longest a measurement is repeated for: after the run that passes it, no more runs.
const MAX_TIMED: Duration = Duration::from_secs(5);

/// Time `f`: the best of `runs` runs (fewer once the runs so far took [`MAX_TIMED`]), with the
/// last run's result.
pub fn best_of<T>(
    runs: u32,
    mut f: impl FnMut() -> anyhow::Result<T>,
) -> anyhow::Result<(Duration, T)> {
    let mut best = Duration::MAX;
    let mut spent = Duration::ZERO;
    let mut last = None;
    for _ in 0..runs.max(1) {
        let start = Instant::now();
        let out = f()?;
        let took = start.elapsed();
        best = best.min(took);
        spent += took;
        last = Some(out);
        if spent > MAX_TIMED {
            break;
        }
    }
    let out = last.context("no run")?;
    Ok((best, out))
}

/// A duration in milliseconds.
pub fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}
