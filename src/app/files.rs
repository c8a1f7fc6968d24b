//! Files: the dialogs (native, through `rfd`, on a thread of their own so the window keeps
//! drawing; tests inject a [`FilePicker`] that answers at once) and what each answer does:
//! open a stack, open or save a scene (SPEC §7), save the view image, export the probe's CSV.

use super::loader::Source;
use super::{Edit, Notice, PendingImage, SfpApp};
use crate::cli::render::OutputFormat;
use crate::illumination::{IllumMethod, IllumOptions};
use crate::viewing::Interp;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, TryRecvError};

/// What a file dialog is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileAction {
    /// File → Open…: a TIFF stack.
    OpenStack,
    /// File → Open folder…: a folder of single-plane TIFFs.
    OpenFolder,
    /// File → Open scene…: a SPEC §7 JSON file shown on the open stack.
    OpenScene,
    /// File → Save scene…: the view as a SPEC §7 JSON file.
    SaveScene,
    /// File → Save image…: the exact view, PNG (8-bit) or TIFF (32-bit float).
    SaveImage,
    /// Export… in the probe section: the measurement and profile as CSV.
    ExportCsv,
}

impl FileAction {
    /// The dialog's title.
    pub fn title(self) -> &'static str {
        match self {
            Self::OpenStack => "Open a TIFF stack",
            Self::OpenFolder => "Open a folder of TIFF planes",
            Self::OpenScene => "Open a scene file",
            Self::SaveScene => "Save the scene",
            Self::SaveImage => "Save the view image",
            Self::ExportCsv => "Export the probe's measurement",
        }
    }

    /// True for the dialogs that choose a file to write.
    pub fn saves(self) -> bool {
        matches!(self, Self::SaveScene | Self::SaveImage | Self::ExportCsv)
    }
}

/// Asks the user for a path (runs on a thread of its own; may block).
pub trait FilePicker: Send + Sync {
    /// A path for `action`, starting in `folder` with the name `suggested` (for saving);
    /// `None` when the user cancelled.
    fn pick(&self, action: FileAction, suggested: &str, folder: Option<&Path>) -> Option<PathBuf>;
}

/// The system's dialogs (the desktop portal, or zenity), through `rfd`.
#[derive(Clone, Copy, Debug, Default)]
pub struct NativePicker;

impl FilePicker for NativePicker {
    fn pick(&self, action: FileAction, suggested: &str, folder: Option<&Path>) -> Option<PathBuf> {
        let mut dialog = rfd::FileDialog::new().set_title(action.title());
        if let Some(folder) = folder {
            dialog = dialog.set_directory(folder);
        }
        dialog = match action {
            FileAction::OpenStack => dialog
                .add_filter("TIFF stacks", &["tif", "tiff", "btf", "tf2", "tf8"])
                .add_filter("All files", &["*"]),
            FileAction::OpenFolder => dialog,
            FileAction::OpenScene | FileAction::SaveScene => {
                dialog.add_filter("Scene files", &["json"])
            }
            FileAction::SaveImage => dialog
                .add_filter("PNG image (8-bit)", &["png"])
                .add_filter("TIFF image (32-bit float)", &["tif", "tiff"]),
            FileAction::ExportCsv => dialog.add_filter("CSV table", &["csv"]),
        };
        match action {
            FileAction::OpenStack | FileAction::OpenScene => dialog.pick_file(),
            FileAction::OpenFolder => dialog.pick_folder(),
            FileAction::SaveScene | FileAction::SaveImage | FileAction::ExportCsv => {
                dialog.set_file_name(suggested).save_file()
            }
        }
    }
}

/// The file dialog under way, if any.
pub struct Dialogs {
    picker: Arc<dyn FilePicker>,
    pending: Option<(FileAction, Receiver<Option<PathBuf>>)>,
    /// The folder of the last file chosen, where the next dialog starts.
    folder: Option<PathBuf>,
}

impl Dialogs {
    /// No dialog open; `picker` answers them.
    pub fn new(picker: Arc<dyn FilePicker>) -> Self {
        Self {
            picker,
            pending: None,
            folder: None,
        }
    }

    /// True while a dialog is open.
    pub fn is_open(&self) -> bool {
        self.pending.is_some()
    }

    /// Opens a dialog for `action` on its own thread (not when one is open already);
    /// `wake` is called when it is answered.
    pub fn ask(
        &mut self,
        action: FileAction,
        suggested: String,
        wake: impl Fn() + Send + 'static,
    ) -> Result<(), String> {
        if self.pending.is_some() {
            return Err("a file dialog is open already".to_owned());
        }
        let (tx, rx) = std::sync::mpsc::channel();
        let picker = Arc::clone(&self.picker);
        let folder = self.folder.clone();
        std::thread::Builder::new()
            .name("sfpview-dialog".to_owned())
            .spawn(move || {
                let answer = picker.pick(action, &suggested, folder.as_deref());
                let _ = tx.send(answer);
                wake();
            })
            .map_err(|e| format!("cannot open the file dialog: {e}"))?;
        self.pending = Some((action, rx));
        Ok(())
    }

