//! Illumination benchmarks: template rays (ρ = 1, 4), layer interpolation, exact back
//! sampling on the σ grid, and entry/exit indices by strip filling vs per-ray intersection.
//!
//! `cargo bench --bench illumination` (short runs: 10 samples, ~2 s per group).

use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;
use sfpview::illumination::lattice::SigmaGrid;
use sfpview::illumination::layer::layer_illuminate;
use sfpview::illumination::template::{
    EntryExit, LayerSampling, TemplateIlluminator, TemplatePath,
};
use sfpview::model::IndexBox;
use sfpview::render::Counters;
use std::hint::black_box;
use std::time::Duration;

// The bench uses only the lattice-wide back sampling of the shared test helper.
#[expect(dead_code)]
#[path = "../tests/illumination/reference.rs"]
mod reference;

/// A smooth synthetic σ field on an n³ grid (sums of sines), σ ∈ [0, 0.1] 1/µm.
fn smooth_sigma(n: usize) -> Vec<f32> {
    let k = std::f64::consts::TAU / n as f64;
    (0..n * n * n)
        .map(|idx| {
            let (x, y, z) = (idx % n, (idx / n) % n, idx / (n * n));
            let v = (1.3 * k * x as f64).sin() * (0.7 * k * y as f64).cos()
                + (0.9 * k * z as f64 + 0.4).sin();
            (0.05 + 0.025 * v).max(0.0) as f32
        })
        .collect()
}

fn bench_illumination(c: &mut Criterion) {
    let n = 64;
    let dims = [n; 3];
    let spacing = [1.0; 3];
    let sigma = smooth_sigma(n);
    let Ok(g) = SigmaGrid::new(dims, spacing, &sigma) else {
        return;
    };
    let dir = DVec3::new(0.3, 0.5, 1.0);
    let counters = Counters::default();
    let mut group = c.benchmark_group("illumination");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(2));
    for (name, rho) in [("template", 1), ("template_rho4", 4)] {
        let Ok(ill) = TemplateIlluminator::new(dims, spacing, dir, rho, 1) else {
            return;
        };
        group.bench_function(format!("{name}/{n}"), |b| {
            b.iter(|| black_box(ill.illuminate(&g, 1.0, &counters).expect("fits in memory")));
        });
    }
    // σ bilinear in each layer (the option), for its cost against the template point.
    if let Ok(ill) = TemplateIlluminator::new(dims, spacing, dir, 1, 1) {
        let ill = ill.with_sampling(LayerSampling::Bilinear);
        group.bench_function(format!("template_bilinear/{n}"), |b| {
            b.iter(|| black_box(ill.illuminate(&g, 1.0, &counters).expect("fits in memory")));
        });
    }
    // Selective re-illumination after a 6³ probe block moved (both blocks retraced).
    if let Ok(ill) = TemplateIlluminator::new(dims, spacing, dir, 1, 1) {
        let old = IndexBox::new([20, 20, 20], [26, 26, 26]);
        let new = IndexBox::new([30, 28, 24], [36, 34, 30]);
        let moved: Vec<f32> = sigma
            .iter()
            .enumerate()
            .map(|(idx, &s)| {
                let p = [idx % n, (idx / n) % n, idx / (n * n)];
                if new.contains(p) { 1.0 } else { s }
            })
            .collect();
        if let Ok(g_new) = SigmaGrid::new(dims, spacing, &moved) {
            let before = ill.illuminate(&g, 1.0, &counters).expect("fits in memory");
            group.bench_function(format!("reilluminate_probe/{n}"), |b| {
                b.iter(|| {
                    let mut field = before.clone();
                    let changed = ill
                        .reilluminate(&g_new, 1.0, &[old, new], &mut field, &counters)
                        .expect("fits in memory");
                    black_box((field, changed))
                });
            });
        }
    }
    group.bench_function(format!("layer/{n}"), |b| {
        b.iter(|| black_box(layer_illuminate(&g, dir, 1.0, &counters).expect("fits in memory")));
    });
    group.bench_function(format!("back_sigma/{n}"), |b| {
        b.iter(|| black_box(reference::back_sample_sigma(&g, dir, 1.0, 1)));
    });
    // Entry/exit indices of a 128³ volume lit obliquely (a large base plane).
    let big = [128; 3];
    let Ok(ill) = TemplateIlluminator::new(big, spacing, DVec3::new(0.6, 0.5, 1.0), 1, 1) else {
        return;
    };
    let frame = ill.frame().clone();
    let path = TemplatePath::new(&frame, [0.0, 0.0]);
    group.bench_function("entry_exit_strips/128", |b| {
        b.iter(|| black_box(EntryExit::by_strips(black_box(&path))));
    });
    group.bench_function("entry_exit_per_ray/128", |b| {
        b.iter(|| black_box(EntryExit::by_ray(black_box(&path))));
    });
    group.finish();
}

criterion_group!(benches, bench_illumination);
criterion_main!(benches);
