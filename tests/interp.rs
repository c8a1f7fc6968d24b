//! The viewing modes against `reference` (SPEC §5, Eq. 1, `--illum back`): each within its
//! error budget on the bundled sample, synthetic volumes and the real stacks of
//! `../shared/data`, the paper's quality order on zoomed views, and pixel subsets equal to
//! the full render bit for bit in every mode.

use crate::util::shared_stack;
use glam::DVec3;
use sfpview::illumination::{IllumMethod, IllumOptions};
use sfpview::image_error::eq1_percent;
use sfpview::render::{Counters, Model, Renderer};
use sfpview::scene::{
    Absorb, Camera, ChannelStyle, LabelStyle, Light, MaterialStyle, Probe, Scene, Table,
};
use sfpview::viewing::Interp;
use sfpview::volume::{Channel, ChannelData, ChannelKind, SourceInfo, Volume};
use std::collections::BTreeMap;
use std::sync::Arc;

/// `bilinear` (the default) must be unnoticeable (SPEC §5).
const BILINEAR_BUDGET_PCT: f64 = 1.5;
/// `trilinear` (issue 3).
const TRILINEAR_BUDGET_PCT: f64 = 1.0;
/// `nearest`: no interpolation, voxel-sized steps show on zoomed views.
const NEAREST_BUDGET_PCT: f64 = 6.0;
/// `template`: the paper's "poor quality" mode; pixels sharing a template ray look alike.
const TEMPLATE_BUDGET_PCT: f64 = 8.0;

/// The view side, pixels (small so the suite stays fast).
const VIEW_PX: u32 = 96;

/// The budgets of `[template, nearest, bilinear, trilinear]`.
const BUDGETS: [f64; 4] = [
    TEMPLATE_BUDGET_PCT,
    NEAREST_BUDGET_PCT,
    BILINEAR_BUDGET_PCT,
    TRILINEAR_BUDGET_PCT,
];

/// The cameras every stack is seen through: along an axis, 45°, and oblique, at zoom 1 and 4.
fn cameras() -> Vec<Camera> {
    let mut out = Vec::new();
    for zoom in [1.0, 4.0] {
        for (yaw_deg, pitch_deg) in [(0.0, 0.0), (45.0, 0.0), (30.0, -25.0)] {
            out.push(Camera {
                yaw_deg,
                pitch_deg,
                zoom,
                width: VIEW_PX,
                height: VIEW_PX,
                ..Camera::default()
            });
        }
    }
    out
}

/// Eq. 1 error of every non-reference mode against `reference`, per camera.
struct Errors {
    name: String,
    /// `(camera, [template, nearest, bilinear, trilinear])`, all lit by `back`.
    rows: Vec<(Camera, [f64; 4])>,
    /// Per camera: the program's default, `bilinear` viewing lit by `template` rays.
    defaults: Vec<f64>,
}

const MODES: [Interp; 4] = [
    Interp::Template,
    Interp::Nearest,
    Interp::Bilinear,
    Interp::Trilinear,
];

fn measure(name: &str, volume: Volume, scene: Scene, cams: &[Camera]) -> Errors {
    let model = Model::new(
        Arc::new(volume),
        scene,
        IllumOptions {
            method: IllumMethod::Back,
            ..IllumOptions::default()
        },
        Arc::new(Counters::default()),
    )
    .unwrap_or_else(|e| panic!("{name}: model: {e}"));
    let model = Arc::new(model);
    let templated = Model::new(
        Arc::clone(model.volume()),
        model.scene().clone(),
        IllumOptions::default(),
        Arc::new(Counters::default()),
    )
    .unwrap_or_else(|e| panic!("{name}: template-lit model: {e}"));
    let templated = Arc::new(templated);
    let mut rows = Vec::new();
    let mut defaults = Vec::new();
    for cam in cams {
        let reference = Renderer::new(Arc::clone(&model), cam, Interp::Reference)
            .expect("reference renderer")
            .render_image()
            .expect("fits in memory")
            .to_rgb8();
        let errs = MODES.map(|interp| {
            let img = Renderer::new(Arc::clone(&model), cam, interp)
                .expect("renderer")
                .render_image()
                .expect("fits in memory");
            eq1_percent(&img.to_rgb8(), &reference)
        });
        rows.push((*cam, errs));
        let default_img = Renderer::new(Arc::clone(&templated), cam, Interp::Bilinear)
            .expect("renderer")
            .render_image()
            .expect("fits in memory");
        defaults.push(eq1_percent(&default_img.to_rgb8(), &reference));
    }
    let errors = Errors {
        name: name.to_owned(),
        rows,
        defaults,
    };
    errors.print();
    errors
}

