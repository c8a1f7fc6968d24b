//! The bundled sample (issue 2 item 7): deterministic, with the geometry `sample::truth` says.

use sfpview::sample::{self, SampleTruth};
use sfpview::volume::{ChannelData, Volume};
use std::sync::OnceLock;

/// The sample, built once for all tests of this binary.
pub fn bundled() -> &'static Volume {
    static SAMPLE: OnceLock<Volume> = OnceLock::new();
    SAMPLE.get_or_init(sample::bundled)
}

fn u16_data(volume: &Volume, c: usize) -> &[u16] {
    match &volume.channels[c].data {
        ChannelData::U16(v) => v,
        other => panic!("channel {c} is {:?}, not uint16", other.sample_type()),
    }
}

/// Raw value of the voxel nearest to `p_um`, if inside.
fn voxel_at(volume: &Volume, c: usize, p_um: [f64; 3]) -> Option<u16> {
    let s = volume.spacing_um();
    let mut ijk = [0; 3];
    for a in 0..3 {
        let i = (p_um[a] / s[a]).floor();
        if i < 0.0 || i >= volume.dims[a] as f64 {
            return None;
        }
        ijk[a] = i as usize;
    }
    Some(u16_data(volume, c)[volume.index(ijk[0], ijk[1], ijk[2])])
}

fn centre(volume: &Volume, i: usize, j: usize, k: usize) -> [f64; 3] {
    let s = volume.spacing_um();
    [
        (i as f64 + 0.5) * s[0],
        (j as f64 + 0.5) * s[1],
        (k as f64 + 0.5) * s[2],
    ]
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// FNV-1a over both channels' little-endian samples.
fn checksum(volume: &Volume) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for c in 0..volume.channels.len() {
        for v in u16_data(volume, c) {
            for byte in v.to_le_bytes() {
                h ^= u64::from(byte);
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        }
    }
    h
}

#[test]
fn sample_has_the_papers_dims_and_voxel_size() {
    let v = bundled();
    assert_eq!(v.dims, [167, 153, 33]);
    assert_eq!(v.voxel_size_um, Some([0.16, 0.16, 0.2]));
    assert_eq!(v.channels.len(), 2);
    assert_eq!(v.channels[0].name.as_deref(), Some("vessel"));
    assert_eq!(v.channels[1].name.as_deref(), Some("nerve"));
    assert_eq!(v.sample_type().name(), "uint16");
    for c in 0..2 {
        assert_eq!(u16_data(v, c).len(), 167 * 153 * 33);
    }
    let t = sample::truth();
    assert_eq!(t.dims, v.dims);
    assert_eq!(Some(t.voxel_size_um), v.voxel_size_um);
}

#[test]
fn sample_is_deterministic() {
    let again = sample::bundled();
    let first = bundled();
    for c in 0..2 {
        assert!(
            u16_data(first, c) == u16_data(&again, c),
            "channel {c} differs between calls"
        );
    }
    // The same on every machine and build: a fixed checksum.
    let sum = checksum(first);
    println!("sample checksum {sum:#018x}");
    assert_eq!(
        sum, SAMPLE_CHECKSUM,
        "the bundled sample changed (checksum {sum:#018x})"
    );
}

/// FNV-1a of the bundled sample's samples. Change it only with a deliberate change of the
/// sample (and say so in the commit).
const SAMPLE_CHECKSUM: u64 = 0x6b0e_b3a7_01dd_30f1;

/// Voxel centres with their distance to the vessel axis and, for a sparse subset of the
/// voxels away from the vessel (every third in x and y), to the nearest fibre.
fn classified(volume: &Volume, truth: &SampleTruth) -> Vec<([usize; 3], f64, f64)> {
    let [nx, ny, nz] = volume.dims;
    let mut out = Vec::with_capacity(nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let p = centre(volume, i, j, k);
                let d_vessel = truth.distance_to_vessel_axis_um(p);
                let far = d_vessel > truth.vessel_radius_um + 1.5 && i % 3 == 0 && j % 3 == 0;
                let d_fibre = if far {
                    truth.nearest_fibre_um(p).map_or(f64::INFINITY, |f| f.1)
                } else {
                    0.0
                };
                out.push(([i, j, k], d_vessel, d_fibre));
            }
        }
    }
    out
}

