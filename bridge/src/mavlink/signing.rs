//! MAVLink 2 message signing: the key file, signing what the bridge sends, checking what it
//! receives, and the policy `--require-signing` applies (see docs/signing.md).
//!
//! # The key file
//!
//! 32 bytes, raw (what `tramline keygen` writes), or the same 32 bytes as 64 hexadecimal
//! digits (a trailing newline allowed), so a key can be pasted from another tool. The file must
//! be readable and writable by its owner only (mode 0600 or narrower): a wider mode is refused
//! with the file and its mode in the error. MAVProxy (`signing setup PASSPHRASE`) derives the
//! key as SHA-256 of a passphrase: [`Key::from_passphrase`] does the same, so `tramline keygen
//! --passphrase` gives the key MAVProxy uses for the same text.
//!
//! # What the `mavlink` crate does and what is done here
//!
//! The SHA-256 framing (key, header, payload, CRC, link id and timestamp; the first 6 bytes of
//! the digest) is the crate's: [`MAVLinkV2MessageRaw::calculate_signature`]. Its
//! `SigningData`, which also keeps the timestamps, does not fit the bridge and is not used:
//! its verdict is a bare `bool` (the bridge counts rejections by reason: bad signature versus
//! replayed timestamp), its link id is fixed per configuration (the bridge signs each link
//! with its own link id from one timestamp counter), its key cannot be replaced at run time
//! (SETUP_SIGNING) and it takes no initial timestamp. [`Signing`] keeps that state instead,
//! with the rules of the MAVLink signing guide: the bridge's timestamp is the larger of the
//! wall clock and every timestamp seen, in 10 µs units since 2015-01-01 00:00 UTC, and goes
//! up by one per signed frame, and a run starts no earlier than the timestamp the last run
//! reserved ([`TIMESTAMP_FILE`]); an incoming stream (link id, system, component) is accepted only
//! with a timestamp above its last one, and a new stream only if its timestamp is at most one
//! minute behind the bridge's.

use std::collections::HashMap;
use std::io::Write as _;
use std::os::unix::fs::{DirBuilderExt as _, OpenOptionsExt as _, PermissionsExt as _};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant, SystemTime};

use ::mavlink::{MAVLinkMessageRaw, MAVLinkV2MessageRaw, Message as _};
use sha2::{Digest as _, Sha256};

use super::dialect::{MavCmd, MavMessage, SETUP_SIGNING_DATA};

/// Bytes in a key.
pub const KEY_LEN: usize = 32;
/// The key file's name in the state directory.
pub const KEY_FILE: &str = "signing.key";
/// The file, in the state directory, holding a timestamp the bridge has not yet reached.
pub const TIMESTAMP_FILE: &str = "signing.timestamp";
/// How far ahead of the current timestamp the reserved one is written (10 minutes): a restart
/// starts there, so it never reuses a timestamp even with a clock that went back, and the file
/// is written once every 10 minutes of timestamps, not per frame.
const RESERVE: u64 = 10 * 60 * 100_000;

/// Unix time of 2015-01-01 00:00:00 UTC, the origin of MAVLink signing timestamps.
const EPOCH_2015_S: u64 = 1_420_070_400;
/// A new stream may start this far (10 µs units: one minute) behind the bridge's timestamp.
const NEW_STREAM_SLACK: u64 = 60 * 100_000;
/// STATUSTEXT about one kind of rejection at most this often...
const WARN_EVERY: Duration = Duration::from_secs(1);
/// ...and about all of them at most this many times per [`WARN_EVERY`] (a sender cycling
/// through message names cannot flood the links with warnings).
const WARN_BURST: u32 = 5;

const IFLAG_SIGNED: u8 = ::mavlink::consts::v2::IFLAG_SIGNED;
const SIGNATURE_SIZE: usize = ::mavlink::consts::v2::SIGNATURE_SIZE;

/// A 32-byte signing key. Its `Debug` shows the fingerprint, never the key.
#[derive(Clone, PartialEq, Eq)]
pub struct Key([u8; KEY_LEN]);

impl std::fmt::Debug for Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Key({})", self.fingerprint())
    }
}

impl Key {
    /// A key of these bytes.
    pub fn from_bytes(b: [u8; KEY_LEN]) -> Self {
        Self(b)
    }

    /// A fresh key from the operating system's random number generator.
    ///
    /// # Errors
    ///
    /// The generator is not available.
    pub fn random() -> Result<Self, KeyError> {
        let mut b = [0u8; KEY_LEN];
        getrandom::fill(&mut b).map_err(|e| KeyError::Random(e.to_string()))?;
        Ok(Self(b))
    }

    /// SHA-256 of the passphrase's UTF-8 bytes: the key MAVProxy's `signing setup PASSPHRASE`
    /// derives.
    pub fn from_passphrase(p: &str) -> Self {
        let mut b = [0u8; KEY_LEN];
        b.copy_from_slice(&Sha256::digest(p.as_bytes()));
        Self(b)
    }

    /// The key's bytes.
    pub fn bytes(&self) -> &[u8; KEY_LEN] {
        &self.0
    }

