//! The default scatter and absorption of each material, from the data: how thick a
//! channel's densest structures are along the view, and how much of it lies in front of the
//! other channels' signal.
//!
//! A grey channel's densest column (its density summed along `z`, the default view and
//! nearly the default light) gets optical depth [`DENSE_OPTICAL_DEPTH`], unless that would
//! hide another channel: on average over another channel's signal, the channel may put at
//! most [`OVERLAP_OPTICAL_DEPTH`] in front of it. A widefield channel around a confocal
//! one (the same nucleus, blurred) is then nearly transparent and glows around it; channels
//! that do not overlap (spots of two colours, a vessel and fibres) keep the full depth, with
//! its shading and shadows. Its scatter makes that densest column, lit from the front,
//! reach radiance 1, so no column seen along the default view in front light clips. A label is a solid object: each gets the same optical
//! depth across its own size, so small and large labels look equally opaque and bright.

use crate::volume::Volume;
use rayon::prelude::*;

/// Optical depth of a grey channel's densest column: translucent (`e^{−1}` ≈ 37 % of the
/// light passes it), so a structure's inner texture shows (chromatin in a nucleus) also when
/// it is turned and seen through longer paths, while it still casts a clear shadow.
pub const DENSE_OPTICAL_DEPTH: f64 = 1.0;

/// Optical depth across a label: a label is a solid object with no inner texture to show,
/// so it is nearly opaque (`e^{−2}` ≈ 14 % of the light passes), shaded like a surface.
pub const LABEL_OPTICAL_DEPTH: f64 = 2.0;

/// The most optical depth a grey channel may put, on average, in front of another channel's
/// signal along the default view: at least `e^{−0.2}` ≈ 82 % of that signal's light passes.
pub const OVERLAP_OPTICAL_DEPTH: f64 = 0.2;

/// A material's scatter and absorption per unit density, without its colour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Optics {
    /// `η` (1/µm).
    pub scatter: f64,
    /// `α^ex = α^em` (1/µm per unit density), the same for every material's light (a scalar
    /// in the scene, so the materials share one light field).
    pub absorb: f64,
}

impl Optics {
    /// The optics that give a uniform column of optical depth `tau` and length `column_um`,
    /// lit from the front, radiance 1: a uniform column of density 1 and length `d` lit
    /// along the view shows `η/(2α) · (1 − e^{−2αd})` (emission `η·e^{−αs}` at depth `s`,
    /// seen through `e^{−αs}`); with `α = τ/d` that is 1 when `η = 2α / (1 − e^{−2τ})`
    /// (`→ 1/d` as `τ → 0`).
    pub fn for_column(tau: f64, column_um: f64) -> Self {
        let absorb = tau / column_um;
        let lit = -(-2.0 * tau).exp_m1();
        Self {
            scatter: 2.0 * absorb / lit,
            absorb,
        }
    }
}

/// What the optics of a grey channel are computed from.
#[derive(Clone, Debug, PartialEq)]
pub struct DensityStats {
    /// The largest of the columns `∫ρ dz` (µm) over the `x, y` grid (the density is clipped
    /// to 1 by the window, so one hot voxel adds at most one voxel's depth); 0 for a channel
    /// without density.
    pub dense_column_um: f64,
    /// `front_um[b]`: the mean over channel `b`'s density of this channel's column in front
    /// of it (µm: `Σ_x ρ_b(x) · ∫_0^{z(x)} ρ(x, y, z′) dz′ / Σ_x ρ_b(x)`, the viewer at `z = 0`
    /// and the voxel's own half counted); 0 where `b` has no density. Its own entry is the
    /// channel's self-overlap, which no rule reads.
    pub front_um: Vec<f64>,
}

/// One image row's part of [`density_stats`]: per channel its columns (channel `c`'s at
/// `c·nx …`), the sums of
/// `ρ_b · front_a` (`[a][b]`) and of `ρ_b`.
struct RowStats {
    columns: Vec<f64>,
    front: Vec<Vec<f64>>,
    mass: Vec<f64>,
}