#[test]
fn vessel_wall_is_bright_lumen_darker_background_noisy() {
    let v = bundled();
    let t = sample::truth();
    let r = t.vessel_radius_um;
    let vessel = u16_data(v, 0);
    let (mut wall, mut lumen, mut background) = (Vec::new(), Vec::new(), Vec::new());
    for ([i, j, k], d_vessel, d_fibre) in classified(v, &t) {
        let value = f64::from(vessel[v.index(i, j, k)]);
        if (d_vessel - r).abs() < 0.08 {
            wall.push(value);
        } else if d_vessel < 0.6 * r {
            lumen.push(value);
        } else if d_vessel > r + 1.5 && d_fibre > 1.5 {
            background.push(value);
        }
    }
    let (wall, lumen, bg) = (mean(&wall), mean(&lumen), mean(&background));
    let bg_var = background.iter().map(|x| (x - bg).powi(2)).sum::<f64>() / background.len() as f64;
    println!(
        "wall {wall:.1} lumen {lumen:.1} background {bg:.2} ± {:.2}",
        bg_var.sqrt()
    );
    assert!(wall > 3.0 * lumen, "wall {wall} vs lumen {lumen}");
    assert!(
        lumen > bg + 50.0,
        "lumen {lumen} should be above background {bg}"
    );
    assert!(
        (bg - t.background_level).abs() < 2.0,
        "background {bg} vs {}",
        t.background_level
    );
    // Poisson noise: variance gain² · λ = 16 · 3 counts².
    let expected_var = sample::GAIN * sample::GAIN * sample::BACKGROUND_PHOTONS;
    assert!(
        (bg_var / expected_var - 1.0).abs() < 0.15,
        "background variance {bg_var}"
    );
}

#[test]
fn fibres_are_where_the_truth_says_and_clear_of_the_vessel() {
    let v = bundled();
    let t = sample::truth();
    assert_eq!(t.fibres_um.len(), 5);
    let bg = t.background_level;
    for (f, line) in t.fibres_um.iter().enumerate() {
        // No fibre touches the vessel wall.
        for p in line {
            let d = t.distance_to_vessel_axis_um(*p);
            assert!(
                (d - t.vessel_radius_um).abs() > t.vessel_radius_um * 0.2,
                "fibre {f} runs into the vessel wall at {p:?}"
            );
        }
        // Bright along its centre-line in the nerve channel, dim in the vessel channel
        // where it is away from the vessel.
        let on: Vec<f64> = line
            .iter()
            .filter_map(|p| voxel_at(v, 1, *p))
            .map(f64::from)
            .collect();
        assert!(on.len() > 20, "fibre {f} is mostly outside the box");
        let on = mean(&on);
        // 1 µm to the side (in the xy-plane) of each point: background.
        let off: Vec<f64> = line
            .iter()
            .map(|p| [p[0] + 0.7, p[1] - 0.7, p[2]])
            .filter(|p| t.nearest_fibre_um(*p).is_some_and(|n| n.1 > 0.8))
            .filter_map(|p| voxel_at(v, 1, p))
            .map(f64::from)
            .collect();
        let off = mean(&off);
        println!("fibre {f}: on {on:.1}, beside {off:.1}");
        assert!(on > bg + 400.0, "fibre {f}: centre-line mean {on}");
        assert!(off < bg + 30.0, "fibre {f}: beside it {off}");
    }
    // Some fibres pass over (smaller z) and under the vessel: the vessel channel stays dim on
    // the fibres but the nerve channel is bright right above the vessel's top.
    let top_of_vessel = |x: f64| {
        let a = t.vessel_axis_um[0];
        let d = t.vessel_direction();
        let s = (x - a[0]) / d[0];
        [a[0] + s * d[0], a[1] + s * d[1], a[2] + s * d[2]]
    };
    let crossing = t.fibres_um[0]
        .iter()
        .min_by(|p, q| {
            t.distance_to_vessel_axis_um(**p)
                .total_cmp(&t.distance_to_vessel_axis_um(**q))
        })
        .copied()
        .unwrap();
    assert!(crossing[2] < top_of_vessel(crossing[0])[2] - t.vessel_radius_um);
}
