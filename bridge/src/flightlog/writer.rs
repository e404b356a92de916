//! The writer thread: MCAP with zstd chunks, a chunk closed, flushed and fsynced at least
//! every [`LogOptions::flush_every`], files rotated by size and age, a statistics sidecar
//! (`FILE.stats.json`) beside each finished file.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::error::{FileError, LogError, Result};
use serde::Serialize;

use super::{Counters, Entry, Item, LogHandle, QUEUE, Topic, now_epoch_ns, schemas};

/// When a new file is started.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Rotation {
    /// After this many bytes of messages (before compression).
    pub max_bytes: Option<u64>,
    /// After this long.
    pub max_age: Option<Duration>,
}

/// What goes into every file besides the messages.
#[derive(Debug, Clone)]
pub struct LogOptions {
    /// The robot's id (metadata `robot`).
    pub robot_id: String,
    /// The configuration of the run (metadata `configuration`, as JSON).
    pub configuration: serde_json::Value,
    /// Files to attach: name, media type, bytes (the mission, the config file).
    pub attachments: Vec<(String, String, Vec<u8>)>,
    /// Rotation (none: one file).
    pub rotation: Rotation,
    /// The longest time between two flushes (each closes a chunk and fsyncs).
    pub flush_every: Duration,
    /// Messages the queue holds before drops.
    pub queue: usize,
}

impl LogOptions {
    /// Options for robot `robot_id` with `configuration`, flushing every 500 ms, no rotation.
    pub fn new(robot_id: impl Into<String>, configuration: serde_json::Value) -> Self {
        Self {
            robot_id: robot_id.into(),
            configuration,
            attachments: Vec::new(),
            rotation: Rotation::default(),
            flush_every: Duration::from_millis(500),
            queue: QUEUE,
        }
    }
}

/// One finished file and what was written into it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FileSummary {
    /// The file.
    pub path: PathBuf,
    /// Messages written, per topic (topics with none left out).
    pub messages: BTreeMap<String, u64>,
    /// Messages written in all.
    pub total: u64,
    /// Flushes (chunks closed and fsynced).
    pub flushes: u64,
}

/// Everything the writer wrote.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LogSummary {
    /// The files, in order.
    pub files: Vec<FileSummary>,
    /// Messages the loop could not queue (channel full, or the writer gone).
    pub dropped: u64,
    /// Messages that could not be serialised.
    pub unserialisable: u64,
}

/// Where the files of a log go: one fixed file, or numbered files in a directory.
#[derive(Debug, Clone)]
pub enum Naming {
    /// Exactly this file (no rotation).
    Single(PathBuf),
    /// `DIR/PREFIX-<UTC start>-<part>.mcap`.
    Rotating {
        /// The directory.
        dir: PathBuf,
        /// The name's start.
        prefix: String,
    },
}

impl Naming {
    fn path(&self, part: u32, start_ns: u64) -> PathBuf {
        match self {
            Naming::Single(p) => p.clone(),
            Naming::Rotating { dir, prefix } => {
                let secs = i64::try_from(start_ns / 1_000_000_000).unwrap_or(0);
                let stamp = chrono::DateTime::from_timestamp(secs, 0).map_or_else(
                    || secs.to_string(),
                    |d| d.format("%Y%m%dT%H%M%SZ").to_string(),
                );
                dir.join(format!("{prefix}-{stamp}-{part:03}.mcap"))
            }
        }
    }
}

/// A flight log being written: the handle for the loop, the writer thread.
#[derive(Debug)]
pub struct FlightLog {
    handle: LogHandle,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<Vec<FileSummary>>>>,
    current: Arc<Mutex<PathBuf>>,
}

impl FlightLog {
    /// Opens the first file (errors here, not later in the thread) and starts the writer.
    ///
    /// # Errors
    ///
    /// The file cannot be created or its header written.
    pub fn start(naming: Naming, opts: LogOptions) -> Result<Self> {
        Self::start_at(naming, opts, now_epoch_ns())
    }

