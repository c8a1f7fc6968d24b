//! Illumination: template rays (entry/exit by strips, hit density, light reduce, selective
//! re-illumination) and layer interpolation against closed forms and exact back sampling.
// See: issue 3 (illumination), issue 4 (selective re-illumination for the local update).

mod reference;

use glam::DVec3;
use reference::back_sample_sigma;
use sfpview::illumination::lattice::{IndexBox, LightLattice, SigmaGrid};
use sfpview::illumination::layer::layer_illuminate;
use sfpview::illumination::template::{
    EntryExit, LayerSampling, TemplateIlluminator, TemplatePath,
};
use sfpview::render::Counters;

/// A small deterministic generator (splitmix64).
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A smooth random σ field: a sum of Gaussian blobs of width ~n/5, scaled so its largest value
/// is `max_sigma` 1/µm.
fn smooth_sigma(dims: [usize; 3], seed: u64, max_sigma: f64) -> Vec<f32> {
    let mut rng = Rng(seed);
    let blobs: Vec<([f64; 3], f64, f64)> = (0..6)
        .map(|_| {
            let c = dims.map(|n| rng.unit() * n as f64);
            let w = (0.12 + 0.12 * rng.unit()) * dims[0].max(dims[1]).max(dims[2]) as f64;
            (c, w, 0.3 + rng.unit())
        })
        .collect();
    let n: usize = dims.iter().product();
    let mut out: Vec<f64> = (0..n)
        .map(|idx| {
            let p = [idx % dims[0], (idx / dims[0]) % dims[1], idx / (dims[0] * dims[1])];
            blobs
                .iter()
                .map(|(c, w, a)| {
                    let d2: f64 = (0..3).map(|k| (p[k] as f64 - c[k]).powi(2)).sum();
                    a * (-d2 / (2.0 * w * w)).exp()
                })
                .sum()
        })
        .collect();
    let max = out.iter().cloned().fold(0.0, f64::max);
    for x in &mut out {
        *x *= max_sigma / max;
    }
    out.into_iter().map(|x| x as f32).collect()
}

/// The directions every geometric test runs: oblique ones of every sign, and the degenerate
/// ones (along an axis, a face diagonal, the body diagonal, nearly grazing a face, a near tie).
fn directions() -> Vec<DVec3> {
    vec![
        DVec3::new(0.3, 0.5, 1.0),
        DVec3::new(-0.7, 0.2, 0.4),
        DVec3::new(0.1, -0.9, -0.3),
        DVec3::new(-0.45, -0.5, -0.6),
        DVec3::new(0.0, 0.0, 1.0),
        DVec3::new(-1.0, 0.0, 0.0),
        DVec3::new(0.0, 1.0, 1.0),
        DVec3::new(1.0, 1.0, 1.0),
        DVec3::new(-1.0, 1.0, -1.0),
        DVec3::new(1.0, 1e-9, 0.0),
        DVec3::new(1.0, 1.0 - 1e-12, 0.25),
    ]
}

fn grid<'a>(dims: [usize; 3], spacing_um: [f64; 3], sigma: &'a [f32]) -> SigmaGrid<'a> {
    SigmaGrid::new(dims, spacing_um, sigma).unwrap()
}

fn coords(idx: usize, dims: [usize; 3]) -> [usize; 3] {
    [idx % dims[0], (idx / dims[0]) % dims[1], idx / (dims[0] * dims[1])]
}

/// Mean and max of |a − b| / l0 over lattice points where `keep` holds.
fn errors(a: &LightLattice, b: &LightLattice, l0: f32, keep: impl Fn([usize; 3]) -> bool) -> (f64, f64) {
    assert_eq!(a.dims, b.dims);
    let mut sum = 0.0;
    let mut max = 0.0f64;
    let mut count = 0usize;
    for (idx, (x, y)) in a.values.iter().zip(&b.values).enumerate() {
        if !keep(coords(idx, a.dims)) {
            continue;
        }
        let e = f64::from((x - y).abs() / l0);
        sum += e;
        max = max.max(e);
        count += 1;
    }
    (sum / count.max(1) as f64, max)
}

/// The depth along −ℓ from voxel centre `p` (index coords) to the box, and whether that back
/// ray leaves through the principal entry face at least `margin` voxels inside its edges.
fn depth_um(
    q: [f64; 3],
    dims: [usize; 3],
    s: [f64; 3],
    ell: DVec3,
    principal: usize,
    margin: f64,
) -> (f64, bool) {
    let ell = [ell.x, ell.y, ell.z];
    let p = [0, 1, 2].map(|a| (q[a] + 0.5) * s[a]);
    let mut best = f64::INFINITY;
    let mut axis = 3;
    for a in 0..3 {
        let d = if ell[a] > 0.0 {
            p[a] / ell[a]
        } else if ell[a] < 0.0 {
            (dims[a] as f64 * s[a] - p[a]) / -ell[a]
        } else {
            f64::INFINITY
        };
        if d < best {
            best = d;
            axis = a;
        }
    }
    let hit = [0, 1, 2].map(|a| p[a] - best * ell[a]);
    let inside = (0..3).filter(|&a| a != principal).all(|a| {
        hit[a] >= margin * s[a] && hit[a] <= (dims[a] as f64 - margin) * s[a]
    });
    (best, axis == principal && inside)
}

