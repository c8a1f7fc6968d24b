//! Strict parsing of the scene file (SPEC §7) and the program's defaults (to be written).

use super::{Camera, Light, Scene};
use crate::error::SceneError;
use crate::volume::Volume;

/// The scene the program shows for `volume` when no scene file is given.
pub fn default_scene(volume: &Volume) -> Scene {
    let _ = volume;
    Scene {
        channels: Vec::new(),
        labels: None,
        light: Light {
            direction: glam::DVec3::new(0.3, 0.5, 1.0) / glam::DVec3::new(0.3, 0.5, 1.0).length(),
            intensity: 1.0,
        },
        camera: Camera::default(),
        exposure: 1.0,
        background: [0.0; 3],
        table: None,
        probe: None,
    }
}

/// Parse a scene file's text strictly against `volume` (unknown keys and out-of-range values
/// are errors naming the key); absent keys take `default_scene`'s values.
pub fn parse(text: &str, volume: &Volume) -> Result<Scene, SceneError> {
    let _ = (text, volume);
    Err(SceneError::Json(
        "scene files are not parsed yet".to_owned(),
    ))
}
