//! The GUI (`sfpview [PATH]`): an eframe window on the CPU renderer. The only module that
//! names egui or eframe.
//!
//! * `mod.rs`: the app state ([`SfpApp`]), its options and its `eframe::App` impl;
//! * [`logic`]: drains the loader and the worker, applies the edits the UI emitted, finishes
//!   saves and the command line's screenshot;
//! * [`ui`]: the menu bar, the side panel and the status bar (functions taking `&mut egui::Ui`
//!   end in `_ui`);
//! * [`view`]: the picture: mouse and wheel, the probe placed by a click, overlays;
//! * [`measure_ui`]: the probe's section: ends, values, the profile plot, copy and export;
//! * [`crop`]: the crop box the renderer treats as the volume, and how a scene of it is saved;
//! * [`csv`]: the measurement and profile as CSV;
//! * [`files`]: file dialogs, opening and saving stacks, scenes, images, recent files;
//! * [`settings`]: what is kept between runs;
//! * [`looks`]: defaults that look right: the colour-blind-safe palette, the table's albedo;
//! * [`help`]: the keyboard shortcuts and the help window;
//! * [`labels_ui`]: the label table, a label picked by a click, hide all / show only;
//! * [`histogram`]: the histogram under each channel's window, its ends to drag;
//! * [`voxel`]: the voxel size, asked for when the file has none and overridable;
//! * [`worker`]: the render thread owning the [`crate::refine::Session`];
//! * [`texture`]: the image texture, updated in place per refinement step;
//! * [`time`]: the time slider of a file with several time points;
//! * [`edits`]: the [`Edit`] enum and the one function mapping an edit to a new scene;
//! * [`loader`]: loading on a background thread with progress and cancel.

pub mod crop;
pub mod csv;
pub mod edits;
pub mod files;
pub mod help;
pub mod histogram;
pub mod labels_ui;
pub mod loader;
pub mod logic;
pub mod looks;
pub mod measure_ui;
pub mod settings;
pub mod texture;
pub mod time;
pub mod ui;
pub mod view;
pub mod voxel;
pub mod worker;

pub use edits::{Edit, ProbeEnd, ViewState};
pub use files::{FileAction, FilePicker, NativePicker};
use loader::{Loader, Source};
use settings::Settings;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use texture::ImageTexture;
use worker::{Notifier, Worker, WorkerOptions, WorkerStatus};

use crate::probe::measure::ProbeMeasurement;
use crate::scene::Probe;
use crate::volume::Volume;
use crate::volume::stats::ChannelStats;

/// How the window starts.
#[derive(Clone)]
pub struct AppOptions {
    /// The stack to open (the bundled sample when `None`).
    pub path: Option<PathBuf>,
    /// A scene file (SPEC §7) to show once the stack is open; its camera's width × height
    /// becomes the render size.
    pub scene: Option<PathBuf>,
    /// Write the view image here (PNG 8-bit or TIFF 32-bit float) once it is exact.
    pub screenshot: Option<PathBuf>,
    /// Close the window after writing the screenshot.
    pub exit_when_exact: bool,
    /// How the render thread refines (tests inject a ray budget).
    pub worker: WorkerOptions,
    /// The file dialogs (tests inject answers).
    pub picker: Arc<dyn FilePicker>,
    /// The window's memory limit at start, bytes (`None`: the program's budget).
    pub memory_limit: Option<u64>,
}

impl Default for AppOptions {
    fn default() -> Self {
        Self {
            path: None,
            scene: None,
            screenshot: None,
            exit_when_exact: false,
            worker: WorkerOptions::default(),
            picker: Arc::new(NativePicker),
            memory_limit: None,
        }
    }
}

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
    /// Per-channel histograms (drawn under the windows).
    pub histograms: Vec<Option<histogram::DisplayHistogram>>,
    /// The voxel size the file states (`None`: none); the volume's may be set by hand.
    pub stated_voxel_size_um: Option<[f64; 3]>,
    /// What the worker is asked to show.
    pub state: ViewState,
}

impl Document {
    /// The unit of positions: "µm", or "pixels" when the file states no voxel size.
    pub fn unit(&self) -> &'static str {
        if self.volume.voxel_size_um.is_some() {
            "µm"
        } else {
            "pixels"
        }
    }

    /// A channel's display name: the file's, or "Channel N" (1-based).
    pub fn channel_name(&self, channel: usize) -> String {
        self.volume
            .channels
            .get(channel)
            .and_then(|c| c.name.clone())
            .filter(|n| !n.trim().is_empty())
            .unwrap_or_else(|| format!("Channel {}", channel + 1))
    }
}

