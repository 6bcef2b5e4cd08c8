//! The CSV tables of gaitq's own formats, read with the `csv` crate: a
//! header of named columns (any order, each once, no other), then rows of
//! numbers, streamed one row at a time. Quoted cells and a UTF-8 BOM are
//! accepted, blank lines skipped; every error names the source, the line
//! and the column.

use super::{FormatError, ReadError};
use std::io::Read;

/// A table being read.
pub(super) struct Table<R> {
    reader: csv::Reader<R>,
    source_name: String,
    expected: Vec<String>,
    /// `position[k]`: the file's index of expected column `k`.
    position: Vec<usize>,
    width: usize,
    record: csv::StringRecord,
}

/// One row of a table: numbers by expected column.
pub(super) struct Row<'a> {
    cells: &'a csv::StringRecord,
    position: &'a [usize],
    expected: &'a [String],
    source_name: &'a str,
    line: usize,
}

impl<R: Read> Table<R> {
    /// Reads the header, which must hold each of `expected` once and nothing else.
    pub fn open(reader: R, source_name: &str, expected: Vec<String>) -> Result<Self, ReadError> {
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(reader);
        let mut header = csv::StringRecord::new();
        let err = |line, col: Option<&str>, msg: &str| {
            ReadError::from(FormatError::new(source_name, line, col, msg))
        };
        if !read_record(&mut reader, &mut header, source_name)? {
            return Err(err(0, None, "empty file: no header"));
        }
        let line = line_of(&header);
        let mut position = vec![usize::MAX; expected.len()];
        for (i, name) in header.iter().enumerate() {
            let k = expected
                .iter()
                .position(|e| e == name)
                .ok_or_else(|| err(line, Some(name), "unknown column in the header"))?;
            if position[k] != usize::MAX {
                return Err(err(line, Some(name), "column appears twice"));
            }
            position[k] = i;
        }
        if let Some(k) = position.iter().position(|&p| p == usize::MAX) {
            return Err(err(
                line,
                Some(&expected[k]),
                "column missing from the header",
            ));
        }
        Ok(Table {
            reader,
            source_name: source_name.to_owned(),
            expected,
            position,
            width: header.len(),
            record: csv::StringRecord::new(),
        })
    }

    /// The next row; `None` at the end of the file.
    pub fn next_row(&mut self) -> Result<Option<Row<'_>>, ReadError> {
        if !read_record(&mut self.reader, &mut self.record, &self.source_name)? {
            return Ok(None);
        }
        let line = line_of(&self.record);
        if self.record.len() != self.width {
            return Err(FormatError::new(
                &self.source_name,
                line,
                None,
                format!("{} cells, the header has {}", self.record.len(), self.width),
            )
            .into());
        }
        Ok(Some(Row {
            cells: &self.record,
            position: &self.position,
            expected: &self.expected,
            source_name: &self.source_name,
            line,
        }))
    }
}

impl Row<'_> {
    /// An error at expected column `k` of this row.
    pub fn error(&self, k: usize, message: impl Into<String>) -> ReadError {
        FormatError::new(
            self.source_name,
            self.line,
            Some(&self.expected[k]),
            message,
        )
        .into()
    }

    /// The number in expected column `k`; `None` for an empty cell.
    pub fn number(&self, k: usize) -> Result<Option<f64>, ReadError> {
        self.parse(k, false)
    }

    /// Like [`Row::number`], and the number must be finite.
    pub fn finite(&self, k: usize) -> Result<Option<f64>, ReadError> {
        self.parse(k, true)
    }

    fn parse(&self, k: usize, finite: bool) -> Result<Option<f64>, ReadError> {
        let cell = &self.cells[self.position[k]];
        if cell.is_empty() {
            return Ok(None);
        }
        match cell.parse::<f64>() {
            Ok(v) if v.is_finite() || !finite => Ok(Some(v)),
            Ok(_) => Err(self.error(k, format!("`{cell}` is not a finite number"))),
            Err(_) if finite => Err(self.error(k, format!("`{cell}` is not a finite number"))),
            Err(_) => Err(self.error(k, format!("`{cell}` is not a number"))),
        }
    }
}

