//! The adaptive refiner on the real renderer (issue 4): every interaction converges to the
//! full render bit for bit, the work each one causes is counted, `render --progressive` and
//! `bench refine`. See: issue 4.

use crate::util::synthetic::{material, scene, volume};
use clap::Parser as _;
use glam::DVec3;
use sfpview::illumination::{IllumMethod, IllumOptions};
use sfpview::refine::{
    Budget, FINER_LIGHT_AFTER_STEPS, ManualClock, Redraw, RefinerOptions, Schedule, Session,
};
use sfpview::render::{
    BuildLimits, CounterSnapshot, Counters, Image, Model, Renderer, coarse_first,
};
use sfpview::scene::camera::box_interval;
use sfpview::scene::{Probe, Scene, Table};
use sfpview::viewing::Interp;
use sfpview::volume::Volume;
use std::sync::Arc;
use std::time::Duration;

// ---------------------------------------------------------------------------------------
// Scenes.

/// Two channels of soft blobs on an anisotropic grid.
fn blobs(n: usize) -> Volume {
    let blob = |c: [f64; 3], r: f64| {
        move |i: usize, j: usize, k: usize| {
            let d2 =
                (i as f64 - c[0]).powi(2) + (j as f64 - c[1]).powi(2) + (k as f64 - c[2]).powi(2);
            (-d2 / (2.0 * r * r)).exp()
        }
    };
    let n_f = n as f64;
    let a = blob([0.3 * n_f, 0.4 * n_f, 0.5 * n_f], 0.15 * n_f);
    let b = blob([0.7 * n_f, 0.65 * n_f, 0.3 * n_f], 0.1 * n_f);
    let c = blob([0.5 * n_f, 0.3 * n_f, 0.6 * n_f], 0.12 * n_f);
    volume(
        [n, n, n / 2],
        [1.0, 1.0, 1.5],
        &[
            &|i, j, k| (a(i, j, k) + 0.8 * b(i, j, k)) as f32,
            &|i, j, k| (c(i, j, k) * 1.2) as f32,
        ],
    )
}

/// An oblique view of [`blobs`] with a table, a probe and light from the upper left front.
fn blob_scene(mirror: f64) -> Scene {
    let mut sc = scene(
        vec![
            material([1.0, 0.4, 0.1], 0.6, 0.3, 0.2),
            material([0.1, 0.6, 1.0], 0.5, 0.2, 0.25),
        ],
        DVec3::new(0.5, 0.4, 1.0),
    );
    sc.camera.yaw_deg = 20.0;
    sc.camera.pitch_deg = -15.0;
    sc.camera.width = 48;
    sc.camera.height = 40;
    sc.camera.zoom = 1.2;
    sc.background = [0.05, 0.05, 0.1];
    sc.table = Some(Table {
        gap_um: 2.0,
        extent: 1.6,
        albedo: [0.7; 3],
        mirror,
    });
    sc.probe = Some(Probe {
        a_um: DVec3::new(4.0, 5.0, 3.0),
        b_um: Some(DVec3::new(7.0, 6.0, 4.0)),
        radius_um: 1.2,
        material: material([1.0; 3], 1.0, 0.8, 0.3),
    });
    sc
}

fn illum(method: IllumMethod) -> IllumOptions {
    IllumOptions {
        method,
        ..IllumOptions::default()
    }
}

fn model(vol: &Volume, sc: &Scene, method: IllumMethod) -> Arc<Model> {
    Arc::new(
        Model::new(
            Arc::new(vol.clone()),
            sc.clone(),
            illum(method),
            Arc::new(Counters::default()),
        )
        .expect("test model"),
    )
}

/// The non-progressive render of `sc` on `vol`, from a fresh model.
fn full_render(vol: &Volume, sc: &Scene, method: IllumMethod, interp: Interp) -> Image {
    Renderer::new(model(vol, sc, method), &sc.camera, interp)
        .expect("test renderer")
        .render_image()
        .expect("fits in memory")
}

fn fixed(spacing_px: u32, blur_prevention: bool) -> RefinerOptions {
    RefinerOptions {
        spacing_px,
        schedule: Schedule::Fixed { a0: 24, da: 8 },
        blur_prevention,
        sweep_after_first: false,
    }
}

/// A clock that moves 10 µs at every reading, for a refiner: a timed budget then ends after
/// the same number of readings, and so at the same pixel, on every run whatever the load.
fn ticking_clock() -> Arc<ManualClock> {
    Arc::new(ManualClock::ticking(Duration::from_micros(10)))
}

/// A converged session of `sc` on `vol`, on a [`ticking_clock`].
fn session(vol: &Volume, sc: &Scene, method: IllumMethod, options: RefinerOptions) -> Session {
    let mut s = Session::with_clock(
        model(vol, sc, method),
        &sc.camera,
        Interp::Trilinear,
        options,
        ticking_clock(),
    )
    .expect("test session");
    s.converge();
    s
}