/// A loaded volume waiting for its first model: the open document stays until the worker
/// has built it, and stays when that fails.
pub struct Opening {
    /// The new document.
    pub doc: Document,
    /// The request that shows it.
    pub seq: u64,
    /// The open stack again (another voxel size or crop), not a new one.
    pub carried: bool,
    /// The memory limit it was sent with.
    pub memory_limit: Option<u64>,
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

/// A line for the user: what happened, or what went wrong and what to change.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Notice {
    /// The text, one line.
    pub text: String,
    /// An error (red), or information.
    pub error: bool,
}

impl Notice {
    /// Information.
    pub fn info(text: impl Into<String>) -> Self {
        Self {
            text: text.into(),
            error: false,
        }
    }

    /// An error.
    pub fn error(text: impl Into<String>) -> Self {
        Self {
            text: text.into(),
            error: true,
        }
    }
}

/// What a click on the picture does.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ClickTool {
    /// Nothing (drags rotate).
    #[default]
    Navigate,
    /// The next click places this end of the probe (a: a new probe; b: its other end).
    PlaceProbe(ProbeEnd),
}

/// What the command line asked the window to do once the stack is open.
#[derive(Clone, Debug, Default)]
pub struct Startup {
    /// The scene file to show, until it is applied.
    pub scene: Option<PathBuf>,
    /// Where to write the exact view image.
    pub screenshot: Option<PathBuf>,
    /// Close the window after the screenshot.
    pub exit_when_exact: bool,
}

/// An image save waiting for the exact picture of `state`.
#[derive(Clone, Debug)]
pub struct PendingImage {
    /// Where.
    pub path: PathBuf,
    /// What (the state when the user asked).
    pub state: ViewState,
    /// Close the window afterwards (the command line's `--exit-when-exact`).
    pub exit: bool,
}

/// The application state.
pub struct SfpApp {
    /// The open volume, once one has loaded.
    pub(crate) doc: Option<Document>,
    /// A loaded volume waiting for its first model.
    pub(crate) opening: Option<Opening>,
    pub(crate) worker: Worker,
    pub(crate) notifier: Arc<Notifier>,
    pub(crate) texture: ImageTexture,
    pub(crate) loader: Option<Loader>,
    /// The last message for the user.
    pub(crate) notice: Option<Notice>,
    /// The path field.
    pub(crate) path_text: String,
    /// Edits emitted by the widgets this frame, applied at the end of the frame.
    pub(crate) edits: Vec<Edit>,
    /// The number of the last request sent to the worker.
    pub(crate) seq: u64,
    /// The state last sent.
    pub(crate) sent: Option<ViewState>,
    /// The window's memory limit, bytes (`None`: the program's budget, see
    /// [`crate::memory::budget`]); the worker's models and the loader are held to it.
    pub(crate) memory_limit: Option<u64>,
    /// The memory limit last sent.
    pub(crate) sent_memory_limit: Option<u64>,
    /// The memory limit as typed, MiB.
    pub(crate) memory_form_mib: f64,
    /// Pan drag not yet sent (less than a whole pixel), pixels.
    pub(crate) pan_remainder_px: [f32; 2],
    pub(crate) measurement: Option<MeasurementCache>,
    /// What a click on the picture does.
    pub(crate) tool: ClickTool,
    /// The probe end being dragged, and whether in depth.
    pub(crate) dragging_end: Option<(ProbeEnd, bool)>,
    /// The render size when fixed by a scene file (`None`: it follows the panel).
    pub(crate) fixed_size: Option<(u32, u32)>,
    pub(crate) startup: Startup,
    /// Image saves waiting for the exact picture.
    pub(crate) pending_images: Vec<PendingImage>,
    pub(crate) files: files::Dialogs,
    pub(crate) settings: Settings,
    /// The help window is open.
    pub(crate) show_help: bool,
    /// Where the picture was drawn in the last frame.
    pub(crate) picture: Option<view::ImageMap>,
    /// The state the next loaded volume is shown with (a new voxel size of the open stack).
    pub(crate) carry: Option<ViewState>,
    /// The voxel size form.
    pub(crate) voxel_form: voxel::VoxelForm,
    /// The time point under the slider while it is dragged (0-based).
    pub(crate) time_drag: Option<usize>,
    /// The time point being loaded (0-based).
    pub(crate) time_pending: Option<usize>,
    /// The labels of the label channel shown, counted.
    pub(crate) labels: Option<labels_ui::LabelTable>,
    /// The label selected in the table (or picked on the picture).
    pub(crate) selected_label: Option<i64>,
    /// The crop shown, if any.
    pub(crate) crop: Option<crop::Crop>,
    /// The crop the volume being made will show.
    pub(crate) pending_crop: Option<crop::CropChange>,
    /// The crop box as typed.
    pub(crate) crop_form: Option<([usize; 3], [usize; 3])>,
    /// Where the command line's run ends: an error to print, set before closing.
    pub(crate) exit_error: Arc<Mutex<Option<String>>>,
    /// The window title last sent.
    pub(crate) title: String,
    /// The window's own time per frame over the last second, for the status bar.
    pub(crate) frame_times: FrameTimes,
    pub(crate) ctx: egui::Context,
}

