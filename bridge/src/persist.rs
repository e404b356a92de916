//! The state files of `tramline run` (`--state-dir`): written atomically, checked on load,
//! never silently lost.
//!
//! # Writing
//!
//! [`write_atomic`]: a temporary file in the same directory, written, `fsync`ed, renamed over
//! the old file, then the directory `fsync`ed. A crash or a failed write leaves the old file
//! or the new one, never half of one, and a failed write leaves the old file untouched.
//!
//! # The check
//!
//! Every file carries a format version and a CRC-32 (IEEE, `crc32fast`) of its bytes, placed
//! where the file's own format tolerates it, so the body stays readable and editable and other
//! tools still open it:
//!
//! * line files (`params.parm`, `vehicle.state`): a first line
//!   `# tramline v1 crc32 XXXXXXXX`, a comment to MAVProxy, QGC and Mission Planner; the CRC
//!   covers everything after that line.
//! * JSON (`mission.plan`): a last top-level field `"tramline_check": "v1 crc32 XXXXXXXX"`;
//!   QGC ignores keys it does not know. The CRC covers the whole file with the eight hex digits
//!   replaced by `00000000`. A field inside the file rather than a sidecar file because two files
//!   cannot be renamed together: a crash between the two renames would leave a plan and a check
//!   that disagree, and a good plan would be refused.
//!
//! # Loading
//!
//! [`load`] gives an [`Outcome`]: a missing file is normal (the caller uses defaults); a file
//! whose check line is missing (written by hand, or saved by QGC) is accepted with a warning,
//! since users edit `.parm` files and copy plans in; a file whose CRC or version does not match,
//! that is not UTF-8 or that does not parse is refused with a message naming the file and the
//! reason, and moved aside to `NAME.bad-N` (the first free `N`; never overwritten, never
//! deleted) so the caller can start from defaults without losing it.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use thiserror::Error;

/// The format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

const LINE_PREFIX: &str = "# tramline v";
const JSON_KEY: &str = "\"tramline_check\": \"v";

/// Where a file's check goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// A text file where `#` starts a comment: a first check line.
    Lines,
    /// A JSON object: a last `tramline_check` field.
    Json,
}

/// Why a file's check was refused (see [`unseal`]).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum SealError {
    /// A line file's first line starts like a check line but is not one.
    #[error("malformed check line '{0}'")]
    CheckLine(String),
    /// A JSON file names `tramline_check` but not in the form this build writes.
    #[error("malformed tramline_check field")]
    Field,
    /// The `tramline_check` field's string does not end.
    #[error("unterminated tramline_check field")]
    Unterminated,
    /// The `tramline_check` field's contents are not `vN crc32 XXXXXXXX`.
    #[error("malformed tramline_check field '{0}'")]
    FieldContents(String),
    /// The checksum is not eight hex digits.
    #[error("malformed checksum '{0}'")]
    Checksum(String),
    /// A format version this build does not read.
    #[error("format version {0}, this build reads version {FORMAT_VERSION}")]
    Version(u32),
    /// The format version is not a number.
    #[error("malformed format version '{text}'")]
    VersionText {
        /// The version as written.
        text: String,
        /// Why it is not a number.
        source: std::num::ParseIntError,
    },
    /// The contents do not give the checksum the file carries.
    #[error(
        "checksum mismatch (file says {found}, contents give {computed}): truncated, damaged or edited"
    )]
    Mismatch {
        /// The checksum in the file.
        found: String,
        /// The checksum of its contents.
        computed: String,
    },
}

fn crc_hex(bytes: &[u8]) -> String {
    format!("{:08x}", crc32fast::hash(bytes))
}

/// `body` with its check added (see the module docs).
pub fn seal(format: Format, body: &str) -> String {
    match format {
        Format::Lines => format!(
            "{LINE_PREFIX}{FORMAT_VERSION} crc32 {}\n{body}",
            crc_hex(body.as_bytes())
        ),
        Format::Json => {
            let t = body.trim_end();
            let open = t.strip_suffix('}').unwrap_or(t).trim_end();
            let comma = if open.ends_with('{') { "" } else { "," };
            let zero =
                format!("{open}{comma}\n  {JSON_KEY}{FORMAT_VERSION} crc32 00000000\"\n}}\n");
            let crc = crc_hex(zero.as_bytes());
            zero.replacen(
                &format!("v{FORMAT_VERSION} crc32 00000000\""),
                &format!("v{FORMAT_VERSION} crc32 {crc}\""),
                1,
            )
        }
    }
}