/// The density statistics of channels `channels` of `volume`, each read through its window
/// of `windows` (SPEC §2: `ρ = clamp((v − lo)/(hi − lo), 0, 1)`, NaN as `lo`), in one
/// parallel pass over the image rows.
pub fn density_stats(
    volume: &Volume,
    channels: &[usize],
    windows: &[[f64; 2]],
) -> Vec<DensityStats> {
    let [nx, ny, nz] = volume.dims;
    let n = channels.len().min(windows.len());
    let dz_um = volume.spacing_um()[2];
    // One voxel `i` of the row with some density into the sums, in `z` order (per channel
    // `c` its row of densities, and of columns so far, at `c·nx …`).
    let add_voxel =
        |i: usize, rho: &[f64], prefix: &mut [f64], front: &mut [Vec<f64>], mass: &mut [f64]| {
            for (a, front_a) in front.iter_mut().enumerate() {
                let in_front = prefix[a * nx + i] + 0.5 * rho[a * nx + i] * dz_um;
                for (b, f) in front_a.iter_mut().enumerate() {
                    *f += rho[b * nx + i] * in_front;
                }
            }
            for (c, m) in mass.iter_mut().enumerate() {
                let r = rho[c * nx + i];
                *m += r;
                prefix[c * nx + i] += r * dz_um;
            }
        };
    let row = |j: usize| -> RowStats {
        let mut rho = vec![0.0; n * nx];
        let mut prefix = vec![0.0; n * nx];
        let mut held = vec![0u64; nx.div_ceil(64)];
        let mut front = vec![vec![0.0; n]; n];
        let mut mass = vec![0.0; n];
        for k in 0..nz {
            let start = volume.index(0, j, k);
            for (c, (&channel, &[lo, hi])) in channels.iter().zip(windows).enumerate() {
                let scale = if hi > lo { 1.0 / (hi - lo) } else { 0.0 };
                if let Some(ch) = volume.channels.get(channel) {
                    ch.data
                        .window_into(start, lo, scale, &mut rho[c * nx..(c + 1) * nx]);
                }
            }
            // Nothing to add where no channel has density (most of a sparse stack): the
            // voxels with some, 64 a word, visited in order.
            for (w, held) in held.iter_mut().enumerate() {
                *held = 0;
                for c in 0..n {
                    let part = &rho[c * nx + 64 * w..c * nx + (64 * w + 64).min(nx)];
                    for (b, &r) in part.iter().enumerate() {
                        *held |= u64::from(r != 0.0) << b;
                    }
                }
            }
            for (w, &word) in held.iter().enumerate() {
                let mut bits = word;
                while bits != 0 {
                    let i = 64 * w + bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    add_voxel(i, &rho, &mut prefix, &mut front, &mut mass);
                }
            }
        }
        RowStats {
            columns: prefix,
            front,
            mass,
        }
    };
    let rows: Vec<RowStats> = (0..ny).into_par_iter().map(row).collect();
    (0..n)
        .map(|a| {
            let dense_column_um = rows
                .iter()
                .flat_map(|r| r.columns[a * nx..(a + 1) * nx].iter().copied())
                .fold(0.0, f64::max);
            let front_um = (0..n)
                .map(|b| {
                    let mass: f64 = rows.iter().map(|r| r.mass[b]).sum();
                    let front: f64 = rows.iter().map(|r| r.front[a][b]).sum();
                    if mass > 0.0 { front / mass } else { 0.0 }
                })
                .collect();
            DensityStats {
                dense_column_um,
                front_um,
            }
        })
        .collect()
}

