//! Refinement benchmarks with a synthetic tracer: the refiner's own cost (scratch to
//! convergence against tracing every pixel once) and the work saved by the edits.
//!
//! Groups: `refine/trace_all/N` (one `trace` call of every pixel), `refine/scratch/N`
//! (restart → converged), `refine/recolour/N` (an identical recolour → converged),
//! `refine/translate33/N` (a 33 % pan → converged), `refine/invalidate5/N` (a 5 % mask →
//! converged).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sfpview::refine::{Budget, PixelMask, Rect, Refiner, RefinerOptions, Schedule, Tracer};
use std::hint::black_box;
use std::time::Duration;

/// An analytic picture with `work` extra operations per ray to stand in for a view ray.
struct Analytic {
    size: (u32, u32),
    pan_x: i64,
    work: u32,
}

impl Analytic {
    fn colour(&self, x: u32, y: u32) -> [f32; 3] {
        let gx = (i64::from(x) - self.pan_x) as f32;
        let gy = y as f32;
        let mut acc = 0.0f32;
        for k in 0..self.work {
            acc += (gx * 0.01 + k as f32 * 0.1).sin() * 1e-4;
        }
        let disc = (gx - 100.0).powi(2) + (gy - 90.0).powi(2) < 2500.0;
        let base = if disc {
            0.8
        } else {
            0.2 + 0.1 * (gx * 0.05).sin()
        };
        [base + acc, 0.3 + 0.2 * (gy * 0.03).cos(), 0.4]
    }
}

impl Tracer for Analytic {
    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn trace(&self, pixels: &[[u32; 2]], out: &mut [[f32; 3]]) {
        for (&[x, y], o) in pixels.iter().zip(out.iter_mut()) {
            *o = self.colour(x, y);
        }
    }
}

fn options() -> RefinerOptions {
    RefinerOptions {
        spacing_px: 8,
        schedule: Schedule::Fixed { a0: 24, da: 8 },
        blur_prevention: true,
        sweep_after_first: false,
    }
}

fn converge(r: &mut Refiner, t: &Analytic) {
    while !r.step(t, Budget::Rays(4096)).done {}
}

fn bench_refine(c: &mut Criterion) {
    let n = 256u32;
    let mut group = c.benchmark_group("refine");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(2));
    group.throughput(Throughput::Elements(u64::from(n * n)));
    let tracer = Analytic {
        size: (n, n),
        pan_x: 0,
        work: 20,
    };
    let pixels: Vec<[u32; 2]> = (0..n).flat_map(|y| (0..n).map(move |x| [x, y])).collect();
    let mut out = vec![[0.0; 3]; pixels.len()];
    group.bench_function(format!("trace_all/{n}"), |b| {
        b.iter(|| tracer.trace(black_box(&pixels), &mut out));
    });
    let mut r = Refiner::with_options(&tracer, options()).expect("fits in memory");
    group.bench_function(format!("scratch/{n}"), |b| {
        b.iter(|| {
            r.restart(&tracer);
            converge(&mut r, &tracer);
        });
    });
    group.bench_function(format!("recolour/{n}"), |b| {
        b.iter(|| {
            r.recolour(&tracer);
            converge(&mut r, &tracer);
        });
    });
    let shift = i64::from(n / 3);
    let moved = Analytic {
        pan_x: shift,
        ..tracer
    };
    group.bench_function(format!("translate33/{n}"), |b| {
        b.iter_batched(
            || {
                let mut r = Refiner::with_options(&tracer, options()).expect("fits in memory");
                converge(&mut r, &tracer);
                r
            },
            |mut r| {
                r.translate(shift, 0, &moved);
                converge(&mut r, &moved);
            },
            criterion::BatchSize::LargeInput,
        );
    });
    let side = (f64::from(n * n) * 0.05).sqrt() as u32;
    let mask = PixelMask::from_rects(
        n,
        n,
        &[Rect {
            x: n / 3,
            y: n / 3,
            width: side,
            height: side,
        }],
    );
    group.bench_function(format!("invalidate5/{n}"), |b| {
        b.iter(|| {
            r.invalidate(&tracer, &mask);
            converge(&mut r, &tracer);
        });
    });
    group.finish();
}

criterion_group!(benches, bench_refine);
criterion_main!(benches);