    /// The answer of the open dialog once it is there (`None` inside: cancelled).
    pub fn poll(&mut self) -> Option<(FileAction, Option<PathBuf>)> {
        let (action, rx) = self.pending.as_ref()?;
        let action = *action;
        let answer = match rx.try_recv() {
            Ok(answer) => answer,
            Err(TryRecvError::Empty) => return None,
            Err(TryRecvError::Disconnected) => None,
        };
        self.pending = None;
        if let Some(parent) = answer.as_deref().and_then(Path::parent) {
            self.folder = Some(parent.to_path_buf());
        }
        Some((action, answer))
    }
}

/// Opens a dialog for `action` with a suggested file name.
pub fn ask(app: &mut SfpApp, action: FileAction) {
    let stem = app
        .doc
        .as_ref()
        .map_or_else(|| "sfpview".to_owned(), |d| file_stem(&d.source));
    let suggested = match action {
        FileAction::SaveScene => format!("{stem}.json"),
        FileAction::SaveImage => format!("{stem}.png"),
        FileAction::ExportCsv => format!("{stem}-probe.csv"),
        _ => String::new(),
    };
    let wake = app.wake();
    if let Err(message) = app.files.ask(action, suggested, wake) {
        app.notice = Some(Notice::error(message));
    }
}

/// The stem file names are suggested from.
fn file_stem(source: &Source) -> String {
    match source {
        Source::Sample => "sample".to_owned(),
        Source::Path(p) => p
            .file_stem()
            .map_or_else(|| "stack".to_owned(), |s| s.to_string_lossy().into_owned()),
    }
}

/// Does what `action` is for with the chosen `path`.
pub fn complete(app: &mut SfpApp, action: FileAction, path: PathBuf) {
    match action {
        FileAction::OpenStack | FileAction::OpenFolder => {
            app.path_text = path.display().to_string();
            app.open(Source::Path(path));
        }
        FileAction::OpenScene => open_scene(app, &path),
        FileAction::SaveScene => save_scene(app, &path),
        FileAction::SaveImage => save_image(app, path, false),
        FileAction::ExportCsv => export_csv(app, &path),
    }
}

/// Reads `path` and shows it on the open stack, at its own render size; an error keeps the
/// view and says what is wrong with which key.
pub fn open_scene(app: &mut SfpApp, path: &Path) {
    match read_scene(app, path) {
        Ok(scene) => {
            app.fixed_size = Some((scene.camera.width, scene.camera.height));
            app.edits.push(Edit::Scene(Box::new(scene)));
            app.notice = Some(Notice::info(format!(
                "Opened {}; the render size is the scene's ({} × {} pixels)",
                path.display(),
                app.fixed_size.map_or(0, |s| s.0),
                app.fixed_size.map_or(0, |s| s.1)
            )));
        }
        Err(message) => app.notice = Some(Notice::error(message)),
    }
}

/// The scene in `path`, parsed against the open volume; the error is one line naming the
/// file (and the key).
pub fn read_scene(app: &SfpApp, path: &Path) -> Result<crate::scene::Scene, String> {
    let doc = app
        .doc
        .as_ref()
        .ok_or_else(|| "open a stack before a scene".to_owned())?;
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("{}: cannot read the scene file: {e}", path.display()))?;
    // A scene file is of the whole stack; while a crop is shown it is moved into the crop.
    let volume = app.crop.as_ref().map_or(&doc.volume, |c| &c.full);
    let scene = crate::scene::json::parse(&text, volume)
        .map_err(|e| format!("{}: {e}", path.display()).replace('\n', " "))?;
    Ok(match &app.crop {
        Some(crop) => {
            let s = crop.full.spacing_um();
            let corner = glam::DVec3::from(std::array::from_fn::<f64, 3, _>(|a| {
                crop.lo[a] as f64 * s[a]
            }));
            super::crop::moved_scene(
                &scene,
                -corner,
                crop.full.extent_um(),
                doc.volume.extent_um(),
            )
        }
        None => scene,
    })
}

/// Writes the view as a scene file. The file is read back and the window shows the scene as
/// read (the same view; numbers equal to the last bit), so `sfpview render --scene` with the
/// same methods reproduces the picture exactly.
pub fn save_scene(app: &mut SfpApp, path: &Path) {
    let Some(doc) = &app.doc else {
        return;
    };
    if let Some(crop) = app.crop.clone() {
        save_cropped_scene(app, &crop, path);
        return;
    }
    let text = crate::scene::write::to_string(&doc.state.scene);
    if let Err(e) = crate::cli::write_atomic(path, text.as_bytes()) {
        app.notice = Some(Notice::error(format!("{e:#}")));
        return;
    }
    match crate::scene::json::parse(&text, &doc.volume) {
        Ok(scene) => {
            if scene != doc.state.scene {
                app.edits.push(Edit::Scene(Box::new(scene)));
            }
            let command = render_command(&doc.source, path, &doc.state.illum, doc.state.interp);
            app.notice = Some(Notice::info(format!(
                "Saved {}; `{command}` renders this view",
                path.display()
            )));
        }
        Err(e) => {
            app.notice = Some(Notice::error(format!(
                "{}: the scene written does not read back: {e}",
                path.display()
            )));
        }
    }
}

