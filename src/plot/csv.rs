//! Reading the diagnostics CSV that `fountain simulate --diagnostics` writes, strictly.

use std::path::{Path, PathBuf};
use std::time::Duration;

use super::DiagnosticsSeries;
use crate::offline::{CSV_HEADER, CSV_HEADER_V1, CSV_HEADER_V2};
use crate::sim::StepDiagnostics;

/// Why a diagnostics CSV could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    /// The file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The first line is not [`CSV_HEADER`].
    #[error("{}, line 1: not a fountain diagnostics CSV: expected the header `{expected}`, found `{found}`", path.display())]
    Header {
        /// The file.
        path: PathBuf,
        /// The header expected.
        expected: &'static str,
        /// The first line found.
        found: String,
    },
    /// A data row is malformed.
    #[error("{}, line {line}: {message}", path.display())]
    Row {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        message: String,
    },
    /// The file has a header but no rows.
    #[error("{}: no diagnostics rows after the header", path.display())]
    NoRows {
        /// The file.
        path: PathBuf,
    },
}

/// Reads a diagnostics CSV. The file holds no rest density, so it is given here
/// (1000 kg/m³ in every seed scene).
pub fn read_csv(path: impl AsRef<Path>, rest_density: f32) -> Result<DiagnosticsSeries, CsvError> {
    let path = path.as_ref();
    let text =
        crate::limits::read_bounded_text(path, crate::limits::MAX_CSV_BYTES, "a diagnostics CSV")
            .map_err(|source| CsvError::Read {
            path: path.into(),
            source,
        })?;
    parse_csv(&text, path, rest_density)
}