/// How soon the window repaints when the worker wakes it. Not zero: egui paints two frames
/// for a request without delay, one for a delayed request.
const WORKER_REPAINT_DELAY: std::time::Duration = std::time::Duration::from_millis(1);

/// The window's own time per frame (eframe's `cpu_usage`: the app's logic, its widgets and
/// the painting, not the wait for the next frame) over the last second: what the status bar
/// shows, so a frame that keeps the window from answering at 60 Hz (16 ms) is seen.
#[derive(Clone, Debug, Default)]
pub(crate) struct FrameTimes {
    /// `(time s, frame ms)`, oldest first.
    recent: std::collections::VecDeque<(f64, f32)>,
}

impl FrameTimes {
    /// How far back the frames are kept, seconds.
    const WINDOW_S: f64 = 1.0;

    /// A frame at `now_s` took `ms`; frames older than a second are dropped.
    pub(crate) fn record(&mut self, now_s: f64, ms: f32) {
        self.recent.push_back((now_s, ms));
        while self
            .recent
            .front()
            .is_some_and(|&(t, _)| t < now_s - Self::WINDOW_S)
        {
            self.recent.pop_front();
        }
    }

    /// The longest frame of the last second, ms.
    pub(crate) fn max_ms(&self) -> Option<f32> {
        self.recent.iter().map(|&(_, ms)| ms).reduce(f32::max)
    }
}

impl SfpApp {
    /// The app on `ctx` with `options`, loading its stack (or the bundled sample) in the
    /// background; `settings` are what the last run kept.
    pub fn new(ctx: &egui::Context, options: AppOptions) -> std::io::Result<Self> {
        Self::with_settings(ctx, options, Settings::default())
    }

    /// [`Self::new`] with the settings kept by the last run.
    pub fn with_settings(
        ctx: &egui::Context,
        options: AppOptions,
        settings: Settings,
    ) -> std::io::Result<Self> {
        let memory_limit = options.memory_limit.or(settings.memory_limit);
        let notifier = Arc::new(Notifier::default());
        let (wake_ctx, wake_notifier) = (ctx.clone(), Arc::clone(&notifier));
        let worker = Worker::spawn(options.worker, move || {
            wake_notifier.notify();
            // One frame per wake: `request_repaint` paints two (egui's settling frame), and
            // under a software GL each frame of the whole window costs what the refiner
            // would have spent on rays; the worker wakes again for whatever is new.
            wake_ctx.request_repaint_after(WORKER_REPAINT_DELAY);
        })?;
        let mut app = Self {
            doc: None,
            opening: None,
            worker,
            notifier,
            texture: ImageTexture::default(),
            loader: None,
            notice: None,
            path_text: options
                .path
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
            edits: Vec::new(),
            seq: 0,
            sent: None,
            memory_limit,
            sent_memory_limit: None,
            memory_form_mib: memory_limit.map_or(1024.0, |b| b as f64 / f64::from(1u32 << 20)),
            pan_remainder_px: [0.0; 2],
            measurement: None,
            tool: ClickTool::Navigate,
            dragging_end: None,
            fixed_size: None,
            startup: Startup {
                scene: options.scene,
                screenshot: options.screenshot,
                exit_when_exact: options.exit_when_exact,
            },
            pending_images: Vec::new(),
            files: files::Dialogs::new(options.picker),
            settings,
            show_help: false,
            picture: None,
            carry: None,
            voxel_form: voxel::VoxelForm::default(),
            frame_times: FrameTimes::default(),
            time_drag: None,
            time_pending: None,
            labels: None,
            selected_label: None,
            crop: None,
            pending_crop: None,
            crop_form: None,
            exit_error: Arc::new(Mutex::new(None)),
            title: String::new(),
            ctx: ctx.clone(),
        };
        app.open(options.path.map_or(Source::Sample, Source::Path));
        Ok(app)
    }

