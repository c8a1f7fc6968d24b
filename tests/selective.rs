//! Selective re-illumination wired into the renderer: a probe move retraces only the light
//! rays through the probe's old and new blocks, and the result equals a full rebuild bit for
//! bit (issue 3 item 3, issue 4 interaction c).

use glam::DVec3;
use sfpview::illumination::{IllumMethod, IllumOptions};
use sfpview::render::{Counters, Model, Renderer};
use sfpview::scene::Probe;
use sfpview::viewing::Interp;
use sfpview::volume::Volume;
use std::sync::Arc;

fn probe_at(a_um: [f64; 3], b_um: [f64; 3]) -> Probe {
    Probe {
        a_um: DVec3::from(a_um),
        b_um: Some(DVec3::from(b_um)),
        radius_um: 0.6,
        material: sfpview::scene::defaults::default_probe_material(),
    }
}

/// `model`'s light fields equal, bit for bit, those of a model built afresh for its scene and
/// illumination on `volume`.
fn assert_light_as_rebuilt(volume: &Arc<Volume>, model: &Model, what: &str) {
    let fresh = Model::new(
        Arc::clone(volume),
        model.scene().clone(),
        model.illum(),
        Arc::default(),
    )
    .expect("fresh model");
    let (a, b) = (
        &model.light().expect("the model's light").fields,
        &fresh.light().expect("the fresh light").fields,
    );
    assert_eq!(a.len(), b.len(), "{what}: light fields");
    for (a, b) in a.iter().zip(b) {
        assert!(a.values == b.values, "{what}: light differs from a rebuild");
    }
}

#[test]
fn probe_move_relights_selectively_and_exactly() {
    let volume = Arc::new(sfpview::sample::bundled());
    let mut scene = sfpview::scene::defaults::default_scene(&volume);
    scene.light.direction = DVec3::new(0.4, 0.3, 1.0).normalize_or_zero();
    scene.probe = Some(probe_at([6.0, 6.0, 2.0], [12.0, 9.0, 4.0]));
    for (rho, light_reduce) in [(1, 1), (2, 1), (1, 2)] {
        let illum = IllumOptions {
            method: IllumMethod::Template,
            rho,
            light_reduce,
        };
        let counters = Arc::new(Counters::default());
        let base = Model::new(
            Arc::clone(&volume),
            scene.clone(),
            illum,
            Arc::clone(&counters),
        )
        .expect("model");
        let full_rays = counters.snapshot().light_rays;

        let mut moved = scene.clone();
        moved.probe = Some(probe_at([14.0, 12.0, 3.0], [18.0, 16.0, 5.0]));
        let before = counters.snapshot();
        let (edited, rebuilt) = base.update(moved.clone(), illum).expect("edit");
        let selective_rays = (counters.snapshot() - before).light_rays;
        assert!(rebuilt.light && !rebuilt.changed_blocks.is_empty());
        assert!(
            selective_rays * 4 < full_rays,
            "rho {rho} R {light_reduce}: {selective_rays} rays retraced of {full_rays}"
        );

        let fresh = Model::new(Arc::clone(&volume), moved.clone(), illum, Arc::default())
            .expect("fresh model");
        assert_eq!(
            edited.light().unwrap().fields.len(),
            fresh.light().unwrap().fields.len()
        );
        for (a, b) in edited
            .light()
            .unwrap()
            .fields
            .iter()
            .zip(&fresh.light().unwrap().fields)
        {
            assert!(
                a.values == b.values,
                "rho {rho} R {light_reduce}: selective light differs from a full rebuild"
            );
        }
        let camera = sfpview::scene::Camera {
            width: 64,
            height: 64,
            yaw_deg: 20.0,
            pitch_deg: 15.0,
            ..moved.camera
        };
        let img_edit = Renderer::new(Arc::new(edited), &camera, Interp::Trilinear)
            .expect("renderer")
            .render_image()
            .unwrap();
        let img_fresh = Renderer::new(Arc::new(fresh), &camera, Interp::Trilinear)
            .expect("renderer")
            .render_image()
            .unwrap();
        assert!(img_edit.rgb == img_fresh.rgb, "rho {rho} R {light_reduce}");
    }
}