    /// All zero: in SETUP_SIGNING, "disable signing".
    pub fn is_zero(&self) -> bool {
        self.0.iter().all(|&b| b == 0)
    }

    /// The first 8 bytes of SHA-256 of the key, in hex: names the key without revealing it.
    pub fn fingerprint(&self) -> String {
        hex(&Sha256::digest(self.0)[..8])
    }
}

/// Lower-case hex of `b`.
pub fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// Why a SETUP_SIGNING was not carried out ([`Signing::setup`]); its text is the STATUSTEXT
/// sent back.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// It came on a link that is not trusted.
    #[error("SETUP_SIGNING refused: untrusted link ({refused} so far)")]
    Untrusted {
        /// How many have been refused, this one included.
        refused: u64,
    },
    /// An all-zero key, but the key file could not be removed.
    #[error("Signing not disabled: key file kept")]
    KeyKept(#[source] std::io::Error),
    /// The new key could not be written to the key file.
    #[error("Signing key not saved")]
    NotSaved(#[source] KeyError),
}

/// What is wrong with a key file.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    /// It cannot be read.
    #[error("signing key {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Group or others may read or write it.
    #[error(
        "signing key {}: mode {mode:04o} lets group or others read or write it; \
         run `chmod 600 {}`",
        path.display(),
        path.display()
    )]
    Mode {
        /// The file.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
    /// Not 32 bytes nor 64 hex digits.
    #[error(
        "signing key {}: {len} bytes; a key is 32 raw bytes or 64 hexadecimal digits \
         (make one with `tramline keygen`)",
        path.display()
    )]
    Format {
        /// The file.
        path: PathBuf,
        /// Its length.
        len: usize,
    },
    /// Not a regular file.
    #[error("signing key {}: not a regular file", path.display())]
    NotAFile {
        /// The path.
        path: PathBuf,
    },
    /// The file exists and `--force` was not given.
    #[error("{} exists: not overwritten (use --force to replace the key)", path.display())]
    Exists {
        /// The file.
        path: PathBuf,
    },
    /// It cannot be written.
    #[error("writing signing key {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// No randomness.
    #[error("the operating system's random number generator failed: {0}")]
    Random(String),
}

/// Reads a key file, refusing one whose mode lets group or others in (see the module docs).
///
/// # Errors
///
/// [`KeyError`], naming the file.
pub fn load_key(path: &Path) -> Result<Key, KeyError> {
    let read = |source| KeyError::Read {
        path: path.to_path_buf(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(read)?;
    if !meta.is_file() {
        return Err(KeyError::NotAFile {
            path: path.to_path_buf(),
        });
    }
    let mode = meta.permissions().mode() & 0o7777;
    if mode & 0o077 != 0 {
        return Err(KeyError::Mode {
            path: path.to_path_buf(),
            mode,
        });
    }
    let bytes = std::fs::read(path).map_err(read)?;
    parse_key(&bytes).ok_or(KeyError::Format {
        path: path.to_path_buf(),
        len: bytes.len(),
    })
}

/// 32 raw bytes, or 64 hex digits with optional surrounding whitespace.
fn parse_key(bytes: &[u8]) -> Option<Key> {
    if let Ok(b) = <[u8; KEY_LEN]>::try_from(bytes) {
        return Some(Key(b));
    }
    let t = std::str::from_utf8(bytes).ok()?.trim();
    if t.len() != 2 * KEY_LEN || !t.is_ascii() {
        return None;
    }
    let mut b = [0u8; KEY_LEN];
    for (i, d) in b.iter_mut().enumerate() {
        *d = u8::from_str_radix(&t[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(Key(b))
}

/// Writes `key` (32 raw bytes) to `path` with mode 0600, atomically: a temporary file created
/// 0600 in the same directory, written, `fsync`ed, then renamed over the old file (`force`) or
/// hard-linked to `path`, which fails if the file exists, so an existing key is never replaced
/// without `force`, not even by a race. The directory is created (0700) if missing.
///
/// # Errors
///
/// [`KeyError::Exists`] without `force`, or the I/O error naming the file.
pub fn write_key(path: &Path, key: &Key, force: bool) -> Result<(), KeyError> {
    let werr = |source| KeyError::Write {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.exists() {
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o700)
            .create(&dir)
            .map_err(werr)?;
    }
    if !force && path.symlink_metadata().is_ok() {
        return Err(KeyError::Exists {
            path: path.to_path_buf(),
        });
    }
    let name = path
        .file_name()
        .map_or_else(|| KEY_FILE.into(), |n| n.to_string_lossy().into_owned());
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&tmp)?;
        // The umask cannot widen 0600, but an odd one could narrow it below what we read back.
        f.set_permissions(std::fs::Permissions::from_mode(0o600))?;
        f.write_all(key.bytes())?;
        f.sync_all()?;
        Ok(())
    };
    write().map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        werr(e)
    })?;
    let placed = if force {
        std::fs::rename(&tmp, path)
    } else {
        let r = std::fs::hard_link(&tmp, path);
        let _ = std::fs::remove_file(&tmp);
        if let Err(e) = &r
            && e.kind() == std::io::ErrorKind::AlreadyExists
        {
            return Err(KeyError::Exists {
                path: path.to_path_buf(),
            });
        }
        r
    };
    placed.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        werr(e)
    })?;
    if let Ok(d) = std::fs::File::open(&dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Now as a MAVLink signing timestamp: 10 µs units since 2015-01-01 00:00 UTC (0 if the clock
/// is before that).
pub fn timestamp_now() -> u64 {
    let us = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros());
    let since = us.saturating_sub(u128::from(EPOCH_2015_S) * 1_000_000) / 10;
    u64::try_from(since).unwrap_or(u64::MAX) & 0xffff_ffff_ffff
}

/// What the signature of an incoming frame says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Verdict {
    /// Signed with our key, timestamp in order.
    Valid,
    /// Not signed (or a MAVLink 1 frame).
    Unsigned,
    /// Signed, but not with our key (or altered).
    BadSignature,
    /// Signed with our key, but with a timestamp not after the last one of its stream (a
    /// replay) or over a minute behind ours for a new stream.
    Stale,
    /// Signed, but the bridge has no key to check it with.
    NoKey,
}

