//! Reading a flight log back: every message up to the end or up to the first damaged record
//! (an unfinished file after a crash), with the metadata and attachments.

use std::collections::BTreeMap;
use std::path::Path;

use super::error::{FileError, LogError, Result};
use serde::de::DeserializeOwned;

/// One message of a log.
#[derive(Debug, Clone)]
pub struct Logged {
    /// Its topic.
    pub topic: String,
    /// Its schema's name.
    pub schema_name: String,
    /// Its schema's encoding.
    pub schema_encoding: String,
    /// Its schema.
    pub schema: Vec<u8>,
    /// Its message encoding.
    pub encoding: String,
    /// Per-channel sequence number.
    pub sequence: u32,
    /// Unix-epoch nanoseconds.
    pub log_time: u64,
    /// When it was published (the same here).
    pub publish_time: u64,
    /// The JSON.
    pub data: Vec<u8>,
}

/// An attachment of a log.
#[derive(Debug, Clone)]
pub struct Attached {
    /// Its name.
    pub name: String,
    /// Its media type.
    pub media_type: String,
    /// When it was written.
    pub log_time: u64,
    /// When it was made.
    pub create_time: u64,
    /// Its bytes.
    pub data: Vec<u8>,
}

/// A whole log read back.
#[derive(Debug, Clone, Default)]
pub struct LogFile {
    /// Every message, in file order.
    pub messages: Vec<Logged>,
    /// The metadata records: name → key → value.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// The attachments.
    pub attachments: Vec<Attached>,
    /// True when the file ended with its footer and magic (it was finished).
    pub finished: bool,
    /// Why reading stopped early, for an unfinished or damaged file.
    pub stopped: Option<String>,
}

/// True when `bytes` end with the MCAP magic (a finished file).
pub fn has_end_magic(bytes: &[u8]) -> bool {
    bytes.len() >= 2 * mcap::MAGIC.len() && bytes.ends_with(mcap::MAGIC)
}

impl LogFile {
    /// Reads `path`; an unfinished file is read up to its last complete chunk.
    ///
    /// # Errors
    ///
    /// The file cannot be read or is not MCAP at all.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(FileError::at("reading", path))?;
        Self::parse(&bytes).map_err(|e| LogError::Reading {
            path: path.to_path_buf(),
            source: Box::new(e),
        })
    }

    /// Reads a log from memory.
    ///
    /// # Errors
    ///
    /// Not an MCAP file (no magic at the start).
    pub fn parse(bytes: &[u8]) -> Result<Self> {
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(LogError::NotMcap);
        }
        let mut out = LogFile {
            finished: has_end_magic(bytes),
            ..LogFile::default()
        };
        let opts = enumset::enum_set!(mcap::read::Options::IgnoreEndMagic);
        let stream = mcap::MessageStream::new_with_options(bytes, opts)?;
        for m in stream {
            match m {
                Ok(m) => {
                    let (schema_name, schema_encoding, schema) = match &m.channel.schema {
                        Some(s) => (s.name.clone(), s.encoding.clone(), s.data.to_vec()),
                        None => (String::new(), String::new(), Vec::new()),
                    };
                    out.messages.push(Logged {
                        topic: m.channel.topic.clone(),
                        schema_name,
                        schema_encoding,
                        schema,
                        encoding: m.channel.message_encoding.clone(),
                        sequence: m.sequence,
                        log_time: m.log_time,
                        publish_time: m.publish_time,
                        data: m.data.to_vec(),
                    });
                }
                Err(e) => {
                    out.stopped = Some(e.to_string());
                    break;
                }
            }
        }
        let records = mcap::read::LinearReader::new_with_options(bytes, opts)?;
        for r in records {
            match r {
                Ok(mcap::records::Record::Metadata(m)) => {
                    out.metadata.insert(m.name, m.metadata);
                }
                Ok(mcap::records::Record::Attachment { header, data, .. }) => {
                    out.attachments.push(Attached {
                        name: header.name,
                        media_type: header.media_type,
                        log_time: header.log_time,
                        create_time: header.create_time,
                        data: data.to_vec(),
                    });
                }
                Ok(_) => {}
                Err(e) => {
                    if out.stopped.is_none() {
                        out.stopped = Some(e.to_string());
                    }
                    break;
                }
            }
        }
        Ok(out)
    }

    /// The messages of `topic`, decoded.
    ///
    /// # Errors
    ///
    /// A message that is not a `T` (names the topic and its sequence number).
    pub fn decode<T: DeserializeOwned>(&self, topic: &str) -> Result<Vec<T>> {
        self.messages
            .iter()
            .filter(|m| m.topic == topic)
            .map(|m| {
                serde_json::from_slice(&m.data).map_err(|source| LogError::Decode {
                    topic: topic.to_string(),
                    sequence: m.sequence,
                    source,
                })
            })
            .collect()
    }

    /// Messages per topic.
    pub fn counts(&self) -> BTreeMap<String, u64> {
        let mut c = BTreeMap::new();
        for m in &self.messages {
            *c.entry(m.topic.clone()).or_insert(0) += 1;
        }
        c
    }

    /// The JSON configuration the run wrote into its metadata.
    ///
    /// # Errors
    ///
    /// No `configuration` metadata, or not JSON.
    pub fn configuration(&self) -> Result<serde_json::Value> {
        let text = self
            .metadata
            .get("configuration")
            .and_then(|m| m.get("json"))
            .ok_or(LogError::NoConfiguration)?;
        serde_json::from_str(text).map_err(LogError::Configuration)
    }
}