/// Steps `s` with `budget` until done, checking that no step exceeds a ray budget.
fn converge(s: &mut Session, budget: Budget) {
    for _ in 0..1_000_000 {
        let progress = s.step(budget);
        if let Budget::Rays(n) = budget {
            assert!(
                progress.rays <= n.max(1),
                "{} rays in a {n}-ray step",
                progress.rays
            );
        }
        if progress.done {
            return;
        }
    }
    panic!("no convergence");
}

fn assert_bits_equal(got: &Image, want: &Image, what: &str) {
    assert_eq!(
        (got.width, got.height),
        (want.width, want.height),
        "{what}: size"
    );
    let differing = got
        .rgb
        .iter()
        .zip(&want.rgb)
        .filter(|(a, b)| a.map(f32::to_bits) != b.map(f32::to_bits))
        .count();
    assert_eq!(
        differing, 0,
        "{what}: pixels differing from the full render"
    );
}

fn counters(s: &Session) -> CounterSnapshot {
    s.model().counters().snapshot()
}

// ---------------------------------------------------------------------------------------
// Every interaction.

#[test]
fn every_interaction_converges_to_the_full_render_for_several_budgets() {
    let vol = blobs(14);
    let base = blob_scene(0.25);
    type Change = fn(&mut Scene);
    let changes: [(&str, Change, &str); 10] = [
        ("yaw", |s| s.camera.yaw_deg += 7.0, "restart"),
        ("zoom", |s| s.camera.zoom *= 1.3, "restart"),
        (
            "colour",
            |s| s.channels[0].material.color = [0.2, 0.9, 0.3],
            "recolour",
        ),
        ("exposure", |s| s.exposure = 1.4, "recolour"),
        (
            "viewing absorption",
            |s| s.channels[1].material.absorb_em = sfpview::scene::Absorb::Scalar(0.6),
            "recolour",
        ),
        (
            "visibility",
            |s| s.channels[1].material.visible = false,
            "recolour",
        ),
        ("window", |s| s.channels[0].window = [0.1, 0.8], "recolour"),
        (
            "probe move",
            |s| {
                if let Some(p) = s.probe.as_mut() {
                    p.a_um += DVec3::new(2.0, 1.0, 0.5);
                    p.b_um = p.b_um.map(|b| b + DVec3::new(2.0, 1.0, 0.5));
                }
            },
            "invalidate",
        ),
        (
            "pan by whole pixels",
            |s| {
                s.camera.pan_x_px += 9.0;
                s.camera.pan_y_px -= 4.0;
            },
            "translate",
        ),
        (
            "pan and colour",
            |s| {
                s.camera.pan_x_px -= 5.0;
                s.channels[1].material.color = [1.0, 1.0, 0.0];
            },
            "translate+recolour",
        ),
    ];
    let before = session(&vol, &base, IllumMethod::Back, fixed(4, true));
    for (name, change, expected) in changes {
        let mut after = base.clone();
        change(&mut after);
        let want = full_render(&vol, &after, IllumMethod::Back, Interp::Trilinear);
        for budget in [
            Budget::Rays(37),
            Budget::Rays(u64::MAX),
            Budget::Micros(300),
        ] {
            let mut s = before.clone();
            let edits = s
                .show(after.clone(), illum(IllumMethod::Back), Interp::Trilinear)
                .expect("edit");
            let kinds: Vec<&str> = edits
                .iter()
                .map(|e| match e {
                    Redraw::Restart => "restart",
                    Redraw::Recolour => "recolour",
                    Redraw::Invalidate(_) => "invalidate",
                    Redraw::Translate { .. } => "translate",
                })
                .collect();
            assert_eq!(kinds.join("+"), expected, "{name}: edits");
            converge(&mut s, budget);
            assert_bits_equal(&s.image(), &want, &format!("{name}, {budget:?}"));
        }
    }
}

