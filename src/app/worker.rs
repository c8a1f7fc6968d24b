//! The render thread: it owns the [`Session`], takes the newest request from the UI (stale
//! ones are dropped at once), plans and commits it, and refines in small time budgets. After
//! each step it leaves the changed rectangle's RGBA for the UI (merged with any the UI has not
//! taken yet) and wakes the UI with `request_repaint`.

use super::edits::ViewState;
use crate::refine::{Budget, Rect, RefinerOptions, Session};
use crate::render::Counters;
use crate::render::Model;
use crate::scene::Scene;
use crate::volume::Volume;
use std::sync::mpsc::{Receiver, Sender, TryRecvError};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Time budget of one refinement step: short, so a new edit is seen within a few ms.
pub const STEP_BUDGET: Duration = Duration::from_millis(6);

/// What the UI asks the worker to show.
#[derive(Clone, Debug)]
pub enum Request {
    /// A new volume (a new session) shown with `state`.
    Open {
        /// The volume.
        volume: Arc<Volume>,
        /// What to show.
        state: Box<ViewState>,
    },
    /// The current volume shown with a new state.
    Show(Box<ViewState>),
}

/// Pixels for the texture: the RGBA of `rect` of a `size` image.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameUpdate {
    /// `(width, height)` of the whole image.
    pub size: (u32, u32),
    /// The changed rectangle.
    pub rect: Rect,
    /// Its pixels, packed RGBA, row-major.
    pub rgba: Vec<u8>,
}

/// What the worker reports about the picture it shows.
#[derive(Clone, Debug, Default)]
pub struct WorkerStatus {
    /// Requests planned and committed since the worker started.
    pub edits_applied: u64,
    /// The scene of the model shown (camera included).
    pub scene: Option<Arc<Scene>>,
    /// The refiner's pass (0 = the raster).
    pub pass: u32,
    /// Rays traced since the last edit.
    pub rays: u64,
    /// Fraction of the pixels traced with the current view, 0..1.
    pub traced_fraction: f64,
    /// Every pixel traced: the picture is exact.
    pub done: bool,
    /// From receiving the last request to the end of the first step after it.
    pub first_response: Option<Duration>,
    /// From receiving the last request to the exact picture.
    pub converged: Option<Duration>,
    /// The last request that failed, one line; cleared by the next that succeeds.
    pub error: Option<String>,
}

/// What the worker leaves for the UI.
#[derive(Debug, Default)]
pub struct Shared {
    /// Pixels not yet copied into the texture.
    pub frame: Option<FrameUpdate>,
    /// The status.
    pub status: WorkerStatus,
}

/// The UI's handle on the render thread. Dropping it stops the thread.
pub struct Worker {
    tx: Option<Sender<Request>>,
    shared: Arc<Mutex<Shared>>,
    thread: Option<JoinHandle<()>>,
}

impl Worker {
    /// Starts the render thread; `wake` is called whenever new pixels are ready (the UI
    /// passes `egui::Context::request_repaint`).
    pub fn spawn(wake: impl Fn() + Send + 'static) -> std::io::Result<Self> {
        let (tx, rx) = std::sync::mpsc::channel();
        let shared = Arc::new(Mutex::new(Shared::default()));
        let thread_shared = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("sfpview-render".to_owned())
            .spawn(move || run(&rx, &thread_shared, &wake))?;
        Ok(Self {
            tx: Some(tx),
            shared,
            thread: Some(thread),
        })
    }

    /// Sends a request; the worker drops any older one it has not started.
    pub fn send(&self, request: Request) {
        if let Some(tx) = &self.tx {
            // A closed channel means the thread ended (it only ends when we drop `tx`).
            let _ = tx.send(request);
        }
    }

    /// Takes the pixels not yet shown.
    pub fn take_frame(&self) -> Option<FrameUpdate> {
        lock(&self.shared).frame.take()
    }