#[test]
fn uniform_slab_follows_beer_lambert() {
    let dims = [20, 18, 16];
    let spacing = [1.0, 0.8, 1.5];
    let sigma_per_um = 0.08f32;
    let sigma = vec![sigma_per_um; dims.iter().product()];
    let g = grid(dims, spacing, &sigma);
    let counters = Counters::default();
    let l0 = 2.0f32;
    for dir in directions() {
        let ell = dir.normalize();
        for (rho, sampling) in [
            (1, LayerSampling::Bilinear),
            (4, LayerSampling::Bilinear),
            (1, LayerSampling::TemplatePoint),
        ] {
            let ill = TemplateIlluminator::new(dims, spacing, dir, rho, 1)
                .unwrap()
                .with_sampling(sampling);
            let field = ill.illuminate(&g, l0, &counters);
            let layer = layer_illuminate(&g, dir, l0, &counters);
            let p_axis = ill.frame().principal_axis();
            let mut checked = 0;
            for (idx, (&l, &ll)) in field.values.iter().zip(&layer.values).enumerate() {
                assert!(l.is_finite() && (0.0..=l0).contains(&l), "{dir}: L = {l}");
                let q = coords(idx, dims).map(|x| x as f64);
                let (depth, from_face) = depth_um(q, dims, spacing, ell, p_axis, 5.0);
                let exact = l0 * (-f64::from(sigma_per_um) * depth).exp() as f32;
                // Template rays: every point, side faces included.
                let rel = ((l - exact) / exact).abs();
                assert!(
                    rel < 0.005,
                    "template {dir} rho {rho} {sampling:?} at {q:?}: {l} vs {exact}"
                );
                // Layer interpolation: away from the side faces (it clamps there).
                if from_face {
                    let rel = ((ll - exact) / exact).abs();
                    assert!(rel < 0.005, "layer {dir} at {q:?}: {ll} vs {exact}");
                    checked += 1;
                }
            }
            assert!(checked > 100, "{dir}: only {checked} points checked");
        }
        // A reduced lattice: exact at its points too (those inside the box).
        for reduce in [2, 3] {
            let ill = TemplateIlluminator::new(dims, spacing, dir, 2, reduce).unwrap();
            let field = ill.illuminate(&g, l0, &counters);
            for (idx, &l) in field.values.iter().enumerate() {
                let q = field.index_coords_of(coords(idx, field.dims));
                if (0..3).any(|a| q[a] > dims[a] as f64 - 0.5) {
                    continue;
                }
                let p_axis = ill.frame().principal_axis();
                let (depth, _) = depth_um(q, dims, spacing, ell, p_axis, 0.0);
                let exact = l0 * (-f64::from(sigma_per_um) * depth).exp() as f32;
                let rel = ((l - exact) / exact).abs();
                assert!(rel < 0.005, "reduce {reduce} {dir} at {q:?}: {l} vs {exact}");
            }
        }
    }
}

#[test]
fn template_matches_back_sampling_on_smooth_data() {
    // Stated error: against exact back sampling on a smooth random volume (σ up to 0.15/µm,
    // blobs 3–7 voxels wide, optical depth up to ~3), mean |ΔL| < 1 % of L0 and max < 5 % at
    // ρ = 1; mean < 0.3 % and max < 1.5 % at ρ = 4.
    let dims = [28, 24, 20];
    let spacing = [1.0, 1.0, 1.6];
    let sigma = smooth_sigma(dims, 7, 0.15);
    let g = grid(dims, spacing, &sigma);
    let counters = Counters::default();
    for dir in [
        DVec3::new(0.3, 0.5, 1.0),
        DVec3::new(-0.8, 0.3, -0.5),
        DVec3::new(1.0, 1.0, 1.0),
    ] {
        let exact = back_sample_sigma(&g, dir, 1.0, 1);
        for (rho, mean_max, max_max) in [(1, 0.01, 0.05), (4, 0.003, 0.015)] {
            let ill = TemplateIlluminator::new(dims, spacing, dir, rho, 1).unwrap();
            let field = ill.illuminate(&g, 1.0, &counters);
            let (mean, max) = errors(&field, &exact, 1.0, |_| true);
            println!("smooth {dir} rho {rho}: mean {mean:.5} max {max:.5}");
            assert!(
                mean < mean_max && max < max_max,
                "{dir} rho {rho}: mean {mean} max {max}"
            );
        }
    }
}