/// Checks `text`'s seal. `Ok(Some(body))` when it matches (the body without the check line for
/// [`Format::Lines`], the whole text for JSON), `Ok(None)` when there is no check.
///
/// # Errors
///
/// [`SealError`] when the check is malformed or the version or the CRC does not match.
pub fn unseal(format: Format, text: &str) -> Result<Option<&str>, SealError> {
    let (version, crc, covered): (&str, &str, Vec<u8>) = match format {
        Format::Lines => {
            let Some(rest) = text.strip_prefix(LINE_PREFIX) else {
                return Ok(None);
            };
            let (line, body) = rest.split_once('\n').unwrap_or((rest, ""));
            let mut it = line.split_whitespace();
            let (Some(v), Some("crc32"), Some(c), None) =
                (it.next(), it.next(), it.next(), it.next())
            else {
                return Err(SealError::CheckLine(line.trim().to_string()));
            };
            return check(v, c, body.as_bytes()).map(|()| Some(body));
        }
        Format::Json => {
            let Some(at) = text.rfind(JSON_KEY) else {
                if text.contains("\"tramline_check\"") {
                    return Err(SealError::Field);
                }
                return Ok(None);
            };
            let start = at + JSON_KEY.len();
            let rest = &text[start..];
            let end = rest.find('"').ok_or(SealError::Unterminated)?;
            let mut it = rest[..end].split_whitespace();
            let (Some(v), Some("crc32"), Some(c), None) =
                (it.next(), it.next(), it.next(), it.next())
            else {
                return Err(SealError::FieldContents(rest[..end].to_string()));
            };
            if c.len() != 8 || !c.is_ascii() {
                return Err(SealError::Checksum(c.to_string()));
            }
            // Where the CRC digits are in the text (`c` is a slice of it).
            let digits = c.as_ptr() as usize - text.as_ptr() as usize;
            let mut zero = text.as_bytes().to_vec();
            zero[digits..digits + 8].copy_from_slice(b"00000000");
            (v, c, zero)
        }
    };
    check(version, crc, &covered).map(|()| Some(text))
}

fn check(version: &str, crc: &str, covered: &[u8]) -> Result<(), SealError> {
    match version.parse::<u32>() {
        Ok(FORMAT_VERSION) => {}
        Ok(v) => return Err(SealError::Version(v)),
        Err(source) => {
            return Err(SealError::VersionText {
                text: version.to_string(),
                source,
            });
        }
    }
    let computed = crc_hex(covered);
    if crc.eq_ignore_ascii_case(&computed) {
        Ok(())
    } else {
        Err(SealError::Mismatch {
            found: crc.to_string(),
            computed,
        })
    }
}

/// Writes `bytes` to `path` atomically (see the module docs), creating the directory.
///
/// # Errors
///
/// The I/O error, naming the file; the previous file is intact and the temporary file removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let named = |e: std::io::Error| {
        std::io::Error::new(e.kind(), format!("writing {}: {e}", path.display()))
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(named)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "state".into());
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)?;
        // The rename itself reaches the disk with the directory's fsync; some file systems
        // refuse to fsync a directory, which is not an error of ours.
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(())
    };
    write().map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        named(e)
    })
}

/// Writes `body` sealed (see [`seal`]) atomically.
///
/// # Errors
///
/// As [`write_atomic`].
pub fn save(path: &Path, format: Format, body: &str) -> std::io::Result<()> {
    write_atomic(path, seal(format, body).as_bytes())
}

/// Moves `path` to the first free `path.bad-N` (N from 1), never replacing a file.
///
/// # Errors
///
/// The I/O error, or too many refused files.
pub fn move_aside(path: &Path) -> std::io::Result<PathBuf> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "state".into());
    for n in 1..10_000 {
        let aside = path.with_file_name(format!("{name}.bad-{n}"));
        // A hard link fails when the target exists, where a rename would replace it.
        match std::fs::hard_link(path, &aside) {
            Ok(()) => {
                std::fs::remove_file(path)?;
                return Ok(aside);
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(_) if !aside.exists() => {
                // No hard links here (some file systems): rename into the free name.
                std::fs::rename(path, &aside)?;
                return Ok(aside);
            }
            Err(_) => continue,
        }
    }
    Err(std::io::Error::other(format!(
        "{}: too many refused copies (.bad-1 to .bad-9999)",
        path.display()
    )))
}