#[test]
fn a_large_light_is_shown_coarse_first_and_every_edit_converges_to_the_full_render() {
    // 208 × 208 × 104 voxels: a lattice above COARSE_FIRST_MIN_POINTS.
    let vol = blobs(208);
    let mut sc = blob_scene(0.3);
    let asked = illum(IllumMethod::Template);
    let coarse = coarse_first(asked, vol.dims).expect("a large lattice is lit coarse first");
    assert_eq!((coarse.light_reduce, coarse.rho), (4, 1));
    let interp = Interp::Bilinear;
    let full = |sc: &Scene| full_render(&vol, sc, IllumMethod::Template, interp);
    let few_rays = Budget::Rays(16);

    // Opening: the stand-in first, then the light asked for; done only then.
    let mut s = Session::open(
        Arc::new(vol.clone()),
        sc.clone(),
        asked,
        interp,
        fixed(8, true),
        BuildLimits::program(),
    )
    .expect("test session");
    assert!(s.shows_coarse_light());
    assert_eq!(s.model().illum(), coarse);
    s.converge();
    assert!(s.is_done() && !s.shows_coarse_light());
    assert_eq!(s.model().illum(), asked);
    assert_bits_equal(&s.image(), &full(&sc), "opened");

    // A light edit: lit coarse, what it converges to known from the plan.
    sc.light.direction = DVec3::new(-0.3, 0.5, 1.0);
    let plan = s.plan(sc.clone(), asked, interp).expect("plan");
    assert!(plan.rebuilt.light);
    assert_eq!(plan.finer_light, Some(asked));
    assert_eq!(plan.model.illum(), coarse);
    let final_image = plan.final_renderer().expect("renderer").render_image();
    assert_bits_equal(
        &final_image.expect("fits"),
        &full(&sc),
        "the plan's final renderer",
    );
    s.commit(plan);
    assert!(!s.step(few_rays).done);

    // A turn while the stand-in shows keeps it (no light traced) and its count of steps,
    // until the turned view's picture is whole: the stand-in's first iteration answers it.
    sc.camera.yaw_deg += 10.0;
    let plan = s.plan(sc.clone(), asked, interp).expect("plan");
    assert!(!plan.rebuilt.light);
    assert_eq!(plan.finer_light, Some(asked));
    s.commit(plan);
    for step in 1..FINER_LIGHT_AFTER_STEPS {
        assert!(!s.step(few_rays).done);
        assert!(s.shows_coarse_light(), "step {step}");
    }
    let mut waited = 0;
    while !s.refiner().has_whole_picture() {
        assert!(!s.step(few_rays).done);
        assert!(
            s.shows_coarse_light(),
            "the stand-in stays until the picture is whole"
        );
        waited += 1;
    }
    assert!(waited > 0, "the turned picture was whole at once");
    // The next step builds the light asked for and traces every pixel again.
    assert!(!s.step(few_rays).done);
    assert!(!s.shows_coarse_light());
    assert_eq!(s.model().illum(), asked);
    s.converge();
    assert_bits_equal(&s.image(), &full(&sc), "relit and turned");

    // A window edit traces the one light field again: coarse first too.
    let [lo, hi] = sc.channels[0].window;
    sc.channels[0].window = [lo, lo + 0.8 * (hi - lo)];
    let plan = s.plan(sc.clone(), asked, interp).expect("plan");
    assert_eq!(plan.finer_light, Some(asked));
    s.commit(plan);
    s.converge();
    assert_bits_equal(&s.image(), &full(&sc), "rewindowed");

    // The other methods, and small lattices, are lit at once.
    for method in [IllumMethod::Layer, IllumMethod::Back, IllumMethod::None] {
        assert_eq!(coarse_first(illum(method), vol.dims), None, "{method:?}");
    }
    assert_eq!(coarse_first(asked, blobs(24).dims), None);
}

#[test]
fn a_sequence_of_edits_during_refinement_converges_to_the_last_scene() {
    let vol = blobs(12);
    let mut sc = blob_scene(0.0);
    let mut s = session(&vol, &sc, IllumMethod::Back, fixed(8, true));
    let steps: [fn(&mut Scene); 5] = [
        |s| s.camera.pan_x_px += 3.0,
        |s| s.channels[0].material.color = [0.5, 0.5, 0.5],
        |s| {
            if let Some(p) = s.probe.as_mut() {
                p.a_um.x += 1.5;
            }
        },
        |s| s.camera.pan_y_px += 11.0,
        |s| s.camera.yaw_deg -= 4.0,
    ];
    for change in steps {
        change(&mut sc);
        s.show(sc.clone(), illum(IllumMethod::Back), Interp::Trilinear)
            .expect("edit");
        // A little work, then the next edit cancels the rest.
        s.step(Budget::Rays(150));
    }
    converge(&mut s, Budget::Rays(500));
    let want = full_render(&vol, &sc, IllumMethod::Back, Interp::Trilinear);
    assert_bits_equal(&s.image(), &want, "after the sequence");
}

// ---------------------------------------------------------------------------------------
// Probe move: the changed-pixel mask.

/// True when the ray of pixel `(x, y)` misses the volume but lands on the table.
fn table_only(r: &Renderer, table: &Table, x: u32, y: u32) -> bool {
    let g = &r.view().geometry;
    let ray = g.ray(x, y);
    let half = r.model().half_extent_um();
    box_interval(&ray, half).is_none() && sfpview::viewing::table::hit(table, &ray, half).is_some()
}