#[test]
fn light_reduce_error_is_small_on_smooth_data() {
    // A lattice R times coarser, sampled at every voxel centre inside the lattice's hull
    // (outside it `sample` clamps to the edge points, which a lit face makes visible), against
    // exact back sampling at the voxel centres. Typical confocal absorption (σ ≤ 0.05/µm).
    // Stated error: R = 2 mean < 0.75 % and max < 5 % of L0; R = 3 mean < 1.5 %, max < 8 %.
    let dims = [30, 26, 22];
    let spacing = [1.0, 1.0, 1.6];
    let sigma = smooth_sigma(dims, 11, 0.05);
    let g = grid(dims, spacing, &sigma);
    let counters = Counters::default();
    for dir in [DVec3::new(0.3, 0.5, 1.0), DVec3::new(-0.8, 0.3, -0.5)] {
        let exact = back_sample_sigma(&g, dir, 1.0, 1);
        for (reduce, mean_max, max_max) in [(2, 0.0075, 0.05), (3, 0.015, 0.08)] {
            let ill = TemplateIlluminator::new(dims, spacing, dir, 2, reduce).unwrap();
            let field = ill.illuminate(&g, 1.0, &counters);
            assert_eq!(field.dims, LightLattice::lattice_dims(dims, reduce));
            let first = f64::from(reduce - 1) / 2.0;
            let last = field.index_coords_of(field.dims.map(|n| n - 1));
            let mut sum = 0.0;
            let mut max = 0.0f64;
            let mut count = 0usize;
            for (idx, &l) in exact.values.iter().enumerate() {
                let q = coords(idx, dims).map(|x| x as f64);
                if (0..3).any(|a| q[a] < first || q[a] > last[a]) {
                    continue;
                }
                let e = f64::from((field.sample(q) - l).abs());
                sum += e;
                max = max.max(e);
                count += 1;
            }
            let mean = sum / count as f64;
            println!("reduce {reduce} {dir}: mean {mean:.5} max {max:.5} over {count} voxels");
            assert!(count > 5000);
            assert!(
                mean < mean_max && max < max_max,
                "{dir} reduce {reduce}: mean {mean} max {max}"
            );
        }
    }
}

/// The paper's Fig. 3: a strongly absorbing cube. Mean |ΔL| against exact back sampling over
/// the central plane y = 25 of a 50³ volume holding a 30³ cube of σ = 0.5/µm.
fn cube_ripple(rho: u32, sampling: LayerSampling) -> f64 {
    let dims = [50, 50, 50];
    let spacing = [1.0; 3];
    let sigma: Vec<f32> = (0..dims.iter().product())
        .map(|idx| {
            let p = coords(idx, dims);
            if p.iter().all(|&x| (10..40).contains(&x)) { 0.5 } else { 0.0 }
        })
        .collect();
    let g = grid(dims, spacing, &sigma);
    let dir = DVec3::new(0.45, 0.3, 1.0);
    let ill = TemplateIlluminator::new(dims, spacing, dir, rho, 1)
        .unwrap()
        .with_sampling(sampling);
    let field = ill.illuminate(&g, 1.0, &Counters::default());
    // Exact values on the plane only (back sampling every point would be O(n⁴)).
    let plane = plane_exact(&g, dir, 25);
    let mut sum = 0.0;
    for &(idx, l) in &plane {
        sum += f64::from((field.values[idx] - l).abs());
    }
    sum / plane.len() as f64
}

/// Exact light at the voxel centres of the plane y = `y` (index, value).
fn plane_exact(g: &SigmaGrid<'_>, dir: DVec3, y: usize) -> Vec<(usize, f32)> {
    // Back sampling on a one-voxel-thick copy would change σ; instead sample the full grid and
    // keep the plane: cheap enough at 50³ for one plane when done point by point.
    let dims = g.dims;
    let mut out = Vec::new();
    for z in 0..dims[2] {
        for x in 0..dims[0] {
            let idx = x + dims[0] * (y + dims[1] * z);
            out.push((idx, reference::back_sample_point(g, dir, 1.0, [x, y, z])));
        }
    }
    out
}

#[test]
fn ripples_fall_with_rho() {
    let mut prev = f64::INFINITY;
    for rho in [1, 2, 4, 16] {
        let bilinear = cube_ripple(rho, LayerSampling::Bilinear);
        let point = cube_ripple(rho, LayerSampling::TemplatePoint);
        println!("cube ripple rho {rho}: bilinear {bilinear:.5} template point {point:.5}");
        // The documented default: bilinear σ in the layer ripples less than the template point.
        assert!(bilinear < point, "rho {rho}: bilinear {bilinear} vs template point {point}");
        assert!(bilinear < prev, "rho {rho}: {bilinear} not below {prev}");
        prev = bilinear;
    }
}