/// Removes the temporary files `.NAME.tmp-PID` beside `path` that an interrupted write left
/// (one per crash), unless their process still runs.
pub fn remove_stale_temps(path: &Path) {
    let (Some(dir), Some(name)) = (path.parent(), path.file_name()) else {
        return;
    };
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let prefix = format!(".{}.tmp-", name.to_string_lossy());
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let file = e.file_name();
        let Some(pid) = file.to_str().and_then(|f| f.strip_prefix(&prefix)) else {
            continue;
        };
        let alive = pid.parse::<u32>().is_ok_and(|p| {
            p == std::process::id() || Path::new("/proc").join(p.to_string()).exists()
        });
        if !alive && e.file_type().is_ok_and(|t| t.is_file()) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// What [`load`] found.
#[derive(Debug, PartialEq)]
pub enum Outcome<T> {
    /// No file: use the defaults.
    Missing,
    /// Checked and parsed.
    Loaded(T),
    /// Parsed, but there was no check (a hand-edited or foreign file); the warning says so.
    Unchecked(T, String),
    /// Refused and moved aside; the message names the file, the reason and where it went.
    Refused(String),
}

impl<T> Outcome<T> {
    /// The value, when there is one.
    pub fn value(self) -> Option<T> {
        match self {
            Outcome::Loaded(v) | Outcome::Unchecked(v, _) => Some(v),
            Outcome::Missing | Outcome::Refused(_) => None,
        }
    }

    /// The warning for the operator, when there is one.
    pub fn warning(&self) -> Option<&str> {
        match self {
            Outcome::Unchecked(_, w) | Outcome::Refused(w) => Some(w),
            Outcome::Missing | Outcome::Loaded(_) => None,
        }
    }
}

/// Reads `path`, checks its seal and parses it with `parse` (see the module docs). `parse`
/// gets the whole text, check included: the check is a comment in a line file and an extra
/// field in JSON, so parsers of either format skip it, and its line numbers are the file's.
/// `parse`'s error, as it displays, is the reason given in [`Outcome::Refused`].
///
/// # Errors
///
/// An I/O error reading the file or moving it aside (the file is then where it was).
pub fn load<T, E: std::fmt::Display>(
    path: &Path,
    format: Format,
    parse: impl FnOnce(&str) -> Result<T, E>,
) -> std::io::Result<Outcome<T>> {
    remove_stale_temps(path);
    let refuse = |reason: &dyn std::fmt::Display| -> std::io::Result<Outcome<T>> {
        let aside = move_aside(path)?;
        Ok(Outcome::Refused(format!(
            "{}: {reason}; refused, kept as {}, using defaults",
            path.display(),
            aside.display()
        )))
    };
    if path.is_dir() {
        // Not a file at all (made by mistake): treated as a damaged one, moved aside whole.
        return refuse(&"a directory, not a file");
    }
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Outcome::Missing),
        Err(e) => {
            let named = |e: std::io::Error| {
                std::io::Error::new(e.kind(), format!("reading {}: {e}", path.display()))
            };
            // Unreadable (permissions, a device): aside, when it can be moved.
            return refuse(&format!("unreadable ({e})")).map_err(|_| named(e));
        }
    };
    let Ok(text) = std::str::from_utf8(&bytes) else {
        return refuse(&"not UTF-8 text");
    };
    let checked = match unseal(format, text) {
        Ok(seal) => seal.is_some(),
        Err(reason) => return refuse(&reason),
    };
    match parse(text) {
        Ok(v) if checked => Ok(Outcome::Loaded(v)),
        Ok(v) => Ok(Outcome::Unchecked(
            v,
            format!(
                "{}: no tramline check line (edited by hand?); accepted, sealed on the next save",
                path.display()
            ),
        )),
        Err(reason) => refuse(&reason),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn lines(s: &str) -> Result<Vec<String>, String> {
        s.lines()
            .filter(|l| !l.starts_with('#'))
            .map(|l| {
                if l.starts_with("BAD") {
                    Err(format!("bad line '{l}'"))
                } else {
                    Ok(l.to_string())
                }
            })
            .collect()
    }

    #[test]
    fn a_directory_in_the_files_place_is_moved_aside_and_stale_temps_go() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("params.parm");
        std::fs::create_dir(&path).unwrap();
        std::fs::write(path.join("inside"), "kept").unwrap();
        // A temporary file of a process that is gone (pid 0 never is one of ours), and one
        // of this process's: only the first goes.
        let stale = dir.path().join(".params.parm.tmp-0");
        let ours = dir
            .path()
            .join(format!(".params.parm.tmp-{}", std::process::id()));
        std::fs::write(&stale, "half").unwrap();
        std::fs::write(&ours, "writing").unwrap();
        let got = load(&path, Format::Lines, lines).unwrap();
        let Outcome::Refused(w) = got else {
            panic!("{got:?}")
        };
        assert!(w.contains("a directory, not a file"), "{w}");
        assert!(w.contains("params.parm.bad-1"), "{w}");
        assert!(!path.exists());
        let aside = dir.path().join("params.parm.bad-1");
        assert_eq!(
            std::fs::read_to_string(aside.join("inside")).unwrap(),
            "kept"
        );
        assert!(!stale.exists());
        assert!(ours.exists());
        // The defaults are saved in its place.
        save(&path, Format::Lines, "A 1\n").unwrap();
        assert!(matches!(
            load(&path, Format::Lines, lines).unwrap(),
            Outcome::Loaded(_)
        ));
    }

    #[test]
    fn both_formats_round_trip_and_any_flipped_byte_is_caught() {
        let cases = [
            (Format::Lines, "A 1\nB 2.5\n"),
            (Format::Json, "{\n  \"a\": 1,\n  \"b\": [1, 2]\n}\n"),
        ];
        for (f, body) in cases {
            let sealed = seal(f, body);
            let got = unseal(f, &sealed).unwrap().unwrap();
            match f {
                Format::Lines => assert_eq!(got, body),
                Format::Json => {
                    let v: serde_json::Value = serde_json::from_str(got).unwrap();
                    assert_eq!(v["b"][1], 2);
                    assert!(
                        v["tramline_check"]
                            .as_str()
                            .unwrap()
                            .starts_with("v1 crc32 ")
                    );
                }
            }
            // Every single-byte change is refused (CRC-32 catches all of them), or the seal
            // disappears altogether (then the file is "unchecked", never silently "loaded").
            let b = sealed.as_bytes();
            let mut refused = 0;
            for i in 0..b.len() {
                let mut c = b.to_vec();
                c[i] ^= 0x01;
                let Ok(t) = String::from_utf8(c) else {
                    continue;
                };
                match unseal(f, &t) {
                    Err(_) => refused += 1,
                    Ok(None) => {}
                    Ok(Some(_)) => panic!("{f:?}: byte {i} flipped and accepted"),
                }
            }
            assert!(refused > b.len() / 2, "{f:?}: {refused} of {}", b.len());
        }
    }

    #[test]
    fn load_refuses_moves_aside_and_keeps_the_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.parm");
        assert_eq!(load(&p, Format::Lines, lines).unwrap(), Outcome::Missing);
        save(&p, Format::Lines, "A 1\nB 2\n").unwrap();
        assert_eq!(
            load(&p, Format::Lines, lines).unwrap(),
            Outcome::Loaded(vec!["A 1".to_string(), "B 2".to_string()])
        );
        let good = std::fs::read(&p).unwrap();
        let v2 = String::from_utf8(good.clone())
            .unwrap()
            .replace("# tramline v1", "# tramline v2");
        let bad: Vec<(&str, Vec<u8>)> = vec![
            ("checksum mismatch", good[..good.len() - 2].to_vec()),
            ("checksum mismatch", {
                let mut b = good.clone();
                let n = b.len() - 2;
                b[n] ^= 0x04;
                b
            }),
            ("format version 2", v2.into_bytes()),
            ("not UTF-8", vec![0xff, 0xfe, 0x00, 0x41]),
            (
                "bad line 'BAD'",
                seal(Format::Lines, "A 1\nBAD\n").into_bytes(),
            ),
        ];
        for (n, (why, bytes)) in bad.iter().enumerate() {
            std::fs::write(&p, bytes).unwrap();
            let o = load(&p, Format::Lines, lines).unwrap();
            let Outcome::Refused(w) = &o else {
                panic!("{why}: {o:?}")
            };
            assert!(w.contains("x.parm") && w.contains(why), "{w}");
            let aside = dir.path().join(format!("x.parm.bad-{}", n + 1));
            assert!(w.contains(&aside.display().to_string()), "{w}");
            assert_eq!(&std::fs::read(&aside).unwrap(), bytes, "{why}");
            assert!(!p.exists());
        }
        // Unchecked (hand-written) is accepted with a warning.
        std::fs::write(&p, "A 1\n").unwrap();
        let o = load(&p, Format::Lines, lines).unwrap();
        assert!(o.warning().unwrap().contains("no tramline check line"));
        assert_eq!(o.value().unwrap(), vec!["A 1".to_string()]);
    }

    #[test]
    fn a_failed_write_leaves_the_previous_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.plan");
        save(&p, Format::Json, "{\"a\": 1}").unwrap();
        let before = std::fs::read(&p).unwrap();
        // A rename onto a non-empty directory fails after the temporary file is written.
        let q = dir.path().join("d");
        std::fs::create_dir(&q).unwrap();
        std::fs::write(q.join("inside"), "x").unwrap();
        let e = save(&q, Format::Json, "{\"a\": 2}").unwrap_err();
        assert!(e.to_string().contains("writing"), "{e}");
        assert_eq!(std::fs::read_to_string(q.join("inside")).unwrap(), "x");
        assert_eq!(std::fs::read(&p).unwrap(), before);
        let left: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(left.iter().all(|n| !n.contains(".tmp")), "{left:?}");
    }
}
