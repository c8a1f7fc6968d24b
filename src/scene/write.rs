//! The scene as a SPEC §7 file: every key written (nothing left to the defaults), so that
//! [`super::json::parse`] of the text gives back the same [`Scene`] on the same volume and
//! `sfpview render --scene` shows the same view.
//!
//! Numbers are written in the shortest form that reads back to the same `f64` (serde_json's
//! `float_roundtrip`). `"labels": null` is written for a scene without a label channel (an
//! absent key would take the volume's own); the table and the probe appear only when present.

use super::{Absorb, MaterialStyle, Scene};
use serde_json::{Map, Value, json};

/// The scene as a JSON value with every SPEC §7 key.
pub fn to_value(scene: &Scene) -> Value {
    let mut root = Map::new();
    let channels = scene
        .channels
        .iter()
        .map(|c| {
            let mut obj = material(&c.material);
            obj.insert("window".to_owned(), json!(c.window));
            Value::Object(obj)
        })
        .collect();
    root.insert("channels".to_owned(), Value::Array(channels));
    let labels = scene.labels.as_ref().map_or(Value::Null, |l| {
        let materials: Map<String, Value> = l
            .materials
            .iter()
            .map(|(value, m)| (value.to_string(), Value::Object(material(m))))
            .collect();
        json!({"channel": l.channel, "materials": materials})
    });
    root.insert("labels".to_owned(), labels);
    let d = scene.light.direction;
    root.insert(
        "light".to_owned(),
        json!({"direction": [d.x, d.y, d.z], "intensity": scene.light.intensity}),
    );
    let c = &scene.camera;
    root.insert(
        "camera".to_owned(),
        json!({
            "yaw": c.yaw_deg, "pitch": c.pitch_deg, "zoom": c.zoom,
            "pan_x": c.pan_x_px, "pan_y": c.pan_y_px, "width": c.width, "height": c.height
        }),
    );
    root.insert("exposure".to_owned(), json!(scene.exposure));
    root.insert("background".to_owned(), json!(scene.background));
    if let Some(t) = &scene.table {
        root.insert(
            "table".to_owned(),
            json!({"gap": t.gap_um, "extent": t.extent, "albedo": t.albedo, "mirror": t.mirror}),
        );
    }
    if let Some(p) = &scene.probe {
        let mut obj = material(&p.material);
        obj.insert("a".to_owned(), json!(p.a_um.to_array()));
        if let Some(b) = p.b_um {
            obj.insert("b".to_owned(), json!(b.to_array()));
        }
        obj.insert("radius".to_owned(), json!(p.radius_um));
        root.insert("probe".to_owned(), Value::Object(obj));
    }
    Value::Object(root)
}

/// The scene file's text: [`to_value`], pretty-printed, with a final newline.
pub fn to_string(scene: &Scene) -> String {
    let mut text = serde_json::to_string_pretty(&to_value(scene)).unwrap_or_default();
    text.push('\n');
    text
}

/// A material's five keys.
fn material(m: &MaterialStyle) -> Map<String, Value> {
    let absorb = |a: &Absorb| match a {
        Absorb::Scalar(x) => json!(x),
        Absorb::PerMaterial(v) => json!(v),
    };
    let mut obj = Map::new();
    obj.insert("color".to_owned(), json!(m.color));
    obj.insert("scatter".to_owned(), json!(m.scatter));
    obj.insert("absorb_ex".to_owned(), absorb(&m.absorb_ex));
    obj.insert("absorb_em".to_owned(), absorb(&m.absorb_em));
    obj.insert("visible".to_owned(), json!(m.visible));
    obj
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::MaterialStyle;
    use crate::scene::defaults::{default_probe, default_scene, default_table};
    use crate::scene::json::parse;
    use crate::volume::{Channel, ChannelData, ChannelKind, SourceInfo, Volume};
    use glam::DVec3;

    fn volume() -> Volume {
        let n = 6 * 5 * 4;
        let grey = Channel {
            name: Some("grey".into()),
            kind: ChannelKind::Grey,
            data: ChannelData::U16((0..n).map(|i| (i * 97 % 1000) as u16).collect()),
        };
        let labels = Channel {
            name: Some("cells".into()),
            kind: ChannelKind::Label,
            data: ChannelData::U8((0..n).map(|i| (i % 3) as u8).collect()),
        };
        Volume {
            dims: [6, 5, 4],
            voxel_size_um: Some([0.3, 0.3, 1.1]),
            channels: vec![grey, labels],
            source: SourceInfo::generated(),
        }
    }

    #[test]
    fn a_written_scene_parses_back_to_itself() {
        let v = volume();
        let mut scene = default_scene(&v);
        scene.channels[0].window = [12.5, 987.25];
        scene.channels[0].material.absorb_ex = Absorb::PerMaterial(vec![0.1, 0.2, 0.3, 0.4]);
        scene.channels[0].material.color = [0.1, 1.0 / 3.0, 0.7];
        scene.camera.yaw_deg = 31.7;
        scene.camera.pitch_deg = -12.25;
        scene.camera.zoom = 1.75;
        scene.camera.pan_x_px = -3.0;
        scene.camera.pan_y_px = 0.5;
        scene.camera.width = 333;
        scene.camera.height = 222;
        scene.exposure = 1.3;
        scene.background = [0.0, 0.1, 0.2];
        scene.light.direction = DVec3::new(0.3, 0.5, 1.0) / DVec3::new(0.3, 0.5, 1.0).length();
        scene.table = Some(default_table(v.extent_um()));
        let mut probe = default_probe(&v);
        probe.b_um = Some(DVec3::new(1.0, 0.25, 3.0));
        scene.probe = Some(probe);
        if let Some(labels) = scene.labels.as_mut() {
            labels.materials.insert(
                2,
                MaterialStyle {
                    color: [0.5, 0.25, 0.125],
                    scatter: 0.3,
                    absorb_ex: Absorb::Scalar(0.2),
                    absorb_em: Absorb::Scalar(0.05),
                    visible: false,
                },
            );
        }
        let back = parse(&to_string(&scene), &v).expect("parses");
        assert_eq!(back.channels, scene.channels);
        assert_eq!(back.labels, scene.labels);
        assert_eq!(back.camera, scene.camera);
        assert_eq!(back.table, scene.table);
        assert_eq!(back.probe, scene.probe);
        assert_eq!(
            (back.exposure, back.background),
            (scene.exposure, scene.background)
        );
        assert!((back.light.direction - scene.light.direction).length() < 1e-15);
        // The light direction is normalised again on reading: a second round trip moves it
        // by rounding only.
        let again = parse(&to_string(&back), &v).expect("parses again");
        assert!((again.light.direction - scene.light.direction).length() < 1e-15);
        assert_eq!(again.probe, scene.probe);
    }

    #[test]
    fn a_scene_without_labels_says_so() {
        let v = volume();
        let mut scene = default_scene(&v);
        assert!(
            scene.labels.is_some(),
            "the volume proposes its label channel"
        );
        // Both channels grey: the label channel gets a style of its own.
        scene.labels = None;
        let mut second = scene.channels[0].clone();
        second.window = [0.0, 2.0];
        scene.channels.push(second);
        let text = to_string(&scene);
        assert!(text.contains("\"labels\": null"), "{text}");
        let back = parse(&text, &v).expect("parses");
        assert_eq!(back.labels, None);
        assert_eq!(back.channels, scene.channels);
    }
}