#[test]
fn probe_move_with_a_table_refines_only_the_shadowed_pixels_and_equals_the_full_render() {
    let vol = blobs(14);
    for (mirror, method, interp) in [
        (0.0, IllumMethod::Back, Interp::Trilinear),
        (0.4, IllumMethod::Back, Interp::Trilinear),
        (0.0, IllumMethod::None, Interp::Trilinear),
        // The defaults: template light (re-illuminated selectively) and bilinear viewing.
        (0.3, IllumMethod::Template, Interp::Bilinear),
    ] {
        // Oblique light and a probe near the +x side: its shadow falls on the volume and,
        // beyond the volume's edge, on the table.
        let mut before_scene = blob_scene(mirror);
        before_scene.light.direction = DVec3::new(0.7, 0.4, 1.0).normalize_or_zero();
        before_scene.camera.yaw_deg = -20.0;
        if let Some(t) = before_scene.table.as_mut() {
            t.gap_um = 1.0;
        }
        if let Some(p) = before_scene.probe.as_mut() {
            p.a_um = DVec3::new(8.5, 6.0, 3.0);
            p.b_um = Some(DVec3::new(10.5, 7.0, 4.0));
        }
        let mut after_scene = before_scene.clone();
        if let Some(p) = after_scene.probe.as_mut() {
            p.a_um += DVec3::new(1.5, 2.0, 0.0);
            p.b_um = p.b_um.map(|b| b + DVec3::new(1.5, 2.0, 0.0));
        }
        let what = format!("mirror {mirror}, {method:?}, {interp:?}");
        let mut before = Session::new(
            model(&vol, &before_scene, method),
            &before_scene.camera,
            interp,
            fixed(4, true),
        )
        .expect("session");
        before.converge();
        let old_image = before.image();
        let plan = before
            .plan(after_scene.clone(), illum(method), interp)
            .expect("plan");
        let Some(Redraw::Invalidate(mask)) = plan.redraws.first().cloned() else {
            panic!(
                "{what}: a probe move is a local update, got {:?}",
                plan.redraws
            );
        };
        let want = full_render(&vol, &after_scene, method, interp);
        // Every pixel that changes is in the mask; the mask is a part of the view only.
        let (w, h) = (48u32, 40u32);
        let mut changed = 0;
        let mut changed_on_table = 0;
        let table = after_scene.table.expect("table");
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) as usize;
                if old_image.rgb[i].map(f32::to_bits) != want.rgb[i].map(f32::to_bits) {
                    changed += 1;
                    assert!(
                        mask.contains(x, y),
                        "{what}: changed pixel ({x}, {y}) unmarked"
                    );
                    if table_only(&plan.renderer, &table, x, y) {
                        changed_on_table += 1;
                    }
                }
            }
        }
        assert!(changed > 0, "{what}: the probe move changes the picture");
        assert!(
            mask.count() < (w * h) as usize * 3 / 5,
            "{what}: the mask covers {} of {} pixels",
            mask.count(),
            w * h
        );
        if method != IllumMethod::None {
            // The probe's shadow on the table: pixels that see only the table change too.
            assert!(changed_on_table > 0, "{what}: no table pixel changed");
        }
        let mut s = before.clone();
        let rays0 = s.refiner().rays_total();
        s.commit(plan);
        converge(&mut s, Budget::Rays(64));
        assert_bits_equal(&s.image(), &want, &what);
        let traced = s.refiner().rays_total() - rays0;
        assert!(
            traced <= mask.count() as u64,
            "{what}: {traced} rays for {} marked pixels",
            mask.count()
        );
    }
}

#[test]
fn the_probe_shadow_on_the_volume_is_redrawn_outside_the_probe_itself() {
    // A wide slab behind a probe, lit straight along z and seen obliquely: the probe's shadow
    // on the slab lies beside the probe on the screen.
    let vol = volume(
        [16, 16, 12],
        [1.0; 3],
        &[&|_, _, k| if k >= 8 { 1.0 } else { 0.0 }],
    );
    let mut sc = scene(vec![material([0.9, 0.9, 0.2], 0.8, 0.3, 0.1)], DVec3::Z);
    sc.camera.yaw_deg = 35.0;
    sc.camera.width = 40;
    sc.camera.height = 40;
    sc.probe = Some(Probe {
        a_um: DVec3::new(6.0, 8.0, 2.0),
        b_um: None,
        radius_um: 1.5,
        material: material([1.0; 3], 0.0, 2.0, 0.0),
    });
    let mut after = sc.clone();
    if let Some(p) = after.probe.as_mut() {
        p.a_um.y += 4.0;
    }
    let before = session(&vol, &sc, IllumMethod::Back, fixed(4, true));
    let plan = before
        .plan(after.clone(), illum(IllumMethod::Back), Interp::Trilinear)
        .expect("plan");
    let want = full_render(&vol, &after, IllumMethod::Back, Interp::Trilinear);
    // The pixels that meet the probe's blocks alone miss part of the change: the shadow.
    let direct = plan.renderer.pixels_meeting(&plan.rebuilt.changed_blocks);
    let old = before.image();
    let shadow_only = (0..want.rgb.len())
        .filter(|&i| old.rgb[i] != want.rgb[i] && !direct[i])
        .count();
    assert!(shadow_only > 0, "the shadow moves beside the probe");
    let mut s = before.clone();
    s.commit(plan);
    converge(&mut s, Budget::Rays(50));
    assert_bits_equal(&s.image(), &want, "probe shadow on the slab");
}

