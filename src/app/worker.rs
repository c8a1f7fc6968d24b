//! The render thread: it owns the [`Session`], takes the newest request from the UI (stale
//! ones are dropped at once), plans and commits it, and refines in small budgets. After each
//! step it leaves the changed rectangle's RGBA for the UI (merged with any the UI has not
//! taken yet), the renderer it shows (for picking) and, once the picture is exact, the exact
//! image (for saving), and wakes the UI.
//!
//! A request that fails (a model that cannot be built: over the memory budget, a bad scene)
//! leaves the session as it was: the last good picture stays, and the status names the
//! failed request and why.
//!
//! A newer request cancels the model build in progress: [`Worker::send`] raises the build's
//! token (the model checks it between its stages, [`BuildLimits`]); the cancelled request
//! stays pending, merged with the newer one, so nothing the UI sent is lost.

use super::edits::ViewState;
use crate::memory::{self, Limit};
use crate::refine::{Budget, Rect, RefinerOptions, Session};
use crate::render::{BuildLimits, Image, Renderer};
use crate::volume::{CancelToken, Volume};
use std::sync::mpsc::{Receiver, Sender, TryRecvError};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Time budget of one refinement step in the window: short, so a new edit is seen within a
/// few ms.
pub const STEP_BUDGET: Duration = Duration::from_millis(6);

/// While it refines, the worker wakes the window at most this often (10 Hz; at once for the
/// first step after a request, the exact picture and a failure): each wake repaints the
/// window, and under Xvfb Mesa's software GL took half of both cores repainting after every
/// 6 ms step, so the refinement converged 4× slower than `bench perf`'s. The pixels of the
/// steps between wakes are merged into the next frame.
pub const PICTURE_REFRESH: Duration = Duration::from_millis(100);

/// How the worker refines: the budget of one step and the refiner's options. The window uses
/// a time budget; tests use a ray budget and a fixed schedule, so the work done does not
/// depend on the machine's load (the clock is injected this way).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WorkerOptions {
    /// The budget of one step.
    pub budget: Budget,
    /// The refiner of each new session.
    pub refiner: RefinerOptions,
}

impl Default for WorkerOptions {
    fn default() -> Self {
        Self {
            budget: Budget::Micros(u64::try_from(STEP_BUDGET.as_micros()).unwrap_or(u64::MAX)),
            refiner: RefinerOptions::default(),
        }
    }
}

/// What the UI asks the worker to show.
#[derive(Clone, Debug)]
pub struct Request {
    /// Numbers the requests (increasing); the status reports the last applied and failed.
    pub seq: u64,
    /// A new volume (a new session), or `None` for the current one.
    pub volume: Option<Arc<Volume>>,
    /// What to show.
    pub state: Box<ViewState>,
    /// The window's memory limit in bytes (`None`: the program's budget, as
    /// [`crate::memory::budget`] measures it or `--memory-limit` sets it).
    pub memory_limit: Option<u64>,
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

/// A request that failed: the session kept what it showed before.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Failure {
    /// The request's number.
    pub seq: u64,
    /// Why, one line.
    pub message: String,
}

/// What the worker reports about the picture it shows.
#[derive(Clone, Debug, Default)]
pub struct WorkerStatus {
    /// Requests planned and committed since the worker started.
    pub edits_applied: u64,
    /// The number of the last request applied (0: none yet).
    pub applied_seq: u64,
    /// The state shown (the last request applied), camera included.
    pub shown: Option<Arc<ViewState>>,
    /// The refiner's pass (0 = the raster).
    pub pass: u32,
    /// Rays traced since the last edit.
    pub rays: u64,
    /// Fraction of the pixels traced with the current view, 0..1.
    pub traced_fraction: f64,
    /// Every pixel traced: the picture is exact.
    pub done: bool,
    /// The light shown is a coarse stand-in for the one asked for, which is built next
    /// ([`Session`]'s coarse light first).
    pub coarse_light: bool,
    /// From receiving the last request to the end of the first step after it.
    pub first_response: Option<Duration>,
    /// From receiving the last request to the exact picture.
    pub converged: Option<Duration>,
    /// The last request that failed; cleared by a later one that succeeds.
    pub failed: Option<Failure>,
    /// Model builds stopped because a newer request arrived.
    pub builds_cancelled: u64,
}