impl Verdict {
    /// How a rejection reads: "Rejected unsigned COMMAND_LONG".
    pub fn word(self) -> &'static str {
        match self {
            Self::Valid => "signed",
            Self::Unsigned => "unsigned",
            Self::BadSignature => "badly signed",
            Self::Stale => "replayed",
            Self::NoKey => "unverifiable",
        }
    }
}

/// What to do with a message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Admission {
    /// Hand it to the vehicle.
    Deliver,
    /// Drop it; with a STATUSTEXT to send (rate-limited) when `Some`.
    Reject(Option<String>),
}

/// Rejections counted, by reason and message name.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Counts {
    /// (reason, message name) → count.
    pub rejected: HashMap<(Verdict, &'static str), u64>,
    /// Unsigned heartbeats not delivered under `--require-signing` (not warned about: a
    /// ground station sends one a second).
    pub unsigned_heartbeats: u64,
    /// SETUP_SIGNING refused on an untrusted link.
    pub setup_refused: u64,
    /// SETUP_SIGNING accepted on a trusted link.
    pub setup_accepted: u64,
    /// Frames signed on the way out.
    pub signed_out: u64,
    /// Signed frames in that verified.
    pub valid_in: u64,
}

impl Counts {
    /// Rejections with this reason, all messages.
    pub fn by_reason(&self, v: Verdict) -> u64 {
        self.rejected
            .iter()
            .filter(|((r, _), _)| *r == v)
            .map(|(_, n)| n)
            .sum()
    }
}

#[derive(Debug, Default)]
struct State {
    key: Option<Key>,
    /// The next outgoing timestamp is at least this.
    timestamp: u64,
    streams: HashMap<(u8, u32, u8), u64>,
    counts: Counts,
    warned: HashMap<(Verdict, &'static str), Instant>,
    /// The current warning window's start and the warnings sent in it.
    window: Option<(Instant, u32)>,
    /// Where the reserved timestamp is kept, and the value last written there.
    reserve: Option<(PathBuf, u64)>,
}

impl State {
    /// Writes a new reserved timestamp when the current one has reached the last.
    fn keep_reserve(&mut self) {
        let ts = self.timestamp;
        if let Some((path, reserved)) = &mut self.reserve
            && ts >= *reserved
        {
            let next = ts.saturating_add(RESERVE);
            match crate::persist::write_atomic(path, format!("{next}\n").as_bytes()) {
                Ok(()) => *reserved = next,
                Err(e) => {
                    tracing::error!("signing timestamp not saved: {e}");
                    // Not again for every frame: try at the next reserve step.
                    *reserved = next;
                }
            }
        }
    }
}

/// The signing state of one `tramline run`, shared by the links and the router.
#[derive(Debug, Default)]
pub struct Signing {
    state: Mutex<State>,
    /// Reject unsigned state-changing messages.
    pub require: bool,
    /// Where SETUP_SIGNING writes the key (`None`: it is not written).
    pub key_path: Option<PathBuf>,
}

/// Messages allowed without a signature under `--require-signing`: they only read, so a
/// ground station without the key can still see the vehicle, its parameters and its mission.
// MISSION_REQUEST and GET_HOME_POSITION are deprecated in the dialect but still sent by
// ground stations, and the vehicle answers them.
#[allow(deprecated)]
pub fn allowed_unsigned(msg: &MavMessage) -> bool {
    use MavMessage as M;
    let read_command = |c: MavCmd| {
        matches!(
            c,
            MavCmd::MAV_CMD_REQUEST_MESSAGE
                | MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
                | MavCmd::MAV_CMD_GET_HOME_POSITION
        )
    };
    match msg {
        M::PARAM_REQUEST_LIST(_)
        | M::PARAM_REQUEST_READ(_)
        | M::MISSION_REQUEST_LIST(_)
        | M::MISSION_REQUEST_INT(_)
        | M::MISSION_REQUEST(_)
        | M::MISSION_ACK(_) => true,
        M::COMMAND_LONG(c) => read_command(c.command),
        M::COMMAND_INT(c) => read_command(c.command),
        _ => false,
    }
}

impl Signing {
    /// Signing with `key` (none: unsigned until a SETUP_SIGNING installs one).
    pub fn new(key: Option<Key>, require: bool, key_path: Option<PathBuf>) -> Self {
        Self {
            state: Mutex::new(State {
                key,
                timestamp: timestamp_now(),
                ..State::default()
            }),
            require,
            key_path,
        }
    }