    /// Starts loading `source` in the background (a load under way is cancelled). The open
    /// volume stays until the new one is shown; a failed load keeps it.
    pub fn open(&mut self, source: Source) {
        let wake = self.wake();
        let budget = self.memory_budget_bytes();
        self.start_loader(Loader::start(source, budget, wake));
    }

    /// The bytes a load may take: the window's memory limit, else the program's budget.
    pub(crate) fn memory_budget_bytes(&self) -> u64 {
        self.memory_limit
            .unwrap_or_else(|| crate::memory::budget().bytes)
    }

    /// The window's memory limit in bytes (`None`: the program's budget).
    pub fn memory_limit(&self) -> Option<u64> {
        self.memory_limit
    }

    /// Sets the window's memory limit (`None`: the program's budget) for the loads and
    /// model builds from now on; the open model is rebuilt under it with the next request.
    pub fn set_memory_limit(&mut self, bytes: Option<u64>) {
        self.memory_limit = bytes;
        if let Some(b) = bytes {
            self.memory_form_mib = b as f64 / f64::from(1u32 << 20);
        }
    }

    /// Takes a loader just started (or the reason it could not start).
    pub(crate) fn start_loader(&mut self, loader: std::io::Result<Loader>) {
        if let Some(old) = self.loader.take() {
            old.cancel();
        }
        match loader {
            Ok(loader) => self.loader = Some(loader),
            Err(e) => self.notice = Some(Notice::error(format!("cannot start loading: {e}"))),
        }
    }

    /// A wake-up for a background thread: counts the event and repaints.
    pub(crate) fn wake(&self) -> impl Fn() + Send + Sync + 'static {
        let (ctx, notifier) = (self.ctx.clone(), Arc::clone(&self.notifier));
        move || {
            notifier.notify();
            ctx.request_repaint();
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

    /// The exact image of the picture shown, once it is exact (what Save image writes).
    pub fn exact_image(&self) -> Option<Arc<worker::Exact>> {
        self.worker.exact()
    }

    /// What the worker reports.
    pub fn worker_status(&self) -> WorkerStatus {
        self.worker.status()
    }

    /// The last message for the user.
    pub fn notice(&self) -> Option<&Notice> {
        self.notice.as_ref()
    }

    /// The last error message (a failed load, render or save).
    pub fn load_error(&self) -> Option<&str> {
        self.notice
            .as_ref()
            .filter(|n| n.error)
            .map(|n| n.text.as_str())
    }

    /// True while a load runs or a loaded volume waits for its first model.
    pub fn is_loading(&self) -> bool {
        self.loader.is_some() || self.opening.is_some()
    }

    /// Texture updates applied so far (each a landed refinement step).
    pub fn texture_updates(&self) -> u64 {
        self.texture.updates
    }

    /// The texture's size, once the first pixels arrived.
    pub fn texture_size(&self) -> Option<[usize; 2]> {
        self.texture.handle().map(egui::TextureHandle::size)
    }

    /// The probe's measurements, when there is a probe.
    pub fn measurement(&self) -> Option<&ProbeMeasurement> {
        self.measurement.as_ref().map(|m| &m.measurement)
    }

    /// What a click on the picture does.
    pub fn tool(&self) -> ClickTool {
        self.tool
    }

    /// The settings kept between runs.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The render size fixed by a scene file, if any.
    pub fn fixed_size(&self) -> Option<(u32, u32)> {
        self.fixed_size
    }

    /// Where the picture was drawn in the last frame (its rect and render pixels per point).
    pub fn picture(&self) -> Option<view::ImageMap> {
        self.picture
    }

    /// The label channel's labels and voxel counts, when labels are shown.
    pub fn label_table(&self) -> Option<&labels_ui::LabelTable> {
        self.labels.as_ref()
    }

    /// The label selected in the table or picked on the picture.
    pub fn selected_label(&self) -> Option<i64> {
        self.selected_label
    }

    /// True while the "this file states no voxel size" window is open.
    pub fn asking_voxel_size(&self) -> bool {
        self.voxel_form.asking
    }

    /// True while the help window is open.
    pub fn help_open(&self) -> bool {
        self.show_help
    }

    /// Events of the background threads so far (loads, refinement steps, dialogs).
    pub fn background_events(&self) -> u64 {
        self.notifier.count()
    }

    /// Waits until a background thread reports something after event `seen` (see
    /// [`Self::background_events`]) or `timeout` passes; returns the event count. Tests wait
    /// on this instead of sleeping.
    pub fn wait_for_background(&self, seen: u64, timeout: Duration) -> u64 {
        self.notifier.wait_past(seen, timeout)
    }

    /// The error the command line's run ends with, if any.
    pub fn exit_error(&self) -> Option<String> {
        self.exit_error
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }
}

impl eframe::App for SfpApp {
    fn logic(&mut self, ctx: &egui::Context, _frame: &mut eframe::Frame) {
        logic::logic(self, ctx);
    }

    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        if let Some(cpu_s) = frame.info().cpu_usage {
            let now = ui.input(|i| i.time);
            self.frame_times.record(now, 1e3 * cpu_s);
        }
        ui::app_ui(self, ui);
        logic::apply_edits(self);
    }

