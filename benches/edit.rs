//! What an edit costs before any pixel is traced, on a stack of the size microscopists open
//! (512×512×64×2 uint16, 0.2×0.2×0.5 µm): the step the GUI's render thread takes between two
//! frames of a probe drag (`Session::plan` + `commit`: the model edit with selective
//! re-illumination, the new renderer, the pixels the move changed), beside building the model
//! of the moved probe from scratch (what a viewer without shared grids and selective
//! re-illumination pays per move); and the model edits of a light drag (new light fields from
//! the kept σ^ex) and of a window slider (one channel's densities, σ^ex and light anew).
//!
//! ```text
//! cargo bench --bench edit
//! ```

use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;
use sfpview::illumination::IllumOptions;
use sfpview::refine::{RefinerOptions, Session};
use sfpview::render::{Counters, Model};
use sfpview::scene::Scene;
use sfpview::viewing::Interp;
use sfpview::volume::{Channel, ChannelData, ChannelKind, SourceInfo, Volume};
use std::sync::Arc;
use std::time::Duration;

const DIMS: [usize; 3] = [512, 512, 64];

/// Two channels of smooth blobs over a background (separable Gaussians, cheap to make).
fn volume() -> Volume {
    let [nx, ny, nz] = DIMS;
    let gauss = |n: usize, c: f64, w: f64| -> Vec<f64> {
        (0..n)
            .map(|i| (-((i as f64 - c) / w).powi(2) / 2.0).exp())
            .collect()
    };
    let channel = |c: usize| {
        let blobs: Vec<[Vec<f64>; 3]> = (0..6)
            .map(|b| {
                let f = (b * 37 + c * 101) as f64;
                [
                    gauss(nx, (f * 13.7) % nx as f64, 30.0),
                    gauss(ny, (f * 29.3) % ny as f64, 30.0),
                    gauss(nz, (f * 7.1) % nz as f64, 8.0),
                ]
            })
            .collect();
        let mut data = Vec::with_capacity(nx * ny * nz);
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let v: f64 = blobs.iter().map(|[x, y, z]| x[i] * y[j] * z[k]).sum();
                    data.push((100.0 + 3000.0 * v + ((i * 7 + j * 13 + k) % 17) as f64) as u16);
                }
            }
        }
        Channel {
            name: None,
            kind: ChannelKind::Grey,
            data: ChannelData::U16(data),
        }
    };
    Volume {
        dims: DIMS,
        voxel_size_um: Some([0.2, 0.2, 0.5]),
        channels: vec![channel(0), channel(1)],
        source: SourceInfo::generated(),
    }
}

/// The probe of step `i` of a drag: a short segment moved by 1 % of the box per step.
fn dragged(scene: &Scene, extent: DVec3, i: usize) -> Scene {
    let mut s = scene.clone();
    let d = extent * 0.01 * (i % 8) as f64;
    if let Some(p) = s.probe.as_mut() {
        p.a_um = extent * DVec3::new(0.35, 0.4, 0.4) + d;
        p.b_um = Some(extent * DVec3::new(0.45, 0.45, 0.5) + d);
    }
    s
}

fn bench(c: &mut Criterion) {
    let volume = Arc::new(volume());
    let extent = DVec3::from(volume.extent_um());
    let mut scene = sfpview::scene::defaults::default_scene(&volume);
    scene.probe = Some(sfpview::scene::defaults::default_probe(&volume));
    let scene = dragged(&scene, extent, 0);
    let illum = IllumOptions::default();

    let mut group = c.benchmark_group("edit");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(4));
    let model =
        Model::new(Arc::clone(&volume), scene.clone(), illum, Arc::default()).expect("model");
    let camera = scene.camera;
    let mut session = Session::new(
        Arc::new(model),
        &camera,
        Interp::Bilinear,
        RefinerOptions::default(),
    )
    .expect("session");
    let mut step = 0;
    group.bench_function("probe_drag_step/512x512x64x2", |b| {
        b.iter(|| {
            step += 1;
            let plan = session
                .plan(dragged(&scene, extent, step), illum, Interp::Bilinear)
                .expect("plan");
            session.commit(plan);
        })
    });
    group.bench_function("probe_model_from_scratch/512x512x64x2", |b| {
        b.iter(|| {
            step += 1;
            Model::new(
                Arc::clone(&volume),
                dragged(&scene, extent, step),
                illum,
                Arc::new(Counters::default()),
            )
            .expect("model")
        })
    });
    let mut model = Arc::new(
        Model::new(Arc::clone(&volume), scene.clone(), illum, Arc::default()).expect("model"),
    );
    group.bench_function("light_edit/512x512x64x2", |b| {
        b.iter(|| {
            step += 1;
            let mut s = model.scene().clone();
            let t = (step % 8) as f64 * 0.05;
            s.light.direction = DVec3::new(0.3 + t, 0.5 - t, 1.0).normalize_or_zero();
            model = Arc::new(model.update(s, illum).expect("light edit").0);
        })
    });
    group.bench_function("window_edit/512x512x64x2", |b| {
        b.iter(|| {
            step += 1;
            let mut s = model.scene().clone();
            s.channels[0].window[1] =
                scene.channels[0].window[1] * (1.0 + 0.02 * (step % 8) as f64);
            model = Arc::new(model.update(s, illum).expect("window edit").0);
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
