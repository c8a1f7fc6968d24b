//! Loading a volume on a background thread, with progress (planes done of total) and
//! cancellation. The UI polls [`Loader::poll`] each frame.

use super::histogram::{DisplayHistogram, display_histogram};
use crate::volume::stats::{ChannelStats, label_candidates, volume_stats};
use crate::volume::{CancelToken, LoadOptions, Progress, Volume};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, TryRecvError};
use std::sync::{Arc, Mutex};

/// What to load.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Source {
    /// The bundled sample.
    Sample,
    /// A TIFF file or a folder of single-plane TIFFs.
    Path(PathBuf),
}

impl Source {
    /// The name the window title shows.
    pub fn display_name(&self) -> String {
        match self {
            Self::Sample => "bundled sample".to_owned(),
            Self::Path(p) => p.file_name().map_or_else(
                || p.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            ),
        }
    }
}

/// A loaded volume and what the UI needs to know about it.
#[derive(Clone, Debug)]
pub struct Loaded {
    /// Where it came from.
    pub source: Source,
    /// The volume.
    pub volume: Arc<Volume>,
    /// Integer channels whose values look like labels (offered as label channels).
    pub label_candidates: Vec<usize>,
    /// Per-channel statistics (computed here, off the UI thread).
    pub stats: Vec<ChannelStats>,
    /// Per-channel histograms to draw under the windows.
    pub histograms: Vec<Option<DisplayHistogram>>,
}

/// How a load ended.
pub enum Outcome {
    /// Still running: planes done of total (zeros until the first plane).
    Running(Progress),
    /// Done.
    Loaded(Box<Loaded>),
    /// Failed or cancelled: one line naming the file.
    Failed(String),
}

/// A load on its own thread.
pub struct Loader {
    /// What is being loaded.
    pub source: Source,
    progress: Arc<Mutex<Progress>>,
    cancel: CancelToken,
    rx: Receiver<Result<Loaded, String>>,
}

impl Loader {
    /// Starts loading `source`; `wake` is called on progress and at the end.
    pub fn start(source: Source, wake: impl Fn() + Send + Sync + 'static) -> std::io::Result<Self> {
        let what = source.clone();
        Self::start_with(source, wake, move |progress, cancel| match &what {
            Source::Sample => Ok(crate::sample::bundled()),
            Source::Path(path) => load_path(path, progress, cancel),
        })
    }

    /// Starts making the volume of `source` with `work` (a load, or a volume derived from the
    /// open one: another voxel size, a crop) on the loader thread; `wake` is called on progress
    /// and at the end. The statistics and label candidates are computed there too.
    pub fn start_with(
        source: Source,
        wake: impl Fn() + Send + Sync + 'static,
        work: impl FnOnce(&(dyn Fn(Progress) + Sync), &CancelToken) -> Result<Volume, String>
        + Send
        + 'static,
    ) -> std::io::Result<Self> {
        let progress = Arc::new(Mutex::new(Progress {
            planes_done: 0,
            planes_total: 0,
        }));
        let cancel = CancelToken::new();
        let (tx, rx) = std::sync::mpsc::channel();
        let (thread_source, thread_progress, thread_cancel) =
            (source.clone(), Arc::clone(&progress), cancel.clone());
        std::thread::Builder::new()
            .name("sfpview-load".to_owned())
            .spawn(move || {
                let report = |p: Progress| {
                    if let Ok(mut slot) = thread_progress.lock() {
                        *slot = p;
                    }
                    wake();
                };
                let result = work(&report, &thread_cancel).map(|v| describe(thread_source, v));
                // The UI may have gone; nothing to tell then.
                let _ = tx.send(result);
                wake();
            })?;
        Ok(Self {
            source,
            progress,
            cancel,
            rx,
        })
    }

    /// Asks the load to stop (it ends with "loading cancelled").
    pub fn cancel(&self) {
        self.cancel.cancel();
    }

    /// Planes done of total so far (zeros until the first plane).
    pub fn progress(&self) -> Progress {
        self.progress.lock().map_or(
            Progress {
                planes_done: 0,
                planes_total: 0,
            },
            |p| *p,
        )
    }

    /// Where the load stands; takes the result once it is there.
    pub fn poll(&self) -> Outcome {
        match self.rx.try_recv() {
            Ok(Ok(loaded)) => Outcome::Loaded(Box::new(loaded)),
            Ok(Err(message)) => Outcome::Failed(message),
            Err(TryRecvError::Empty) => Outcome::Running(self.progress()),
            Err(TryRecvError::Disconnected) => Outcome::Failed(format!(
                "{}: the loader stopped",
                self.source.display_name()
            )),
        }
    }
}

/// What the UI needs to know about a fresh volume (the work of the loader thread after the
/// volume is there).
fn describe(source: Source, volume: Volume) -> Loaded {
    let label_candidates = label_candidates(&volume);
    Loaded {
        source,
        stats: volume_stats(&volume),
        histograms: volume
            .channels
            .iter()
            .map(|c| display_histogram(&c.data))
            .collect(),
        volume: Arc::new(volume),
        label_candidates,
    }
}

/// Loads a file or folder; the error names it.
fn load_path(
    path: &Path,
    progress: &(dyn Fn(Progress) + Sync),
    cancel: &CancelToken,
) -> Result<Volume, String> {
    let options = LoadOptions {
        memory_budget_bytes: crate::memory::budget().bytes,
        progress: Some(progress),
        cancel: Some(cancel),
    };
    let volume = crate::volume::load(path, &options)
        .map_err(|e| format!("{}: {e}", path.display()).replace('\n', " "))?;
    if volume.voxel_count() == 0 || volume.channels.is_empty() {
        return Err(format!("{}: the volume has no voxels", path.display()));
    }
    Ok(volume)
}
