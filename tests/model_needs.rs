//! Model no more than the scene needs (issue 12 §4), asserted with the renderer's counters:
//! a light field without excitation absorption gets no illumination pass, a window edit
//! re-illuminates only the fields whose σ^ex it changes, and cropped-away material costs
//! nothing. (Invisible materials: `render::invisible_materials_cost_nothing`.)

use crate::util::synthetic::{material, scene, volume};
use glam::DVec3;
use sfpview::illumination::{IllumMethod, IllumOptions};
use sfpview::render::{CounterSnapshot, Counters, Model, Renderer};
use sfpview::scene::{Absorb, Scene};
use sfpview::viewing::Interp;
use sfpview::volume::Volume;
use std::sync::Arc;

/// Two smooth 10³ channels (1 µm voxels).
fn two_channels() -> Volume {
    volume(
        [10, 10, 10],
        [1.0; 3],
        &[&|i, j, k| ((i + 2 * j + k) % 7) as f32 / 6.0, &|i, j, k| {
            ((3 * i + j + 2 * k) % 5) as f32 / 4.0
        }],
    )
}

/// Two materials with per-material excitation absorption: field 0 (material 0's column) is
/// absorbed only by material 0, field 1 (material 1's) only by material 1. Lit obliquely,
/// seen obliquely.
fn separate_columns() -> Scene {
    let mut s = scene(
        vec![
            material([1.0, 0.4, 0.2], 0.6, 0.0, 0.05),
            material([0.2, 0.6, 1.0], 0.5, 0.0, 0.08),
        ],
        DVec3::new(0.3, 0.2, 1.0),
    );
    s.channels[0].material.absorb_ex = Absorb::PerMaterial(vec![0.3, 0.0]);
    s.channels[1].material.absorb_ex = Absorb::PerMaterial(vec![0.0, 0.2]);
    s.camera.yaw_deg = 30.0;
    s.camera.pitch_deg = -20.0;
    s
}

fn options(method: IllumMethod) -> IllumOptions {
    IllumOptions {
        method,
        ..IllumOptions::default()
    }
}

/// The model of `s` on `v` with its light fields built (back sampling builds them when a
/// view first reads them: here, as any view but the reference would).
fn model(v: &Volume, s: &Scene, method: IllumMethod) -> Model {
    let m = Model::new(
        Arc::new(v.clone()),
        s.clone(),
        options(method),
        Arc::new(Counters::default()),
    )
    .expect("model");
    m.light().expect("fits in memory");
    m
}

fn image(m: Model, s: &Scene) -> Vec<[f32; 3]> {
    Renderer::new(Arc::new(m), &s.camera, Interp::Trilinear)
        .expect("renderer")
        .render_image()
        .expect("fits in memory")
        .rgb
}

/// The light-field work of building `s` on `v` from nothing.
fn work(v: &Volume, s: &Scene, method: IllumMethod) -> CounterSnapshot {
    let m = model(v, s, method);
    let n = m.counters().snapshot();
    CounterSnapshot { view_rays: 0, ..n }
}

#[test]
fn a_field_without_excitation_absorption_gets_no_illumination_pass() {
    let v = two_channels();
    // Material 1 absorbs no excitation light at all: its field's column is (0, 0).
    let mut s = separate_columns();
    s.channels[1].material.absorb_ex = Absorb::PerMaterial(vec![0.0, 0.0]);
    let with_one = {
        // The same scene with material 1's excitation column made equal to material 0's:
        // one absorbed field, traced once.
        let mut t = s.clone();
        t.channels[0].material.absorb_ex = Absorb::PerMaterial(vec![0.3, 0.3]);
        t.channels[1].material.absorb_ex = Absorb::PerMaterial(vec![0.0, 0.0]);
        t
    };
    for method in [IllumMethod::Template, IllumMethod::Layer, IllumMethod::Back] {
        let m = model(&v, &s, method);
        let n = m.counters().snapshot();
        assert_eq!(
            m.light().unwrap().fields.len(),
            2,
            "{method:?}: two light groups"
        );
        assert_eq!(
            n.light_fields_built, 1,
            "{method:?}: only the absorbed field"
        );
        // The unabsorbed field is L0 everywhere, exactly.
        assert!(
            m.light().unwrap().fields[1]
                .values
                .iter()
                .all(|&v| v == u16::MAX),
            "{method:?}: L ≡ L0"
        );
        // As much tracing as a scene with one absorbed field: the other costs no ray.
        let one = work(&v, &with_one, method);
        assert_eq!(
            (n.light_rays, n.samples),
            (one.light_rays, one.samples),
            "{method:?}: the zero column traced rays"
        );
        // And the picture is the one tracing it would give: back sampling of a σ ≡ 0 field
        // is L0 exactly, so the back-lit images are equal bit for bit.
        if method == IllumMethod::Back {
            let mut traced = s.clone();
            // 1e-300 absorbs nothing measurable but is not 0: the field is traced.
            traced.channels[1].material.absorb_ex = Absorb::PerMaterial(vec![0.0, 1e-300]);
            let t = model(&v, &traced, method);
            assert_eq!(t.counters().snapshot().light_fields_built, 2);
            assert_eq!(
                image(m, &s),
                image(t, &traced),
                "constant field = traced field"
            );
        }
    }
}