// ---------------------------------------------------------------------------------------
// What each interaction costs.

#[test]
fn a_colour_change_traces_zero_light_rays() {
    let vol = blobs(12);
    let sc = blob_scene(0.0);
    let mut s = session(&vol, &sc, IllumMethod::Back, fixed(8, true));
    let c0 = counters(&s);
    let mut after = sc.clone();
    after.channels[0].material.color = [0.3, 0.8, 0.2];
    after.exposure = 0.9;
    after.background = [0.1, 0.0, 0.0];
    s.show(after.clone(), illum(IllumMethod::Back), Interp::Trilinear)
        .expect("edit");
    converge(&mut s, Budget::Rays(200));
    let d = counters(&s) - c0;
    assert_eq!(
        (d.light_rays, d.light_fields_built),
        (0, 0),
        "light work for a colour change"
    );
    assert!(d.view_rays > 0, "the view is re-traced");
    let want = full_render(&vol, &after, IllumMethod::Back, Interp::Trilinear);
    assert_bits_equal(&s.image(), &want, "colour change");
}

#[test]
fn hiding_a_material_relights_only_when_it_absorbs_excitation_light() {
    let vol = blobs(12);
    let mut sc = blob_scene(0.0);
    // Channel 1 absorbs no excitation light: hiding it leaves the light fields.
    sc.channels[1].material.absorb_ex = sfpview::scene::Absorb::Scalar(0.0);
    sc.channels[0].material.absorb_ex = sfpview::scene::Absorb::PerMaterial(vec![0.3, 0.3, 0.3]);
    sc.channels[1].material.absorb_ex = sfpview::scene::Absorb::PerMaterial(vec![0.0, 0.0, 0.0]);
    for (hide, relights) in [(1usize, false), (0, true)] {
        let mut s = session(&vol, &sc, IllumMethod::Back, fixed(8, true));
        let c0 = counters(&s);
        let mut after = sc.clone();
        after.channels[hide].material.visible = false;
        s.show(after.clone(), illum(IllumMethod::Back), Interp::Trilinear)
            .expect("edit");
        converge(&mut s, Budget::Rays(300));
        let d = counters(&s) - c0;
        assert_eq!(
            d.light_fields_built > 0,
            relights,
            "hiding channel {hide}: relit"
        );
        let want = full_render(&vol, &after, IllumMethod::Back, Interp::Trilinear);
        assert_bits_equal(&s.image(), &want, &format!("channel {hide} hidden"));
    }
}

#[test]
fn a_translation_traces_view_rays_only_for_the_uncovered_pixels() {
    let vol = blobs(12);
    let mut sc = blob_scene(0.0);
    // A table wide enough that every pixel's ray meets the box or the table, so the view-ray
    // counter counts every traced pixel; a fractional base pan.
    if let Some(t) = sc.table.as_mut() {
        t.extent = 40.0;
    }
    sc.camera.pan_x_px = 0.3;
    sc.camera.pan_y_px = -0.7;
    let (w, h) = (48i64, 40i64);
    let mut s = session(&vol, &sc, IllumMethod::Back, fixed(4, true));
    assert_eq!(
        counters(&s).view_rays,
        (w * h) as u64,
        "every pixel meets the box or the table"
    );
    for (dx, dy) in [(13i64, -5i64), (-16, 0), (0, 9), (-70, 2)] {
        let c0 = counters(&s);
        sc.camera.pan_x_px += dx as f64;
        sc.camera.pan_y_px += dy as f64;
        let edits = s
            .show(sc.clone(), illum(IllumMethod::Back), Interp::Trilinear)
            .expect("edit");
        assert_eq!(
            edits,
            vec![Redraw::Translate {
                dx_px: dx,
                dy_px: dy
            }],
            "pan ({dx}, {dy})"
        );
        converge(&mut s, Budget::Rays(100));
        let kept = (w - dx.abs()).max(0) * (h - dy.abs()).max(0);
        let d = counters(&s) - c0;
        assert_eq!(
            d.view_rays,
            (w * h - kept) as u64,
            "pan ({dx}, {dy}): view rays"
        );
        assert_eq!(d.light_rays, 0, "pan ({dx}, {dy}): light rays");
        let want = full_render(&vol, &sc, IllumMethod::Back, Interp::Trilinear);
        assert_bits_equal(&s.image(), &want, &format!("pan ({dx}, {dy})"));
    }
    // A fractional pan change cannot be a translation: the view restarts.
    sc.camera.pan_x_px += 0.5;
    let edits = s
        .show(sc.clone(), illum(IllumMethod::Back), Interp::Trilinear)
        .expect("edit");
    assert_eq!(edits, vec![Redraw::Restart], "half-pixel pan");
    converge(&mut s, Budget::Rays(400));
    let want = full_render(&vol, &sc, IllumMethod::Back, Interp::Trilinear);
    assert_bits_equal(&s.image(), &want, "half-pixel pan");
}

