//! Files in and out: recordings from gaitq CSV, Xsens MT Manager folders,
//! OpenSim `.sto` and MVNX (`import` picks by path); angles as CSV, OpenSim
//! `.mot` and a summary JSON.
//!
//! Readers take a reader (`Read` or `BufRead`) plus a source name for
//! messages; every error names the source, the line and the column. Writers
//! take any `Write`. The two CSV formats share `csv_table`.

pub mod angles_csv;
mod csv_table;
pub mod imu_names;
pub mod mot;
pub mod mvnx;
pub mod recording_csv;
pub mod sto;
pub mod summary_json;
pub mod xsens;

use crate::model::{AngleSeries, ImportReport, Recording};

use std::fmt;

/// A malformed input file: where, and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct FormatError {
    pub source_name: String,
    /// 1-based line number; 0 when the problem is the file as a whole.
    pub line: usize,
    pub column: Option<String>,
    pub message: String,
}

impl fmt::Display for FormatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.source_name)?;
        if self.line > 0 {
            write!(f, ":{}", self.line)?;
        }
        if let Some(c) = &self.column {
            write!(f, ", column `{c}`")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl FormatError {
    pub(crate) fn new(
        source_name: &str,
        line: usize,
        column: Option<&str>,
        message: impl Into<String>,
    ) -> Self {
        FormatError {
            source_name: source_name.to_owned(),
            line,
            column: column.map(str::to_owned),
            message: message.into(),
        }
    }
}

/// The ways reading a file can fail.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{0}")]
    Format(#[from] FormatError),
    #[error("reading {source_name}: {source}")]
    Io {
        source_name: String,
        #[source]
        source: std::io::Error,
    },
}

/// Formats a time or an angle for the CSV files: enough digits to carry the
/// solver's precision through a round trip of the file.
pub(crate) fn write_number(out: &mut String, value: f64, decimals: usize) {
    use std::fmt::Write;
    let _ = write!(out, "{value:.decimals$}");
}

/// Opens a file for one of the readers, naming it in the error.
pub(crate) fn open(path: &std::path::Path) -> Result<std::io::BufReader<std::fs::File>, ReadError> {
    std::fs::File::open(path)
        .map(std::io::BufReader::new)
        .map_err(|source| ReadError::Io {
            source_name: path.display().to_string(),
            source,
        })
}

/// Reads a recording from a file, choosing the format from the path.
pub fn read_recording(path: &std::path::Path) -> Result<Recording, ReadError> {
    import(path).map(|(rec, _)| rec)
}

/// Reads any supported recording: a folder of Xsens MT Manager exports, an
/// OpenSim `.sto`, an Xsens `.mvnx`, or gaitq's CSV.
pub fn import(path: &std::path::Path) -> Result<(Recording, ImportReport), ReadError> {
    let name = path.display().to_string();
    if path.is_dir() {
        return xsens::read_folder(path);
    }
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("sto") => sto::read(open(path)?, &name),
        Some("mvnx") => {
            let text = std::fs::read_to_string(path).map_err(|source| ReadError::Io {
                source_name: name.clone(),
                source,
            })?;
            mvnx::read(&text, &name)
        }
        _ => {
            let rec = recording_csv::read(open(path)?, &name)?;
            let report = ImportReport {
                format: "gaitq-csv",
                rate_hz: rec.rate_hz(),
                notes: vec![format!("{} frames", rec.len())],
            };
            Ok((rec, report))
        }
    }
}

/// Reads an angles CSV file.
pub fn read_angles(path: &std::path::Path) -> Result<AngleSeries, ReadError> {
    angles_csv::read(open(path)?, &path.display().to_string())
}