/// The default optics of grey channels with statistics `stats`: channel `a` gets
/// `α_a = min(τ / C_a, τ_o / max_{b≠a} F_ab)` with `τ` = [`DENSE_OPTICAL_DEPTH`], `C_a` its
/// dense column, `τ_o` = [`OVERLAP_OPTICAL_DEPTH`] and `F_ab` its column in front of `b`'s
/// signal, `b` over the channels `shown` (a hidden channel's signal is not hidden by
/// anything), then [`Optics::for_column`] of the optical depth `α_a · C_a` its densest
/// column gets. A channel without density (all of it below its window) gets `fallback`.
pub fn grey_optics(stats: &[DensityStats], shown: &[bool], fallback: Optics) -> Vec<Optics> {
    stats
        .iter()
        .enumerate()
        .map(|(a, s)| {
            if s.dense_column_um <= 0.0 {
                return fallback;
            }
            let overlap_um = s
                .front_um
                .iter()
                .enumerate()
                .filter(|&(b, _)| b != a && shown.get(b).copied().unwrap_or(true))
                .map(|(_, &f)| f)
                .fold(0.0, f64::max);
            let mut absorb = DENSE_OPTICAL_DEPTH / s.dense_column_um;
            if overlap_um > 0.0 {
                absorb = absorb.min(OVERLAP_OPTICAL_DEPTH / overlap_um);
            }
            Optics::for_column(absorb * s.dense_column_um, s.dense_column_um)
        })
        .collect()
}