/// [`save_scene`] while a crop is shown: the scene file has no crop key, so the scene is
/// written in the whole stack's frame (see [`super::crop`]) and the notice says so.
fn save_cropped_scene(app: &mut SfpApp, crop: &super::crop::Crop, path: &Path) {
    let Some(doc) = &app.doc else {
        return;
    };
    let s = crop.full.spacing_um();
    let corner = glam::DVec3::from(std::array::from_fn::<f64, 3, _>(|a| {
        crop.lo[a] as f64 * s[a]
    }));
    let scene = super::crop::moved_scene(
        &doc.state.scene,
        corner,
        doc.volume.extent_um(),
        crop.full.extent_um(),
    );
    let text = crate::scene::write::to_string(&scene);
    app.notice = Some(match crate::cli::write_atomic(path, text.as_bytes()) {
        Ok(()) => Notice::info(format!(
            "Saved {} for the whole stack: a scene file has no crop, so `{}` shows this view uncropped",
            path.display(),
            render_command(&doc.source, path, &doc.state.illum, doc.state.interp)
        )),
        Err(e) => Notice::error(format!("{e:#}")),
    });
}

/// The `sfpview render` command that renders `scene` of `source` as the window shows it
/// (the methods are not scene keys, so non-default ones are options).
pub fn render_command(
    source: &Source,
    scene: &Path,
    illum: &IllumOptions,
    interp: Interp,
) -> String {
    let stack = match source {
        Source::Sample => "--sample".to_owned(),
        Source::Path(p) => quoted(p),
    };
    let mut command = format!("sfpview render {stack} --scene {}", quoted(scene));
    if interp != Interp::default() {
        command.push_str(&format!(" --interp {}", interp.name()));
    }
    if illum.method != IllumMethod::default() {
        let name = match illum.method {
            IllumMethod::Template => "template",
            IllumMethod::Layer => "layer",
            IllumMethod::Back => "back",
            IllumMethod::None => "none",
        };
        command.push_str(&format!(" --illum {name}"));
    }
    if illum.rho != 1 {
        command.push_str(&format!(" --rho {}", illum.rho));
    }
    if illum.light_reduce != 1 {
        command.push_str(&format!(" --light-reduce {}", illum.light_reduce));
    }
    command.push_str(" -o view.png");
    command
}

/// A path for a shell command line, quoted when it holds anything but plain characters.
fn quoted(p: &Path) -> String {
    let s = p.display().to_string();
    if s.chars()
        .all(|c| c.is_ascii_alphanumeric() || "/._-+".contains(c))
    {
        s
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// Queues a save of the view image to `path` (written once the picture is exact); a bad
/// extension is refused at once.
pub fn save_image(app: &mut SfpApp, path: PathBuf, exit: bool) {
    if let Err(e) = OutputFormat::from_path(&path) {
        app.notice = Some(Notice::error(format!("{e:#}")));
        return;
    }
    let Some(doc) = &app.doc else {
        return;
    };
    app.notice = Some(Notice::info(format!(
        "Saving {} when the picture is exact…",
        path.display()
    )));
    app.pending_images.push(PendingImage {
        path,
        state: doc.state.clone(),
        exit,
    });
}

/// Writes the probe's measurement and profile as CSV.
pub fn export_csv(app: &mut SfpApp, path: &Path) {
    let Some(text) = super::csv::csv_text(app) else {
        app.notice = Some(Notice::error(
            "there is no probe to export: place one first",
        ));
        return;
    };
    app.notice = Some(match crate::cli::write_atomic(path, text.as_bytes()) {
        Ok(()) => Notice::info(format!(
            "Exported the probe's measurement to {}",
            path.display()
        )),
        Err(e) => Notice::error(format!("{e:#}")),
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_render_command_names_non_default_methods() {
        let default = render_command(
            &Source::Sample,
            Path::new("/tmp/s.json"),
            &IllumOptions::default(),
            Interp::default(),
        );
        assert_eq!(
            default,
            "sfpview render --sample --scene /tmp/s.json -o view.png"
        );
        let other = render_command(
            &Source::Path("/data/my stack.tif".into()),
            Path::new("s.json"),
            &IllumOptions {
                method: IllumMethod::Template,
                rho: 2,
                light_reduce: 3,
            },
            Interp::Trilinear,
        );
        assert_eq!(
            other,
            "sfpview render '/data/my stack.tif' --scene s.json --interp trilinear --rho 2 --light-reduce 3 -o view.png"
        );
    }
}
