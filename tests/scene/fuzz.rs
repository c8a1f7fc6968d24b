//! Seeded mutation fuzzing of the scene file (issue 13 item 6): valid scene files mutated by
//! byte flips, deletions, insertions of odd tokens, truncation, type swaps, extreme numbers,
//! NaN-like strings, unknown and duplicate keys, and deep nesting. Every mutant parses, or
//! fails with one error line that names a key the mutant has (or, for text that is not JSON,
//! its position) — never a panic; and every scene it parses to holds only values its keys'
//! rules allow.

use super::{float1, grey_and_labels, grey2};
use serde_json::Value;
use sfpview::error::SceneError;
use sfpview::sample::SplitMix64;
use sfpview::scene::json;
use sfpview::scene::validate::MAX_IMAGE_SIDE_PX;
use sfpview::scene::{Absorb, MaterialStyle, Scene};
use sfpview::volume::Volume;
use std::panic::{AssertUnwindSafe, catch_unwind};

/// Valid scene files that between them give every key (SPEC §7's example among them).
const SEEDS: &[&str] = &[
    r#"{
  "channels": [
    {"window": [100, 3000], "color": [1, 0.2, 0.1], "scatter": 0.5,
     "absorb_ex": 0.05, "absorb_em": 0.05, "visible": true}
  ],
  "labels": {"channel": 1, "materials": {"1": {"color": [0,1,0], "scatter": 1, "absorb_ex": 0.1, "absorb_em": 0.1}}},
  "light": {"direction": [0.3, 0.5, 1.0], "intensity": 1.0},
  "camera": {"yaw": 0, "pitch": 0, "zoom": 1, "pan_x": 0, "pan_y": 0, "width": 512, "height": 512},
  "exposure": 1.0,
  "background": [0, 0, 0],
  "table": {"gap": 2.0, "extent": 1.5, "albedo": [0.8, 0.8, 0.8], "mirror": 0.0},
  "probe": {"a": [10, 10, 5], "b": [40, 30, 12], "radius": 0.5, "color": [1, 1, 1],
            "scatter": 1.0, "absorb_ex": 0.1, "absorb_em": 0.1}
}"#,
    r#"{"channels": [{"window": [0, 10], "absorb_ex": [0.1, 0.2], "absorb_em": [0.3, 0.1]}, {"visible": false, "color": [0.5, 0.5, 0]}],
  "labels": null, "table": {"albedo": 0.3, "mirror": 1}, "probe": {"b": null, "a": [1, 1, 1], "visible": false},
  "camera": {"width": 640.0, "height": 1, "zoom": 0.25, "pan_x": -12.5, "yaw": 370}, "background": [0.1, 0.2, 0.3]}"#,
    r#"{"labels": {"channel": 0, "materials": {"7": {"color": [0.1, 0.2, 0.3]}, "-2": {"visible": false, "absorb_ex": [0, 0.5, 1]}}},
  "light": {"direction": [0, 0, 5], "intensity": 0}, "exposure": 0}"#,
    r#"{"table": {}, "probe": {}, "light": {}, "camera": {}, "channels": []}"#,
];

/// Tokens an editor slip or a careless generator leaves in a file.
const TOKENS: &[&str] = &[
    "null",
    "true",
    "false",
    "\"NaN\"",
    "NaN",
    "\"Infinity\"",
    "Infinity",
    "-Infinity",
    "\"-inf\"",
    "1e309",
    "-1e309",
    "1e308",
    "5e-324",
    "18446744073709551616",
    "-0",
    "0x10",
    "[]",
    "{}",
    ",",
    ":",
    "\"",
    "\"zz\": 1,",
    "\\u0000",
    "é",
];

/// Numbers at the edges of every range.
const EXTREMES: &[f64] = &[
    1e308,
    -1e308,
    5e-324,
    -5e-324,
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    16_384.0,
    16_385.0,
    1e15,
    9_007_199_254_740_992.0,
    1.8e19,
];

/// Values of every JSON kind, for type swaps.
fn swap_value(rng: &mut SplitMix64) -> Value {
    let choices = [
        Value::Null,
        Value::Bool(rng.below(2) == 0),
        serde_json::json!(EXTREMES[rng.below(EXTREMES.len() as u64) as usize]),
        serde_json::json!(u64::MAX),
        serde_json::json!(i64::MIN),
        Value::String("NaN".into()),
        Value::String("inf".into()),
        Value::String("1".into()),
        Value::String(String::new()),
        serde_json::json!([]),
        serde_json::json!([1, 2, 3]),
        serde_json::json!([0, 0, 0]),
        serde_json::json!([[1], [2]]),
        serde_json::json!({}),
        serde_json::json!({"a": 1}),
    ];
    choices[rng.below(choices.len() as u64) as usize].clone()
}

