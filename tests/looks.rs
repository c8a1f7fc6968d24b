//! The default look (issue 11 part 6: "defaults that look right on a new stack"), on the real
//! stacks of `../shared/data` and the bundled sample: no channel hidden by another, bright
//! specimens, labels in distinct saturated colours, the box filling the view.

use crate::util::{shared_stack, synthetic};
use sfpview::illumination::{IllumMethod, IllumOptions};
use sfpview::render::{Counters, Image, Model, Renderer};
use sfpview::scene::Scene;
use sfpview::scene::defaults::{DEFAULT_FILL, default_scene};
use sfpview::viewing::Interp;
use sfpview::volume::Volume;
use std::sync::Arc;

/// The view side of these renders, pixels.
const VIEW_PX: u32 = 160;

/// The default scene of `volume` at `VIEW_PX`², as the program shows it.
fn scene_of(volume: &Volume) -> Scene {
    let mut scene = default_scene(volume);
    scene.camera.width = VIEW_PX;
    scene.camera.height = VIEW_PX;
    scene
}

/// `scene` on `volume`, rendered as the program does by default (template light, bilinear).
fn render(volume: &Arc<Volume>, scene: &Scene) -> Image {
    let model = Model::new(
        Arc::clone(volume),
        scene.clone(),
        IllumOptions::default(),
        Arc::new(Counters::default()),
    )
    .expect("model");
    Renderer::new(Arc::new(model), &scene.camera, Interp::Bilinear)
        .expect("renderer")
        .render_image()
        .expect("image")
}

/// The 8-bit display pixels of `image`.
fn display(image: &Image) -> Vec<[u8; 3]> {
    image
        .to_rgb8()
        .chunks_exact(3)
        .map(|p| [p[0], p[1], p[2]])
        .collect()
}

/// Each channel's light in the picture with every channel shown, as a fraction of its light
/// when it is shown alone (the others hidden). Two channels, magenta and green by default:
/// red is channel 0's light, green channel 1's.
fn kept_light(volume: Volume) -> [f64; 2] {
    let volume = Arc::new(volume);
    let scene = scene_of(&volume);
    assert_eq!(scene.channels.len(), 2);
    assert_eq!(
        (
            scene.channels[0].material.color,
            scene.channels[1].material.color
        ),
        ([1.0, 0.0, 1.0], [0.0, 1.0, 0.0])
    );
    let sum = |image: &Image, c: usize| image.rgb.iter().map(|p| f64::from(p[c])).sum::<f64>();
    let both = render(&volume, &scene);
    let alone = |shown: usize, component: usize| {
        let mut s = scene.clone();
        s.channels[1 - shown].material.visible = false;
        sum(&both, component) / sum(&render(&volume, &s), component)
    };
    [alone(0, 0), alone(1, 1)]
}

#[test]
fn the_widefield_channel_does_not_hide_the_confocal_one() {
    // Channel 2 is the same nucleus seen widefield: a blurred copy around channel 1.
    let Some(volume) = shared_stack("xyzc_16bit__dna_conf_wf.tif") else {
        return;
    };
    let kept = kept_light(volume);
    println!("dna_conf_wf: light kept with both shown {kept:?}");
    for (c, k) in kept.iter().enumerate() {
        assert!(
            *k > 0.6,
            "channel {} keeps only {:.0} % of its light beside the other",
            c + 1,
            100.0 * k
        );
    }
}

#[test]
fn channels_that_do_not_overlap_keep_their_light() {
    let spots = shared_stack("xyzc_16bit__spots.tif");
    for (name, volume) in [
        ("sample", Some(crate::sample::bundled().clone())),
        ("spots", spots),
    ] {
        let Some(volume) = volume else { continue };
        let kept = kept_light(volume);
        println!("{name}: light kept with both shown {kept:?}");
        assert!(kept.iter().all(|&k| k > 0.8), "{name}: {kept:?}");
    }
}

/// The brightest channel of the display pixels that show something (above 2 of 255).
fn lit_brightness(pixels: &[[u8; 3]]) -> Vec<u8> {
    pixels
        .iter()
        .map(|p| p[0].max(p[1]).max(p[2]))
        .filter(|&m| m > 2)
        .collect()
}

