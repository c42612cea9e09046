//! File helpers shared by every format: atomic writes and parse errors that name line and column.

use crate::{Error, Result};
use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, fsync, rename, fsync of
/// the folder. A reader (or a crash) sees either the old content or the new one, never a mix.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let err = |source| Error::Write { path: path.to_path_buf(), source };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(err)?;
    let mut tmp = tempfile::Builder::new()
        .prefix(&format!(".{}.", path.file_name().and_then(|n| n.to_str()).unwrap_or("file")))
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(err)?;
    tmp.write_all(bytes).map_err(err)?;
    tmp.as_file().sync_all().map_err(err)?;
    tmp.persist(path).map_err(|e| err(e.error))?;
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Reads a whole text file, naming it in the error.
pub fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| Error::Read { path: path.to_path_buf(), source })
}

/// Parses TOML, mapping the parser's byte span to "line L, column C".
pub fn parse_toml<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<T> {
    toml::from_str(text).map_err(|e| {
        let location = match e.span() {
            Some(span) => line_col(text, span.start),
            None => "file".to_string(),
        };
        Error::parse(path, location, e.message().to_string())
    })
}

/// Parses JSON, naming line and column.
pub fn parse_json<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<T> {
    serde_json::from_str(text).map_err(|e| {
        let msg = e.to_string();
        // serde_json appends " at line L column C"; keep the message and move the position first.
        let message = msg.split(" at line ").next().unwrap_or(&msg).to_string();
        Error::parse(path, format!("line {}, column {}", e.line(), e.column()), message)
    })
}

/// "line L, column C" (1-based) of a byte offset.
pub fn line_col(text: &str, offset: usize) -> String {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map(|l| l.chars().count()).unwrap_or(0) + 1;
    format!("line {line}, column {col}")
}

/// Reads every record of a CSV file with a header into `T`, reporting the line of a bad record.
pub fn read_csv<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    let text = read_text(path)?;
    read_csv_str(path, &text)
}

/// As [`read_csv`], from text already read (`path` only names it in errors).
pub fn read_csv_str<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<Vec<T>> {
    let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).comment(Some(b'#')).from_reader(text.as_bytes());
    let header: Vec<String> = reader.headers().map(|h| h.iter().map(str::to_string).collect()).unwrap_or_default();
    let mut out = Vec::new();
    for record in reader.deserialize() {
        out.push(record.map_err(|e| csv_error_in(path, &e, &header))?);
    }
    Ok(out)
}

/// Converts a csv error to ours with its line.
pub fn csv_error(path: &Path, e: &csv::Error) -> Error {
    csv_error_in(path, e, &[])
}

/// As [`csv_error`], naming the column of a bad cell from the file's `header`.
fn csv_error_in(path: &Path, e: &csv::Error, header: &[String]) -> Error {
    let location = match e.position() {
        Some(p) => format!("line {}", p.line()),
        None => "file".to_string(),
    };
    let message = match e.kind() {
        csv::ErrorKind::Deserialize { err, .. } => match err.field() {
            Some(f) => match header.get(f as usize) {
                Some(name) => format!("column '{name}': {}", err.kind()),
                None => format!("field {}: {}", f + 1, err.kind()),
            },
            None => err.kind().to_string(),
        },
        csv::ErrorKind::UnequalLengths { expected_len, len, .. } => {
            format!("expected {expected_len} fields, found {len}")
        }
        other => format!("{other:?}"),
    };
    Error::parse(path, location, message)
}

/// Serialises rows as CSV (with header) and writes the file atomically.
pub fn write_csv<T: serde::Serialize>(path: &Path, rows: &[T]) -> Result<()> {
    let mut writer = csv::Writer::from_writer(Vec::new());
    for row in rows {
        writer
            .serialize(row)
            .map_err(|e| Error::Write { path: path.to_path_buf(), source: std::io::Error::other(e.to_string()) })?;
    }
    let bytes = writer
        .into_inner()
        .map_err(|e| Error::Write { path: path.to_path_buf(), source: std::io::Error::other(e.to_string()) })?;
    write_atomic(path, &bytes)
}