/// Every node of `v`, as JSON pointers.
fn pointers(v: &Value, at: String, out: &mut Vec<String>) {
    match v {
        Value::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                pointers(item, format!("{at}/{i}"), out);
            }
        }
        Value::Object(map) => {
            for (k, item) in map {
                let escaped = k.replace('~', "~0").replace('/', "~1");
                pointers(item, format!("{at}/{escaped}"), out);
            }
        }
        _ => {}
    }
    out.push(at);
}

const PLACEHOLDER: &str = "\u{1}placeholder\u{1}";

/// `text` with the node at a random pointer replaced by `replacement(node)` (JSON text);
/// `None` when `text` is not JSON.
fn replace_node(
    text: &str,
    rng: &mut SplitMix64,
    replacement: impl FnOnce(&Value, &mut SplitMix64) -> String,
) -> Option<String> {
    let mut root: Value = serde_json::from_str(text).ok()?;
    let mut all = Vec::new();
    pointers(&root, String::new(), &mut all);
    let at = &all[rng.below(all.len() as u64) as usize];
    let node = root.pointer_mut(at)?;
    let new = replacement(node, rng);
    *node = Value::String(PLACEHOLDER.into());
    let quoted = serde_json::to_string(PLACEHOLDER).ok()?;
    Some(
        serde_json::to_string(&root)
            .ok()?
            .replacen(&quoted, &new, 1),
    )
}

/// `node` (an object) as JSON text with its first key given twice (`duplicate`) or renamed;
/// `None` for anything else.
fn rekeyed(node: &Value, duplicate: bool) -> Option<String> {
    let map = node.as_object()?;
    let mut members = map.iter().map(|(k, v)| (Value::String(k.clone()), v));
    let (k, v) = members.next()?;
    let first = if duplicate {
        format!("{k}: {v}, {k}: {v}")
    } else {
        format!("{}: {v}", Value::String(format!("{}s", k.as_str()?)))
    };
    let rest = members.map(|(k, v)| format!(", {k}: {v}"));
    Some(format!("{{{first}{}}}", rest.collect::<String>()))
}

/// One mutation of `text`.
fn mutate(text: &str, rng: &mut SplitMix64) -> String {
    let bytes = text.as_bytes();
    let at = rng.below(bytes.len() as u64 + 1) as usize;
    // Cut points on character boundaries, so the text stays UTF-8 (as `read_to_string`
    // demands before the parser sees it).
    let boundary = |mut i: usize| {
        while !text.is_char_boundary(i) {
            i -= 1;
        }
        i
    };
    let at = boundary(at);
    let kind = rng.below(10);
    let structural = match kind {
        // A byte flipped to another JSON-ish character.
        0 if at < text.len() => {
            let alphabet = b"{}[],:\"0123456789-+.eEtrufalsn \n\\x";
            let c = alphabet[rng.below(alphabet.len() as u64) as usize] as char;
            let end = (at + 1..=text.len())
                .find(|&i| text.is_char_boundary(i))
                .unwrap_or(text.len());
            return format!("{}{c}{}", &text[..at], &text[end..]);
        }
        // A few bytes deleted.
        1 => {
            let end = boundary((at + 1 + rng.below(8) as usize).min(text.len()));
            return format!("{}{}", &text[..at], &text[end.max(at)..]);
        }
        // An odd token inserted.
        2 => {
            let token = TOKENS[rng.below(TOKENS.len() as u64) as usize];
            return format!("{}{token}{}", &text[..at], &text[at..]);
        }
        // Truncated.
        3 => return text[..at].to_owned(),
        // A value swapped for one of another kind.
        4 => replace_node(text, rng, |_, rng| swap_value(rng).to_string()),
        // A number at the edge of a range.
        5 => replace_node(text, rng, |node, rng| {
            let v = EXTREMES[rng.below(EXTREMES.len() as u64) as usize];
            if node.is_number() || rng.below(4) == 0 {
                serde_json::json!(v).to_string()
            } else {
                node.to_string()
            }
        }),
        // Deeply nested lists or objects (serde_json stops at 128 levels).
        6 => replace_node(text, rng, |node, rng| {
            let depth = [2, 20, 127, 128, 129, 5_000][rng.below(6) as usize];
            if rng.below(2) == 0 {
                format!("{}{node}{}", "[".repeat(depth), "]".repeat(depth))
            } else {
                format!("{}{node}{}", "{\"k\": ".repeat(depth), "}".repeat(depth))
            }
        }),
        // A key renamed (an unknown key) or an object given a duplicate key.
        7 => replace_node(text, rng, |node, rng| {
            rekeyed(node, rng.below(2) == 0).unwrap_or_else(|| node.to_string())
        }),
        // A NaN-like string or bare word where a number was.
        8 => replace_node(text, rng, |node, rng| {
            if node.is_number() {
                ["\"NaN\"", "\"1e999\"", "\"-0\"", "NaN", "Infinity"][rng.below(5) as usize]
                    .to_owned()
            } else {
                node.to_string()
            }
        }),
        // An unknown key added to an object.
        _ => replace_node(text, rng, |node, _| match node {
            Value::Object(map) => {
                let mut map = map.clone();
                map.insert("unknown_key".into(), Value::from(1));
                Value::Object(map).to_string()
            }
            _ => node.to_string(),
        }),
    };
    structural.unwrap_or_else(|| text.to_owned())
}