#[test]
fn the_budget_is_respected_and_every_pixel_is_traced_once_from_scratch() {
    let vol = blobs(10);
    let sc = blob_scene(0.0);
    for n in [1u64, 7, 100] {
        let mut s = Session::new(
            model(&vol, &sc, IllumMethod::None),
            &sc.camera,
            Interp::Trilinear,
            fixed(8, true),
        )
        .expect("session");
        let c0 = counters(&s);
        let mut total = 0;
        loop {
            let before = counters(&s).view_rays;
            let p = s.step(Budget::Rays(n));
            assert!(p.rays <= n, "{} rays in a {n}-ray step", p.rays);
            assert!(
                counters(&s).view_rays - before <= n,
                "renderer rays in a {n}-ray step"
            );
            total += p.rays;
            if p.done {
                break;
            }
        }
        assert_eq!(total, 48 * 40, "budget {n}: each pixel traced once");
        assert!(counters(&s).view_rays - c0.view_rays <= total);
        let want = full_render(&vol, &sc, IllumMethod::None, Interp::Trilinear);
        assert_bits_equal(&s.image(), &want, &format!("budget {n}"));
    }
}

#[test]
fn blur_prevention_changes_the_order_of_work_never_the_final_image() {
    let vol = blobs(12);
    let sc = blob_scene(0.0);
    let mut after = sc.clone();
    // A small colour change: most pixels move by less than 1.5 %.
    after.channels[0].material.color = [0.97, 0.42, 0.1];
    let want = full_render(&vol, &after, IllumMethod::Back, Interp::Trilinear);
    let mut first = Vec::new();
    for blur in [true, false] {
        let mut s = session(&vol, &sc, IllumMethod::Back, fixed(8, blur));
        s.show(after.clone(), illum(IllumMethod::Back), Interp::Trilinear)
            .expect("edit");
        // The first response: iteration 0 done.
        while s.step(Budget::Rays(16)).iteration == 0 {}
        first.push(s.refiner().display().to_vec());
        converge(&mut s, Budget::Rays(64));
        assert_bits_equal(&s.image(), &want, &format!("blur prevention {blur}"));
    }
    assert_ne!(
        first[0], first[1],
        "blur prevention changes the first response"
    );
}

#[test]
fn a_one_voxel_line_between_raster_points_is_in_the_final_image() {
    // A one-voxel-wide bright line at x index 10, one voxel per pixel: raster columns at
    // d = 4 are 0, 4, 8, 12, so the raster never sees it.
    let vol = volume(
        [32, 32, 4],
        [1.0; 3],
        &[&|i, _, _| if i == 10 { 1.0 } else { 0.0 }],
    );
    let mut sc = scene(vec![material([1.0; 3], 1.0, 0.0, 0.0)], DVec3::Z);
    let diagonal = (32f64 * 32.0 * 2.0 + 16.0).sqrt();
    sc.camera.width = 32;
    sc.camera.height = 32;
    sc.camera.zoom = diagonal / 32.0;
    let mut s = Session::new(
        model(&vol, &sc, IllumMethod::None),
        &sc.camera,
        Interp::Trilinear,
        fixed(4, true),
    )
    .expect("session");
    while s.step(Budget::Rays(1)).iteration == 0 {}
    let shown = |s: &Session, x: usize| s.refiner().display()[16 * 32 + x][0];
    assert_eq!(
        shown(&s, 10),
        shown(&s, 8),
        "the first response interpolates the line away"
    );
    converge(&mut s, Budget::Rays(64));
    let want = full_render(&vol, &sc, IllumMethod::None, Interp::Trilinear);
    assert_bits_equal(&s.image(), &want, "thin line");
    assert!(
        shown(&s, 10) > shown(&s, 8) + 100 && shown(&s, 10) > shown(&s, 12) + 100,
        "the line is in the final image: {} vs {} / {}",
        shown(&s, 10),
        shown(&s, 8),
        shown(&s, 12)
    );
}

// ---------------------------------------------------------------------------------------
// The command line.

