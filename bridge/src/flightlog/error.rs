//! What can go wrong writing, reading or repairing a flight log. The causes are kept as
//! sources: `{:#}` prints the whole chain ("reading run-1.mcap: not an MCAP file …").

use std::path::PathBuf;

use thiserror::Error;

pub use crate::error::FileError;

/// A flight log error.
#[derive(Debug, Error)]
pub enum LogError {
    /// A file could not be created, read, written or synced.
    #[error(transparent)]
    File(#[from] FileError),
    /// The MCAP library refused a record of `path`.
    #[error("{}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: mcap::McapError,
    },
    /// The bytes do not start with MCAP's magic.
    #[error("not an MCAP file (no magic at the start)")]
    NotMcap,
    /// The MCAP library refused the bytes of a log read from memory.
    #[error(transparent)]
    Parse(#[from] mcap::McapError),
    /// Reading `path` failed.
    #[error("reading {}", path.display())]
    Reading {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: Box<LogError>,
    },
    /// Repairing `path` failed.
    #[error("recovering {}", path.display())]
    Recovering {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: Box<LogError>,
    },
    /// A message of `topic` is not what its schema says.
    #[error("{topic} message #{sequence}")]
    Decode {
        /// Its topic.
        topic: String,
        /// Its per-channel sequence number.
        sequence: u32,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
    /// The log has no `configuration` metadata record.
    #[error("the log has no configuration metadata")]
    NoConfiguration,
    /// The `configuration` metadata is not JSON.
    #[error("the log's configuration metadata is not JSON")]
    Configuration(#[source] serde_json::Error),
    /// A schema, the configuration or a sidecar could not be serialised.
    #[error("serialising the {0}")]
    Serialise(&'static str, #[source] serde_json::Error),
    /// The writer thread could not be started.
    #[error("starting the flight-log thread")]
    Thread(#[source] std::io::Error),
    /// The writer thread panicked.
    #[error("the flight-log thread panicked")]
    Panicked,
}

/// A flight log result.
pub type Result<T> = std::result::Result<T, LogError>;

impl LogError {
    /// A `map_err` adapter for the MCAP library's errors on `path`.
    pub fn mcap(path: &std::path::Path) -> impl Fn(mcap::McapError) -> Self + '_ {
        move |source| Self::Mcap {
            path: path.to_path_buf(),
            source,
        }
    }
}