impl Errors {
    fn print(&self) {
        println!(
            "{}: Eq. 1 % against reference (template nearest bilinear trilinear, back light; bilinear with template light)",
            self.name
        );
        for ((cam, e), d) in self.rows.iter().zip(&self.defaults) {
            println!(
                "  yaw {:5.1} pitch {:5.1} zoom {}: {:6.3} {:6.3} {:6.3} {:6.3} | {:6.3}",
                cam.yaw_deg, cam.pitch_deg, cam.zoom, e[0], e[1], e[2], e[3], d
            );
        }
    }

    /// Every mode within its budget on every camera; on the zoomed views together, `template`
    /// and `nearest` worse than `bilinear` (the paper's quality order).
    fn check(&self, budgets: [f64; 4]) {
        let mut failures = Vec::new();
        for ((cam, _), &d) in self.rows.iter().zip(&self.defaults) {
            if d >= BILINEAR_BUDGET_PCT {
                failures.push(format!(
                    "{}: bilinear with template light at yaw {} pitch {} zoom {}: {d:.3} % ≥ {} %",
                    self.name, cam.yaw_deg, cam.pitch_deg, cam.zoom, BILINEAR_BUDGET_PCT
                ));
            }
        }
        for (cam, e) in &self.rows {
            for ((interp, &err), &budget) in MODES.iter().zip(e).zip(&budgets) {
                if err >= budget {
                    failures.push(format!(
                        "{}: {} at yaw {} pitch {} zoom {}: {err:.3} % ≥ {} %",
                        self.name,
                        interp.name(),
                        cam.yaw_deg,
                        cam.pitch_deg,
                        cam.zoom,
                        budget
                    ));
                }
            }
        }
        let zoomed: Vec<&[f64; 4]> = self
            .rows
            .iter()
            .filter(|(c, _)| c.zoom > 1.0)
            .map(|(_, e)| e)
            .collect();
        let mean = |m: usize| zoomed.iter().map(|e| e[m]).sum::<f64>() / zoomed.len() as f64;
        let (template, nearest, bilinear) = (mean(0), mean(1), mean(2));
        if !(template > bilinear && nearest > bilinear) {
            failures.push(format!(
                "{}: zoomed views, mean error template {template:.3} %, nearest {nearest:.3} %, \
                 bilinear {bilinear:.3} %: template and nearest should be worse than bilinear",
                self.name
            ));
        }
        assert!(failures.is_empty(), "{}", failures.join("\n"));
    }
}

/// The centre block of at most `max` voxels per axis of `volume` (x and y; z kept), so the
/// back-sampled reference light of big stacks stays quick.
fn centre_crop(volume: &Volume, max: [usize; 3]) -> Volume {
    let dims = volume.dims;
    let new: [usize; 3] = std::array::from_fn(|a| dims[a].min(max[a]));
    let lo: [usize; 3] = std::array::from_fn(|a| (dims[a] - new[a]) / 2);
    let channels = volume
        .channels
        .iter()
        .map(|c| {
            let mut values = Vec::with_capacity(new.iter().product());
            for k in 0..new[2] {
                for j in 0..new[1] {
                    for i in 0..new[0] {
                        values.push(
                            c.data
                                .get_f64(volume.index(lo[0] + i, lo[1] + j, lo[2] + k)),
                        );
                    }
                }
            }
            let data = if c.data.sample_type().is_integer() {
                ChannelData::I32(values.iter().map(|&v| v as i32).collect())
            } else {
                ChannelData::F64(values)
            };
            Channel {
                name: c.name.clone(),
                kind: c.kind,
                data,
            }
        })
        .collect();
    Volume {
        dims: new,
        voxel_size_um: volume.voxel_size_um,
        channels,
        source: SourceInfo::generated(),
    }
}

fn default_scene(volume: &Volume) -> Scene {
    sfpview::scene::defaults::default_scene(volume)
}

#[test]
fn every_mode_within_budget_on_the_bundled_sample() {
    let volume = sfpview::sample::bundled();
    let scene = default_scene(&volume);
    measure("sample", volume, scene, &cameras()).check(BUDGETS);
}

#[test]
fn every_mode_within_budget_on_the_nucleus_stack() {
    let Some(volume) = shared_stack("xyzc_16bit__dna_conf_wf.tif") else {
        return;
    };
    // 133×130×45: the centre 112×112 keeps the back-sampled reference light quick.
    let volume = centre_crop(&volume, [112, 112, 45]);
    let scene = default_scene(&volume);
    measure("dna_conf_wf", volume, scene, &cameras()).check(BUDGETS);
}