fn cli_command(argv: &[&str]) -> sfpview::cli::Command {
    sfpview::cli::Cli::try_parse_from(argv)
        .expect("arguments")
        .command
        .expect("a subcommand")
}

#[test]
fn render_progressive_writes_the_same_bytes_as_render() {
    let dir = tempfile::tempdir().expect("temp dir");
    let vol = blobs(12);
    for ext in ["png", "tif"] {
        let mut files = Vec::new();
        for progressive in [false, true] {
            let out = dir.path().join(format!("out-{progressive}.{ext}"));
            let out_s = out.to_str().expect("utf-8 path").to_owned();
            let mut argv = vec![
                "sfpview",
                "render",
                "--sample",
                "--interp",
                "trilinear",
                "--illum",
                "back",
                "--width",
                "37",
                "--height",
                "29",
                "--yaw",
                "30",
                "--pitch",
                "-20",
                "--pan-x",
                "2.5",
                "-o",
                &out_s,
            ];
            if progressive {
                argv.push("--progressive");
            }
            let sfpview::cli::Command::Render(args) = cli_command(&argv) else {
                panic!("not a render command");
            };
            sfpview::cli::render::render_volume(&args, vol.clone()).expect("render");
            files.push(std::fs::read(&out).expect("output"));
        }
        assert!(!files[0].is_empty());
        assert_eq!(
            files[0], files[1],
            "{ext}: --progressive gives the same bytes"
        );
    }
}

#[test]
fn bench_refine_writes_csv_and_chart_and_every_run_converges_exactly() {
    use sfpview::cli::bench_refine::{Settings, bench, write_outputs};
    use sfpview::image_error::eq1_percent;
    let dir = tempfile::tempdir().expect("temp dir");
    let out_dir = dir.path().join("bench");
    let out_s = out_dir.to_str().expect("utf-8 path").to_owned();
    // The command line parses.
    let cmd = cli_command(&[
        "sfpview",
        "bench",
        "refine",
        "--sample",
        "--out-dir",
        &out_s,
    ]);
    assert!(matches!(
        cmd,
        sfpview::cli::Command::Bench(sfpview::cli::bench::BenchArgs::Refine(_))
    ));
    let vol = blobs(12);
    let mut sc = blob_scene(0.0);
    sc.probe = None;
    sc.table = None;
    let settings = Settings {
        width: 40,
        height: 32,
        interp: Interp::Trilinear,
        illum: illum(IllumMethod::Back),
        step: Budget::Rays(200),
        options: fixed(8, true),
        repeat: 2,
        clock: ticking_clock(),
    };
    let report = bench(vol.clone(), sc.clone(), &settings).expect("bench");
    write_outputs(&report, &out_dir).expect("outputs");
    let csv = std::fs::read_to_string(out_dir.join("refine.csv")).expect("csv");
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("interaction,mode,step,elapsed_ms,rays,error_pct")
    );
    // The CSV holds every step of every run as measured, in order.
    let measured: Vec<(String, String, u32, f64, u64, f64)> = report
        .results
        .iter()
        .flat_map(|r| {
            [&r.scratch, &r.accelerated]
                .into_iter()
                .flat_map(move |run| {
                    run.rows.iter().map(move |row| {
                        (
                            r.interaction.to_owned(),
                            run.mode.name().to_owned(),
                            row.step,
                            row.elapsed_ms,
                            row.rays,
                            row.error_pct,
                        )
                    })
                })
        })
        .collect();
    let written: Vec<(String, String, u32, f64, u64, f64)> = lines
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            assert_eq!(f.len(), 6, "row {line}");
            (
                f[0].to_owned(),
                f[1].to_owned(),
                f[2].parse().expect("step"),
                f[3].parse().expect("elapsed_ms"),
                f[4].parse().expect("rays"),
                f[5].parse().expect("error_pct"),
            )
        })
        .collect();
    assert_eq!(written.len(), measured.len());
    for (w, m) in written.iter().zip(&measured) {
        assert_eq!((&w.0, &w.1, w.2, w.4), (&m.0, &m.1, m.2, m.4));
        assert!(
            (w.3 - m.3).abs() < 1e-3 && (w.5 - m.5).abs() < 1e-5,
            "{w:?} vs {m:?}"
        );
    }
    let seen: std::collections::BTreeSet<(&str, &str)> = written
        .iter()
        .map(|w| (w.0.as_str(), w.1.as_str()))
        .collect();
    assert_eq!(seen.len(), 8, "four interactions × two modes: {seen:?}");
    for r in &report.results {
        // From scratch the first image is blank: its error is that of a black image against
        // the full render of the new view, computed here on its own.
        let after = sfpview::cli::bench_refine::after_scene(
            r.interaction,
            &sfpview::cli::bench_refine::bench_scene(sc.clone(), &vol, 40, 32),
            &vol,
        );
        let full = full_render(&vol, &after, IllumMethod::Back, Interp::Trilinear).to_rgb8();
        let black = eq1_percent(&vec![0; full.len()], &full);
        assert!(black > 1.0, "{}: the view shows something", r.interaction);
        assert!(
            (r.scratch.rows[0].error_pct - black).abs() < 1e-9,
            "{}: scratch starts blank: {} vs {black}",
            r.interaction,
            r.scratch.rows[0].error_pct
        );
        // Each mode's model update is counted in its times.
        assert!(
            r.scratch.rows[0].elapsed_ms >= r.scratch_prepare_ms,
            "{}",
            r.interaction
        );
        assert!(
            r.accelerated.rows[0].elapsed_ms >= r.prepare_ms,
            "{}",
            r.interaction
        );
    }
    for r in &report.results {
        assert!(
            r.scratch.exact && r.accelerated.exact,
            "{}: exact",
            r.interaction
        );
        let last = |run: &sfpview::refine::measure::Run| run.rows.last().map(|r| r.error_pct);
        assert_eq!(
            last(&r.scratch),
            Some(0.0),
            "{}: scratch ends at 0 %",
            r.interaction
        );
        assert_eq!(last(&r.accelerated), Some(0.0), "{}", r.interaction);
    }
    let translation = report
        .results
        .iter()
        .find(|r| r.interaction == "translation")
        .expect("translation");
    let rays = |run: &sfpview::refine::measure::Run| run.rows.last().map_or(0, |r| r.rays);
    assert_eq!(
        rays(&translation.scratch),
        40 * 32,
        "scratch traces every pixel"
    );
    assert_eq!(
        rays(&translation.accelerated),
        40 * 32 - (40 - 13) * 32,
        "accelerated traces the uncovered third"
    );
    let png = image::open(out_dir.join("refine.png")).expect("chart");
    assert_eq!((png.width(), png.height()), (1200, 900));
    let mut names: Vec<String> = std::fs::read_dir(&out_dir)
        .expect("dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["refine.csv", "refine.png"], "no temp files left");
}