/// A drag is a chain of moves, each edit starting from the last: the light of every step
/// equals a full rebuild for the probe where it is, bit for bit — also when the probe comes
/// back over where it was at the first build, and with two light fields.
#[test]
fn a_chain_of_probe_moves_stays_exact() {
    let volume = Arc::new(sfpview::sample::bundled());
    let mut one_field = sfpview::scene::defaults::default_scene(&volume);
    one_field.light.direction = DVec3::new(-0.5, 0.3, 1.0).normalize_or_zero();
    one_field.probe = Some(probe_at([6.0, 6.0, 2.0], [12.0, 9.0, 4.0]));
    let mut two_fields = one_field.clone();
    let a = two_fields.channels[0].material.absorb_ex.get(0);
    two_fields.channels[0].material.absorb_ex =
        sfpview::scene::Absorb::PerMaterial(vec![a, 3.0 * a, a]);
    let path = [
        ([14.0, 12.0, 3.0], [18.0, 16.0, 5.0]),
        ([8.0, 7.0, 2.5], [13.0, 10.0, 4.5]), // over the first position
        ([20.0, 4.0, 1.0], [22.0, 20.0, 6.0]),
    ];
    for (name, scene, fields) in [("one field", one_field, 1), ("two fields", two_fields, 2)] {
        for (rho, light_reduce) in [(1, 1), (2, 1), (1, 2)] {
            let illum = IllumOptions {
                method: IllumMethod::Template,
                rho,
                light_reduce,
            };
            let mut model = Model::new(Arc::clone(&volume), scene.clone(), illum, Arc::default())
                .expect("model");
            assert_eq!(model.light().unwrap().fields.len(), fields, "{name}");
            for (step, (a_um, b_um)) in path.into_iter().enumerate() {
                let mut moved = model.scene().clone();
                moved.probe = Some(probe_at(a_um, b_um));
                let (edited, rebuilt) = model.update(moved.clone(), illum).expect("edit");
                assert!(rebuilt.light && !rebuilt.changed_blocks.is_empty());
                let fresh = Model::new(Arc::clone(&volume), moved, illum, Arc::default())
                    .expect("fresh model");
                for (a, b) in edited
                    .light()
                    .unwrap()
                    .fields
                    .iter()
                    .zip(&fresh.light().unwrap().fields)
                {
                    assert!(
                        a.values == b.values,
                        "{name}, rho {rho} R {light_reduce}, step {step}: differs from a rebuild"
                    );
                }
                model = edited;
            }
        }
    }
}

/// A light edit keeps the σ^ex grids of the fields it replaces (σ does not depend on the light);
/// after probe moves they are those of the first build, patched at the probe's blocks. Either
/// way the new fields equal a full rebuild bit for bit.
#[test]
fn a_light_edit_after_probe_moves_equals_a_rebuild() {
    let volume = Arc::new(sfpview::sample::bundled());
    let mut scene = sfpview::scene::defaults::default_scene(&volume);
    scene.probe = Some(probe_at([6.0, 6.0, 2.0], [12.0, 9.0, 4.0]));
    let illum = IllumOptions {
        method: IllumMethod::Template,
        rho: 1,
        light_reduce: 1,
    };
    let check = |model: &Model, what: &str| assert_light_as_rebuilt(&volume, model, what);
    let mut model =
        Model::new(Arc::clone(&volume), scene.clone(), illum, Arc::default()).expect("model");
    for step in 0..3 {
        let mut moved = model.scene().clone();
        let d = 2.0 * (step + 1) as f64;
        moved.probe = Some(probe_at([6.0 + d, 6.0, 2.0], [12.0 + d, 9.0, 4.0]));
        model = model.update(moved, illum).expect("probe edit").0;
        let mut lit = model.scene().clone();
        lit.light.direction = DVec3::new(0.2 * step as f64 - 0.3, 0.4, 1.0).normalize_or_zero();
        let (edited, rebuilt) = model.update(lit, illum).expect("light edit");
        assert!(rebuilt.light && !rebuilt.grid);
        check(&edited, &format!("step {step}, light moved"));
        // Another lattice (R = 2) and hit density from the same σ.
        let coarser = IllumOptions {
            rho: 2,
            light_reduce: 2,
            ..illum
        };
        let (other, _) = edited
            .update(edited.scene().clone(), coarser)
            .expect("options edit");
        check(&other, &format!("step {step}, rho 2 R 2"));
        model = edited;
    }
    // A window edit changes that channel's window (the raw values are shared): the same grid
    // as a fresh build.
    let mut windowed = model.scene().clone();
    windowed.channels[1].window[1] *= 0.8;
    let (edited, rebuilt) = model.update(windowed, illum).expect("window edit");
    assert!(rebuilt.grid && rebuilt.light);
    let fresh = Model::new(
        Arc::clone(&volume),
        edited.scene().clone(),
        illum,
        Arc::default(),
    )
    .expect("fresh model");
    assert_eq!(edited.grid().grey_sources(), fresh.grid().grey_sources());
    assert_ne!(model.grid().grey_sources(), fresh.grid().grey_sources());
    check(&edited, "window");
    // Without a probe the σ grids are shared as they are.
    let mut bare = scene.clone();
    bare.probe = None;
    let model = Model::new(Arc::clone(&volume), bare, illum, Arc::default()).expect("model");
    let mut lit = model.scene().clone();
    lit.light.direction = DVec3::new(-0.6, 0.1, 1.0).normalize_or_zero();
    check(&model.update(lit, illum).expect("light edit").0, "no probe");
}

