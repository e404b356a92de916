//! Repairing an unfinished log (the bridge was killed, the power went): every message up to
//! the last complete chunk is written, with its schemas, channels, sequence numbers, times,
//! metadata and attachments, into a new finished file next to it (`X.recovered.mcap`, written
//! to a temporary name and renamed); the original is kept.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use super::error::{FileError, LogError, Result};

use super::read::{LogFile, has_end_magic};

/// What a recovery did.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered {
    /// The new, finished file.
    pub path: PathBuf,
    /// Messages it holds.
    pub messages: u64,
    /// Why reading the original stopped, if it did before its end.
    pub stopped: Option<String>,
}

/// The recovered file's name for `path`: `X.mcap` → `X.recovered.mcap`.
pub fn recovered_path(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map_or_else(|| "log".to_string(), |s| s.to_string_lossy().into_owned());
    path.with_file_name(format!("{stem}.recovered.mcap"))
}

/// Re-indexes `path` into [`recovered_path`].
///
/// # Errors
///
/// The file cannot be read, is not MCAP, or the new file cannot be written.
pub fn recover(path: &Path) -> Result<Recovered> {
    let log = LogFile::read(path)?;
    let out = recovered_path(path);
    let name = out.file_name().map_or_else(
        || "recovered.mcap".into(),
        |n| n.to_string_lossy().into_owned(),
    );
    let tmp = out.with_file_name(format!(".{name}.tmp"));
    let result = write(&log, &tmp).and_then(|()| {
        std::fs::rename(&tmp, &out).map_err(|e| FileError::at("renaming to", &out)(e).into())
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result?;
    Ok(Recovered {
        path: out,
        messages: log.messages.len() as u64,
        stopped: log.stopped,
    })
}

fn write(log: &LogFile, path: &Path) -> Result<()> {
    let file = std::fs::File::create(path).map_err(FileError::at("creating", path))?;
    let sync = file
        .try_clone()
        .map_err(FileError::at("opening for fsync", path))?;
    let err = LogError::mcap(path);
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        // zstd on this thread: no worker threads competing with the control loop.
        .compression_threads(0)
        .profile("")
        .create(BufWriter::new(file))
        .map_err(&err)?;
    for (name, md) in &log.metadata {
        w.write_metadata(&mcap::records::Metadata {
            name: name.clone(),
            metadata: md.clone(),
        })
        .map_err(&err)?;
    }
    for a in &log.attachments {
        w.attach(&mcap::Attachment {
            log_time: a.log_time,
            create_time: a.create_time,
            name: a.name.clone(),
            media_type: a.media_type.clone(),
            data: std::borrow::Cow::Borrowed(&a.data),
        })
        .map_err(&err)?;
    }
    let mut channels: BTreeMap<String, u16> = BTreeMap::new();
    for m in &log.messages {
        let id = match channels.get(&m.topic) {
            Some(id) => *id,
            None => {
                let sid = w
                    .add_schema(&m.schema_name, &m.schema_encoding, &m.schema)
                    .map_err(&err)?;
                let id = w
                    .add_channel(sid, &m.topic, &m.encoding, &BTreeMap::new())
                    .map_err(&err)?;
                channels.insert(m.topic.clone(), id);
                id
            }
        };
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: id,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            },
            &m.data,
        )
        .map_err(&err)?;
    }
    w.finish().map_err(&err)?;
    drop(w);
    sync.sync_all().map_err(FileError::at("fsync of", path))?;
    Ok(())
}

/// Repairs every unfinished `*.mcap` in `dir` that has no recovered copy yet (the bridge does
/// this at start). Returns what it did; a file it cannot repair is reported, not fatal.
pub fn repair_dir(dir: &Path) -> Vec<Result<Recovered>> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|x| x == "mcap")
                && !p.to_string_lossy().ends_with(".recovered.mcap")
        })
        .collect();
    paths.sort();
    let mut out = Vec::new();
    for p in paths {
        if recovered_path(&p).exists() {
            continue;
        }
        let finished = std::fs::read(&p).map(|b| has_end_magic(&b)).unwrap_or(true);
        if !finished {
            out.push(recover(&p).map_err(|e| LogError::Recovering {
                path: p.clone(),
                source: Box::new(e),
            }));
        }
    }
    out
}