    /// As [`FlightLog::start`], robot time 0 being Unix-epoch nanoseconds `epoch_ns`.
    ///
    /// # Errors
    ///
    /// As [`FlightLog::start`].
    pub fn start_at(naming: Naming, opts: LogOptions, epoch_ns: u64) -> Result<Self> {
        if let Naming::Rotating { dir, .. } = &naming {
            std::fs::create_dir_all(dir)
                .map_err(FileError::at("creating the log directory", dir))?;
        }
        let first = Part::open(naming.path(0, now_epoch_ns()), &opts)?;
        let current = Arc::new(Mutex::new(first.path.clone()));
        let (tx, rx) = sync_channel(opts.queue.max(1));
        let counters = Arc::new(Counters::default());
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let stop = stop.clone();
            let current = current.clone();
            std::thread::Builder::new()
                .name("flightlog".into())
                .spawn(move || run(rx, &stop, first, &naming, &opts, &current))
                .map_err(LogError::Thread)?
        };
        Ok(Self {
            handle: LogHandle {
                tx: Some(tx),
                counters,
                epoch_ns: epoch_ns.max(1),
            },
            stop,
            thread: Some(thread),
            current,
        })
    }

    /// The loop's handle.
    pub fn handle(&self) -> LogHandle {
        self.handle.clone()
    }

    /// The file being written now.
    pub fn current_path(&self) -> PathBuf {
        self.current
            .lock()
            .map_or_else(|p| p.into_inner().clone(), |p| p.clone())
    }

    /// Writes what is queued, finishes the file (summary and index) and its sidecar.
    ///
    /// # Errors
    ///
    /// A write failed (the messages up to the last flush are on disk).
    pub fn finish(mut self) -> Result<LogSummary> {
        self.stop.store(true, Ordering::SeqCst);
        let files = match self.thread.take().map(JoinHandle::join) {
            Some(Ok(r)) => r?,
            Some(Err(_)) => return Err(LogError::Panicked),
            None => Vec::new(),
        };
        let c = &self.handle.counters;
        Ok(LogSummary {
            files,
            dropped: c.dropped.load(Ordering::Relaxed),
            unserialisable: c.unserialisable.load(Ordering::Relaxed),
        })
    }
}