    /// `tramline run`'s signing: the key from `--signing-key FILE`, else from
    /// `STATE_DIR/signing.key` if that exists, else none. SETUP_SIGNING writes to the same file.
    /// The first timestamp is the later of the wall clock and `STATE_DIR/signing.timestamp` (a
    /// timestamp reserved by the last run, see [`TIMESTAMP_FILE`]); a file that does not parse
    /// is ignored with a warning (the wall clock is used).
    ///
    /// # Errors
    ///
    /// The key file is unreadable, too widely readable or malformed.
    pub fn from_args(
        key_file: Option<&Path>,
        require: bool,
        state_dir: &Path,
    ) -> Result<Self, KeyError> {
        let path = key_file.map_or_else(|| state_dir.join(KEY_FILE), Path::to_path_buf);
        let key = if key_file.is_some() || path.symlink_metadata().is_ok() {
            Some(load_key(&path)?)
        } else {
            None
        };
        let s = Self::new(key, require, Some(path));
        let ts_path = state_dir.join(TIMESTAMP_FILE);
        let saved = match std::fs::read_to_string(&ts_path) {
            Ok(t) => t.trim().parse::<u64>().ok().or_else(|| {
                tracing::warn!("{}: not a timestamp, ignored", ts_path.display());
                None
            }),
            Err(_) => None,
        };
        {
            let mut st = s.lock();
            st.timestamp = st.timestamp.max(saved.unwrap_or(0) & 0xffff_ffff_ffff);
            if st.key.is_some() {
                st.reserve = Some((ts_path, 0));
                st.keep_reserve();
            } else {
                // Written once a key is installed and a frame signed.
                st.reserve = Some((ts_path, st.timestamp));
            }
        }
        Ok(s)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        // A panic while holding this lock cannot leave the state inconsistent in a way that
        // matters more than stopping: keep going with it.
        self.state
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// The key's fingerprint, if there is a key.
    pub fn fingerprint(&self) -> Option<String> {
        self.lock().key.as_ref().map(Key::fingerprint)
    }

    /// A copy of the counters.
    pub fn counts(&self) -> Counts {
        self.lock().counts.clone()
    }

    /// Checks an incoming frame's signature (and records its timestamp when it is valid).
    pub fn verify(&self, raw: &MAVLinkMessageRaw) -> Verdict {
        let MAVLinkMessageRaw::V2(m) = raw else {
            return Verdict::Unsigned;
        };
        if m.incompatibility_flags() & IFLAG_SIGNED == 0 {
            return Verdict::Unsigned;
        }
        let mut st = self.lock();
        let st = &mut *st;
        let Some(key) = &st.key else {
            return Verdict::NoKey;
        };
        let mut sig = [0u8; 6];
        m.calculate_signature(key.bytes(), &mut sig);
        if sig != m.signature_value() {
            return Verdict::BadSignature;
        }
        let ts = m.signature_timestamp();
        let stream = (m.signature_link_id(), m.system_id(), m.component_id());
        st.timestamp = st.timestamp.max(timestamp_now());
        let in_order = match st.streams.get(&stream) {
            Some(&last) => ts > last,
            None => ts.saturating_add(NEW_STREAM_SLACK) >= st.timestamp,
        };
        if !in_order {
            return Verdict::Stale;
        }
        // Only frames signed with the key reach here, so only key holders grow the map.
        st.streams.insert(stream, ts);
        st.timestamp = st.timestamp.max(ts);
        st.counts.valid_in += 1;
        Verdict::Valid
    }

    /// What to do with a decoded message whose signature said `v`, counting a rejection.
    ///
    /// With a key: badly signed and replayed messages are always rejected; unsigned ones only
    /// under `--require-signing`, and then only those not in [`allowed_unsigned`]. Without a key
    /// signatures cannot be checked: everything is delivered, unless `--require-signing`.
    pub fn admit(&self, v: Verdict, msg: Option<&MavMessage>, name: &'static str) -> Admission {
        let mut st = self.lock();
        let reject = match v {
            Verdict::Valid => false,
            Verdict::BadSignature | Verdict::Stale => true,
            Verdict::Unsigned | Verdict::NoKey => {
                if !self.require {
                    false
                } else if let Some(MavMessage::HEARTBEAT(_)) = msg {
                    st.counts.unsigned_heartbeats += 1;
                    return Admission::Reject(None);
                } else {
                    !msg.is_some_and(allowed_unsigned)
                }
            }
        };
        if !reject {
            return Admission::Deliver;
        }
        let n = {
            let c = st.counts.rejected.entry((v, name)).or_insert(0);
            *c += 1;
            *c
        };
        let now = Instant::now();
        let kind_quiet = match st.warned.get(&(v, name)) {
            Some(t) => now.duration_since(*t) >= WARN_EVERY,
            None => true,
        };
        let window = match st.window {
            Some((start, n)) if now.duration_since(start) < WARN_EVERY => (start, n),
            _ => (now, 0),
        };
        st.window = Some(window);
        if kind_quiet && window.1 < WARN_BURST {
            st.window = Some((window.0, window.1 + 1));
            st.warned.insert((v, name), now);
            Admission::Reject(Some(format!("Rejected {} {name} ({n} so far)", v.word())))
        } else {
            Admission::Reject(None)
        }
    }

    /// A SETUP_SIGNING: installs its key and timestamp on a trusted link (an all-zero key
    /// disables signing and removes the key file), refuses it otherwise. The text to send
    /// back as a STATUSTEXT: `Ok` for INFO, `Err` for WARNING.
    ///
    /// # Errors
    ///
    /// [`SetupError`]: the refusal or the write failure (logged with its cause); its text is
    /// the STATUSTEXT's.
    pub fn setup(&self, trusted: bool, d: &SETUP_SIGNING_DATA) -> Result<String, SetupError> {
        let mut st = self.lock();
        if !trusted {
            st.counts.setup_refused += 1;
            return Err(SetupError::Untrusted {
                refused: st.counts.setup_refused,
            });
        }
        let key = Key::from_bytes(d.secret_key);
        if key.is_zero() {
            if let Some(p) = &self.key_path
                && let Err(e) = std::fs::remove_file(p)
                && e.kind() != std::io::ErrorKind::NotFound
            {
                tracing::error!("removing the signing key {}: {e}", p.display());
                return Err(SetupError::KeyKept(e));
            }
            st.key = None;
            st.streams.clear();
            st.counts.setup_accepted += 1;
            return Ok("Signing disabled".into());
        }
        if let Some(p) = &self.key_path
            && let Err(e) = write_key(p, &key, true)
        {
            tracing::error!("{e}");
            return Err(SetupError::NotSaved(e));
        }
        let fp = key.fingerprint();
        st.key = Some(key);
        st.streams.clear();
        st.timestamp = st.timestamp.max(d.initial_timestamp & 0xffff_ffff_ffff);
        st.counts.setup_accepted += 1;
        Ok(format!("Signing key {fp} installed"))
    }

    /// `frame` (an unsigned MAVLink 2 frame as [`super::codec::encode`] makes) signed with link
    /// id `link_id`; `None` without a key or for bytes that are not such a frame.
    pub fn sign(&self, frame: &[u8], link_id: u8) -> Option<Vec<u8>> {
        let mut st = self.lock();
        let st = &mut *st;
        let key = st.key.as_ref()?;
        // STX, len, incompat, compat, seq, sys, comp, msgid×3, payload, crc×2.
        let len = usize::from(*frame.get(1)?);
        let end = 10 + len + 2;
        if frame.first() != Some(&::mavlink::MAV_STX_V2)
            || frame.len() != end
            || frame[2] != 0
            || end + SIGNATURE_SIZE > ::mavlink::consts::MAX_FRAME_SIZE
        {
            return None;
        }
        let mut buf = [0u8; ::mavlink::consts::MAX_FRAME_SIZE];
        buf[..end].copy_from_slice(frame);
        buf[2] = IFLAG_SIGNED;
        let id = u32::from_le_bytes([frame[7], frame[8], frame[9], 0]);
        let crc = ::mavlink::calculate_crc(&buf[1..10 + len], MavMessage::extra_crc(id));
        buf[10 + len..end].copy_from_slice(&crc.to_le_bytes());
        let mut m = MAVLinkV2MessageRaw::from_bytes_unparsed(buf);
        st.timestamp = st.timestamp.max(timestamp_now());
        *m.signature_link_id_mut() = link_id;
        m.signature_timestamp_bytes_mut()
            .copy_from_slice(&st.timestamp.to_le_bytes()[..6]);
        let mut sig = [0u8; 6];
        m.calculate_signature(key.bytes(), &mut sig);
        m.signature_value_mut().copy_from_slice(&sig);
        st.timestamp += 1;
        st.keep_reserve();
        st.counts.signed_out += 1;
        Some(m.raw_bytes().to_vec())
    }

    /// One line for the exit summary; `None` when signing played no part (no key, no
    /// `--require-signing`, nothing counted).
    pub fn summary(&self) -> Option<String> {
        let st = self.lock();
        let c = &st.counts;
        if st.key.is_none() && !self.require && *c == Counts::default() {
            return None;
        }
        let key = st
            .key
            .as_ref()
            .map_or_else(|| "none".to_string(), Key::fingerprint);
        let mut names: Vec<String> = {
            let mut v: Vec<_> = c.rejected.iter().collect();
            v.sort();
            v.iter()
                .map(|((r, n), k)| format!("{k} {} {n}", r.word()))
                .collect()
        };
        if names.is_empty() {
            names.push("none".into());
        }
        Some(format!(
            "signing: key {key}{}; {} frames signed out, {} signed frames in verified; \
             rejected: {} unsigned, {} badly signed, {} replayed, {} unverifiable ({}); \
             unsigned heartbeats ignored {}; SETUP_SIGNING accepted {}, refused {}",
            if self.require {
                ", --require-signing"
            } else {
                ""
            },
            c.signed_out,
            c.valid_in,
            c.by_reason(Verdict::Unsigned),
            c.by_reason(Verdict::BadSignature),
            c.by_reason(Verdict::Stale),
            c.by_reason(Verdict::NoKey),
            names.join(", "),
            c.unsigned_heartbeats,
            c.setup_accepted,
            c.setup_refused,
        ))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    // SET_MODE is deprecated in the dialect, but ground stations send it.
    #![allow(deprecated)]
    use super::*;
    use crate::mavlink::codec;
    use crate::mavlink::dialect::{COMMAND_LONG_DATA, HEARTBEAT_DATA, SET_MODE_DATA};

    fn arm() -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: 1,
            target_component: 1,
            param1: 1.0,
            ..Default::default()
        })
    }

