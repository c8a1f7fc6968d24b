//! Speed of what every start of the program pays: building the bundled sample, and the
//! default windows (two histogram passes per channel).

use criterion::{Criterion, criterion_group, criterion_main};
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
    let n = 512 * 512 * 64;
    let u16s: Vec<u16> = (0..n as u32)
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
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
