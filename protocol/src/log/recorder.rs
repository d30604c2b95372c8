//! [`Recorder`]: subscribes to every topic of a fleet and logs it.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::{FoxgloveSink, LogOptions, LogStats, LogWriter};
use crate::error::{Error, Result};
use crate::topic::{self, FleetId};
use crate::transport::{Subscription, Transport};

/// How late the recorder may take a message: it collects them on this period where
/// the bus would otherwise wake it for each one (iceoryx2), staying off the cores
/// while a sensed obstacle is being delivered to the fleet. Well under one
/// subscriber queue's worth of any one publisher's messages on a topic.
pub const RECORDER_LATENCY: Duration = Duration::from_millis(2);

/// How a recorder runs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecorderOptions {
    /// How the log is written.
    pub log: LogOptions,
    /// The open chunk is closed and written at least this often while messages
    /// arrive, bounding what a crash can lose. 1 s by default.
    pub flush_interval: Duration,
    /// Sender name of the recorder's liveliness token
    /// (`agrifleet/<fleet>/alive/<name>`); `None` declares no token.
    pub token_name: Option<String>,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        RecorderOptions {
            log: LogOptions::default(),
            flush_interval: Duration::from_secs(1),
            token_name: Some(topic::sender::RECORDER.to_owned()),
        }
    }
}

/// State shared between the recording loop and its handle.
#[derive(Default)]
struct Control {
    stop: AtomicBool,
    flush_requests: AtomicU64,
    flushes: AtomicU64,
    logged: AtomicU64,
    snapshot: Mutex<LogStats>,
}

impl Control {
    fn publish(&self, stats: &LogStats) {
        *self.snapshot.lock().unwrap_or_else(|p| p.into_inner()) = stats.clone();
    }
}

/// Records a fleet's bus to an MCAP file. Runs as a thread of any process
/// ([`Recorder::spawn`]) or as the body of a recorder process ([`Recorder::run`]).
#[derive(Debug)]
pub struct Recorder;

/// A recorder running in its own thread. Dropping it without [`stop`] stops and
/// finishes the log too, but loses the result.
///
/// [`stop`]: RecorderHandle::stop
pub struct RecorderHandle {
    control: Arc<Control>,
    thread: Option<JoinHandle<Result<LogStats>>>,
    path: PathBuf,
}

impl std::fmt::Debug for RecorderHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecorderHandle")
            .field("path", &self.path)
            .field("logged", &self.logged())
            .finish()
    }
}

impl Recorder {
    /// Subscribes to `agrifleet/<fleet>/**` on `transport`, creates the log at
    /// `path` and records in a new thread until [`RecorderHandle::stop`].
    ///
    /// The subscription exists when this returns, so messages published after it
    /// are recorded (on iceoryx2, topics created later are discovered; see
    /// [`crate::transport::iceoryx2`]).
    pub fn spawn(
        transport: Arc<dyn Transport>,
        fleet: &FleetId,
        path: impl AsRef<Path>,
        options: RecorderOptions,
    ) -> Result<RecorderHandle> {
        Recorder::spawn_with_sink(transport, fleet, path, options, None)
    }

    /// [`Recorder::spawn`], also sending every Foxglove message it derives to `sink`
    /// (a live view) as it logs it.
    pub fn spawn_with_sink(
        transport: Arc<dyn Transport>,
        fleet: &FleetId,
        path: impl AsRef<Path>,
        options: RecorderOptions,
        sink: Option<Arc<dyn FoxgloveSink>>,
    ) -> Result<RecorderHandle> {
        let path = path.as_ref().to_owned();
        let subscription = transport.subscribe_batched(&topic::all(fleet), RECORDER_LATENCY)?;
        let mut writer = LogWriter::create(&path, fleet, &options.log)?;
        if let Some(sink) = sink {
            writer = writer.with_sink(sink);
        }
        let token = match &options.token_name {
            Some(name) => Some(transport.declare_token(&topic::liveliness(fleet, name)?)?),
            None => None,
        };
        let control = Arc::new(Control::default());
        let thread_control = control.clone();
        let thread = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                let _keep = (transport, token);
                record_loop(
                    subscription,
                    writer,
                    &options,
                    &thread_control,
                    &thread_control.stop,
                )
            })
            .map_err(|e| Error::Thread {
                what: "recorder",
                detail: e.to_string(),
            })?;
        Ok(RecorderHandle {
            control,
            thread: Some(thread),
            path,
        })
    }

    /// Records on the calling thread until `stop` is set (e.g. by a signal
    /// handler), then finishes the log and returns its counts.
    pub fn run(
        transport: &dyn Transport,
        fleet: &FleetId,
        path: impl AsRef<Path>,
        options: RecorderOptions,
        stop: &AtomicBool,
    ) -> Result<LogStats> {
        let subscription = transport.subscribe_batched(&topic::all(fleet), RECORDER_LATENCY)?;
        let writer = LogWriter::create(path, fleet, &options.log)?;
        let _token = match &options.token_name {
            Some(name) => Some(transport.declare_token(&topic::liveliness(fleet, name)?)?),
            None => None,
        };
        let control = Control::default();
        record_loop(subscription, writer, &options, &control, stop)
    }
}