#[test]
fn a_window_edit_relights_only_the_fields_whose_sigma_it_changes() {
    let v = two_channels();
    let s = separate_columns();
    for method in [IllumMethod::Template, IllumMethod::Layer, IllumMethod::Back] {
        let base = model(&v, &s, method);
        let before = base.counters().snapshot();
        assert_eq!(before.light_fields_built, 2, "{method:?}");
        // Material 1's window: only field 1 has material 1 in its σ^ex.
        let mut edited = s.clone();
        edited.channels[1].window = [0.1, 0.7];
        let (m, rebuilt) = base
            .update(edited.clone(), options(method))
            .expect("update");
        m.light().unwrap();
        let d = base.counters().snapshot() - before;
        assert!(rebuilt.light && rebuilt.grid, "{method:?}: {rebuilt:?}");
        assert_eq!(d.light_fields_built, 1, "{method:?}: one field relit");
        assert_eq!(
            m.light().unwrap().fields[0].values,
            base.light().unwrap().fields[0].values,
            "{method:?}: field 0 kept"
        );
        // The pass is one field's: half the rays of relighting both with layer
        // interpolation (one pass per field); template rays and back sampling trace one ray
        // for all fields together, so there it is as many rays as one pass.
        let fresh = model(&v, &edited, method);
        let full = fresh.counters().snapshot();
        let passes = if method == IllumMethod::Layer { 2 } else { 1 };
        assert_eq!(passes * d.light_rays, full.light_rays, "{method:?}: rays");
        // The result is the fresh model's.
        assert_eq!(
            m.light().unwrap().fields[1].values,
            fresh.light().unwrap().fields[1].values,
            "{method:?}: field 1 as built anew"
        );
        assert_eq!(image(m, &edited), image(fresh, &edited), "{method:?}");

        // A window on a material no field's σ^ex contains: no pass at all.
        let mut dark = s.clone();
        dark.channels[0].material.absorb_ex = Absorb::PerMaterial(vec![0.0, 0.0]);
        dark.channels[1].material.absorb_ex = Absorb::PerMaterial(vec![0.2, 0.2]);
        let base = model(&v, &dark, method);
        let before = base.counters().snapshot();
        let mut edited = dark.clone();
        edited.channels[0].window = [0.2, 0.9];
        let (m, rebuilt) = base.update(edited, options(method)).expect("update");
        m.light().unwrap();
        let d = base.counters().snapshot() - before;
        assert!(rebuilt.grid, "{method:?}");
        assert_eq!(
            (d.light_fields_built, d.light_rays),
            (0, 0),
            "{method:?}: a window outside every σ^ex relit"
        );
    }
}

#[test]
fn cropped_away_material_costs_nothing() {
    // The window's crop box is a volume of the box's voxels (`app::crop::crop_volume`): its
    // model does the work of a volume that size, and none for the voxels cropped away.
    let full = volume(
        [24, 20, 16],
        [1.0; 3],
        &[&|i, j, k| ((i * j + k) % 9) as f32 / 8.0],
    );
    let (lo, hi) = ([4, 6, 2], [14, 12, 10]);
    let cropped = sfpview::app::crop::crop_volume(&full, lo, hi);
    assert_eq!(cropped.dims, [10, 6, 8]);
    let alone = volume(
        [10, 6, 8],
        [1.0; 3],
        &[&|i, j, k| (((i + 4) * (j + 6) + k + 2) % 9) as f32 / 8.0],
    );
    let s = scene(
        vec![material([1.0; 3], 0.5, 0.2, 0.1)],
        DVec3::new(0.2, 0.4, 1.0),
    );
    for method in [IllumMethod::Template, IllumMethod::Layer, IllumMethod::Back] {
        let a = work(&cropped, &s, method);
        let b = work(&alone, &s, method);
        let f = work(&full, &s, method);
        assert_eq!(a, b, "{method:?}: the crop = a volume of its voxels");
        assert!(
            a.samples * 5 < f.samples,
            "{method:?}: crop {} samples vs full {}",
            a.samples,
            f.samples
        );
    }
}
