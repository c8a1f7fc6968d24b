//! The GUI (`sfpview [PATH]`): an eframe window on the CPU renderer. The only module that
//! names egui or eframe.
//!
//! * `mod.rs`: the app state ([`SfpApp`]) and its `eframe::App` impl;
//! * [`logic`]: drains the loader and the worker, applies the edits the UI emitted;
//! * [`ui`]: the panels (functions taking `&mut egui::Ui` end in `_ui`);
//! * [`worker`]: the render thread owning the [`crate::refine::Session`];
//! * [`texture`]: the image texture, updated in place per refinement step;
//! * [`edits`]: the [`Edit`] enum and the one function mapping an edit to a new scene;
//! * [`loader`]: loading on a background thread with progress and cancel.

pub mod edits;
pub mod loader;
pub mod logic;
pub mod texture;
pub mod ui;
pub mod worker;

pub use edits::{Edit, ViewState};
use loader::{Loader, Source};
use std::path::PathBuf;
use std::sync::Arc;
use texture::ImageTexture;
use worker::{Worker, WorkerStatus};

use crate::probe::measure::ProbeMeasurement;
use crate::scene::Probe;
use crate::volume::Volume;
use crate::volume::stats::ChannelStats;

/// The open volume and what is shown of it.
pub struct Document {
    /// Where it came from.
    pub source: Source,
    /// The volume.
    pub volume: Arc<Volume>,
    /// Per-channel statistics (the data range of the window drag values).
    pub stats: Vec<ChannelStats>,
    /// Integer channels that look like labels.
    pub label_candidates: Vec<usize>,
    /// What the worker is asked to show.
    pub state: ViewState,
}

/// The probe's measurements for one probe (recomputed when the probe or labels change).
pub struct MeasurementCache {
    /// The probe measured.
    pub probe: Probe,
    /// The label channel at the time.
    pub label_channel: Option<usize>,
    /// The measurements.
    pub measurement: ProbeMeasurement,
}

/// The application state.
pub struct SfpApp {
    /// The open volume, once one has loaded.
    pub(crate) doc: Option<Document>,
    pub(crate) worker: Worker,
    pub(crate) texture: ImageTexture,
    pub(crate) loader: Option<Loader>,
    /// The last load error, one line.
    pub(crate) load_error: Option<String>,
    /// The path field.
    pub(crate) path_text: String,
    /// Edits emitted by the widgets this frame, applied at the end of the frame.
    pub(crate) edits: Vec<Edit>,
    /// Pan drag not yet sent (less than a whole pixel), pixels.
    pub(crate) pan_remainder_px: [f32; 2],
    pub(crate) measurement: Option<MeasurementCache>,
    /// The window title last sent.
    pub(crate) title: String,
    pub(crate) ctx: egui::Context,
}

impl SfpApp {
    /// The app on `ctx`, loading `path` (or the bundled sample) in the background.
    pub fn new(ctx: &egui::Context, path: Option<PathBuf>) -> std::io::Result<Self> {
        let wake_ctx = ctx.clone();
        let worker = Worker::spawn(move || wake_ctx.request_repaint())?;
        let mut app = Self {
            doc: None,
            worker,
            texture: ImageTexture::default(),
            loader: None,
            load_error: None,
            path_text: path
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
            edits: Vec::new(),
            pan_remainder_px: [0.0; 2],
            measurement: None,
            title: String::new(),
            ctx: ctx.clone(),
        };
        app.open(path.map_or(Source::Sample, Source::Path));
        Ok(app)
    }

    /// Starts loading `source` in the background (a load under way is cancelled). The open
    /// volume stays until the new one has loaded; a failed load keeps it.
    pub fn open(&mut self, source: Source) {
        if let Some(old) = self.loader.take() {
            old.cancel();
        }
        let wake_ctx = self.ctx.clone();
        match Loader::start(source, move || wake_ctx.request_repaint()) {
            Ok(loader) => {
                self.load_error = None;
                self.loader = Some(loader);
            }
            Err(e) => self.load_error = Some(format!("cannot start loading: {e}")),
        }
    }

    /// Queues an edit, as a widget does (applied at the end of the frame).
    pub fn push_edit(&mut self, edit: Edit) {
        self.edits.push(edit);
    }

    /// The open volume.
    pub fn volume(&self) -> Option<&Arc<Volume>> {
        self.doc.as_ref().map(|d| &d.volume)
    }

    /// What the worker is asked to show.
    pub fn view_state(&self) -> Option<&ViewState> {
        self.doc.as_ref().map(|d| &d.state)
    }

    /// What the worker reports.
    pub fn worker_status(&self) -> WorkerStatus {
        self.worker.status()
    }

    /// The last load error.
    pub fn load_error(&self) -> Option<&str> {
        self.load_error.as_deref()
    }

    /// True while a load runs.
    pub fn is_loading(&self) -> bool {
        self.loader.is_some()
    }

    /// Texture updates applied so far (each a landed refinement step).
    pub fn texture_updates(&self) -> u64 {
        self.texture.updates
    }

    /// The texture's size, once the first pixels arrived.
    pub fn texture_size(&self) -> Option<[usize; 2]> {
        self.texture.handle().map(egui::TextureHandle::size)
    }
}

impl eframe::App for SfpApp {
    fn logic(&mut self, ctx: &egui::Context, _frame: &mut eframe::Frame) {
        logic::logic(self, ctx);
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        ui::app_ui(self, ui);
        logic::apply_edits(self);
    }
}

/// Opens the window on `path` (or the bundled sample) and runs until it is closed.
pub fn run(path: Option<PathBuf>) -> anyhow::Result<()> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("sfpview")
            .with_inner_size([1280.0, 800.0])
            .with_drag_and_drop(true),
        ..Default::default()
    };
    eframe::run_native(
        "sfpview",
        options,
        Box::new(move |cc| Ok(Box::new(SfpApp::new(&cc.egui_ctx, path)?))),
    )
    .map_err(|e| anyhow::anyhow!("cannot open the window: {e}"))
}
