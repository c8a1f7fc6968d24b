//! Reading a scene file (SPEC §7): its text → the typed sections ([`super::file`], by serde
//! derive) → the one validation pass ([`super::validate`]) → a [`Scene`].
//!
//! Every error names the full path of its key — `channels[1].window`, `table.mirror`,
//! `labels.materials."3".color` — or, for text that is not JSON (and for a duplicate key),
//! the position in the text: `invalid JSON: … at line 3 column 7`. Every key is optional:
//! an absent key takes the value [`super::defaults`] gives it.

use super::Scene;
use super::file::{Object, SceneFile};
use super::validate::quoted;
use crate::error::SceneError;
use crate::volume::Volume;
use serde_path_to_error::Segment;

/// Parse a scene file's text strictly against `volume` (unknown keys and out-of-range values
/// are errors naming the key); absent keys take the defaults ([`super::defaults`]), and a
/// channel's window is computed from its histogram only when the file does not give it. See
/// [`super::validate::scene`] for how `labels` picks the grey channels.
pub fn parse(text: &str, volume: &Volume) -> Result<Scene, SceneError> {
    super::validate::scene(read(text)?, volume)
}

/// The typed sections of a scene file's text: JSON syntax, unknown and duplicate keys and
/// the kind of each value checked, nothing else.
pub fn read(text: &str) -> Result<SceneFile, SceneError> {
    let mut deserializer = serde_json::Deserializer::from_str(text);
    let Object(file) =
        serde_path_to_error::deserialize(&mut deserializer).map_err(|e| scene_error(&e))?;
    deserializer
        .end()
        .map_err(|e| SceneError::Json(e.to_string()))?;
    Ok(file)
}

/// The scene error of a failed read: a syntax error (and a duplicate key) as invalid JSON
/// at its position, an unknown key by its path, a value of the wrong kind by its path and
/// the value type's message.
fn scene_error(err: &serde_path_to_error::Error<serde_json::Error>) -> SceneError {
    let inner = err.inner();
    if !inner.is_data() {
        return SceneError::Json(inner.to_string());
    }
    let message = message_without_position(inner);
    // serde's words for the two key errors of a derived struct (`de::Error::unknown_field`,
    // `duplicate_field`), and `file::Materials`' for a duplicate label key.
    if message.starts_with("unknown field `") {
        return SceneError::UnknownKey {
            key: key_path(err.path()),
        };
    }
    if let Some(rest) = message
        .strip_prefix("duplicate field `")
        .or_else(|| message.strip_prefix("duplicate key `"))
    {
        let name = rest.split('`').next().unwrap_or_default();
        return SceneError::Json(format!(
            "duplicate key `{name}` at line {} column {}",
            inner.line(),
            inner.column()
        ));
    }
    SceneError::Invalid {
        key: key_path(err.path()),
        message,
    }
}

/// serde_json's message without the " at line L column C" it appends.
fn message_without_position(err: &serde_json::Error) -> String {
    let text = err.to_string();
    let suffix = format!(" at line {} column {}", err.line(), err.column());
    match text.strip_suffix(&suffix) {
        Some(message) if err.line() > 0 => message.to_owned(),
        _ => text,
    }
}

/// A key path as the errors write it: `channels[1].window`, `labels.materials."3".color`
/// (label keys quoted: they are values, not names; so is a key that is empty or holds
/// quotes or control characters, escaped, so the message stays one line), `(scene)` for the
/// whole file.
fn key_path(path: &serde_path_to_error::Path) -> String {
    let segments: Vec<&Segment> = path.iter().collect();
    let mut out = String::new();
    for (i, segment) in segments.iter().enumerate() {
        match segment {
            Segment::Seq { index } => out.push_str(&format!("[{index}]")),
            Segment::Map { key } | Segment::Enum { variant: key } => {
                if !out.is_empty() {
                    out.push('.');
                }
                let in_materials = i == 2
                    && matches!(segments[0], Segment::Map { key } if key == "labels")
                    && matches!(segments[1], Segment::Map { key } if key == "materials");
                let odd = key.is_empty() || key.contains(|c: char| c.is_control() || c == '"');
                if in_materials || odd {
                    out.push_str(&quoted(key));
                } else {
                    out.push_str(key);
                }
            }
            Segment::Unknown => out.push_str(".?"),
        }
    }
    if out.is_empty() {
        "(scene)".to_owned()
    } else {
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn duplicate_keys_are_rejected_at_every_level() {
        for (text, key) in [
            (r#"{"exposure": 1, "exposure": 2}"#, "exposure"),
            (r#"{"camera": {"zoom": 1, "zoom": 2}}"#, "zoom"),
            (r#"{"labels": {"materials": {"3": {}, "3": {}}}}"#, "3"),
        ] {
            match read(text) {
                Err(SceneError::Json(msg)) => {
                    assert!(msg.contains(&format!("duplicate key `{key}`")), "{msg}");
                    assert!(msg.contains("line 1 column"), "{msg}");
                }
                other => panic!("{text}: {other:?}"),
            }
        }
    }

    #[test]
    fn syntax_errors_give_the_position() {
        let Err(SceneError::Json(msg)) = read("{\n  \"exposure\": 1,\n}") else {
            panic!("trailing comma accepted");
        };
        assert!(msg.contains("line 3 column 1"), "{msg}");
        let Err(SceneError::Json(msg)) = read(r#"{"exposure": 1} x"#) else {
            panic!("trailing characters accepted");
        };
        assert!(msg.contains("trailing characters"), "{msg}");
    }
}