#[test]
fn every_stack_opens_bright_without_washing_out() {
    // Each stack with its default scene, and the nucleus stack's confocal channel alone (as
    // README's second picture shows it: `{"channels": [{}, {"visible": false}]}`).
    let mut views: Vec<(String, Arc<Volume>, Scene)> = Vec::new();
    let mut add = |name: &str, volume: Volume, text: &str| {
        let volume = Arc::new(volume);
        let mut scene = sfpview::scene::json::parse(text, &volume).expect("scene");
        scene.camera.width = VIEW_PX;
        scene.camera.height = VIEW_PX;
        views.push((name.to_owned(), volume, scene));
    };
    add("sample", crate::sample::bundled().clone(), "{}");
    for name in [
        "xyzc_16bit__dna_conf_wf.tif",
        "xyz_calibrated_16bit__golgi_bfa.tif",
        "xyzc_16bit__spots.tif",
    ] {
        if let Some(volume) = shared_stack(name) {
            add(name, volume, "{}");
        }
    }
    if let Some(volume) = shared_stack("xyzc_16bit__dna_conf_wf.tif") {
        add(
            "confocal channel alone",
            volume,
            r#"{"channels": [{}, {"visible": false}]}"#,
        );
    }
    for (name, volume, scene) in views {
        // As it opens, and turned (a flat specimen seen obliquely shows longer paths).
        for (yaw_deg, pitch_deg) in [(0.0, 0.0), (35.0, -25.0)] {
            let mut scene = scene.clone();
            (scene.camera.yaw_deg, scene.camera.pitch_deg) = (yaw_deg, pitch_deg);
            let pixels = display(&render(&volume, &scene));
            let mut lit = lit_brightness(&pixels);
            lit.sort_unstable();
            let p99 = lit[(lit.len() - 1) * 99 / 100];
            let clipped = lit.iter().filter(|&&m| m == 255).count() as f64 / lit.len() as f64;
            let view = format!("{name} at yaw {yaw_deg} pitch {pitch_deg}");
            println!(
                "{view}: brightest 1 % from {p99}, {:.1} % clipped",
                100.0 * clipped
            );
            // The brightest structures are bright (0.6 and more; where channels overlap, as
            // on the nucleus stack, each is more transparent and dimmer than alone), and only
            // a small part of the picture clips.
            assert!(
                p99 >= 153,
                "{view}: the brightest 1 % of the picture start at {p99}"
            );
            assert!(clipped < 0.15, "{view}: {:.1} % clipped", 100.0 * clipped);
        }
    }
}

/// Hue (0..360°) and saturation of an 8-bit colour.
fn hue_saturation(p: [u8; 3]) -> (f64, f64) {
    let [r, g, b] = p.map(|c| f64::from(c) / 255.0);
    let max = r.max(g).max(b);
    let delta = max - r.min(g).min(b);
    if delta <= 0.0 {
        return (0.0, 0.0);
    }
    let hue = if max == r {
        60.0 * ((g - b) / delta).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / delta + 2.0)
    } else {
        60.0 * ((r - g) / delta + 4.0)
    };
    (hue, delta / max)
}

#[test]
fn a_label_image_opens_as_labels_in_distinct_saturated_colours() {
    let Some(volume) = shared_stack("platynereis_tp7_nuclei_gt_labels.tif") else {
        return;
    };
    let volume = Arc::new(volume);
    let scene = scene_of(&volume);
    // The label test takes its only channel as labels: 36 labels, each its own material.
    let labels = scene.labels.as_ref().expect("shown as labels");
    assert_eq!((labels.channel, labels.materials.len()), (0, 36));
    assert!(scene.channels.is_empty());
    let pixels = display(&render(&volume, &scene));
    let lit: Vec<[u8; 3]> = pixels
        .iter()
        .copied()
        .filter(|p| p.iter().copied().max().unwrap_or(0) > 40)
        .collect();
    let saturated: Vec<f64> = lit
        .iter()
        .map(|&p| hue_saturation(p))
        .filter(|&(_, s)| s >= 0.5)
        .map(|(h, _)| h)
        .collect();
    let share = saturated.len() as f64 / lit.len() as f64;
    // Twelve hue sectors of 30°: how many hold at least 1 % of the coloured pixels.
    let mut sectors = [0_usize; 12];
    for h in &saturated {
        sectors[(*h / 30.0) as usize % 12] += 1;
    }
    let used = sectors
        .iter()
        .filter(|&&n| n * 100 >= saturated.len())
        .count();
    println!(
        "labels: {} lit pixels, {:.0} % saturated, hue sectors {sectors:?}",
        lit.len(),
        100.0 * share
    );
    assert!(
        share > 0.8,
        "{:.0} % of the labels' pixels saturated",
        100.0 * share
    );
    assert!(used >= 9, "only {used} of 12 hue sectors: {sectors:?}");
}

#[test]
fn the_box_face_spans_the_default_share_of_the_view() {
    // A box of 40 × 20 × 10 µm at density 1 seen along z in a 200 × 100 view: its x side
    // spans 95 % of the shorter image side (95 pixels), its y side half of that.
    let volume = synthetic::volume([40, 20, 10], [1.0; 3], &[&|_, _, _| 1.0]);
    let mut scene = default_scene(&volume);
    scene.channels[0].window = [0.0, 1.0];
    scene.camera.width = 200;
    scene.camera.height = 100;
    let image = synthetic::renderer(&volume, &scene, IllumMethod::Template, Interp::Bilinear)
        .render_image()
        .expect("image");
    let lit = |x: u32, y: u32| synthetic::pixel(&image, x, y)[0] > 1e-3;
    let row = (0..200).filter(|&x| lit(x, 50)).count() as f64;
    let column = (0..100).filter(|&y| lit(100, y)).count() as f64;
    let (want_row, want_column) = (DEFAULT_FILL * 100.0, DEFAULT_FILL * 50.0);
    assert!((row - want_row).abs() <= 1.0, "{row} of {want_row} pixels");
    assert!(
        (column - want_column).abs() <= 1.0,
        "{column} of {want_column} pixels"
    );
}
