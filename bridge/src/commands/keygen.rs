//! `tramline keygen`: a MAVLink 2 signing key file (see [`tramline_bridge::mavlink::signing`] and
//! docs/signing.md).

use std::path::PathBuf;

use crate::cli::KeygenArgs;
use crate::commands::run::default_state_dir;
use tramline_bridge::error::InputError;
use tramline_bridge::mavlink::signing::{KEY_FILE, Key, KeyError, write_key};

/// The file `tramline keygen` writes without `--out`.
pub fn default_key_file() -> PathBuf {
    default_state_dir().join(KEY_FILE)
}

/// Runs `tramline keygen`.
///
/// # Errors
///
/// The file exists (without `--force`), cannot be written, an empty passphrase, or no
/// randomness.
pub fn main(a: &KeygenArgs) -> anyhow::Result<()> {
    let path = a.out.clone().unwrap_or_else(default_key_file);
    let key = match a.passphrase.as_deref() {
        None => Key::random()?,
        Some(p) => {
            let text = if p == "-" {
                let mut line = String::new();
                std::io::stdin()
                    .read_line(&mut line)
                    .map_err(|e| InputError::Arg(format!("--passphrase -: standard input: {e}")))?;
                line.trim_end_matches(['\r', '\n']).to_string()
            } else {
                p.to_string()
            };
            if text.is_empty() {
                return Err(InputError::Arg("--passphrase: the passphrase is empty".into()).into());
            }
            if !text.is_ascii() {
                // MAVProxy encodes the passphrase as ASCII and fails on anything else.
                eprintln!(
                    "tramline keygen: warning: the passphrase is not ASCII: MAVProxy cannot \
                     derive the same key from it (the key is SHA-256 of its UTF-8 bytes)"
                );
            }
            Key::from_passphrase(&text)
        }
    };
    write_key(&path, &key, a.force).map_err(|e| -> anyhow::Error {
        // An existing file is the user's to decide about: an input error (status 2).
        if matches!(e, KeyError::Exists { .. }) {
            InputError::Arg(e.to_string()).into()
        } else {
            e.into()
        }
    })?;
    println!("{}", path.display());
    println!("fingerprint {}", key.fingerprint());
    Ok(())
}