/// The default optics of a label of `voxels` voxels of `voxel_volume_um3` each: optical depth
/// [`LABEL_OPTICAL_DEPTH`] across the diameter of the sphere of its volume,
/// `d = (6·V/π)^{1/3}`, so a small label is as opaque as a large one, and scatter `η = 2α`:
/// lit along the view, a label of any thickness shows at most `η/(2α)` = 1 (through its
/// diameter `1 − e^{−4}` ≈ 0.98), so its colour shows at full strength without the whole
/// label clipping to a flat patch.
pub fn label_optics(voxels: u64, voxel_volume_um3: f64) -> Optics {
    let volume_um3 = voxels.max(1) as f64 * voxel_volume_um3;
    let diameter_um = (6.0 * volume_um3 / std::f64::consts::PI).cbrt();
    let absorb = LABEL_OPTICAL_DEPTH / diameter_um;
    Optics {
        scatter: 2.0 * absorb,
        absorb,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::{Channel, ChannelData, ChannelKind, SourceInfo};

    fn volume(dims: [usize; 3], data: Vec<u16>, spacing: [f64; 3]) -> Volume {
        Volume {
            dims,
            voxel_size_um: Some(spacing),
            channels: vec![Channel {
                name: None,
                kind: ChannelKind::Grey,
                data: ChannelData::U16(data),
            }],
            source: SourceInfo::generated(),
        }
    }

    #[test]
    fn a_uniform_column_lit_from_the_front_reaches_one() {
        for (tau, d) in [(2.0, 5.0), (1.0, 4.0), (0.3, 17.0), (1e-9, 2.0)] {
            let o = Optics::for_column(tau, d);
            let alpha_d = o.absorb * d;
            let radiance = if alpha_d > 1e-6 {
                o.scatter / (2.0 * o.absorb) * -(-2.0 * alpha_d).exp_m1()
            } else {
                o.scatter * d
            };
            assert!((radiance - 1.0).abs() < 1e-6, "τ {tau}: {radiance}");
        }
    }

    /// [`density_stats`] written out voxel by voxel in the order it sums them (rows `j`,
    /// then `z`, then `x`, every voxel visited), one channel's window `[0, 1000]`; indexed as
    /// the module's formula reads.
    #[expect(
        clippy::needless_range_loop,
        reason = "the sums as the formula reads them"
    )]
    fn stats_voxel_by_voxel(v: &Volume) -> Vec<DensityStats> {
        let [nx, ny, nz] = v.dims;
        let n = v.channels.len();
        let dz = v.spacing_um()[2];
        let rho = |c: usize, i: usize, j: usize, k: usize| {
            let mut r = 0.0;
            v.channels[c]
                .data
                .for_each_f64_in(v.index(i, j, k)..v.index(i, j, k) + 1, |_, x| {
                    r = ((x - 0.0) * (1.0 / 1000.0)).clamp(0.0, 1.0);
                });
            r
        };
        let mut columns = vec![vec![0.0f64; nx * ny]; n];
        let mut front = vec![vec![0.0; n]; n];
        let mut mass = vec![0.0; n];
        let mut rows = Vec::new();
        for j in 0..ny {
            let (mut f, mut m) = (vec![vec![0.0; n]; n], vec![0.0; n]);
            let mut prefix = vec![vec![0.0; nx]; n];
            for k in 0..nz {
                for i in 0..nx {
                    for a in 0..n {
                        let in_front = prefix[a][i] + 0.5 * rho(a, i, j, k) * dz;
                        for b in 0..n {
                            f[a][b] += rho(b, i, j, k) * in_front;
                        }
                    }
                    for c in 0..n {
                        m[c] += rho(c, i, j, k);
                        prefix[c][i] += rho(c, i, j, k) * dz;
                    }
                }
            }
            for c in 0..n {
                columns[c][j * nx..(j + 1) * nx].copy_from_slice(&prefix[c]);
            }
            rows.push((f, m));
        }
        for (f, m) in &rows {
            for a in 0..n {
                mass[a] += m[a];
                for b in 0..n {
                    front[a][b] += f[a][b];
                }
            }
        }
        (0..n)
            .map(|a| DensityStats {
                dense_column_um: columns[a].iter().copied().fold(0.0, f64::max),
                front_um: (0..n)
                    .map(|b| {
                        let m: f64 = rows.iter().map(|r| r.1[b]).sum();
                        let f: f64 = rows.iter().map(|r| r.0[a][b]).sum();
                        if m > 0.0 { f / m } else { 0.0 }
                    })
                    .collect(),
            })
            .collect()
    }

    #[test]
    fn the_voxels_with_density_are_summed_as_every_voxel_in_order_would_be() {
        // Rows of 150 voxels (two whole words and a part), sparse densities in three
        // channels that overlap in places: the word-at-a-time visit of the voxels with some
        // density gives the very sums of visiting every voxel.
        let dims = [150, 3, 5];
        let len = 150 * 3 * 5;
        let channel = |seed: usize| -> Channel {
            let data = (0..len)
                .map(|i| {
                    let h = (i * 2654435761 + seed * 40503) % 1009;
                    if h < 200 { (h * 7 % 1400) as u16 } else { 0 }
                })
                .collect();
            Channel {
                name: None,
                kind: ChannelKind::Grey,
                data: ChannelData::U16(data),
            }
        };
        let mut v = volume(dims, vec![0; len], [0.3, 0.3, 1.7]);
        v.channels = vec![channel(1), channel(2), channel(3)];
        let windows = [[0.0, 1000.0]; 3];
        let fast = density_stats(&v, &[0, 1, 2], &windows);
        assert_eq!(fast, stats_voxel_by_voxel(&v));
        assert!(fast.iter().all(|s| s.dense_column_um > 0.0), "{fast:?}");
    }

    #[test]
    fn the_columns_are_the_depth_and_the_front_is_what_lies_before() {
        // 10 × 10 × 8 voxels of 0.5 × 0.5 × 2 µm. Channel 0: a block of 4 × 5 × 3 voxels
        // (z 2..5) at density 1; channel 1: one voxel behind it (z 6) at density 1.
        let mut block = vec![0_u16; 800];
        for k in 2..5 {
            for j in 3..8 {
                for i in 1..5 {
                    block[(k * 10 + j) * 10 + i] = 100;
                }
            }
        }
        let mut behind = vec![0_u16; 800];
        behind[(6 * 10 + 4) * 10 + 2] = 100;
        let mut v = volume([10, 10, 8], block, [0.5, 0.5, 2.0]);
        v.channels.push(Channel {
            name: None,
            kind: ChannelKind::Grey,
            data: ChannelData::U16(behind),
        });
        let s = density_stats(&v, &[0, 1], &[[0.0, 100.0], [0.0, 100.0]]);
        // 20 of the 100 columns hold 3 voxels of 2 µm: the densest is 6 µm.
        assert!((s[0].dense_column_um - 6.0).abs() < 1e-12, "{s:?}");
        // The block's whole column (6 µm) lies in front of the voxel behind it; nothing of
        // channel 1 lies in front of the block.
        assert!((s[0].front_um[1] - 6.0).abs() < 1e-12, "{s:?}");
        assert_eq!(s[1].front_um[0], 0.0);
        // The block's own front: over its three layers 1, 3 and 5 µm, mean 3 µm.
        assert!((s[0].front_um[0] - 3.0).abs() < 1e-12, "{s:?}");
        // Half density: half the column.
        let half = density_stats(&v, &[0], &[[0.0, 200.0]]);
        assert!((half[0].dense_column_um - 3.0).abs() < 1e-12);
    }

    #[test]
    fn one_voxel_of_two_thousand_columns_is_the_densest_and_nan_is_empty() {
        let mut data = vec![0_f32; 2000];
        data[777] = 50.0;
        data[10] = f32::NAN;
        let v = Volume {
            dims: [50, 40, 1],
            voxel_size_um: Some([1.0, 1.0, 3.0]),
            channels: vec![Channel {
                name: None,
                kind: ChannelKind::Grey,
                data: ChannelData::F32(data),
            }],
            source: SourceInfo::generated(),
        };
        let s = density_stats(&v, &[0], &[[0.0, 100.0]]);
        assert!((s[0].dense_column_um - 1.5).abs() < 1e-12, "{s:?}");
        let empty = density_stats(&v, &[0], &[[60.0, 100.0]]);
        assert_eq!(empty[0].dense_column_um, 0.0);
    }

    #[test]
    fn a_channel_in_front_of_another_is_made_transparent() {
        let stats = |dense_column_um: f64, front_um: Vec<f64>| DensityStats {
            dense_column_um,
            front_um,
        };
        let fallback = Optics {
            scatter: 0.2,
            absorb: 0.1,
        };
        // Channel 0 (4 µm dense) lies 1 µm in front of channel 1's signal on average:
        // depth 1 would put 0.25 there, so it gets 0.2 / 1 µm. Channel 1 lies 0.05 µm in
        // front of channel 0's: 1 / 16 µm puts only 0.003 there, it keeps depth 1.
        let tau = DENSE_OPTICAL_DEPTH;
        assert_eq!(tau, 1.0);
        let three = [
            stats(4.0, vec![2.0, 1.0, 0.0]),
            stats(16.0, vec![0.05, 8.0, 0.0]),
            stats(0.0, vec![0.0; 3]),
        ];
        let o = grey_optics(&three, &[true; 3], fallback);
        assert!((o[0].absorb - 0.2).abs() < 1e-12, "{o:?}");
        assert!((o[1].absorb * 16.0 - tau).abs() < 1e-12, "{o:?}");
        assert_eq!(o[2], fallback);
        // With channel 1 hidden, nothing of what is shown lies behind channel 0.
        let o = grey_optics(&three, &[true, false, true], fallback);
        assert!((o[0].absorb * 4.0 - tau).abs() < 1e-12, "{o:?}");
        // Its own front (self-shadowing) sets no limit.
        let alone = grey_optics(&[stats(16.0, vec![8.0])], &[true], fallback);
        assert!((alone[0].absorb * 16.0 - tau).abs() < 1e-12);
    }

    #[test]
    fn labels_of_any_size_get_the_same_depth_across() {
        for voxels in [1_u64, 30, 5000] {
            let o = label_optics(voxels, 0.5);
            let d = (6.0 * voxels as f64 * 0.5 / std::f64::consts::PI).cbrt();
            assert!((o.absorb * d - LABEL_OPTICAL_DEPTH).abs() < 1e-12);
            // Front-lit through its diameter: 1 − e⁻⁴ ≈ 0.98, below 1.
            let centre = o.scatter / (2.0 * o.absorb) * -(-2.0 * o.absorb * d).exp_m1();
            assert!((0.95..1.0).contains(&centre), "{centre}");
        }
    }
}
