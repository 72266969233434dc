//! Reading back the numeric tables the runs write (`metrics.csv` of a victims' or a
//! traitors' run): a wrong header, a row of the wrong width or a bad number is an error that
//! names its line and field.

use std::str::FromStr;

use anyhow::{bail, Context, Result};

/// One data row: its fields and its line in the file (1-based, the header is line 1).
pub struct CsvRecord<'a> {
    line: usize,
    fields: Vec<&'a str>,
}

impl CsvRecord<'_> {
    /// Field `k` (0-based) parsed as `T` (the counts: steps, episodes).
    pub fn parse<T>(&self, k: usize) -> Result<T>
    where
        T: FromStr,
        T::Err: std::error::Error + Send + Sync + 'static,
    {
        self.fields[k].parse().with_context(|| format!("metrics.csv line {}, field {}", self.line, k + 1))
    }

    /// Field `k` (0-based) as a finite float.
    pub fn float(&self, k: usize) -> Result<f64> {
        let v: f64 = self.parse(k)?;
        if !v.is_finite() {
            bail!("metrics.csv line {}, field {}: not finite", self.line, k + 1);
        }
        Ok(v)
    }

    /// Field `k` (0-based) as a float that may be NaN (a value not recorded), never infinite.
    pub fn float_or_nan(&self, k: usize) -> Result<f64> {
        let v: f64 = self.parse(k)?;
        if v.is_infinite() {
            bail!("metrics.csv line {}, field {}: infinite", self.line, k + 1);
        }
        Ok(v)
    }
}

/// The data rows of `text`, whose first line must be `header` (`what` names the table in
/// that error) and whose every other non-blank line has as many fields as the header.
pub fn csv_records<'a>(text: &'a str, header: &str, what: &str) -> Result<Vec<CsvRecord<'a>>> {
    let mut lines = text.lines();
    if lines.next().map(str::trim) != Some(header) {
        bail!("not {what}: the first line must be `{header}`");
    }
    let width = header.split(',').count();
    lines
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, text)| {
            let line = i + 2;
            let fields: Vec<&str> = text.split(',').map(str::trim).collect();
            if fields.len() != width {
                bail!("metrics.csv line {line}: {} fields, expected {width}", fields.len());
            }
            Ok(CsvRecord { line, fields })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "steps,rate,episodes";

    #[test]
    fn rows_are_read_by_the_headers_width_and_blank_lines_skipped() {
        let text = format!("{HEADER}\n0,0.5,100\n\n50,1.0,100\n");
        let rows = csv_records(&text, HEADER, "a table").unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].parse::<u64>(0).unwrap(), 50);
        assert_eq!(rows[1].float(1).unwrap(), 1.0);
        // Line numbers count the header and the blank line.
        assert_eq!(rows[1].line, 4);
    }

    #[test]
    fn errors_name_the_table_the_line_and_the_field() {
        let err = |text: &str| {
            format!(
                "{:#}",
                csv_records(text, HEADER, "a table")
                    .and_then(|rows| {
                        rows.iter().try_for_each(|r| r.parse::<u64>(0).and(r.float(1)).and(r.parse::<u64>(2)).map(drop))
                    })
                    .unwrap_err()
            )
        };
        assert!(err("steps,rate\n").contains("not a table"));
        assert!(err(&format!("{HEADER}\n0,0.5\n")).contains("line 2: 2 fields, expected 3"));
        assert!(err(&format!("{HEADER}\n0,0.5,100\n1,0.5,x\n")).contains("line 3, field 3"));
        assert!(err(&format!("{HEADER}\n0,inf,100\n")).contains("line 2, field 2: not finite"));
        assert!(err(&format!("{HEADER}\n-1,0.5,100\n")).contains("line 2, field 1"));
    }
}