    fn raw(bytes: &[u8]) -> MAVLinkMessageRaw {
        let mut r = ::mavlink::MavlinkReader::new(std::io::Cursor::new(bytes));
        r.read_any_raw_message::<MavMessage>().unwrap()
    }

    fn key(b: u8) -> Key {
        Key::from_bytes([b; KEY_LEN])
    }

    #[test]
    fn sign_then_verify_round_trip_with_the_wire_layout() {
        let tx = Signing::new(Some(key(7)), false, None);
        let rx = Signing::new(Some(key(7)), true, None);
        let plain = codec::encode(5, &arm());
        let signed = tx.sign(&plain, 3).unwrap();
        assert_eq!(signed.len(), plain.len() + 13);
        assert_eq!(signed[2] & 1, 1, "incompat flag SIGNED");
        let n = signed.len();
        assert_eq!(signed[n - 13], 3, "link id");
        // The signature is SHA-256(key ‖ frame up to the link id and timestamp)[..6].
        let mut h = Sha256::new();
        h.update([7u8; 32]);
        h.update(&signed[..n - 6]);
        assert_eq!(&h.finalize()[..6], &signed[n - 6..]);
        // The timestamp is now, in 10 µs units since 2015 (within a second).
        let mut ts = [0u8; 8];
        ts[..6].copy_from_slice(&signed[n - 12..n - 6]);
        let ts = u64::from_le_bytes(ts);
        assert!(timestamp_now().abs_diff(ts) < 100_000, "{ts}");
        // It decodes to the same message and verifies.
        let r = raw(&signed);
        let mut st = codec::DecodeStats::default();
        let Some(codec::Decoded::Msg(_, m)) = codec::decode_raw(&r, &mut st) else {
            panic!()
        };
        assert_eq!(m, arm());
        assert_eq!(rx.verify(&r), Verdict::Valid);
        assert_eq!(
            rx.admit(Verdict::Valid, Some(&m), "COMMAND_LONG"),
            Admission::Deliver
        );
        // Each frame gets a later timestamp.
        let s2 = tx.sign(&plain, 3).unwrap();
        assert_eq!(rx.verify(&raw(&s2)), Verdict::Valid);
        assert_eq!(tx.counts().signed_out, 2);
    }