fn record_loop(
    subscription: Subscription,
    mut writer: LogWriter,
    options: &RecorderOptions,
    control: &Control,
    stop: &AtomicBool,
) -> Result<LogStats> {
    let mut last_flush = Instant::now();
    let mut unflushed = false;
    let mut since_snapshot = 0u32;
    let mut flushes_seen = 0u64;
    loop {
        let stopping = stop.load(Ordering::SeqCst);
        let wait = if stopping {
            Duration::ZERO
        } else {
            options
                .flush_interval
                .saturating_sub(last_flush.elapsed())
                .clamp(Duration::from_millis(1), Duration::from_millis(50))
        };
        let received = if stopping {
            subscription.try_recv()
        } else {
            subscription.recv_timeout(wait)
        };
        match received {
            Ok(Some(d)) => {
                writer.write_wire(&d.topic, &d.payload)?;
                control
                    .logged
                    .store(writer.stats().messages_logged, Ordering::SeqCst);
                unflushed = true;
                since_snapshot += 1;
                if since_snapshot >= 256 {
                    control.publish(writer.stats());
                    since_snapshot = 0;
                }
            }
            Ok(None) => {
                if stopping {
                    break;
                }
                if since_snapshot > 0 {
                    control.publish(writer.stats());
                    since_snapshot = 0;
                }
            }
            // The transport is gone: nothing more will arrive.
            Err(_) => break,
        }
        let requested = control.flush_requests.load(Ordering::SeqCst);
        if requested > flushes_seen || (unflushed && last_flush.elapsed() >= options.flush_interval)
        {
            writer.flush()?;
            last_flush = Instant::now();
            unflushed = false;
            flushes_seen = requested;
            control.publish(writer.stats());
            control.flushes.store(requested, Ordering::SeqCst);
        }
    }
    let stats = writer.finish()?;
    control.publish(&stats);
    Ok(stats)
}

impl RecorderHandle {
    /// The log file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Wire messages logged so far (exact).
    pub fn logged(&self) -> u64 {
        self.control.logged.load(Ordering::SeqCst)
    }

    /// Counts so far (per-topic figures may lag by a few messages).
    pub fn stats(&self) -> LogStats {
        let mut s = self
            .control
            .snapshot
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        s.messages_logged = s.messages_logged.max(self.logged());
        s
    }

    /// Waits until at least `n` wire messages are logged; false on timeout.
    pub fn wait_logged(&self, n: u64, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        while self.logged() < n {
            if Instant::now() >= deadline || self.thread.as_ref().is_none_or(|t| t.is_finished()) {
                return self.logged() >= n;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        true
    }

    /// Closes the open chunk and writes it out; returns once done (everything
    /// logged before the call then survives a crash). Fails after `timeout`.
    pub fn flush(&self, timeout: Duration) -> Result<()> {
        let ticket = self.control.flush_requests.fetch_add(1, Ordering::SeqCst) + 1;
        let deadline = Instant::now() + timeout;
        while self.control.flushes.load(Ordering::SeqCst) < ticket {
            if Instant::now() >= deadline || self.thread.as_ref().is_none_or(|t| t.is_finished()) {
                return Err(Error::Thread {
                    what: "recorder",
                    detail: format!(
                        "flush of {} not done within {timeout:?}",
                        self.path.display()
                    ),
                });
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(())
    }

    /// Stops recording: logs what is already queued, finishes the file (summary,
    /// footer) and returns the final counts.
    pub fn stop(mut self) -> Result<LogStats> {
        self.control.stop.store(true, Ordering::SeqCst);
        match self.thread.take() {
            Some(t) => t.join().map_err(|_| Error::Thread {
                what: "recorder",
                detail: "the recording thread panicked".into(),
            })?,
            None => Ok(self.stats()),
        }
    }
}

impl Drop for RecorderHandle {
    fn drop(&mut self) {
        self.control.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