/// Does `root` have the node at an error's key path (`channels[1].window`,
/// `labels.materials."3".color`, `(scene)`)? Keys may hold any character (`[]probes`), so
/// each step tries every key of the object that the path continues with.
fn has_node(root: &Value, key: &str) -> bool {
    fn walk(node: &Value, rest: &str) -> bool {
        if rest.is_empty() {
            return true;
        }
        if let (Some(index), true) = (rest.strip_prefix('['), node.is_array()) {
            let Some((i, after)) = index.split_once(']') else {
                return false;
            };
            return i
                .parse::<usize>()
                .ok()
                .and_then(|i| node.get(i))
                .is_some_and(|n| walk(n, after.strip_prefix('.').unwrap_or(after)));
        }
        let Some(map) = node.as_object() else {
            return false;
        };
        map.iter().any(|(k, v)| {
            // A key as it is, or quoted and escaped as a JSON string.
            [k.clone(), Value::String(k.clone()).to_string()]
                .iter()
                .any(|name| {
                    rest.strip_prefix(name.as_str()).is_some_and(|after| {
                        (after.is_empty() || after.starts_with(['.', '[']))
                            && walk(v, after.strip_prefix('.').unwrap_or(after))
                    })
                })
        })
    }
    key == "(scene)" || walk(root, key)
}

/// What an error must be: one line, naming a key of `text` (or its parent, for a required
/// key that is missing) or giving the position of a syntax error.
fn check_error(text: &str, err: &SceneError) {
    let message = err.to_string();
    assert!(
        !message.is_empty() && !message.contains('\n'),
        "{text}\n→ not one line: {message:?}"
    );
    match err {
        SceneError::Json(msg) => assert!(
            msg.contains(" at line ") && msg.contains(" column "),
            "{text}\n→ a JSON error without its position: {msg}"
        ),
        SceneError::UnknownKey { key } | SceneError::Invalid { key, .. } => {
            assert!(message.contains(key.as_str()), "{text}\n→ {message}");
            match serde_json::from_str::<Value>(text) {
                Ok(root) => {
                    let required = message.contains("required");
                    let at = if required {
                        key.rsplit_once('.').map_or("(scene)", |(parent, _)| parent)
                    } else {
                        key
                    };
                    assert!(
                        has_node(&root, at),
                        "{text}\n→ names `{key}`, which the file does not have: {message}"
                    );
                }
                // A key error found before a later syntax error: the key's last name is in
                // the text (or it is the whole file).
                Err(_) if key == "(scene)" => {}
                Err(_) => {
                    // The last name of the path, list indices dropped.
                    let mut names = key.as_str();
                    while let Some(open) = names.strip_suffix(']').and_then(|n| n.rfind('[')) {
                        names = &names[..open];
                    }
                    let last = names.rsplit('.').next().unwrap_or(names).trim_matches('"');
                    assert!(
                        text.contains(last),
                        "{text}\n→ names `{key}`, not in the text: {message}"
                    );
                }
            }
        }
        other => panic!("{text}\n→ an error of no known kind: {other:?}"),
    }
}