impl Drop for FlightLog {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn run(
    rx: Receiver<Item>,
    stop: &AtomicBool,
    mut part: Part,
    naming: &Naming,
    opts: &LogOptions,
    current: &Mutex<PathBuf>,
) -> Result<Vec<FileSummary>> {
    let mut done = Vec::new();
    let mut index = 0u32;
    let tick = opts.flush_every.min(Duration::from_millis(100));
    loop {
        match rx.recv_timeout(tick) {
            Ok(e) => part.item(&e)?,
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if stop.load(Ordering::SeqCst) {
            while let Ok(e) = rx.try_recv() {
                part.item(&e)?;
            }
            break;
        }
        if part.last_flush.elapsed() >= opts.flush_every {
            part.flush()?;
        }
        let r = opts.rotation;
        let full = r.max_bytes.is_some_and(|b| part.bytes >= b);
        let old = r.max_age.is_some_and(|a| part.started.elapsed() >= a);
        if matches!(naming, Naming::Rotating { .. }) && (full || old) {
            index += 1;
            let next = Part::open(naming.path(index, now_epoch_ns()), opts)?;
            done.push(std::mem::replace(&mut part, next).finish()?);
            if let Ok(mut c) = current.lock() {
                c.clone_from(&part.path);
            }
        }
    }
    done.push(part.finish()?);
    Ok(done)
}

/// One file being written.
struct Part {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    sync: File,
    channels: [u16; Topic::ALL.len()],
    sequence: [u32; Topic::ALL.len()],
    counts: [u64; Topic::ALL.len()],
    started: Instant,
    last_flush: Instant,
    bytes: u64,
    flushes: u64,
}

impl Part {
    fn open(path: PathBuf, opts: &LogOptions) -> Result<Self> {
        let file = File::create(&path).map_err(FileError::at("creating", &path))?;
        let sync = file
            .try_clone()
            .map_err(FileError::at("opening for fsync", &path))?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // Level 1, zstd's fastest positive level (0, the crate's default, is zstd's 3): zstd
            // was most of the writer's time at 3 (docs/flightlog.md, "Benchmark").
            .compression_level(1)
            // zstd on this thread: no worker threads competing with the control loop.
            .compression_threads(0)
            .profile("")
            .create(BufWriter::new(file))
            .map_err(LogError::mcap(&path))?;
        let err = LogError::mcap(&path);
        let mut channels = [0u16; Topic::ALL.len()];
        for (i, t) in Topic::ALL.iter().enumerate() {
            let schema = serde_json::to_vec(&schemas::schema(t.schema_name()))
                .map_err(|e| LogError::Serialise("schemas", e))?;
            let sid = writer
                .add_schema(t.schema_name(), "jsonschema", &schema)
                .map_err(&err)?;
            channels[i] = writer
                .add_channel(sid, t.name(), "json", &BTreeMap::new())
                .map_err(&err)?;
        }
        let now = now_epoch_ns();
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "robot".into(),
                metadata: BTreeMap::from([
                    ("id".to_string(), opts.robot_id.clone()),
                    ("program".to_string(), "tramline".to_string()),
                    ("version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
                ]),
            })
            .map_err(&err)?;
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "configuration".into(),
                metadata: BTreeMap::from([(
                    "json".to_string(),
                    serde_json::to_string(&opts.configuration)
                        .map_err(|e| LogError::Serialise("configuration", e))?,
                )]),
            })
            .map_err(&err)?;
        for (name, media_type, data) in &opts.attachments {
            writer
                .attach(&mcap::Attachment {
                    log_time: now,
                    create_time: now,
                    name: name.clone(),
                    media_type: media_type.clone(),
                    data: Cow::Borrowed(data),
                })
                .map_err(&err)?;
        }
        drop(err);
        let mut p = Self {
            path,
            writer,
            sync,
            channels,
            sequence: [0; Topic::ALL.len()],
            counts: [0; Topic::ALL.len()],
            started: Instant::now(),
            last_flush: Instant::now(),
            bytes: 0,
            flushes: 0,
        };
        // The header, schemas, channels, metadata and attachments are on disk before the
        // first message.
        p.flush()?;
        Ok(p)
    }

    fn item(&mut self, item: &Item) -> Result<()> {
        match item {
            Item::Message(e) => self.write(e),
            Item::Metadata(name, map) => self
                .writer
                .write_metadata(&mcap::records::Metadata {
                    name: name.clone(),
                    metadata: map.clone(),
                })
                .map_err(LogError::mcap(&self.path)),
        }
    }

    fn write(&mut self, e: &Entry) -> Result<()> {
        let i = e.topic.index();
        self.sequence[i] = self.sequence[i].wrapping_add(1);
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: self.channels[i],
                    sequence: self.sequence[i],
                    log_time: e.time_ns,
                    publish_time: e.time_ns,
                },
                &e.data,
            )
            .map_err(LogError::mcap(&self.path))?;
        self.counts[i] += 1;
        self.bytes += e.data.len() as u64;
        Ok(())
    }

    fn flush(&mut self) -> Result<()> {
        self.writer.flush().map_err(LogError::mcap(&self.path))?;
        self.sync
            .sync_data()
            .map_err(FileError::at("fsync of", &self.path))?;
        self.last_flush = Instant::now();
        self.flushes += 1;
        Ok(())
    }

    fn finish(mut self) -> Result<FileSummary> {
        self.writer.finish().map_err(LogError::mcap(&self.path))?;
        self.sync
            .sync_all()
            .map_err(FileError::at("fsync of", &self.path))?;
        let messages: BTreeMap<String, u64> = Topic::ALL
            .iter()
            .zip(self.counts)
            .filter(|(_, n)| *n > 0)
            .map(|(t, n)| (t.name().to_string(), n))
            .collect();
        let summary = FileSummary {
            path: self.path.clone(),
            total: messages.values().sum(),
            messages,
            flushes: self.flushes,
        };
        crate::tracks::write_atomic(
            &sidecar(&self.path),
            serde_json::to_string_pretty(&summary)
                .map_err(|e| LogError::Serialise("statistics", e))?
                .as_bytes(),
        )?;
        Ok(summary)
    }
}