/// The exact image of a state (every pixel traced: equal to `sfpview render`'s).
#[derive(Clone, Debug)]
pub struct Exact {
    /// What it shows.
    pub state: Arc<ViewState>,
    /// Linear `exposure · I`, the scene's width × height.
    pub image: Image,
}

/// What the worker leaves for the UI.
#[derive(Debug, Default)]
pub struct Shared {
    /// Pixels not yet copied into the texture.
    pub frame: Option<FrameUpdate>,
    /// The status.
    pub status: WorkerStatus,
    /// The renderer of the picture shown (a cheap handle on the model).
    pub renderer: Option<Renderer>,
    /// The exact image, once the picture shown is exact.
    pub exact: Option<Arc<Exact>>,
}

/// Counts events of the background threads and lets a caller wait for the next one (tests
/// wait on it instead of sleeping; the window only repaints).
#[derive(Debug, Default)]
pub struct Notifier {
    count: Mutex<u64>,
    changed: Condvar,
}

impl Notifier {
    /// One more event.
    pub fn notify(&self) {
        let mut c = self
            .count
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        *c += 1;
        self.changed.notify_all();
    }

    /// Events so far.
    pub fn count(&self) -> u64 {
        *self
            .count
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Waits until more than `seen` events happened or `timeout` passed; returns the count.
    pub fn wait_past(&self, seen: u64, timeout: Duration) -> u64 {
        let guard = self
            .count
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let (guard, _) = self
            .changed
            .wait_timeout_while(guard, timeout, |c| *c <= seen)
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        *guard
    }
}

/// The UI's handle on the render thread. Dropping it stops the thread.
pub struct Worker {
    tx: Option<Sender<Request>>,
    shared: Arc<Mutex<Shared>>,
    /// The token of the worker's model builds: raised by [`Self::send`].
    cancel: CancelToken,
    thread: Option<JoinHandle<()>>,
}

impl Worker {
    /// Starts the render thread; `wake` is called whenever something new is ready (the UI
    /// passes `egui::Context::request_repaint`).
    pub fn spawn(
        options: WorkerOptions,
        wake: impl Fn() + Send + 'static,
    ) -> std::io::Result<Self> {
        let (tx, rx) = std::sync::mpsc::channel();
        let shared = Arc::new(Mutex::new(Shared::default()));
        let thread_shared = Arc::clone(&shared);
        let cancel = CancelToken::new();
        let thread_cancel = cancel.clone();
        let thread = std::thread::Builder::new()
            .name("sfpview-render".to_owned())
            .spawn(move || run(&rx, &thread_shared, &wake, options, &thread_cancel))?;
        Ok(Self {
            tx: Some(tx),
            shared,
            cancel,
            thread: Some(thread),
        })
    }