#[test]
fn every_mode_within_budget_on_the_golgi_stack() {
    let Some(volume) = shared_stack("xyz_calibrated_16bit__golgi_bfa.tif") else {
        return;
    };
    let scene = default_scene(&volume);
    measure("golgi_bfa", volume, scene, &cameras()).check(BUDGETS);
}

#[test]
fn every_mode_within_budget_on_the_anisotropic_spots_stack() {
    let Some(volume) = shared_stack("xyzc_16bit__spots.tif") else {
        return;
    };
    let scene = default_scene(&volume);
    measure("spots (z/x ≈ 4.25)", volume, scene, &cameras()).check(BUDGETS);
}

#[test]
fn every_mode_within_budget_on_the_label_stack() {
    let Some(mut volume) = shared_stack("platynereis_tp7_nuclei_gt_labels.tif") else {
        return;
    };
    // 256×256×103 voxels: the centre 96×96×64 keeps the back-sampled reference light quick.
    volume = centre_crop(&volume, [96, 96, 64]);
    volume.channels[0].kind = ChannelKind::Label;
    let mut scene = default_scene(&volume);
    scene.labels = Some(LabelStyle {
        channel: 0,
        materials: BTreeMap::new(),
    });
    measure("platynereis labels", volume, scene, &cameras()).check(BUDGETS);
}

// ---------------------------------------------------------------------------------------
// Synthetic volumes (always available).

/// An anisotropic volume of Gaussian blobs (grey) plus a label channel of two boxes.
fn blobs_and_labels() -> Volume {
    let dims = [40, 36, 14];
    let blobs = [
        ([0.3, 0.4, 0.5], 0.12),
        ([0.7, 0.6, 0.4], 0.08),
        ([0.5, 0.3, 0.7], 0.1),
    ];
    let mut grey = Vec::new();
    let mut labels = Vec::new();
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let p: [f64; 3] = std::array::from_fn(|a| [i, j, k][a] as f64 / dims[a] as f64);
                let v: f64 = blobs
                    .iter()
                    .map(|(c, r)| {
                        let d2: f64 = (0..3).map(|a| (p[a] - c[a]).powi(2)).sum();
                        (-d2 / (2.0 * r * r)).exp()
                    })
                    .sum();
                grey.push(v as f32);
                let label = if (4..12).contains(&i) && (20..30).contains(&j) && k < 7 {
                    1
                } else if (26..34).contains(&i) && (4..10).contains(&j) {
                    2
                } else {
                    0
                };
                labels.push(label);
            }
        }
    }
    Volume {
        dims,
        voxel_size_um: Some([0.5, 0.5, 1.5]),
        channels: vec![
            Channel {
                name: None,
                kind: ChannelKind::Grey,
                data: ChannelData::F32(grey),
            },
            Channel {
                name: None,
                kind: ChannelKind::Label,
                data: ChannelData::U8(labels),
            },
        ],
        source: SourceInfo::generated(),
    }
}

fn material(color: [f64; 3], scatter: f64, absorb: f64) -> MaterialStyle {
    MaterialStyle {
        color,
        scatter,
        absorb_ex: Absorb::Scalar(absorb),
        absorb_em: Absorb::Scalar(absorb),
        visible: true,
    }
}

/// Blobs, two label materials, a probe, a mirroring table: everything a mode samples.
fn rich_scene() -> Scene {
    let mut label_materials = BTreeMap::new();
    label_materials.insert(1, material([0.2, 1.0, 0.3], 0.3, 0.2));
    label_materials.insert(2, material([0.3, 0.4, 1.0], 0.2, 0.1));
    Scene {
        channels: vec![ChannelStyle {
            window: [0.05, 1.0],
            material: material([1.0, 0.6, 0.2], 0.6, 0.3),
        }],
        labels: Some(LabelStyle {
            channel: 1,
            materials: label_materials,
        }),
        light: Light {
            direction: DVec3::new(0.3, 0.5, 1.0)
                .try_normalize()
                .expect("unit light"),
            intensity: 1.0,
        },
        camera: Camera {
            yaw_deg: 25.0,
            pitch_deg: -15.0,
            width: 48,
            height: 40,
            ..Camera::default()
        },
        exposure: 1.0,
        background: [0.05, 0.05, 0.1],
        table: Some(Table {
            gap_um: 1.0,
            extent: 1.5,
            albedo: [0.6; 3],
            mirror: 0.3,
        }),
        probe: Some(Probe {
            a_um: DVec3::new(4.0, 4.0, 3.0),
            b_um: Some(DVec3::new(16.0, 12.0, 15.0)),
            radius_um: 0.6,
            material: material([1.0; 3], 1.0, 0.1),
        }),
    }
}

