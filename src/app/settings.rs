//! What the window keeps between runs (eframe's storage; eframe itself keeps the window's
//! size and place): the recent stacks, the last view and the overlays shown.

use super::SfpApp;
use crate::viewing::Interp;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The storage key.
const KEY: &str = "sfpview";

/// Most recent stacks listed under File → Open recent.
pub const MAX_RECENT: usize = 10;

/// The view angles, zoom and interpolation of the last run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LastView {
    /// Degrees.
    pub yaw_deg: f64,
    /// Degrees.
    pub pitch_deg: f64,
    /// Zoom.
    pub zoom: f64,
    /// The interpolation's CLI name.
    pub interp: String,
}

/// The overlays drawn over the picture (not part of saved images).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct Overlays {
    /// The volume's bounding box.
    pub bounding_box: bool,
    /// The x, y, z axes at the box corner.
    pub axes: bool,
    /// A scale bar in µm.
    pub scale_bar: bool,
}

impl Default for Overlays {
    fn default() -> Self {
        Self {
            bounding_box: true,
            axes: true,
            scale_bar: true,
        }
    }
}

/// Everything kept between runs.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    /// Recently opened stacks, newest first.
    pub recent: Vec<PathBuf>,
    /// The last view, restored on the first stack opened.
    pub last_view: Option<LastView>,
    /// The overlays shown.
    pub overlays: Overlays,
}

impl Settings {
    /// Puts `path` first in the recent list (once), keeping [`MAX_RECENT`].
    pub fn add_recent(&mut self, path: &Path) {
        self.recent.retain(|p| p != path);
        self.recent.insert(0, path.to_path_buf());
        self.recent.truncate(MAX_RECENT);
    }

    /// The interpolation of the last view, if it names one.
    pub fn last_interp(&self) -> Option<Interp> {
        let name = &self.last_view.as_ref()?.interp;
        Interp::ALL.into_iter().find(|i| i.name() == name)
    }
}

/// The settings in `storage` (defaults when absent or unreadable).
pub fn load(storage: &dyn eframe::Storage) -> Settings {
    eframe::get_value(storage, KEY).unwrap_or_default()
}

/// Writes the app's settings, with the view shown now as the last view.
pub fn store(app: &mut SfpApp, storage: &mut dyn eframe::Storage) {
    if let Some(doc) = &app.doc {
        let c = &doc.state.scene.camera;
        app.settings.last_view = Some(LastView {
            yaw_deg: c.yaw_deg,
            pitch_deg: c.pitch_deg,
            zoom: c.zoom,
            interp: doc.state.interp.name().to_owned(),
        });
    }
    eframe::set_value(storage, KEY, &app.settings);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recent_files_are_newest_first_once_and_bounded() {
        let mut s = Settings::default();
        for i in 0..12 {
            s.add_recent(Path::new(&format!("/data/{i}.tif")));
        }
        s.add_recent(Path::new("/data/5.tif"));
        assert_eq!(s.recent.len(), MAX_RECENT);
        assert_eq!(s.recent[0], Path::new("/data/5.tif"));
        assert_eq!(s.recent[1], Path::new("/data/11.tif"));
        assert_eq!(s.recent.iter().filter(|p| p.ends_with("5.tif")).count(), 1);
    }

    #[test]
    fn settings_survive_a_round_trip_and_old_files_load() {
        let mut s = Settings::default();
        s.add_recent(Path::new("/a.tif"));
        s.last_view = Some(LastView {
            yaw_deg: 12.5,
            pitch_deg: -3.0,
            zoom: 2.0,
            interp: "trilinear".into(),
        });
        s.overlays.axes = false;
        let text = serde_json::to_string(&s).unwrap();
        let back: Settings = serde_json::from_str(&text).unwrap();
        assert_eq!(back, s);
        assert_eq!(back.last_interp(), Some(Interp::Trilinear));
        // A file from an older version, with fields missing, takes the defaults.
        let old: Settings = serde_json::from_str(r#"{"recent": ["/b.tif"]}"#).unwrap();
        assert_eq!(old.overlays, Overlays::default());
        assert_eq!(old.last_view, None);
    }
}
