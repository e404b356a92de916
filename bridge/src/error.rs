//! Errors in what the user gave us: a file, a line, a column, or an argument.
//!
//! These exit with status 2 and a one-line message; anything else is an internal failure
//! (status 1).

use std::path::{Path, PathBuf};

use thiserror::Error;

/// Bad input from the user.
#[derive(Debug, Error)]
pub enum InputError {
    /// A cell of a CSV file that is missing or wrong.
    #[error("{}:{line}: column '{column}': {message}", path.display())]
    Cell {
        /// The file.
        path: PathBuf,
        /// 1-based line number in the file.
        line: u64,
        /// The column's header name.
        column: String,
        /// What is wrong.
        message: String,
    },
    /// A file that cannot be read or has the wrong shape.
    #[error("{}: {message}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A command-line value that is wrong.
    #[error("{0}")]
    Arg(String),
}

impl InputError {
    /// A file-level error.
    pub fn file(path: &Path, message: impl Into<String>) -> Self {
        Self::File {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

/// A file operation that failed: what was being done, the file, and the cause (kept as the
/// error's source, so `{:#}` prints "writing tracks.csv: No space left on device").
#[derive(Debug, Error)]
#[error("{doing} {}", path.display())]
pub struct FileError {
    /// What was being done: "writing", "creating", "reading", …
    pub doing: &'static str,
    /// The file.
    pub path: PathBuf,
    /// The cause.
    #[source]
    pub source: std::io::Error,
}

impl FileError {
    /// A `map_err` adapter: `.map_err(FileError::at("writing", path))`.
    pub fn at<'a>(doing: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> Self + 'a {
        move |source| Self {
            doing,
            path: path.to_path_buf(),
            source,
        }
    }
}

/// An error and its causes as one line ("a: b: c"), as anyhow's `{:#}` prints them (the
/// library's errors keep their causes as sources; the library itself has no anyhow).
pub fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cause = c.source();
    }
    s
}
