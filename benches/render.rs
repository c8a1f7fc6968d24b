//! Renderer benchmarks: back-sampling illumination, every viewing mode (`viewing/<mode>/<n>`,
//! the same model and view, throughput in rays), and an
//! end-to-end render, on a synthetic blobby volume (short runs: `sample_size(10)`, ~2 s).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::DVec3;
use sfpview::illumination::{IllumMethod, IllumOptions};
use sfpview::render::{Counters, Model, Renderer};
use sfpview::scene::{Absorb, Camera, ChannelStyle, Light, MaterialStyle, Scene};
use sfpview::viewing::Interp;
use sfpview::volume::{Channel, ChannelData, ChannelKind, SourceInfo, Volume};
use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

/// An `n³` volume of a few Gaussian blobs.
fn blobby(n: usize) -> Volume {
    let blobs = [
        ([0.3, 0.4, 0.5], 0.15),
        ([0.7, 0.6, 0.4], 0.1),
        ([0.5, 0.3, 0.7], 0.12),
    ];
    let mut data = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = [i, j, k].map(|x| x as f64 / n as f64);
                let v: f64 = blobs
                    .iter()
                    .map(|(c, r)| {
                        let d2: f64 = (0..3).map(|a| (p[a] - c[a]).powi(2)).sum();
                        (-d2 / (2.0 * r * r)).exp()
                    })
                    .sum();
                data.push(v as f32);
            }
        }
    }
    Volume {
        dims: [n; 3],
        voxel_size_um: Some([1.0; 3]),
        channels: vec![Channel {
            name: None,
            kind: ChannelKind::Grey,
            data: ChannelData::F32(data),
        }],
        source: SourceInfo::generated(),
    }
}

fn scene(size_px: u32) -> Scene {
    Scene {
        channels: vec![ChannelStyle {
            window: [0.0, 1.0],
            material: MaterialStyle {
                color: [1.0, 0.6, 0.2],
                scatter: 0.5,
                absorb_ex: Absorb::Scalar(0.2),
                absorb_em: Absorb::Scalar(0.2),
                visible: true,
            },
        }],
        labels: None,
        light: Light {
            direction: DVec3::new(0.3, 0.5, 1.0).normalize_or_zero(),
            intensity: 1.0,
        },
        camera: Camera {
            yaw_deg: 30.0,
            pitch_deg: -20.0,
            width: size_px,
            height: size_px,
            ..Camera::default()
        },
        exposure: 1.0,
        background: [0.0; 3],
        table: None,
        probe: None,
    }
}

fn model(vol: &Volume, sc: &Scene, method: IllumMethod) -> Model {
    let options = IllumOptions {
        method,
        ..IllumOptions::default()
    };
    match Model::new(
        Arc::new(vol.clone()),
        sc.clone(),
        options,
        Arc::new(Counters::default()),
    ) {
        Ok(m) => m,
        Err(e) => panic!("bench model: {e}"),
    }
}

fn benches(c: &mut Criterion) {
    let n = 32;
    let vol = blobby(n);
    let sc = scene(128);

    let mut g = c.benchmark_group("illumination");
    g.sample_size(10).measurement_time(Duration::from_secs(2));
    g.throughput(Throughput::Elements((n * n * n) as u64));
    // The model build with each light: the ratio template / back is the paper's claim.
    for (name, method) in [
        ("back", IllumMethod::Back),
        ("template", IllumMethod::Template),
        ("layer", IllumMethod::Layer),
        ("none", IllumMethod::None),
    ] {
        g.bench_function(format!("{name}/{n}"), |b| {
            b.iter(|| black_box(model(&vol, &sc, method)));
        });
    }
    g.finish();

    let lit = Arc::new(model(&vol, &sc, IllumMethod::Back));
    let mut g = c.benchmark_group("viewing");
    g.sample_size(10).measurement_time(Duration::from_secs(2));
    g.throughput(Throughput::Elements(128 * 128));
    for interp in Interp::ALL {
        let r = match Renderer::new(Arc::clone(&lit), &sc.camera, interp) {
            Ok(r) => r,
            Err(e) => panic!("bench renderer: {e}"),
        };
        g.bench_function(format!("{}/{n}", interp.name()), |b| {
            b.iter(|| black_box(r.render_image()));
        });
    }
    g.finish();

    let mut g = c.benchmark_group("render");
    g.sample_size(10).measurement_time(Duration::from_secs(2));
    for (name, method, interp) in [
        ("trilinear_none", IllumMethod::None, Interp::Trilinear),
        ("bilinear_template", IllumMethod::Template, Interp::Bilinear),
    ] {
        g.bench_function(format!("render_full__{name}/{n}"), |b| {
            b.iter(|| {
                let m = Arc::new(model(&vol, &sc, method));
                match Renderer::new(m, &sc.camera, interp) {
                    Ok(r) => black_box(r.render_image()),
                    Err(e) => panic!("bench renderer: {e}"),
                }
            });
        });
    }
    g.finish();
}

criterion_group!(render_benches, benches);
criterion_main!(render_benches);