/// The statistics sidecar of a log file: `FILE.stats.json`.
pub fn sidecar(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".stats.json");
    PathBuf::from(s)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::flightlog::read::LogFile;
    use crate::flightlog::recover;

    fn opts() -> LogOptions {
        let mut o = LogOptions::new("test", serde_json::json!({"kind": "test"}));
        o.attachments.push((
            "mission.plan".into(),
            "application/json".into(),
            b"{}".to_vec(),
        ));
        o
    }

    #[test]
    fn what_is_logged_reads_back_with_its_counts_times_and_sequences() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mcap");
        let log = FlightLog::start_at(Naming::Single(path.clone()), opts(), 1_000_000_000).unwrap();
        let h = log.handle();
        for i in 0..250 {
            h.log(
                Topic::GpsFix,
                f64::from(i) * 0.1,
                &serde_json::json!({"i": i}),
            );
        }
        h.log(Topic::Log, 0.0, &serde_json::json!({"m": "x"}));
        let s = log.finish().unwrap();
        assert_eq!(s.dropped, 0);
        assert_eq!(s.files[0].messages["/gps/fix"], 250);
        assert_eq!(s.files[0].total, 251);
        let r = LogFile::read(&path).unwrap();
        assert!(r.finished && r.stopped.is_none());
        assert_eq!(r.counts()["/gps/fix"], 250);
        let gps: Vec<_> = r
            .messages
            .iter()
            .filter(|m| m.topic == "/gps/fix")
            .collect();
        assert_eq!(gps[0].sequence, 1);
        assert_eq!(gps[249].sequence, 250);
        // Robot time 0 at the given epoch: 1 s, then 100 ms steps.
        assert_eq!(gps[0].log_time, 1_000_000_000);
        assert_eq!(gps[10].log_time, 2_000_000_000);
        assert_eq!(gps[0].schema_name, "tramline.GpsFix");
        assert_eq!(r.metadata["robot"]["id"], "test");
        assert_eq!(r.attachments[0].name, "mission.plan");
        // The sidecar says the same.
        let side: serde_json::Value =
            serde_json::from_slice(&std::fs::read(sidecar(&path)).unwrap()).unwrap();
        assert_eq!(side["messages"]["/gps/fix"], 250);
    }

    #[test]
    fn a_full_queue_drops_and_counts_instead_of_blocking() {
        let dir = tempfile::tempdir().unwrap();
        let mut o = opts();
        o.queue = 4;
        let log = FlightLog::start(Naming::Single(dir.path().join("q.mcap")), o).unwrap();
        let h = log.handle();
        let t = std::time::Instant::now();
        for _ in 0..20_000 {
            h.log(
                Topic::Log,
                0.0,
                &serde_json::json!({"m": "a fairly long line of text"}),
            );
        }
        // 20 000 sends never wait for the disk (bounded, generous).
        assert!(t.elapsed() < Duration::from_secs(20));
        let s = log.finish().unwrap();
        assert_eq!(s.dropped + s.files[0].total, 20_000);
        assert!(s.dropped > 0, "a queue of 4 kept up with 20 000 sends");
    }

    #[test]
    fn time_is_never_zero() {
        let h = LogHandle::disabled();
        assert!(h.time_ns(-5.0) >= 1 && h.time_ns(f64::NAN) >= 1);
        assert!(h.time_ns(1.0) > h.time_ns(0.0));
    }

    #[test]
    fn files_rotate_by_size_each_complete() {
        let dir = tempfile::tempdir().unwrap();
        let mut o = opts();
        o.rotation.max_bytes = Some(2_000);
        o.flush_every = Duration::from_millis(10);
        let log = FlightLog::start(
            Naming::Rotating {
                dir: dir.path().to_path_buf(),
                prefix: "run".into(),
            },
            o,
        )
        .unwrap();
        let h = log.handle();
        for i in 0..400 {
            h.log(
                Topic::GpsFix,
                f64::from(i) * 0.1,
                &serde_json::json!({"i": i}),
            );
            if i % 50 == 0 {
                std::thread::sleep(Duration::from_millis(30));
            }
        }
        let s = log.finish().unwrap();
        assert!(s.files.len() >= 2, "{} files", s.files.len());
        let total: u64 = s.files.iter().map(|f| f.total).sum();
        assert_eq!(total, 400);
        let read: u64 = s
            .files
            .iter()
            .map(|f| LogFile::read(&f.path).unwrap().messages.len() as u64)
            .sum();
        assert_eq!(read, 400);
        assert!(
            s.files
                .iter()
                .all(|f| f.path.to_string_lossy().contains("run-"))
        );
    }

    #[test]
    fn an_unfinished_file_is_recovered_up_to_its_last_flush() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("crash.mcap");
        let mut o = opts();
        o.flush_every = Duration::from_millis(20);
        let log = FlightLog::start(Naming::Single(path.clone()), o).unwrap();
        let h = log.handle();
        for i in 0..100 {
            h.log(
                Topic::GpsFix,
                f64::from(i) * 0.1,
                &serde_json::json!({"i": i}),
            );
        }
        // Wait (bounded) until a flush has put all 100 on disk, then copy the file as a crash
        // would leave it: no summary, no footer.
        let mut copy = Vec::new();
        for _ in 0..200 {
            std::thread::sleep(Duration::from_millis(20));
            copy = std::fs::read(&path).unwrap();
            if LogFile::parse(&copy).unwrap().messages.len() == 100 {
                break;
            }
        }
        drop(log.finish().unwrap());
        let crashed = dir.path().join("crashed.mcap");
        std::fs::write(&crashed, &copy).unwrap();
        // Half a record more, as if killed while writing.
        let mut torn = copy.clone();
        torn.extend_from_slice(&[0x06, 0x40, 0, 0]);
        std::fs::write(&crashed, &torn).unwrap();
        let r = LogFile::read(&crashed).unwrap();
        assert!(!r.finished);
        let rec = recover::recover(&crashed).unwrap();
        assert_eq!(rec.messages, 100);
        assert_eq!(rec.path, dir.path().join("crashed.recovered.mcap"));
        let again = LogFile::read(&rec.path).unwrap();
        assert!(again.finished);
        assert_eq!(again.messages.len(), 100);
        assert_eq!(again.metadata["robot"]["id"], "test");
        assert_eq!(again.attachments.len(), 1);
        // The original is kept; the directory pass skips what was recovered already.
        assert!(crashed.exists());
        assert!(recover::repair_dir(dir.path()).is_empty());
        std::fs::remove_file(&rec.path).unwrap();
        let fixed = recover::repair_dir(dir.path());
        assert_eq!(fixed.len(), 1);
        assert_eq!(fixed[0].as_ref().unwrap().messages, 100);
    }

    #[test]
    fn not_an_mcap_file_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.mcap");
        std::fs::write(&p, b"hello").unwrap();
        let e = crate::error::chain(&LogFile::read(&p).unwrap_err());
        assert!(e.contains("x.mcap"), "{e}");
        assert!(e.contains("not an MCAP file"), "{e}");
    }
}