    /// The current status.
    pub fn status(&self) -> WorkerStatus {
        lock(&self.shared).status.clone()
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        // Closing the channel ends the thread's loop.
        self.tx = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Locks `shared`, recovering the data if a holder panicked (the data stays consistent:
/// every write is a whole-field assignment).
fn lock(shared: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    shared
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Folds a newer request into the pending one: the newest state wins, a pending new volume
/// is kept (with the newer state when it is a plain `Show`).
fn merge(pending: Option<Request>, newer: Request) -> Request {
    match (pending, newer) {
        (Some(Request::Open { volume, .. }), Request::Show(state)) => {
            Request::Open { volume, state }
        }
        (_, newer) => newer,
    }
}

/// The thread's loop.
fn run(rx: &Receiver<Request>, shared: &Mutex<Shared>, wake: &dyn Fn()) {
    let mut session: Option<Session> = None;
    let mut edit_started = Instant::now();
    let mut first_response_pending = false;
    // A new session's image replaces the whole texture (its first pixels may equal the
    // blank surface and so never count as changed).
    let mut send_whole_image = false;
    loop {
        // Wait when there is nothing to refine; else only look.
        let idle = session.as_ref().is_none_or(|s| s.refiner().is_done());
        let mut pending = None;
        if idle {
            match rx.recv() {
                Ok(r) => pending = Some(r),
                Err(_) => return,
            }
        }
        loop {
            match rx.try_recv() {
                Ok(r) => pending = Some(merge(pending, r)),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => return,
            }
        }
        if let Some(request) = pending {
            edit_started = Instant::now();
            let opens = matches!(request, Request::Open { .. });
            match apply(&mut session, request) {
                Ok(()) => {
                    first_response_pending = true;
                    send_whole_image |= opens;
                    let mut s = lock(shared);
                    s.status.edits_applied += 1;
                    s.status.error = None;
                    s.status.first_response = None;
                    s.status.converged = None;
                    s.status.scene = session
                        .as_ref()
                        .map(|x| Arc::new(x.model().scene().clone()));
                }
                Err(message) => {
                    lock(shared).status.error = Some(message);
                    wake();
                }
            }
        }
        let Some(s) = session.as_mut() else {
            continue;
        };
        if s.refiner().is_done() {
            continue;
        }
        let budget_us = u64::try_from(STEP_BUDGET.as_micros()).unwrap_or(u64::MAX);
        let progress = s.step(Budget::Micros(budget_us));
        let (w, h) = s.refiner().size();
        {
            let mut out = lock(shared);
            // Merge with pixels the UI has not taken yet.
            let rect = match out.frame.take() {
                _ if send_whole_image => Rect::full(w, h),
                Some(old) if old.size == (w, h) => old.rect.union(progress.dirty),
                Some(_) => Rect::full(w, h),
                None => progress.dirty,
            }
            .clipped(w, h);
            send_whole_image = false;
            if !rect.is_empty() {
                out.frame = Some(FrameUpdate {
                    size: (w, h),
                    rect,
                    rgba: s.refiner().rgba8(rect),
                });
            }
            let st = &mut out.status;
            st.pass = progress.pass;
            st.rays = st.rays.saturating_add(progress.rays);
            let pixels = (w as usize * h as usize).max(1);
            st.traced_fraction = 1.0 - progress.untraced as f64 / pixels as f64;
            st.done = progress.done;
            if first_response_pending {
                st.first_response = Some(edit_started.elapsed());
                first_response_pending = false;
                st.rays = progress.rays;
            }
            if progress.done {
                st.converged = Some(edit_started.elapsed());
            }
        }
        wake();
    }
}

/// Plans and commits `request` on the session (a new one for a new volume). Errors are one
/// line for the UI; the old session stays.
fn apply(session: &mut Option<Session>, request: Request) -> Result<(), String> {
    match request {
        Request::Open { volume, state } => {
            let ViewState {
                scene,
                illum,
                interp,
            } = *state;
            let camera = scene.camera;
            let model = Model::new(volume, scene, illum, Arc::new(Counters::default()))
                .map_err(|e| e.to_string())?;
            let new = Session::new(Arc::new(model), &camera, interp, RefinerOptions::default())
                .map_err(|e| e.to_string())?;
            *session = Some(new);
            Ok(())
        }
        Request::Show(state) => {
            let Some(s) = session.as_mut() else {
                return Err("no volume is open".to_owned());
            };
            let ViewState {
                scene,
                illum,
                interp,
            } = *state;
            let plan = s.plan(scene, illum, interp).map_err(|e| e.to_string())?;
            s.commit(plan);
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::illumination::IllumOptions;
    use crate::viewing::Interp;
    use crate::volume::{Channel, ChannelData, ChannelKind, SourceInfo};

    fn volume() -> Arc<Volume> {
        let data = (0..8 * 8 * 4).map(|i| (i * 37 % 251) as u8).collect();
        Arc::new(Volume {
            dims: [8, 8, 4],
            voxel_size_um: Some([1.0, 1.0, 1.0]),
            channels: vec![Channel {
                name: None,
                kind: ChannelKind::Grey,
                data: ChannelData::U8(data),
            }],
            source: SourceInfo::generated(),
        })
    }

    fn state(v: &Volume, yaw_deg: f64) -> Box<ViewState> {
        let mut scene = crate::scene::json::default_scene(v);
        scene.camera.width = 24;
        scene.camera.height = 16;
        scene.camera.yaw_deg = yaw_deg;
        Box::new(ViewState {
            scene,
            illum: IllumOptions::default(),
            interp: Interp::Trilinear,
        })
    }

    /// Waits (bounded) until the worker's picture is exact and shows `yaw_deg`.
    fn wait_for(worker: &Worker, yaw_deg: f64) -> WorkerStatus {
        for _ in 0..2000 {
            let st = worker.status();
            if st.done
                && st
                    .scene
                    .as_ref()
                    .is_some_and(|s| s.camera.yaw_deg == yaw_deg)
            {
                return st;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        panic!(
            "the worker never showed yaw {yaw_deg}: {:?}",
            worker.status()
        );
    }

    #[test]
    fn the_newest_request_wins_and_the_frames_cover_the_image() {
        let v = volume();
        let worker = Worker::spawn(|| {}).expect("thread");
        worker.send(Request::Open {
            volume: Arc::clone(&v),
            state: state(&v, 0.0),
        });
        for yaw in 1..=20 {
            worker.send(Request::Show(state(&v, f64::from(yaw))));
        }
        let st = wait_for(&worker, 20.0);
        assert!(st.error.is_none());
        assert!(st.edits_applied <= 21, "{} edits", st.edits_applied);
        assert!(st.converged.is_some() && st.first_response.is_some());
        assert!((st.traced_fraction - 1.0).abs() < 1e-12);
        let frame = worker.take_frame().expect("pixels");
        assert_eq!(frame.size, (24, 16));
        assert_eq!(frame.rgba.len(), frame.rect.area() * 4);
        assert!(worker.take_frame().is_none(), "taken once");
    }

    #[test]
    fn a_failed_request_keeps_the_picture_and_reports_one_line() {
        let v = volume();
        let worker = Worker::spawn(|| {}).expect("thread");
        worker.send(Request::Open {
            volume: Arc::clone(&v),
            state: state(&v, 5.0),
        });
        wait_for(&worker, 5.0);
        // A new session's first frame covers the whole image.
        let frame = worker.take_frame().expect("pixels");
        assert_eq!(frame.rect, Rect::full(24, 16));
        let mut bad = state(&v, 9.0);
        bad.illum.rho = 0;
        worker.send(Request::Show(bad));
        for _ in 0..2000 {
            if worker.status().error.is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let st = worker.status();
        let error = st.error.expect("an error");
        assert!(error.contains("rho") && !error.contains('\n'), "{error}");
        assert_eq!(st.scene.map(|s| s.camera.yaw_deg), Some(5.0));
    }
}
