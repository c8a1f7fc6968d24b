//! Illumination: template rays (entry/exit by strips, hit density, light reduce, selective
//! re-illumination) and layer interpolation against closed forms and exact back sampling.
// See: issue 3 (illumination), issue 4 (selective re-illumination for the local update).

mod reference;

use glam::DVec3;
use reference::back_sample_sigma;
use sfpview::illumination::lattice::SigmaGrid;
use sfpview::illumination::layer::layer_illuminate;
use sfpview::illumination::template::{
    EntryExit, LayerSampling, TemplateIlluminator, TemplatePath,
};
use sfpview::illumination::{LightField, LightLattice};
use sfpview::model::IndexBox;
use sfpview::render::Counters;

use sfpview::sample::SplitMix64 as Rng;

/// A smooth random σ field: a sum of Gaussian blobs of width ~n/5, scaled so its largest value
/// is `max_sigma` 1/µm.
fn smooth_sigma(dims: [usize; 3], seed: u64, max_sigma: f64) -> Vec<f32> {
    let mut rng = Rng(seed);
    let blobs: Vec<([f64; 3], f64, f64)> = (0..6)
        .map(|_| {
            let c = dims.map(|n| rng.uniform() * n as f64);
            let w = (0.12 + 0.12 * rng.uniform()) * dims[0].max(dims[1]).max(dims[2]) as f64;
            (c, w, 0.3 + rng.uniform())
        })
        .collect();
    let n: usize = dims.iter().product();
    let mut out: Vec<f64> = (0..n)
        .map(|idx| {
            let p = [
                idx % dims[0],
                (idx / dims[0]) % dims[1],
                idx / (dims[0] * dims[1]),
            ];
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
    SigmaGrid::new(dims, spacing_um, sigma).expect("a valid σ grid")
}

fn coords(idx: usize, dims: [usize; 3]) -> [usize; 3] {
    [
        idx % dims[0],
        (idx / dims[0]) % dims[1],
        idx / (dims[0] * dims[1]),
    ]
}

/// Mean and max of |a − b| / l0 over lattice points where `keep` holds.
fn errors(
    a: &LightField,
    b: &LightField,
    l0: f32,
    keep: impl Fn([usize; 3]) -> bool,
) -> (f64, f64) {
    assert_eq!(a.lattice.dims, b.lattice.dims);
    let mut sum = 0.0;
    let mut max = 0.0f64;
    let mut count = 0usize;
    for (idx, (x, y)) in a.to_f32().iter().zip(&b.to_f32()).enumerate() {
        if !keep(coords(idx, a.lattice.dims)) {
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
    let inside = (0..3)
        .filter(|&a| a != principal)
        .all(|a| hit[a] >= margin * s[a] && hit[a] <= (dims[a] as f64 - margin) * s[a]);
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
        let ell = dir.try_normalize().unwrap();
        for (rho, sampling) in [
            (1, LayerSampling::Bilinear),
            (4, LayerSampling::Bilinear),
            (1, LayerSampling::TemplatePoint),
        ] {
            let ill = TemplateIlluminator::new(dims, spacing, dir, rho, 1)
                .unwrap()
                .with_sampling(sampling);
            let field = ill.illuminate(&g, l0, &counters).unwrap();
            let layer = layer_illuminate(&g, dir, l0, &counters).unwrap();
            let p_axis = ill.frame().principal_axis();
            let mut checked = 0;
            for (idx, (&l, &ll)) in field.to_f32().iter().zip(&layer.to_f32()).enumerate() {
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
            let field = ill.illuminate(&g, l0, &counters).unwrap();
            for (idx, &l) in field.to_f32().iter().enumerate() {
                let q = field
                    .lattice
                    .index_coords_of(coords(idx, field.lattice.dims));
                if (0..3).any(|a| q[a] > dims[a] as f64 - 0.5) {
                    continue;
                }
                let p_axis = ill.frame().principal_axis();
                let (depth, _) = depth_um(q, dims, spacing, ell, p_axis, 0.0);
                let exact = l0 * (-f64::from(sigma_per_um) * depth).exp() as f32;
                let rel = ((l - exact) / exact).abs();
                assert!(
                    rel < 0.005,
                    "reduce {reduce} {dir} at {q:?}: {l} vs {exact}"
                );
            }
        }
    }
}

#[test]
fn template_matches_back_sampling_on_smooth_data() {
    // Stated error: against exact back sampling on a smooth random volume (σ up to 0.15/µm,
    // blobs 3–7 voxels wide, optical depth up to ~3), mean |ΔL| < 1 % of L0 and max < 6 % at
    // ρ = 1; mean < 0.3 % and max < 2 % at ρ = 4 (measured: 0.5–0.7 % / 3.4–4.7 % and
    // 0.2 % / 1.1–1.5 %).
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
        for (rho, mean_max, max_max) in [(1, 0.01, 0.06), (4, 0.003, 0.02)] {
            let ill = TemplateIlluminator::new(dims, spacing, dir, rho, 1).unwrap();
            let field = ill.illuminate(&g, 1.0, &counters).unwrap();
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
            let field = ill.illuminate(&g, 1.0, &counters).unwrap();
            assert_eq!(field.lattice.dims, LightLattice::new(dims, reduce).dims);
            let first = f64::from(reduce - 1) / 2.0;
            let last = field
                .lattice
                .index_coords_of(field.lattice.dims.map(|n| n - 1));
            let mut sum = 0.0;
            let mut max = 0.0f64;
            let mut count = 0usize;
            for (idx, &l) in exact.to_f32().iter().enumerate() {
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
            if p.iter().all(|&x| (10..40).contains(&x)) {
                0.5
            } else {
                0.0
            }
        })
        .collect();
    let g = grid(dims, spacing, &sigma);
    let dir = DVec3::new(0.45, 0.3, 1.0);
    let ill = TemplateIlluminator::new(dims, spacing, dir, rho, 1)
        .expect("a valid illuminator")
        .with_sampling(sampling);
    let field = ill
        .illuminate(&g, 1.0, &Counters::default())
        .expect("fits in memory");
    // Exact values on the plane only (back sampling every point would be O(n⁴)).
    let plane = plane_exact(&g, dir, 25);
    let mut sum = 0.0;
    for &(idx, l) in &plane {
        sum += f64::from((field.get(idx) - l).abs());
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
    let mut prev_bilinear = f64::INFINITY;
    for rho in [1, 2, 4, 16] {
        let point = cube_ripple(rho, LayerSampling::TemplatePoint);
        let bilinear = cube_ripple(rho, LayerSampling::Bilinear);
        println!("cube ripple rho {rho}: template point {point:.5} bilinear {bilinear:.5}");
        assert!(point < prev, "rho {rho}: {point} not below {prev}");
        assert!(
            bilinear < prev_bilinear,
            "rho {rho}: {bilinear} not below {prev_bilinear}"
        );
        // What the option buys (documented in `template.rs`): somewhat smaller ripples.
        assert!(
            bilinear < point,
            "rho {rho}: bilinear {bilinear} vs template point {point}"
        );
        prev = point;
        prev_bilinear = bilinear;
    }
}

/// σ: a smooth background plus an absorbing block (a "probe") at `block`.
fn with_block(base: &[f32], dims: [usize; 3], block: IndexBox, sigma_block: f32) -> Vec<f32> {
    base.iter()
        .enumerate()
        .map(|(idx, &s)| {
            if block.contains(coords(idx, dims)) {
                sigma_block
            } else {
                s
            }
        })
        .collect()
}

fn bits(field: &LightField) -> Vec<u16> {
    field.values.clone()
}

#[test]
fn selective_reillumination_equals_full_bit_for_bit() {
    let dims = [22, 18, 16];
    let spacing = [1.0, 1.0, 1.5];
    let base = smooth_sigma(dims, 3, 0.1);
    // The probe moves from `old` to `new`; another small block changes its value.
    let old = IndexBox::new([3, 4, 2], [7, 8, 6]);
    let new = IndexBox::new([12, 9, 8], [16, 12, 12]);
    let other = IndexBox::new([18, 1, 13], [20, 3, 14]);
    let sigma_old = with_block(&base, dims, old, 0.9);
    let sigma_new = with_block(&with_block(&base, dims, new, 0.9), dims, other, 0.4);
    let g_old = grid(dims, spacing, &sigma_old);
    let g_new = grid(dims, spacing, &sigma_new);
    let blocks = [old, new, other];
    let dirs = [
        DVec3::new(0.3, 0.5, 1.0),
        DVec3::new(-0.7, 0.2, 0.4),
        DVec3::new(0.1, -0.9, -0.3),
        DVec3::new(0.0, 0.0, 1.0),
        DVec3::new(-1.0, 1.0, -1.0),
        DVec3::new(1.0, 1e-9, 0.0),
    ];
    let options = [
        (1, 1, LayerSampling::Bilinear),
        (1, 1, LayerSampling::TemplatePoint),
        (3, 1, LayerSampling::Bilinear),
        (3, 1, LayerSampling::TemplatePoint),
        (1, 2, LayerSampling::Bilinear),
        (4, 3, LayerSampling::Bilinear),
        (2, 2, LayerSampling::TemplatePoint),
    ];
    for dir in dirs {
        for (rho, reduce, sampling) in options {
            let what = format!("{dir} rho {rho} reduce {reduce} {sampling:?}");
            let ill = TemplateIlluminator::new(dims, spacing, dir, rho, reduce)
                .unwrap()
                .with_sampling(sampling);
            let c_old = Counters::default();
            let before = ill.illuminate(&g_old, 1.5, &c_old).unwrap();
            let c_full = Counters::default();
            let full = ill.illuminate(&g_new, 1.5, &c_full).unwrap();
            let mut field = before.clone();
            let c_sel = Counters::default();
            let changed = ill
                .reilluminate(&g_new, 1.5, &blocks, &mut field, &c_sel)
                .unwrap();
            assert!(bits(&field) == bits(&full), "{what}: not bit-identical");
            let (full_n, sel_n) = (c_full.snapshot(), c_sel.snapshot());
            assert!(
                sel_n.light_rays < full_n.light_rays,
                "{what}: {} rays retraced, a full illumination traces {}",
                sel_n.light_rays,
                full_n.light_rays
            );
            assert_eq!(sel_n.light_rays, changed.rays_retraced);
            assert_eq!(sel_n.light_fields_built, 1);
            // Every point whose value changed is reported, and the voxel box covers it.
            let vb = changed.voxel_bounds(dims).unwrap();
            let mut actually = 0;
            for (idx, (a, b)) in before.values.iter().zip(&full.values).enumerate() {
                if a == b {
                    continue;
                }
                actually += 1;
                let p = coords(idx, full.lattice.dims);
                assert!(changed.contains(p), "{what}: change at {p:?} not reported");
                let q = full.lattice.index_coords_of(p);
                let v = q.map(|x| x.round().max(0.0) as usize);
                let v = [0, 1, 2].map(|a| v[a].min(dims[a] - 1));
                assert!(vb.contains(v), "{what}: {v:?} outside {vb:?}");
            }
            assert!(actually > 0 && changed.points >= actually, "{what}");
            assert!(
                changed.points < full.values.len(),
                "{what}: everything marked"
            );
            assert!(changed.refresh.iter().any(|r| r.rays > 0), "{what}");
        }
    }
}

#[test]
fn reillumination_edge_cases() {
    let dims = [10, 9, 8];
    let sigma = smooth_sigma(dims, 5, 0.2);
    let g = grid(dims, [1.0; 3], &sigma);
    let ill = TemplateIlluminator::new(dims, [1.0; 3], DVec3::new(0.2, 0.4, 1.0), 2, 1).unwrap();
    let counters = Counters::default();
    let full = ill.illuminate(&g, 1.0, &counters).unwrap();
    // No block, or a block outside the volume: nothing retraced, nothing changed.
    let mut field = full.clone();
    let c = Counters::default();
    let empty = IndexBox::new([20, 0, 0], [30, 5, 5]);
    let changed = ill.reilluminate(&g, 1.0, &[empty], &mut field, &c).unwrap();
    assert!(changed.is_empty() && changed.bounds.is_none());
    assert_eq!(c.snapshot().light_rays, 0);
    assert_eq!(field, full);
    // A field of another shape is recomputed in full.
    let lattice = LightLattice {
        dims: [1, 1, 1],
        reduce: 1,
    };
    let mut wrong = LightField::quantised(lattice, 1.0, vec![0]);
    let changed = ill
        .reilluminate(&g, 1.0, &[IndexBox::new([0; 3], [1; 3])], &mut wrong, &c)
        .unwrap();
    assert_eq!(bits(&wrong), bits(&full));
    assert_eq!(changed.points, full.values.len());
    // A block covering the whole volume retraces every ray: still identical.
    let mut field = full.clone();
    for v in &mut field.values {
        *v = 7;
    }
    ill.reilluminate(&g, 1.0, &[IndexBox::new([0; 3], dims)], &mut field, &c)
        .unwrap();
    assert_eq!(bits(&field), bits(&full));
}

/// Which base-plane rays enter and leave at which layer, by walking every ray over every
/// layer (the definition).
fn brute_entry_exit(path: &TemplatePath) -> EntryExit {
    let [n_u, n_v, n_p] = path.dims_c;
    let mut entry = Vec::new();
    let mut exit = Vec::new();
    for ray in 0..path.ray_count() {
        let [i, j] = path.ray_coords(ray);
        let inside: Vec<usize> = (0..n_p)
            .filter(|&t| {
                let u = i + path.steps[0][t];
                let v = j + path.steps[1][t];
                u >= 0 && v >= 0 && (u as usize) < n_u && (v as usize) < n_v
            })
            .collect();
        match (inside.first(), inside.last()) {
            (Some(&a), Some(&b)) => {
                assert_eq!(inside.len(), b + 1 - a, "the inside layers are one run");
                entry.push(a as u32);
                exit.push(b as u32 + 1);
            }
            _ => {
                entry.push(0);
                exit.push(0);
            }
        }
    }
    EntryExit { entry, exit }
}

#[test]
fn strip_filled_entry_exit_equals_per_ray_intersection() {
    let mut rng = Rng(42);
    let mut dirs = directions();
    dirs.extend([
        DVec3::new(1.0, 1.0, 0.0),
        DVec3::new(0.0, -1.0, 0.0),
        DVec3::new(1e-7, 1e-7, -1.0),
        DVec3::new(0.5, 1.0, 1e-8),
    ]);
    for _ in 0..150 {
        let d = DVec3::new(
            rng.uniform() - 0.5,
            rng.uniform() - 0.5,
            rng.uniform() - 0.5,
        );
        dirs.push(d);
    }
    let mut compared = 0;
    for dims in [[13, 9, 7], [1, 5, 8], [16, 16, 16], [3, 1, 1], [40, 6, 11]] {
        for spacing in [[1.0, 1.0, 1.0], [0.3, 0.3, 2.0]] {
            for reduce in [1, 2] {
                for dir in &dirs {
                    let ill = TemplateIlluminator::new(dims, spacing, *dir, 3, reduce).unwrap();
                    for tm in ill.templates() {
                        let by_ray = EntryExit::by_ray(&tm.path);
                        assert!(
                            by_ray == tm.indices,
                            "{dir} {dims:?} {spacing:?} R {reduce}"
                        );
                        assert!(by_ray == EntryExit::by_strips(&tm.path));
                        // Against the definition, on the rays that meet the volume.
                        let brute = brute_entry_exit(&tm.path);
                        for ray in 0..tm.path.ray_count() {
                            let (a, b) = tm.indices.span(ray);
                            let (ba, bb) = brute.span(ray);
                            if ba < bb {
                                assert_eq!((a, b), (ba, bb), "{dir} {dims:?} ray {ray}");
                            } else {
                                assert!(a >= b, "{dir} {dims:?} ray {ray} should miss");
                            }
                        }
                        compared += 1;
                    }
                }
            }
        }
    }
    assert!(compared > 1000);
}

/// The 20 %–80 % rise width (voxels) of a profile going from shadow to light.
fn edge_width(profile: &[(f64, f32)]) -> f64 {
    let lo = profile.iter().map(|p| p.1).fold(f32::INFINITY, f32::min);
    let hi = profile.iter().map(|p| p.1).fold(0.0, f32::max);
    let crossing = |level: f32| {
        let target = lo + level * (hi - lo);
        for w in profile.windows(2) {
            let ((x0, y0), (x1, y1)) = (w[0], w[1]);
            if y0 < target && y1 >= target {
                return x0 + (x1 - x0) * f64::from((target - y0) / (y1 - y0));
            }
        }
        f64::NAN
    };
    crossing(0.8) - crossing(0.2)
}

#[test]
fn layer_interpolation_blurs_a_shadow_edge_more_than_template_rays() {
    // An opaque half plate (x < 24) two voxels thick near the entry face; its shadow edge is
    // measured 33 layers deeper, along x.
    let dims = [64, 32, 40];
    let sigma: Vec<f32> = (0..dims.iter().product())
        .map(|idx| {
            let p = coords(idx, dims);
            if p[0] < 24 && (2..4).contains(&p[2]) {
                2.0
            } else {
                0.0
            }
        })
        .collect();
    let g = grid(dims, [1.0; 3], &sigma);
    let dir = DVec3::new(0.3, 0.2, 1.0);
    let counters = Counters::default();
    let ill = TemplateIlluminator::new(dims, [1.0; 3], dir, 1, 1).unwrap();
    let template = ill.illuminate(&g, 1.0, &counters).unwrap();
    let layer = layer_illuminate(&g, dir, 1.0, &counters).unwrap();
    let (y, z) = (24, 36);
    let profile = |f: &dyn Fn(usize) -> f32| -> Vec<(f64, f32)> {
        (20..56).map(|x| (x as f64, f(x))).collect()
    };
    let at = |field: &LightField, x: usize| field.get(x + dims[0] * (y + dims[1] * z));
    let w_template = edge_width(&profile(&|x| at(&template, x)));
    let w_layer = edge_width(&profile(&|x| at(&layer, x)));
    let w_exact = edge_width(&profile(&|x| {
        reference::back_sample_point(&g, dir, 1.0, [x, y, z])
    }));
    println!(
        "shadow edge width (voxels): exact {w_exact:.2} template {w_template:.2} layer {w_layer:.2}"
    );
    assert!(
        (w_template - w_exact).abs() < 0.75,
        "template {w_template} vs exact {w_exact}"
    );
    assert!(
        w_layer > 2.0 * w_template,
        "layer {w_layer} vs template {w_template}"
    );
}

#[test]
fn results_do_not_depend_on_thread_count() {
    let dims = [20, 17, 15];
    let spacing = [1.0, 0.7, 1.3];
    let base = smooth_sigma(dims, 9, 0.3);
    let block = IndexBox::new([5, 5, 5], [9, 8, 9]);
    let moved = with_block(&base, dims, block, 1.0);
    let g = grid(dims, spacing, &base);
    let g2 = grid(dims, spacing, &moved);
    let dir = DVec3::new(-0.4, 0.6, 0.7);
    let ill = TemplateIlluminator::new(dims, spacing, dir, 3, 1).unwrap();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let c = Counters::default();
            let full = ill.illuminate(&g, 1.0, &c).unwrap();
            let mut re = full.clone();
            ill.reilluminate(&g2, 1.0, &[block], &mut re, &c).unwrap();
            let layer = layer_illuminate(&g, dir, 1.0, &c).unwrap();
            (bits(&full), bits(&re), bits(&layer))
        })
    };
    assert!(run(1) == run(3));
}

#[test]
fn counters_count_fields_rays_and_samples() {
    let dims = [12, 10, 9];
    let sigma = smooth_sigma(dims, 1, 0.05);
    let g = grid(dims, [1.0; 3], &sigma);
    let n: u64 = dims.iter().product::<usize>() as u64;
    for (rho, reduce) in [(1, 1), (3, 1), (2, 2)] {
        let ill = TemplateIlluminator::new(dims, [1.0; 3], DVec3::new(0.5, -0.3, 1.0), rho, reduce)
            .unwrap();
        let c = Counters::default();
        let field = ill.illuminate(&g, 1.0, &c).unwrap();
        let snap = c.snapshot();
        let hits: u64 = ill
            .templates()
            .iter()
            .map(|t| {
                (0..t.path.ray_count())
                    .filter(|&r| t.indices.hits(r))
                    .count() as u64
            })
            .sum();
        assert_eq!(snap.light_fields_built, 1);
        assert_eq!(snap.light_rays, hits);
        // Light is never spent here: every lattice point is sampled once per template.
        assert_eq!(snap.samples, u64::from(rho) * field.values.len() as u64);
        assert_eq!(snap.view_rays, 0);
    }
    let c = Counters::default();
    layer_illuminate(&g, DVec3::new(0.5, -0.3, 1.0), 1.0, &c).unwrap();
    let snap = c.snapshot();
    assert_eq!(
        (snap.light_fields_built, snap.light_rays, snap.samples),
        (1, 0, n)
    );
}

#[test]
fn spent_light_and_bad_input_never_panic() {
    // An opaque volume: rays stop early, the far side is 0, nothing is NaN.
    let dims = [9, 8, 30];
    let sigma = vec![5.0f32; dims.iter().product()];
    let g = grid(dims, [1.0; 3], &sigma);
    let c = Counters::default();
    let ill = TemplateIlluminator::new(dims, [1.0; 3], DVec3::new(0.1, 0.1, 1.0), 2, 1).unwrap();
    let field = ill.illuminate(&g, 1.0, &c).unwrap();
    assert_eq!(field.values[field.values.len() - 1], 0);
    assert!(c.snapshot().samples < 2 * field.values.len() as u64);
    // A σ slice too short for its grid is read as 0 there, not a panic.
    let short = SigmaGrid {
        dims,
        spacing_um: [1.0; 3],
        sigma_per_um: &sigma[..10],
    };
    assert!(ill.check(&short).is_err());
    let f = ill.illuminate(&short, 1.0, &c).unwrap();
    assert_eq!(f.values.len(), field.values.len());
    let f = layer_illuminate(&short, DVec3::new(0.1, 0.1, 1.0), 1.0, &c).unwrap();
    assert_eq!(f.values.len(), field.values.len());
    // A zero direction: layer gives L ≡ L0, the illuminator refuses.
    let f = layer_illuminate(&g, DVec3::ZERO, 0.5, &c).unwrap();
    assert!(f.l0 == 0.5 && f.values.iter().all(|&v| v == LightField::FULL));
    // L0 = 0: every value 0.
    let f = ill.illuminate(&g, 0.0, &c).unwrap();
    assert!(f.values.iter().all(|&v| v == 0));
    assert!(
        TemplateIlluminator::new(dims, [1.0; 3], DVec3::new(f64::INFINITY, 0.0, 1.0), 1, 1)
            .is_err()
    );
    // A single voxel, every direction.
    let one = [0.3f32];
    let g1 = grid([1, 1, 1], [1.0; 3], &one);
    for dir in directions() {
        let ill = TemplateIlluminator::new([1, 1, 1], [1.0; 3], dir, 4, 1).unwrap();
        let f = ill.illuminate(&g1, 1.0, &c).unwrap();
        let p_axis = ill.frame().principal_axis();
        let (depth, _) = depth_um(
            [0.0; 3],
            [1, 1, 1],
            [1.0; 3],
            dir.try_normalize().unwrap(),
            p_axis,
            0.0,
        );
        let exact = (-0.3 * depth).exp() as f32;
        assert!((f.get(0) - exact).abs() < 1e-5, "{dir}: {}", f.get(0));
    }
}