#[test]
fn every_mode_within_budget_on_synthetic_blobs_and_labels() {
    let volume = blobs_and_labels();
    let mut scene = rich_scene();
    scene.table = None;
    scene.probe = None;
    measure("synthetic blobs + labels", volume, scene, &cameras()).check(BUDGETS);
}

fn xorshift(state: &mut u64) -> u64 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    *state
}

#[test]
fn pixel_subsets_equal_the_full_render_bit_for_bit_in_every_mode() {
    let volume = Arc::new(blobs_and_labels());
    let scene = rich_scene();
    for light_reduce in [1, 2] {
        let model = Arc::new(
            Model::new(
                Arc::clone(&volume),
                scene.clone(),
                IllumOptions {
                    method: IllumMethod::Back,
                    light_reduce,
                    ..IllumOptions::default()
                },
                Arc::new(Counters::default()),
            )
            .unwrap(),
        );
        for interp in Interp::ALL {
            let r = Renderer::new(Arc::clone(&model), &scene.camera, interp).unwrap();
            let full = r.render_image().unwrap();
            let (w, h) = r.size();
            let mut state = 0x9E37_79B9_7F4A_7C15u64 ^ u64::from(light_reduce);
            let mut pixels: Vec<[u32; 2]> = (0..300)
                .map(|_| {
                    let x = (xorshift(&mut state) % u64::from(w)) as u32;
                    let y = (xorshift(&mut state) % u64::from(h)) as u32;
                    [x, y]
                })
                .collect();
            // A few single pixels rendered alone, and the random batch.
            for p in pixels.iter().take(5) {
                let mut one = [[0f32; 3]];
                r.render_pixels(&[*p], &mut one).unwrap();
                assert_eq!(
                    one[0].map(f32::to_bits),
                    full.rgb[(p[1] * w + p[0]) as usize].map(f32::to_bits),
                    "{interp:?}, reduce {light_reduce}: pixel {p:?} alone"
                );
            }
            pixels.reverse();
            let mut out = vec![[0f32; 3]; pixels.len()];
            r.render_pixels(&pixels, &mut out).unwrap();
            for (p, o) in pixels.iter().zip(&out) {
                assert_eq!(
                    o.map(f32::to_bits),
                    full.rgb[(p[1] * w + p[0]) as usize].map(f32::to_bits),
                    "{interp:?}, reduce {light_reduce}: pixel {p:?}"
                );
            }
            assert!(
                full.rgb.iter().any(|p| p[0] > 0.01),
                "{interp:?}: the view shows something"
            );
        }
    }
}

#[test]
fn modes_on_planes_take_one_sample_per_plane_like_trilinear() {
    // Along z through a 40×36×14 volume (no table, no probe, transparent enough to cross):
    // every plane mode samples each of the 14 planes once; trilinear's DDA steps the finest
    // voxel side (0.5 µm) through the 1.5 µm slices: three samples per plane.
    let volume = Arc::new(blobs_and_labels());
    let mut scene = rich_scene();
    scene.table = None;
    scene.probe = None;
    scene.channels[0].material = material([1.0; 3], 0.1, 0.0);
    scene.labels = None;
    scene.camera = Camera {
        width: 8,
        height: 8,
        zoom: 4.0,
        ..Camera::default()
    };
    for interp in [
        Interp::Template,
        Interp::Nearest,
        Interp::Bilinear,
        Interp::Trilinear,
    ] {
        let counters = Arc::new(Counters::default());
        let model = Model::new(
            Arc::clone(&volume),
            scene.clone(),
            IllumOptions {
                method: IllumMethod::None,
                ..IllumOptions::default()
            },
            Arc::clone(&counters),
        )
        .unwrap();
        let r = Renderer::new(Arc::new(model), &scene.camera, interp).unwrap();
        let before = counters.snapshot();
        r.render_image().unwrap();
        let after = counters.snapshot();
        assert_eq!(after.view_rays - before.view_rays, 64, "{interp:?}: rays");
        let per_plane = if interp == Interp::Trilinear { 3 } else { 1 };
        assert_eq!(
            after.samples - before.samples,
            64 * 14 * per_plane,
            "{interp:?}: samples"
        );
    }
}