    #[test]
    fn a_wrong_key_or_an_altered_frame_is_rejected_and_counted() {
        let tx = Signing::new(Some(key(1)), false, None);
        let rx = Signing::new(Some(key(2)), false, None);
        let signed = tx.sign(&codec::encode(0, &arm()), 0).unwrap();
        assert_eq!(rx.verify(&raw(&signed)), Verdict::BadSignature);
        // Same key, a changed timestamp byte: the CRC still holds, the signature does not.
        let good = Signing::new(Some(key(1)), false, None);
        let mut t = signed.clone();
        let n = t.len();
        t[n - 8] ^= 1;
        assert_eq!(good.verify(&raw(&t)), Verdict::BadSignature);
        // Rejected even without --require-signing; the first says so, the next is quiet.
        let a = rx.admit(Verdict::BadSignature, Some(&arm()), "COMMAND_LONG");
        assert_eq!(
            a,
            Admission::Reject(Some("Rejected badly signed COMMAND_LONG (1 so far)".into()))
        );
        let b = rx.admit(Verdict::BadSignature, Some(&arm()), "COMMAND_LONG");
        assert_eq!(b, Admission::Reject(None));
        assert_eq!(rx.counts().by_reason(Verdict::BadSignature), 2);
        let sum = rx.summary().unwrap();
        assert!(sum.contains("2 badly signed"), "{sum}");
        assert!(Signing::default().summary().is_none());
    }