#[test]
fn template_and_layer_light_are_close_to_back_sampling_on_the_sample() {
    let volume = Arc::new(sfpview::sample::bundled());
    let scene = sfpview::scene::defaults::default_scene(&volume);
    let field = |method| {
        let m = Model::new(
            Arc::clone(&volume),
            scene.clone(),
            IllumOptions {
                method,
                ..IllumOptions::default()
            },
            Arc::default(),
        )
        .expect("model");
        m.light().unwrap().fields[0].to_f32()
    };
    let back = field(IllumMethod::Back);
    for (method, budget) in [(IllumMethod::Template, 0.01), (IllumMethod::Layer, 0.03)] {
        let f = field(method);
        let mean_abs: f64 = f
            .iter()
            .zip(&back)
            .map(|(a, b)| f64::from((a - b).abs()))
            .sum::<f64>()
            / back.len() as f64;
        assert!(
            mean_abs < budget,
            "{method:?}: mean |L − L_back| = {mean_abs:.4} (budget {budget}, L0 = 1)"
        );
    }
}

#[test]
fn light_edits_on_a_reduced_lattice_reuse_the_block_means_and_equal_a_rebuild() {
    let volume = Arc::new(sfpview::sample::bundled());
    let scene = sfpview::scene::defaults::default_scene(&volume);
    let illum = IllumOptions {
        method: IllumMethod::Template,
        rho: 1,
        light_reduce: sfpview::model::sigma_means::KEEP_MIN_REDUCE,
    };
    let same_light = |model: &Model, what: &str| assert_light_as_rebuilt(&volume, model, what);
    let mut model =
        Model::new(Arc::clone(&volume), scene.clone(), illum, Arc::default()).expect("model");
    assert_eq!(
        model.grid().sigma_means.kept_reduce(),
        Some(illum.light_reduce),
        "kept by the build"
    );
    for step in 0..3 {
        let mut lit = model.scene().clone();
        lit.light.direction = DVec3::new(0.3 * step as f64 - 0.4, 0.5, 1.0).normalize_or_zero();
        let (edited, rebuilt) = model.update(lit, illum).expect("light edit");
        assert!(rebuilt.light && !rebuilt.grid);
        assert!(
            Arc::ptr_eq(edited.grid(), model.grid()),
            "the grid, and the means it keeps, are shared"
        );
        same_light(&edited, &format!("light edit {step}"));
        model = edited;
    }
    // Another absorption on the same grid: its own means, then the light edit reads them.
    let mut absorbing = model.scene().clone();
    let ex = absorbing.channels[0].material.absorb_ex.get(0);
    absorbing.channels[0].material.absorb_ex = sfpview::scene::Absorb::Scalar(2.0 * ex + 0.01);
    let (edited, _) = model.update(absorbing, illum).expect("absorption edit");
    same_light(&edited, "absorption edit");
    let mut lit = edited.scene().clone();
    lit.light.direction = DVec3::new(0.1, -0.6, 1.0).normalize_or_zero();
    same_light(
        &edited.update(lit, illum).expect("light edit").0,
        "light after absorption",
    );
    // A window edit makes a new grid, which makes its means again.
    let mut windowed = model.scene().clone();
    windowed.channels[1].window[1] *= 0.8;
    let (edited, rebuilt) = model.update(windowed, illum).expect("window edit");
    assert!(rebuilt.grid && !Arc::ptr_eq(edited.grid(), model.grid()));
    same_light(&edited, "window edit");
}
