//! Speed of what every start of the program pays: building the bundled sample, the
//! default windows (two histogram passes per channel), and reading a scene file (SPEC §7's
//! example on the sample; a file of 500 label materials).

use criterion::{Criterion, criterion_group, criterion_main};
use sfpview::scene::json;
use sfpview::scene::window::default_window;
use sfpview::volume::ChannelData;
use std::hint::black_box;
use std::time::Duration;

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("scene");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(2));
    group.bench_function("sample/bundled", |b| b.iter(sfpview::sample::bundled));

    // 16 M voxels of uint16 and of float32 (a 512×512×64 stack).
    let n: u32 = 512 * 512 * 64;
    let u16s: Vec<u16> = (0..n)
        .map(|i| (100 + (i.wrapping_mul(2_654_435_761) >> 22)) as u16)
        .collect();
    let f32s: Vec<f32> = u16s.iter().map(|&v| f32::from(v) * 0.37).collect();
    let (u16s, f32s) = (ChannelData::U16(u16s), ChannelData::F32(f32s));
    group.bench_function("window/u16/16M", |b| {
        b.iter(|| default_window(black_box(&u16s)))
    });
    group.bench_function("window/f32/16M", |b| {
        b.iter(|| default_window(black_box(&f32s)))
    });

    // Scene files: every key given (no histogram), and a long list of label materials.
    let sample = &sfpview::sample::bundled();
    let spec_example = SPEC_EXAMPLE;
    group.bench_function("parse/spec_example", |b| {
        b.iter(|| json::parse(black_box(spec_example), sample))
    });
    let materials: Vec<String> = (1..=500)
        .map(|v| {
            format!(
                r#""{v}": {{"color": [0.5, 0.25, 1], "scatter": 1.5, "absorb_ex": 0.1, "absorb_em": 0.2, "visible": true}}"#
            )
        })
        .collect();
    let labels = format!(
        r#"{{"channels": [{{"window": [100, 3000]}}], "labels": {{"channel": 1, "materials": {{{}}}}}}}"#,
        materials.join(", ")
    );
    group.bench_function("parse/labels/500", |b| {
        b.iter(|| json::parse(black_box(&labels), sample))
    });
    group.finish();
}

/// SPEC §7's example scene (channel 1 of the sample is uint16, so it can be the labels).
const SPEC_EXAMPLE: &str = r#"{
  "channels": [
    {"window": [100, 3000], "color": [1, 0.2, 0.1], "scatter": 0.5,
     "absorb_ex": 0.05, "absorb_em": 0.05, "visible": true}
  ],
  "labels": {"channel": 1, "materials": {"1": {"color": [0,1,0], "scatter": 1, "absorb_ex": 0.1, "absorb_em": 0.1}}},
  "light": {"direction": [0.3, 0.5, 1.0], "intensity": 1.0},
  "camera": {"yaw": 0, "pitch": 0, "zoom": 1, "pan_x": 0, "pan_y": 0, "width": 512, "height": 512},
  "exposure": 1.0,
  "background": [0, 0, 0],
  "table": {"gap": 2.0, "extent": 1.5, "albedo": [0.8, 0.8, 0.8], "mirror": 0.0},
  "probe": {"a": [10, 10, 5], "b": [40, 30, 12], "radius": 0.5, "color": [1, 1, 1],
            "scatter": 1.0, "absorb_ex": 0.1, "absorb_em": 0.1}
}"#;

criterion_group!(benches, bench);
criterion_main!(benches);