    #[test]
    fn a_replayed_or_old_timestamp_is_rejected() {
        let tx = Signing::new(Some(key(9)), false, None);
        let rx = Signing::new(Some(key(9)), false, None);
        let f1 = tx.sign(&codec::encode(0, &arm()), 1).unwrap();
        let f2 = tx.sign(&codec::encode(1, &arm()), 1).unwrap();
        assert_eq!(rx.verify(&raw(&f2)), Verdict::Valid);
        // The same frame again, and an earlier one of the same stream.
        assert_eq!(rx.verify(&raw(&f2)), Verdict::Stale);
        assert_eq!(rx.verify(&raw(&f1)), Verdict::Stale);
        // A new stream (another link id) starting two minutes in the past, signed correctly.
        let mut f3 = tx.sign(&codec::encode(2, &arm()), 2).unwrap();
        let n = f3.len();
        let ts = timestamp_now() - 2 * NEW_STREAM_SLACK;
        f3[n - 12..n - 6].copy_from_slice(&ts.to_le_bytes()[..6]);
        let mut h = Sha256::new();
        h.update([9u8; 32]);
        h.update(&f3[..n - 6]);
        let d = h.finalize();
        f3[n - 6..].copy_from_slice(&d[..6]);
        assert_eq!(rx.verify(&raw(&f3)), Verdict::Stale);
        assert_eq!(
            rx.admit(Verdict::Stale, Some(&arm()), "COMMAND_LONG"),
            Admission::Reject(Some("Rejected replayed COMMAND_LONG (1 so far)".into()))
        );
    }

    #[test]
    fn require_signing_rejects_unsigned_writes_and_lets_reads_through() {
        let rx = Signing::new(Some(key(3)), true, None);
        let set_mode = MavMessage::SET_MODE(SET_MODE_DATA {
            custom_mode: 10,
            target_system: 1,
            base_mode: Default::default(),
        });
        assert!(matches!(
            rx.admit(Verdict::Unsigned, Some(&set_mode), "SET_MODE"),
            Admission::Reject(Some(_))
        ));
        assert!(matches!(
            rx.admit(Verdict::Unsigned, Some(&arm()), "COMMAND_LONG"),
            Admission::Reject(Some(t)) if t == "Rejected unsigned COMMAND_LONG (1 so far)"
        ));
        let list = MavMessage::PARAM_REQUEST_LIST(Default::default());
        assert_eq!(
            rx.admit(Verdict::Unsigned, Some(&list), "PARAM_REQUEST_LIST"),
            Admission::Deliver
        );
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        assert_eq!(
            rx.admit(Verdict::Unsigned, Some(&hb), "HEARTBEAT"),
            Admission::Reject(None)
        );
        let c = rx.counts();
        assert_eq!(
            (c.by_reason(Verdict::Unsigned), c.unsigned_heartbeats),
            (2, 1)
        );
        // A burst of different message names: at most WARN_BURST warnings a second in all.
        let flood = Signing::new(Some(key(3)), true, None);
        let warned = [
            "SET_MODE",
            "PARAM_SET",
            "MISSION_COUNT",
            "MANUAL_CONTROL",
            "MISSION_ITEM",
            "COMMAND_INT",
            "MISSION_CLEAR_ALL",
            "SET_HOME_POSITION",
        ]
        .iter()
        .filter(|n| {
            matches!(
                flood.admit(Verdict::Unsigned, Some(&set_mode), n),
                Admission::Reject(Some(_))
            )
        })
        .count();
        assert_eq!(warned, WARN_BURST as usize);
        assert_eq!(flood.counts().by_reason(Verdict::Unsigned), 8);
        // Without --require-signing unsigned messages are accepted.
        let lax = Signing::new(Some(key(3)), false, None);
        assert_eq!(
            lax.admit(Verdict::Unsigned, Some(&arm()), "COMMAND_LONG"),
            Admission::Deliver
        );
        // Every write the vehicle handles needs a signature.
        for m in [
            "MISSION_COUNT",
            "MISSION_ITEM_INT",
            "MISSION_CLEAR_ALL",
            "MISSION_SET_CURRENT",
            "PARAM_SET",
            "MANUAL_CONTROL",
            "RC_CHANNELS_OVERRIDE",
            "SET_POSITION_TARGET_GLOBAL_INT",
            "MISSION_WRITE_PARTIAL_LIST",
            "SET_HOME_POSITION",
        ] {
            let id = MavMessage::message_id_from_name(m).unwrap();
            let msg = MavMessage::default_message_from_id(id).unwrap();
            assert!(!allowed_unsigned(&msg), "{m}");
        }
    }