    /// The panels' own colour: the panels paint no background of their own (see
    /// [`ui::app_ui`]), so the clear shows through them.
    fn clear_color(&self, visuals: &egui::Visuals) -> [f32; 4] {
        visuals.panel_fill.to_normalized_gamma_f32()
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        // A command-line screenshot run leaves the user's settings alone.
        if !self.startup.exit_when_exact {
            settings::store(self, storage);
        }
    }
}

/// `sfpview [PATH] [--scene S.json] [--screenshot OUT] [--exit-when-exact]`: the window on
/// PATH (or the bundled sample) as the command line asks. A bad screenshot name is refused
/// before the window opens.
pub fn run_from_args(path: Option<PathBuf>, args: &crate::cli::WindowArgs) -> anyhow::Result<()> {
    if let Some(out) = &args.screenshot {
        crate::cli::render::OutputFormat::from_path(out)?;
    }
    run(AppOptions {
        path,
        scene: args.scene.clone(),
        screenshot: args.screenshot.clone(),
        exit_when_exact: args.exit_when_exact,
        ..AppOptions::default()
    })
}

/// Opens the window as `options` say and runs until it is closed. With a screenshot to take
/// and `exit_when_exact`, an error on the way (a bad stack, scene or output) closes the
/// window and is returned.
pub fn run(options: AppOptions) -> anyhow::Result<()> {
    let headless_job = options.screenshot.is_some() && options.exit_when_exact;
    let viewport = egui::ViewportBuilder::default()
        .with_title("sfpview")
        .with_inner_size([1280.0, 800.0])
        .with_drag_and_drop(true);
    let native = eframe::NativeOptions {
        viewport,
        // A screenshot run must not take the last session's window or view.
        persist_window: !headless_job,
        // No dithering: the picture is 8-bit already, and a software GL pays for the noise at
        // every pixel of every frame (a quarter of its time in a turn, under Xvfb's Mesa).
        dithering: false,
        ..Default::default()
    };
    let exit_error: Arc<Mutex<Option<String>>> = Arc::new(Mutex::new(None));
    let app_exit = Arc::clone(&exit_error);
    eframe::run_native(
        "sfpview",
        native,
        Box::new(move |cc| {
            let settings = if headless_job {
                Settings::default()
            } else {
                cc.storage.map(settings::load).unwrap_or_default()
            };
            let mut app = SfpApp::with_settings(&cc.egui_ctx, options, settings)?;
            app.exit_error = app_exit;
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| anyhow::anyhow!("cannot open the window: {e}"))?;
    let error = exit_error
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .take();
    match error {
        Some(message) => Err(anyhow::anyhow!(message)),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::FrameTimes;

    #[test]
    fn frame_times_keep_the_longest_frame_of_the_last_second() {
        let mut f = FrameTimes::default();
        assert_eq!(f.max_ms(), None);
        f.record(0.0, 30.0);
        f.record(0.5, 4.0);
        assert_eq!(f.max_ms(), Some(30.0));
        // A second after the slow frame it is forgotten.
        f.record(1.2, 5.0);
        assert_eq!(f.max_ms(), Some(5.0));
    }
}