    /// Sends a request; the worker drops any older one it has not started and stops the
    /// model build in progress, if any.
    pub fn send(&self, request: Request) {
        if let Some(tx) = &self.tx {
            // A closed channel means the thread ended (it only ends when we drop `tx`).
            let _ = tx.send(request);
            self.cancel.cancel();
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

    /// The renderer of the picture shown.
    pub fn renderer(&self) -> Option<Renderer> {
        lock(&self.shared).renderer.clone()
    }

    /// The exact image of the picture shown, once it is exact.
    pub fn exact(&self) -> Option<Arc<Exact>> {
        lock(&self.shared).exact.clone()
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

/// Folds a newer request into the pending one: the newest state and number win, a pending
/// new volume is kept unless the newer request brings its own.
fn merge(pending: Option<Request>, newer: Request) -> Request {
    match pending {
        Some(Request {
            volume: Some(volume),
            ..
        }) if newer.volume.is_none() => Request {
            volume: Some(volume),
            ..newer
        },
        _ => newer,
    }
}

/// The thread's loop.
fn run(
    rx: &Receiver<Request>,
    shared: &Mutex<Shared>,
    wake: &dyn Fn(),
    options: WorkerOptions,
    cancel: &CancelToken,
) {
    let mut session: Option<Session> = None;
    // A request whose build a newer one cancelled: applied again, merged with the newer.
    let mut retry: Option<Request> = None;
    let mut edit_started = Instant::now();
    let mut first_response_pending = false;
    // A new session's image replaces the whole texture (its first pixels may equal the
    // blank surface and so never count as changed).
    let mut send_whole_image = false;
    let mut last_wake: Option<Instant> = None;
    // The size and rectangle of the pixels changed since the UI was last woken.
    let mut unsent: Option<((u32, u32), Rect)> = None;
    loop {
        // Wait when there is nothing to refine or retry; else only look.
        let idle = retry.is_none() && session.as_ref().is_none_or(Session::is_done);
        let mut pending = retry.take();
        let mut received = false;
        if idle {
            match rx.recv() {
                Ok(r) => {
                    pending = Some(r);
                    received = true;
                }
                Err(_) => return,
            }
        }
        loop {
            match rx.try_recv() {
                Ok(r) => {
                    pending = Some(merge(pending, r));
                    received = true;
                }
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => return,
            }
        }
        // Lowered once the channel is drained: a request sent from now on (the UI sends, then
        // raises the token) stops the build of this one.
        cancel.reset();
        if received {
            // Timed from the newest request's arrival (a retried build keeps its start).
            edit_started = Instant::now();
        }
        if let Some(request) = pending {
            let opens = request.volume.is_some();
            let seq = request.seq;
            let shown = Arc::new((*request.state).clone());
            match apply(&mut session, request.clone(), options.refiner, cancel) {
                Ok(()) => {
                    first_response_pending = true;
                    send_whole_image |= opens;
                    let mut s = lock(shared);
                    s.status.edits_applied += 1;
                    s.status.applied_seq = seq;
                    s.status.failed = None;
                    s.status.first_response = None;
                    s.status.converged = None;
                    s.status.done = false;
                    s.status.shown = Some(shown);
                    s.renderer = session.as_ref().map(|x| x.renderer().clone());
                    s.exact = None;
                }
                Err(Applied::Cancelled) => {
                    lock(shared).status.builds_cancelled += 1;
                    retry = Some(request);
                    continue;
                }
                Err(Applied::Failed(message)) => {
                    lock(shared).status.failed = Some(Failure { seq, message });
                    wake();
                }
            }
        }
        let Some(s) = session.as_mut() else {
            continue;
        };
        if s.is_done() {
            continue;
        }
        let progress = s.step(options.budget);
        let failure = s.take_failure();
        let urgent = first_response_pending || progress.done || failure.is_some();
        let wakes = urgent || last_wake.is_none_or(|t| t.elapsed() >= PICTURE_REFRESH);
        let (w, h) = s.refiner().size();
        let exact = progress.done.then(|| s.image());
        let changed = if send_whole_image {
            Rect::full(w, h)
        } else {
            progress.dirty
        };
        unsent = Some(((w, h), merged(unsent.take(), (w, h), changed)));
        send_whole_image = false;
        {
            let mut out = lock(shared);
            if wakes && let Some(unsent) = unsent.take() {
                leave_frame(&mut out, s, unsent);
            }
            if let (Some(image), Some(state)) = (exact, out.status.shown.clone()) {
                out.exact = Some(Arc::new(Exact { state, image }));
            }
            let st = &mut out.status;
            st.pass = progress.pass;
            st.rays = st.rays.saturating_add(progress.rays);
            let pixels = (w as usize * h as usize).max(1);
            st.traced_fraction = 1.0 - progress.untraced as f64 / pixels as f64;
            st.done = progress.done;
            st.coarse_light = s.shows_coarse_light();
            if first_response_pending {
                st.first_response = Some(edit_started.elapsed());
                first_response_pending = false;
                st.rays = progress.rays;
            }
            if progress.done {
                st.converged = Some(edit_started.elapsed());
            }
            if let Some(message) = failure {
                // The light asked for could not be built: its coarse stand-in stays.
                st.failed = Some(Failure {
                    seq: st.applied_seq,
                    message,
                });
            }
        }
        if wakes {
            wake();
            last_wake = Some(Instant::now());
        }
    }
}

/// Leaves for the UI the pixels of `session`'s picture changed since the UI was last woken
/// (`(size, rectangle)`), merged with those it has not taken yet, packed as RGBA.
fn leave_frame(out: &mut Shared, session: &Session, ((w, h), changed): ((u32, u32), Rect)) {
    let old = out.frame.take().map(|f| (f.size, f.rect));
    let rect = merged(old, (w, h), changed).clipped(w, h);
    if !rect.is_empty() {
        out.frame = Some(FrameUpdate {
            size: (w, h),
            rect,
            rgba: session.refiner().rgba8(rect),
        });
    }
}

/// The rectangle `changed` of a `size` image merged with `old` (a rectangle of an image of
/// its size, if any): their union, or the whole image when the sizes differ.
fn merged(old: Option<((u32, u32), Rect)>, size: (u32, u32), changed: Rect) -> Rect {
    match old {
        Some((s, rect)) if s == size => rect.union(changed),
        Some(_) => Rect::full(size.0, size.1),
        None => changed,
    }
}

/// Why a request was not applied.
#[derive(Clone, Debug, PartialEq, Eq)]
enum Applied {
    /// A newer request stopped its model build.
    Cancelled,
    /// It cannot be shown: one line for the UI.
    Failed(String),
}

impl From<crate::error::RenderError> for Applied {
    fn from(e: crate::error::RenderError) -> Self {
        match e {
            crate::error::RenderError::Cancelled => Self::Cancelled,
            e => Self::Failed(e.to_string().replace('\n', " ")),
        }
    }
}

/// The memory budget of `memory_limit` (the window's setting), else the program's.
fn budget_of(memory_limit: Option<u64>) -> memory::Budget {
    memory_limit.map_or_else(memory::budget, |bytes| memory::Budget {
        bytes,
        limit: Limit::Window,
    })
}

/// Plans and commits `request` on the session: a new one for a new volume or another memory
/// limit, else an update of its model. On an error the old session stays.
fn apply(
    session: &mut Option<Session>,
    request: Request,
    refiner: RefinerOptions,
    cancel: &CancelToken,
) -> Result<(), Applied> {
    let ViewState {
        scene,
        illum,
        interp,
    } = *request.state;
    let new_limit = session.as_ref().is_some_and(|s| {
        let budget = s.model().limits().budget;
        match request.memory_limit {
            Some(bytes) => budget.limit != Limit::Window || budget.bytes != bytes,
            None => budget.limit == Limit::Window,
        }
    });
    let volume = match (request.volume, session.as_ref()) {
        (Some(v), _) => Some(v),
        (None, Some(s)) if new_limit => Some(Arc::clone(s.model().volume())),
        _ => None,
    };
    if let Some(volume) = volume {
        let limits = BuildLimits {
            budget: budget_of(request.memory_limit),
            cancel: cancel.clone(),
        };
        *session = Some(Session::open(
            volume, scene, illum, interp, refiner, limits,
        )?);
        return Ok(());
    }
    let Some(s) = session.as_mut() else {
        return Err(Applied::Failed("no volume is open".to_owned()));
    };
    let plan = s.plan(scene, illum, interp)?;
    s.commit(plan);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::illumination::IllumOptions;
    use crate::refine::Schedule;
    use crate::render::{Counters, Model};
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
        let mut scene = crate::scene::defaults::default_scene(v);
        scene.camera.width = 24;
        scene.camera.height = 16;
        scene.camera.yaw_deg = yaw_deg;
        Box::new(ViewState {
            scene,
            illum: IllumOptions::default(),
            interp: Interp::Trilinear,
        })
    }

    /// A ray budget and a fixed schedule: the same work on every run, whatever the load.
    fn options() -> WorkerOptions {
        WorkerOptions {
            budget: Budget::Rays(64),
            refiner: RefinerOptions {
                schedule: Schedule::Fixed { a0: 24, da: 8 },
                ..RefinerOptions::default()
            },
        }
    }

    /// A worker whose wake-ups are counted, to wait on.
    fn worker() -> (Worker, Arc<Notifier>) {
        let notifier = Arc::new(Notifier::default());
        let n = Arc::clone(&notifier);
        let worker = Worker::spawn(options(), move || n.notify()).expect("thread");
        (worker, notifier)
    }

    /// Waits on the worker's wake-ups until `done` holds (at most 60 s, then panics).
    fn wait_until(
        worker: &Worker,
        notifier: &Notifier,
        what: &str,
        done: impl Fn(&WorkerStatus) -> bool,
    ) -> WorkerStatus {
        let deadline = Instant::now() + Duration::from_secs(60);
        let mut seen = notifier.count();
        loop {
            let st = worker.status();
            if done(&st) {
                return st;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            assert!(!left.is_zero(), "the worker never {what}: {st:?}");
            seen = notifier.wait_past(seen, left);
        }
    }

    fn shows_exact(st: &WorkerStatus, yaw_deg: f64) -> bool {
        st.done
            && st
                .shown
                .as_ref()
                .is_some_and(|s| s.scene.camera.yaw_deg == yaw_deg)
    }

    #[test]
    fn the_newest_request_wins_and_the_frames_cover_the_image() {
        let v = volume();
        // The first wake-up blocks the worker until the test has queued twenty requests:
        // they are all pending at once, and only the newest may be applied.
        let (entered_tx, entered_rx) = std::sync::mpsc::channel::<()>();
        let (release_tx, release_rx) = std::sync::mpsc::channel::<()>();
        let release_rx = Mutex::new(Some(release_rx));
        let notifier = Arc::new(Notifier::default());
        let n = Arc::clone(&notifier);
        let worker = Worker::spawn(options(), move || {
            if let Some(rx) = release_rx.lock().expect("lock").take() {
                let _ = entered_tx.send(());
                let _ = rx.recv();
            }
            n.notify();
        })
        .expect("thread");
        worker.send(Request {
            seq: 1,
            volume: Some(Arc::clone(&v)),
            state: state(&v, 0.0),
            memory_limit: None,
        });
        entered_rx.recv().expect("the worker stepped once");
        assert_eq!(worker.status().edits_applied, 1);
        for yaw in 1..=20 {
            worker.send(Request {
                seq: 1 + yaw,
                volume: None,
                state: state(&v, f64::from(yaw as u32)),
                memory_limit: None,
            });
        }
        release_tx.send(()).expect("release");
        let st = wait_until(&worker, &notifier, "showed yaw 20", |st| {
            shows_exact(st, 20.0)
        });
        assert!(st.failed.is_none());
        assert_eq!(
            st.edits_applied, 2,
            "the twenty queued requests are applied as one"
        );
        assert_eq!(st.applied_seq, 21);
        assert!(st.converged.is_some() && st.first_response.is_some());
        assert!((st.traced_fraction - 1.0).abs() < 1e-12);
        let frame = worker.take_frame().expect("pixels");
        assert_eq!(frame.size, (24, 16));
        assert_eq!(frame.rgba.len(), frame.rect.area() * 4);
        assert!(worker.take_frame().is_none(), "taken once");
    }

    #[test]
    fn the_exact_image_equals_the_plain_render() {
        let v = volume();
        let (worker, notifier) = worker();
        let s = state(&v, 30.0);
        worker.send(Request {
            seq: 1,
            volume: Some(Arc::clone(&v)),
            state: s.clone(),
            memory_limit: None,
        });
        wait_until(&worker, &notifier, "became exact", |st| {
            shows_exact(st, 30.0)
        });
        let exact = worker.exact().expect("an exact image");
        assert_eq!(*exact.state, *s);
        let model = Model::new(
            Arc::clone(&v),
            s.scene.clone(),
            s.illum,
            Arc::new(Counters::default()),
        )
        .expect("model");
        let plain = Renderer::new(Arc::new(model), &s.scene.camera, s.interp)
            .expect("renderer")
            .render_image()
            .expect("image");
        assert_eq!(exact.image, plain);
        let renderer = worker.renderer().expect("renderer");
        assert_eq!(renderer.size(), (24, 16));
    }

    #[test]
    fn a_failed_request_keeps_the_picture_and_reports_one_line() {
        let v = volume();
        let (worker, notifier) = worker();
        worker.send(Request {
            seq: 1,
            volume: Some(Arc::clone(&v)),
            state: state(&v, 5.0),
            memory_limit: None,
        });
        wait_until(&worker, &notifier, "showed yaw 5", |st| {
            shows_exact(st, 5.0)
        });
        // A new session's first frame covers the whole image.
        let frame = worker.take_frame().expect("pixels");
        assert_eq!(frame.rect, Rect::full(24, 16));
        let mut bad = state(&v, 9.0);
        bad.illum.rho = 0;
        worker.send(Request {
            seq: 2,
            volume: None,
            state: bad,
            memory_limit: None,
        });
        let st = wait_until(&worker, &notifier, "reported the failure", |st| {
            st.failed.is_some()
        });
        let failure = st.failed.expect("a failure");
        assert_eq!(failure.seq, 2);
        assert!(
            failure.message.contains("rho") && !failure.message.contains('\n'),
            "{failure:?}"
        );
        assert_eq!(st.applied_seq, 1);
        assert_eq!(st.shown.map(|s| s.scene.camera.yaw_deg), Some(5.0));
        // The exact image of the good state is still there.
        assert_eq!(
            worker.exact().map(|e| e.state.scene.camera.yaw_deg),
            Some(5.0)
        );
    }

    #[test]
    fn a_raised_token_stops_the_build_and_keeps_the_session() {
        let v = volume();
        let token = CancelToken::new();
        let request = |seq, volume, state| Request {
            seq,
            volume,
            state,
            memory_limit: None,
        };
        let mut session = None;
        apply(
            &mut session,
            request(1, Some(Arc::clone(&v)), state(&v, 0.0)),
            options().refiner,
            &token,
        )
        .expect("built");
        token.cancel();
        let mut brighter = state(&v, 0.0);
        brighter.scene.exposure = 2.5;
        let stopped = apply(
            &mut session,
            request(2, None, brighter.clone()),
            options().refiner,
            &token,
        );
        assert_eq!(stopped, Err(Applied::Cancelled));
        let new_volume = apply(
            &mut session,
            request(3, Some(Arc::clone(&v)), brighter.clone()),
            options().refiner,
            &token,
        );
        assert_eq!(new_volume, Err(Applied::Cancelled));
        let kept = session.as_ref().expect("session");
        assert_eq!(kept.model().scene().exposure, 1.0, "the old model stays");
        token.reset();
        apply(
            &mut session,
            request(4, None, brighter),
            options().refiner,
            &token,
        )
        .expect("built once lowered");
        assert_eq!(session.expect("session").model().scene().exposure, 2.5);
    }

    #[test]
    fn a_model_over_the_windows_memory_limit_fails_and_the_session_stays() {
        let v = volume();
        let token = CancelToken::new();
        let mut session = None;
        let limited = |seq, limit| Request {
            seq,
            volume: Some(Arc::clone(&v)),
            state: state(&v, 0.0),
            memory_limit: limit,
        };
        let Err(Applied::Failed(message)) = apply(
            &mut session,
            limited(1, Some(100)),
            options().refiner,
            &token,
        ) else {
            panic!("a 100-byte limit must refuse the model");
        };
        assert!(
            message.contains("the stack with its render model needs")
                && message.contains("the window's memory limit"),
            "{message}"
        );
        assert!(session.is_none());
        apply(&mut session, limited(2, None), options().refiner, &token).expect("built");
        // The same volume under a tiny limit: a rebuild, refused; the session stays.
        let mut again = limited(3, Some(100));
        again.volume = None;
        assert!(matches!(
            apply(&mut session, again, options().refiner, &token),
            Err(Applied::Failed(_))
        ));
        assert_ne!(
            session.expect("session").model().limits().budget.limit,
            Limit::Window
        );
    }
}
