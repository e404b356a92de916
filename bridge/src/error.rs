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