fn check_material(text: &str, m: &MaterialStyle) {
    assert!(m.color.iter().all(|c| (0.0..=1.0).contains(c)), "{text}");
    assert!(m.scatter.is_finite() && m.scatter >= 0.0, "{text}");
    for a in [&m.absorb_ex, &m.absorb_em] {
        let ok = |v: &f64| v.is_finite() && *v >= 0.0;
        match a {
            Absorb::Scalar(v) => assert!(ok(v), "{text}"),
            Absorb::PerMaterial(list) => assert!(!list.is_empty() && list.iter().all(ok), "{text}"),
        }
    }
}

/// What a parsed scene must be: every value within its key's rule.
fn check_scene(text: &str, scene: &Scene) {
    for ch in &scene.channels {
        assert!(ch.window[0] < ch.window[1], "{text}");
        check_material(text, &ch.material);
    }
    if let Some(labels) = &scene.labels {
        for (value, m) in &labels.materials {
            assert_ne!(*value, 0, "{text}");
            check_material(text, m);
        }
    }
    assert!(
        (scene.light.direction.length() - 1.0).abs() < 1e-12,
        "{text}"
    );
    assert!(scene.light.intensity.is_finite() && scene.light.intensity >= 0.0);
    let c = scene.camera;
    assert!(c.zoom.is_finite() && c.zoom > 0.0, "{text}");
    for v in [c.yaw_deg, c.pitch_deg, c.pan_x_px, c.pan_y_px] {
        assert!(v.is_finite(), "{text}");
    }
    for side in [c.width, c.height] {
        assert!((1..=MAX_IMAGE_SIDE_PX).contains(&side), "{text}");
    }
    assert!(
        scene.exposure.is_finite() && scene.exposure >= 0.0,
        "{text}"
    );
    assert!(scene.background.iter().all(|b| (0.0..=1.0).contains(b)));
    if let Some(t) = &scene.table {
        assert!(t.gap_um.is_finite() && t.gap_um >= 0.0, "{text}");
        assert!(t.extent.is_finite() && t.extent > 0.0, "{text}");
        assert!(t.albedo.iter().all(|a| (0.0..=1.0).contains(a)), "{text}");
        assert!((0.0..=1.0).contains(&t.mirror), "{text}");
    }
    if let Some(p) = &scene.probe {
        assert!(p.a_um.is_finite(), "{text}");
        assert!(p.b_um.is_none_or(|b| b.is_finite()), "{text}");
        assert!(p.radius_um.is_finite() && p.radius_um > 0.0, "{text}");
        check_material(text, &p.material);
    }
}

/// Thousands of seeded mutants on three volumes: no panic, every error one line naming its
/// key or position, every parsed scene within the rules. Counts of each outcome are checked
/// too, so that the mutations keep reaching every kind of error and some valid files.
#[test]
fn mutated_scene_files_fail_cleanly_or_parse_to_valid_scenes() {
    let volumes: [Volume; 3] = [grey2(), grey_and_labels(), float1()];
    let mut rng = SplitMix64(0x5CE7_E000_F022);
    let (mut parsed, mut json_errors, mut unknown, mut invalid) = (0, 0, 0, 0);
    for case in 0..10_000 {
        let mut text = SEEDS[case % SEEDS.len()].to_owned();
        for _ in 0..=rng.below(3) {
            text = mutate(&text, &mut rng);
        }
        for volume in &volumes {
            let result = catch_unwind(AssertUnwindSafe(|| json::parse(&text, volume)))
                .unwrap_or_else(|_| panic!("the parser panicked on:\n{text}"));
            match result {
                Ok(scene) => {
                    check_scene(&text, &scene);
                    parsed += 1;
                }
                Err(err) => {
                    check_error(&text, &err);
                    match err {
                        SceneError::Json(_) => json_errors += 1,
                        SceneError::UnknownKey { .. } => unknown += 1,
                        _ => invalid += 1,
                    }
                }
            }
        }
    }
    // Every outcome is reached many times (30 000 parses in all).
    for (what, n) in [
        ("parsed", parsed),
        ("JSON errors", json_errors),
        ("unknown keys", unknown),
        ("invalid values", invalid),
    ] {
        assert!(n >= 1_000, "only {n} {what}");
    }
}