/// Parses the text of a diagnostics CSV; `path` only names it in errors. The header must
/// be exactly [`CSV_HEADER`] (or an older [`CSV_HEADER_V2`] or [`CSV_HEADER_V1`]); every row must
/// have its columns, whole numbers where the
/// writer writes them (step, particles, iterations) and finite numbers elsewhere. Line
/// ends may be `\n` or `\r\n`; one final newline is expected, blank lines are not.
pub fn parse_csv(
    text: &str,
    path: &Path,
    rest_density: f32,
) -> Result<DiagnosticsSeries, CsvError> {
    let mut lines = text.split('\n').map(|l| l.strip_suffix('\r').unwrap_or(l));
    let header = lines.next().unwrap_or("");
    if ![CSV_HEADER, CSV_HEADER_V2, CSV_HEADER_V1].contains(&header) {
        return Err(CsvError::Header {
            path: path.into(),
            expected: CSV_HEADER,
            found: header.chars().take(200).collect(),
        });
    }
    let names: Vec<&str> = header.split(',').collect();
    let columns = names.len();
    let body: Vec<&str> = lines.collect();
    // A file ends with a newline, which leaves one empty piece at the end.
    let body = match body.split_last() {
        Some((&"", rest)) => rest,
        _ => &body[..],
    };
    let mut rows = Vec::with_capacity(body.len());
    for (k, line) in body.iter().enumerate() {
        let number = k + 2;
        let err = |message: String| CsvError::Row {
            path: path.into(),
            line: number,
            message,
        };
        if line.trim().is_empty() {
            return Err(err("empty line".into()));
        }
        let cols: Vec<&str> = line.split(',').collect();
        if cols.len() != columns {
            return Err(err(format!(
                "expected {columns} columns ({header}), found {}",
                cols.len()
            )));
        }
        let float = |i: usize| -> Result<f64, CsvError> {
            match cols[i].trim().parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                Ok(_) => Err(err(format!(
                    "column `{}`: `{}` is not finite",
                    names[i], cols[i]
                ))),
                Err(_) => Err(err(format!(
                    "column `{}`: `{}` is not a number",
                    names[i], cols[i]
                ))),
            }
        };
        let whole = |i: usize| -> Result<u64, CsvError> {
            cols[i].trim().parse::<u64>().map_err(|_| {
                err(format!(
                    "column `{}`: `{}` is not a whole number",
                    names[i], cols[i]
                ))
            })
        };
        let narrow = |i: usize| -> Result<u32, CsvError> {
            let v = whole(i)?;
            u32::try_from(v).map_err(|_| err(format!("column `{}`: {v} is too large", names[i])))
        };
        let mut row = StepDiagnostics {
            step: whole(0)?,
            time: float(1)?,
            particles: narrow(2)?,
            rest_density,
            mean_density: float(3)? as f32,
            max_density: float(4)? as f32,
            mean_error: float(5)? as f32,
            max_error: float(6)? as f32,
            iterations: narrow(7)?,
            max_speed: float(8)? as f32,
            kinetic_energy: float(9)?,
            pump_speed: float(10)? as f32,
            step_time: Duration::try_from_secs_f64(float(11)? * 1e-3).unwrap_or_default(),
            ..StepDiagnostics::default()
        };
        if columns > 12 {
            row.signed_error = float(12)? as f32;
            row.volume = float(13)? as f32;
            row.substeps = narrow(14)?;
            row.clamped = narrow(15)?;
            row.limited = narrow(16)?;
        }
        if columns > 17 {
            row.asleep = narrow(17)?;
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(CsvError::NoRows { path: path.into() });
    }
    Ok(DiagnosticsSeries { rest_density, rows })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<DiagnosticsSeries, CsvError> {
        parse_csv(text, Path::new("d.csv"), 1000.0)
    }

    const ROW: &str = "3,0.066667,2600,990.5,1020,0.5,2,4,1.5,10.25,5,1.2500,-0.8,2.59,4,0,0,7";
    const ROW_V2: &str = "3,0.066667,2600,990.5,1020,0.5,2,4,1.5,10.25,5,1.2500,-0.8,2.59,4,0,0";
    const ROW_V1: &str = "3,0.066667,2600,990.5,1020,0.5,2,4,1.5,10.25,5,1.2500";

    #[test]
    fn a_first_release_file_still_parses() {
        let s = parse(&format!("{CSV_HEADER_V1}\n{ROW_V1}\n")).unwrap();
        assert_eq!(s.rows[0].mean_density, 990.5);
        // Its rows have 12 columns, not the 18 of today's header.
        assert!(parse(&format!("{CSV_HEADER}\n{ROW_V1}\n")).is_err());
        assert!(parse(&format!("{CSV_HEADER_V1}\n{ROW}\n")).is_err());
    }

    #[test]
    fn a_file_from_before_sleeping_water_still_parses() {
        let s = parse(&format!("{CSV_HEADER_V2}\n{ROW_V2}\n")).unwrap();
        let r = s.rows[0];
        assert_eq!(
            (r.signed_error, r.volume, r.substeps, r.asleep),
            (-0.8, 2.59, 4, 0)
        );
        assert!(parse(&format!("{CSV_HEADER}\n{ROW_V2}\n")).is_err());
        assert!(parse(&format!("{CSV_HEADER_V2}\n{ROW}\n")).is_err());
    }

    #[test]
    fn a_good_file_parses_every_column() {
        let s = parse(&format!("{CSV_HEADER}\n{ROW}\r\n{ROW}\n")).unwrap();
        assert_eq!(s.rows.len(), 2);
        let r = s.rows[0];
        assert_eq!((r.step, r.particles, r.iterations), (3, 2600, 4));
        assert_eq!(
            (r.mean_density, r.max_density, r.pump_speed),
            (990.5, 1020.0, 5.0)
        );
        assert_eq!(
            (r.time, r.kinetic_energy, r.step_time),
            (0.066667, 10.25, Duration::from_micros(1250))
        );
        assert_eq!((r.signed_error, r.volume, r.substeps), (-0.8, 2.59, 4));
        assert_eq!(r.asleep, 7);
        assert_eq!(s.rest_density, 1000.0);
        // No final newline is fine too.
        assert_eq!(
            parse(&format!("{CSV_HEADER}\n{ROW}")).unwrap().rows.len(),
            1
        );
    }

    #[test]
    fn broken_files_name_the_line_and_column() {
        let cases = [
            ("", "line 1: not a fountain diagnostics CSV"),
            ("step,time\n1,2\n", "expected the header"),
            (&format!("{CSV_HEADER}\n"), "no diagnostics rows"),
            (
                &format!("{CSV_HEADER}\n{ROW}\n1,2,3\n"),
                "line 3: expected 18 columns",
            ),
            (
                &format!("{CSV_HEADER}\n{ROW}\n\n{ROW}\n"),
                "line 3: empty line",
            ),
            (
                &format!("{CSV_HEADER}\n{}\n", ROW.replace("990.5", "abc")),
                "line 2: column `mean_density`: `abc` is not a number",
            ),
            (
                &format!("{CSV_HEADER}\n{}\n", ROW.replace("990.5", "NaN")),
                "column `mean_density`: `NaN` is not finite",
            ),
            (
                &format!("{CSV_HEADER}\n{}\n", ROW.replacen("3,", "3.5,", 1)),
                "column `step`: `3.5` is not a whole number",
            ),
            (
                &format!("{CSV_HEADER}\n{}\n", ROW.replace(",4,", ",-4,")),
                "column `iterations`: `-4` is not a whole number",
            ),
        ];
        for (text, needle) in cases {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.starts_with("d.csv"), "{e}");
            assert!(e.contains(needle), "{needle}: {e}");
        }
    }
}