    #[test]
    fn key_files_are_0600_32_bytes_and_wider_modes_are_refused() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("sub/signing.key");
        let k = Key::random().unwrap();
        write_key(&p, &k, false).unwrap();
        let meta = std::fs::metadata(&p).unwrap();
        assert_eq!(meta.permissions().mode() & 0o777, 0o600);
        assert_eq!(meta.len(), 32);
        assert_eq!(load_key(&p).unwrap(), k);
        // Not overwritten without force; replaced with it.
        let k2 = Key::random().unwrap();
        assert_ne!(k, k2);
        assert!(matches!(
            write_key(&p, &k2, false),
            Err(KeyError::Exists { .. })
        ));
        assert_eq!(load_key(&p).unwrap(), k);
        write_key(&p, &k2, true).unwrap();
        assert_eq!(load_key(&p).unwrap(), k2);
        // 0644 is refused with the mode and the file in the message.
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = load_key(&p).unwrap_err().to_string();
        assert!(e.contains("0644") && e.contains("signing.key"), "{e}");
        // Hex is accepted; a wrong length is refused with the length.
        let h = d.path().join("hex.key");
        std::fs::write(&h, format!("{}\n", hex(k.bytes()))).unwrap();
        std::fs::set_permissions(&h, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(load_key(&h).unwrap(), k);
        std::fs::write(&h, b"short").unwrap();
        let e = load_key(&h).unwrap_err().to_string();
        assert!(e.contains("5 bytes"), "{e}");
    }

    #[test]
    fn the_timestamp_starts_after_the_reserved_one_and_the_reserve_moves_ahead() {
        let d = tempfile::tempdir().unwrap();
        let kp = d.path().join(KEY_FILE);
        write_key(&kp, &key(4), false).unwrap();
        let ahead = timestamp_now() + 5 * RESERVE;
        std::fs::write(d.path().join(TIMESTAMP_FILE), format!("{ahead}\n")).unwrap();
        let s = Signing::from_args(None, false, d.path()).unwrap();
        let read = || -> u64 {
            std::fs::read_to_string(d.path().join(TIMESTAMP_FILE))
                .unwrap()
                .trim()
                .parse()
                .unwrap()
        };
        // Reserved again at once, RESERVE past the start.
        assert_eq!(read(), ahead + RESERVE);
        let f = s.sign(&codec::encode(0, &arm()), 0).unwrap();
        let n = f.len();
        let mut ts = [0u8; 8];
        ts[..6].copy_from_slice(&f[n - 12..n - 6]);
        assert_eq!(u64::from_le_bytes(ts), ahead);
        // A later run with the clock behind starts at the reserve, after everything sent.
        drop(s);
        let s2 = Signing::from_args(None, false, d.path()).unwrap();
        let f2 = s2.sign(&codec::encode(0, &arm()), 0).unwrap();
        ts[..6].copy_from_slice(&f2[n - 12..n - 6]);
        assert_eq!(u64::from_le_bytes(ts), ahead + RESERVE);
        // A damaged file is ignored: the wall clock.
        std::fs::write(d.path().join(TIMESTAMP_FILE), "garbage").unwrap();
        let s3 = Signing::from_args(None, false, d.path()).unwrap();
        let f3 = s3.sign(&codec::encode(0, &arm()), 0).unwrap();
        ts[..6].copy_from_slice(&f3[n - 12..n - 6]);
        assert!(u64::from_le_bytes(ts).abs_diff(timestamp_now()) < 100_000);
    }

    #[test]
    fn the_passphrase_key_is_sha256_of_the_passphrase() {
        // SHA-256("abc") from FIPS 180-2.
        let k = Key::from_passphrase("abc");
        assert_eq!(
            hex(k.bytes()),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_ne!(k.fingerprint(), hex(&k.bytes()[..8]));
        assert!(!format!("{k:?}").contains("ba7816"));
    }

    #[test]
    fn setup_signing_installs_only_on_a_trusted_link_and_zero_disables() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("signing.key");
        let s = Signing::new(None, false, Some(p.clone()));
        let data = SETUP_SIGNING_DATA {
            initial_timestamp: timestamp_now() + 1_000_000,
            target_system: 1,
            target_component: 1,
            secret_key: [5; 32],
        };
        let e = s.setup(false, &data).unwrap_err();
        assert_eq!(
            e.to_string(),
            "SETUP_SIGNING refused: untrusted link (1 so far)"
        );
        assert!(!p.exists());
        assert!(s.fingerprint().is_none());
        let ok = s.setup(true, &data).unwrap();
        assert!(ok.contains(&key(5).fingerprint()), "{ok}");
        assert_eq!(load_key(&p).unwrap(), key(5));
        // The initial timestamp is a floor for what is sent next.
        let f = s.sign(&codec::encode(0, &arm()), 0).unwrap();
        let n = f.len();
        let mut ts = [0u8; 8];
        ts[..6].copy_from_slice(&f[n - 12..n - 6]);
        assert!(u64::from_le_bytes(ts) >= data.initial_timestamp);
        let zero = SETUP_SIGNING_DATA {
            secret_key: [0; 32],
            ..data
        };
        assert_eq!(s.setup(true, &zero).unwrap(), "Signing disabled");
        assert!(!p.exists());
        assert!(s.sign(&codec::encode(0, &arm()), 0).is_none());
        let c = s.counts();
        assert_eq!((c.setup_accepted, c.setup_refused), (2, 1));
    }
}