// ---------------------------------------------------------------------------------------
// The bundled sample and a real stack.

/// The four bench interactions on `vol` with its default scene (plus a table and a probe) at
/// a small size: every run converges to the full render bit for bit, the probe move refines
/// part of the view only, the translation only the uncovered third.
fn interactions_are_exact_on(vol: Volume, what: &str, method: IllumMethod, interp: Interp) {
    use sfpview::cli::bench_refine::{Settings, bench};
    let sc = sfpview::scene::defaults::default_scene(&vol);
    let settings = Settings {
        width: 56,
        height: 48,
        interp,
        // A coarser light lattice: the mask's lattice cells are R = 2 voxels.
        illum: IllumOptions {
            method,
            rho: 1,
            light_reduce: 2,
        },
        step: Budget::Rays(300),
        // The default, timed schedule, on a clock that only the refiner's readings move.
        options: RefinerOptions::default(),
        repeat: 1,
        clock: ticking_clock(),
    };
    let report = bench(vol, sc, &settings).expect("bench");
    for r in &report.results {
        assert!(
            r.scratch.exact && r.accelerated.exact,
            "{what}, {}: converged images equal the full render",
            r.interaction
        );
        let rays = |run: &sfpview::refine::measure::Run| run.rows.last().map_or(0, |r| r.rays);
        match r.interaction {
            "probe_move" => assert!(
                r.marked_px.is_some_and(|n| n < 56 * 48) && rays(&r.accelerated) < 56 * 48,
                "{what}: the probe move marks {:?} pixels, traces {}",
                r.marked_px,
                rays(&r.accelerated)
            ),
            "translation" => assert_eq!(rays(&r.accelerated), 18 * 48, "{what}: uncovered only"),
            _ => {}
        }
    }
}

#[test]
fn the_bundled_sample_converges_exactly_for_every_interaction() {
    // The defaults: template light (re-illuminated selectively), bilinear viewing.
    interactions_are_exact_on(
        sfpview::sample::bundled(),
        "bundled sample",
        IllumMethod::Template,
        Interp::Bilinear,
    );
}

#[test]
fn a_real_stack_converges_exactly_for_every_interaction() {
    let Some(path) = crate::util::require_shared_file("data/xyzc_16bit__dna_conf_wf.tif") else {
        return;
    };
    let options = sfpview::volume::LoadOptions {
        memory_budget_bytes: 1 << 30,
        time_point: 0,
        progress: None,
        cancel: None,
    };
    let vol = sfpview::volume::load(&path, &options).expect("the stack loads");
    interactions_are_exact_on(vol, "dna_conf_wf", IllumMethod::Template, Interp::Trilinear);
}