/// Reads the next record that is not blank; `false` at the end.
fn read_record<R: Read>(
    reader: &mut csv::Reader<R>,
    record: &mut csv::StringRecord,
    source_name: &str,
) -> Result<bool, ReadError> {
    loop {
        match reader.read_record(record) {
            Ok(false) => return Ok(false),
            // A line of nothing but separators and blanks counts as blank.
            Ok(true) if record.iter().all(str::is_empty) && record.len() <= 1 => continue,
            Ok(true) => return Ok(true),
            Err(e) => return Err(csv_error(e, source_name)),
        }
    }
}

fn line_of(record: &csv::StringRecord) -> usize {
    record.position().map_or(0, |p| p.line() as usize)
}

fn csv_error(e: csv::Error, source_name: &str) -> ReadError {
    let line = e.position().map_or(0, |p| p.line() as usize);
    match e.into_kind() {
        csv::ErrorKind::Io(source) => ReadError::Io {
            source_name: source_name.to_owned(),
            source,
        },
        csv::ErrorKind::Utf8 { err, .. } => {
            FormatError::new(source_name, line, None, format!("not UTF-8 text: {err}")).into()
        }
        other => FormatError::new(source_name, line, None, format!("{other:?}")).into(),
    }
}

/// Writes rows of numbers under a header, streaming.
pub(super) struct TableWriter<W: std::io::Write> {
    writer: csv::Writer<W>,
    cell: String,
}

impl<W: std::io::Write> TableWriter<W> {
    pub fn new(out: W, header: &[String]) -> std::io::Result<Self> {
        let mut writer = csv::WriterBuilder::new().from_writer(out);
        writer.write_record(header).map_err(io_error)?;
        Ok(TableWriter {
            writer,
            cell: String::with_capacity(24),
        })
    }

    /// A number with `decimals` decimals; `None` an empty cell.
    pub fn number(&mut self, value: Option<f64>, decimals: usize) -> std::io::Result<()> {
        self.cell.clear();
        if let Some(v) = value {
            super::write_number(&mut self.cell, v, decimals);
        }
        self.writer.write_field(&self.cell).map_err(io_error)
    }

    pub fn end_row(&mut self) -> std::io::Result<()> {
        self.writer.write_record(None::<&[u8]>).map_err(io_error)
    }

    pub fn finish(mut self) -> std::io::Result<()> {
        self.writer.flush()
    }
}

fn io_error(e: csv::Error) -> std::io::Error {
    match e.into_kind() {
        csv::ErrorKind::Io(e) => e,
        other => std::io::Error::other(format!("{other:?}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> Result<Vec<Vec<Option<f64>>>, String> {
        let mut t = Table::open(text.as_bytes(), "t.csv", vec!["a".into(), "b".into()])
            .map_err(|e| e.to_string())?;
        let mut rows = Vec::new();
        while let Some(row) = t.next_row().map_err(|e| e.to_string())? {
            rows.push(vec![
                row.number(0).map_err(|e| e.to_string())?,
                row.number(1).map_err(|e| e.to_string())?,
            ]);
        }
        Ok(rows)
    }

    #[test]
    fn a_bom_quotes_crlf_and_blank_lines_are_read() {
        let text = "\u{feff}b,\"a\"\r\n\r\n1,\" 2.5 \"\r\n  \r\n,3\r\n";
        assert_eq!(
            table(text).unwrap(),
            vec![vec![Some(2.5), Some(1.0)], vec![Some(3.0), None]]
        );
    }

    #[test]
    fn errors_name_the_line_of_the_file() {
        assert_eq!(
            table("a,b\n\n1,2\n3,x\n").unwrap_err(),
            "t.csv:4, column `b`: `x` is not a number"
        );
        assert_eq!(
            table("a,b\n1,2,3\n").unwrap_err(),
            "t.csv:2: 3 cells, the header has 2"
        );
        assert_eq!(
            table("a,a\n").unwrap_err(),
            "t.csv:1, column `a`: column appears twice"
        );
        assert_eq!(table("\n\n").unwrap_err(), "t.csv: empty file: no header");
    }
}
