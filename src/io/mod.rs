//! File helpers shared by every format: atomic writes and parse errors that name line and column.

use crate::{Error, Result};
use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, fsync, rename, fsync of
/// the folder. A reader (or a crash) sees either the old content or the new one, never a mix.
///
/// The temporary file is locked (`flock`) while it is written. A process killed mid-write leaves
/// its temporary behind unlocked; the next write of the same target deletes such leftovers, so
/// crashes never pile up `.NAME.*.tmp` files (a temporary still locked by a live writer is kept).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// [`write_atomic`] of what `write` writes (buffered), for content too large to hold in memory
/// first; `write` may be called again if the first temporary file vanished before its rename.
pub fn write_atomic_with(path: &Path, mut write: impl FnMut(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    let err = |source| Error::Write { path: path.to_path_buf(), source };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(err)?;
    let prefix = format!(".{}.", path.file_name().and_then(|n| n.to_str()).unwrap_or("file"));
    remove_stale_temps(dir, &prefix);
    // A concurrent cleaner may delete our temporary in the instant before we lock it; the rename
    // then fails with NotFound and we simply write again.
    let mut attempt = 0;
    loop {
        attempt += 1;
        let mut tmp = tempfile::Builder::new().prefix(&prefix).suffix(".tmp").tempfile_in(dir).map_err(err)?;
        lock_exclusive(tmp.as_file(), true).map_err(err)?;
        {
            let mut buffered = std::io::BufWriter::with_capacity(1 << 16, tmp.as_file_mut());
            write(&mut buffered).map_err(err)?;
            buffered.flush().map_err(err)?;
        }
        tmp.as_file().sync_all().map_err(err)?;
        match tmp.persist(path) {
            Ok(_) => break,
            Err(e) if e.error.kind() == std::io::ErrorKind::NotFound && attempt < 3 => continue,
            Err(e) => return Err(err(e.error)),
        }
    }
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// `flock(LOCK_EX)` on a file (`wait`: block until free, else fail at once when held). The lock
/// belongs to the open file and ends with it or with the process.
#[cfg(unix)]
fn lock_exclusive(file: &std::fs::File, wait: bool) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    let op = if wait { libc::LOCK_EX } else { libc::LOCK_EX | libc::LOCK_NB };
    // SAFETY: flock on a descriptor we own for the duration of the call.
    if unsafe { libc::flock(file.as_raw_fd(), op) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Elsewhere no lock is taken and no leftover is ever judged stale.
#[cfg(not(unix))]
fn lock_exclusive(_file: &std::fs::File, wait: bool) -> std::io::Result<()> {
    if wait {
        Ok(())
    } else {
        Err(std::io::Error::other("locking not supported"))
    }
}

/// Deletes `dir/PREFIX*.tmp` files that no live writer holds locked (leftovers of a killed write).
fn remove_stale_temps(dir: &Path, prefix: &str) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        if !(name.starts_with(prefix) && name.ends_with(".tmp")) {
            continue;
        }
        let candidate = entry.path();
        let Ok(file) = std::fs::File::open(&candidate) else { continue };
        // Only an unlocked temporary is stale; the lock is released with the file (or the process).
        if lock_exclusive(&file, false).is_ok() {
            let _ = std::fs::remove_file(&candidate);
        }
    }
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

/// Writes `header` and then the rows `rows()` yields as CSV, atomically and without holding the
/// text in memory (`rows` may be called again, see [`write_atomic_with`]). `header` must name
/// the rows' fields in order; it is written even when there are no rows.
pub fn write_csv_streamed<T: serde::Serialize, I: IntoIterator<Item = T>>(
    path: &Path,
    header: &str,
    mut rows: impl FnMut() -> I,
) -> Result<()> {
    write_atomic_with(path, |w| {
        w.write_all(header.as_bytes())?;
        w.write_all(b"\n")?;
        let mut writer = csv::WriterBuilder::new().has_headers(false).from_writer(w);
        for row in rows() {
            writer.serialize(row).map_err(|e| std::io::Error::other(e.to_string()))?;
        }
        writer.flush()
    })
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
