//! Reading users' CSV files with errors that name the file, the line and the column.
//!
//! The `csv` crate does the parsing; this adds the lookup of columns by name and the
//! conversion of cells to numbers with messages a user can act on.

use std::path::{Path, PathBuf};

use crate::error::InputError;

/// A CSV file read whole: a header row, then records. Lines starting with `#` are comments.
#[derive(Debug, Clone)]
pub struct Table {
    path: PathBuf,
    headers: Vec<String>,
    rows: Vec<Row>,
}

/// One record and the line it came from.
#[derive(Debug, Clone)]
pub struct Row {
    /// 1-based line number in the file.
    pub line: u64,
    cells: Vec<String>,
}

impl Table {
    /// Reads `path`. An unreadable file, a file with no header, or a malformed record is an
    /// error naming the file (and line).
    pub fn read(path: &Path) -> Result<Self, InputError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| InputError::file(path, format!("cannot read: {e}")))?;
        Self::parse(path, &text)
    }

    /// Parses `text` as if read from `path`.
    pub fn parse(path: &Path, text: &str) -> Result<Self, InputError> {
        let mut rdr = csv::ReaderBuilder::new()
            .comment(Some(b'#'))
            .trim(csv::Trim::All)
            .flexible(true)
            .from_reader(text.as_bytes());
        let headers: Vec<String> = rdr
            .headers()
            .map_err(|e| InputError::file(path, format!("cannot read the header row: {e}")))?
            .iter()
            .map(str::to_owned)
            .collect();
        if headers.iter().all(String::is_empty) {
            return Err(InputError::file(path, "no header row: the file is empty"));
        }
        let mut rows = Vec::new();
        for rec in rdr.records() {
            let rec = rec.map_err(|e| {
                let line = e.position().map_or(0, |p| p.line());
                InputError::file(path, format!("line {line}: {e}"))
            })?;
            let line = rec.position().map_or(0, |p| p.line());
            if rec.iter().all(str::is_empty) {
                continue;
            }
            rows.push(Row {
                line,
                cells: rec.iter().map(str::to_owned).collect(),
            });
        }
        Ok(Self {
            path: path.to_path_buf(),
            headers,
            rows,
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The records.
    pub fn rows(&self) -> &[Row] {
        &self.rows
    }

    /// True when every one of `names` is a column.
    pub fn has_columns(&self, names: &[&str]) -> bool {
        names.iter().all(|n| self.index(n).is_some())
    }

    /// The index of column `name`, if there is one.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.headers.iter().position(|h| h == name)
    }

    /// The indices of `names`, or an error naming the first missing column and the ones there.
    pub fn require(&self, names: &[&str]) -> Result<Vec<usize>, InputError> {
        names
            .iter()
            .map(|n| {
                self.index(n).ok_or_else(|| {
                    InputError::file(
                        &self.path,
                        format!(
                            "missing column '{n}' (the header has: {})",
                            self.headers.join(", ")
                        ),
                    )
                })
            })
            .collect()
    }

    /// The number in column `col` of `row`: an error names file, line and column when the
    /// cell is missing, empty, not a number, or not finite.
    pub fn number(&self, row: &Row, col: usize) -> Result<f64, InputError> {
        let column = self.headers.get(col).cloned().unwrap_or_default();
        let cell = |message: String| InputError::Cell {
            path: self.path.clone(),
            line: row.line,
            column: column.clone(),
            message,
        };
        let text = row
            .cells
            .get(col)
            .map(String::as_str)
            .filter(|s| !s.is_empty())
            .ok_or_else(|| cell("missing value".into()))?;
        let v: f64 = text
            .parse()
            .map_err(|_| cell(format!("'{text}' is not a number")))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(cell(format!("'{text}' is not a finite number")))
        }
    }

    /// An error about `row`'s cell in column `col`, with `message`.
    pub fn cell_error(&self, row: &Row, col: usize, message: impl Into<String>) -> InputError {
        InputError::Cell {
            path: self.path.clone(),
            line: row.line,
            column: self.headers.get(col).cloned().unwrap_or_default(),
            message: message.into(),
        }
    }
}

/// Parses `"A,B,…"` into exactly `N` finite numbers, for flags like `--home LAT,LON`.
pub fn parse_numbers<const N: usize>(flag: &str, text: &str) -> Result<[f64; N], InputError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(InputError::Arg(format!(
            "{flag} takes {N} comma-separated numbers, got '{text}'"
        )));
    }
    let mut out = [0.0; N];
    for (o, p) in out.iter_mut().zip(&parts) {
        *o = p
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| InputError::Arg(format!("{flag}: '{p}' is not a finite number")))?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_file_line_and_column() {
        let t = Table::parse(
            Path::new("cal.csv"),
            "# comment\nheading_deg,azimuth_deg\n9.2,0.01\nabc,45\n1,\n",
        )
        .unwrap();
        assert_eq!(t.rows().len(), 3);
        let h = t.require(&["heading_deg", "azimuth_deg"]).unwrap();
        assert_eq!(t.number(&t.rows()[0], h[0]).unwrap(), 9.2);
        let e = t.number(&t.rows()[1], h[0]).unwrap_err().to_string();
        assert_eq!(e, "cal.csv:4: column 'heading_deg': 'abc' is not a number");
        let e = t.number(&t.rows()[2], h[1]).unwrap_err().to_string();
        assert_eq!(e, "cal.csv:5: column 'azimuth_deg': missing value");
        let e = t.require(&["lat_deg"]).unwrap_err().to_string();
        assert!(e.contains("missing column 'lat_deg'"), "{e}");
        assert!(Table::parse(Path::new("e.csv"), "").is_err());
    }

    #[test]
    fn flag_numbers() {
        assert_eq!(
            parse_numbers::<2>("--home", "36.94, 30.84").unwrap(),
            [36.94, 30.84]
        );
        assert!(parse_numbers::<2>("--home", "36.94").is_err());
        assert!(
            parse_numbers::<2>("--home", "36.94,x")
                .unwrap_err()
                .to_string()
                .contains("'x'")
        );
        assert!(parse_numbers::<2>("--home", "nan,1").is_err());
    }
}

/// `s` safe to put in a log line, a STATUSTEXT or a file: every control character (a newline,
/// an escape sequence) written out as its Rust escape (`\n`, `\u{1b}`), so that text from a
/// link, a device or a file can never forge a line or drive a terminal.
pub fn printable(s: &str) -> String {
    if !s.chars().any(char::is_control) {
        return s.to_string();
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

#[cfg(test)]
mod printable_tests {
    use super::printable;

    #[test]
    fn control_characters_are_written_out() {
        assert_eq!(printable("WP_SPEED"), "WP_SPEED");
        assert_eq!(printable("X\nERROR forged"), "X\\nERROR forged");
        assert_eq!(printable("a\u{1b}[2Jb\r"), "a\\u{1b}[2Jb\\r");
        assert!(!printable("\n\r\t\u{7}").chars().any(char::is_control));
    }
}
