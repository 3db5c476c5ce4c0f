//! Reader of the SimBench profile file (`cases/profiles/simbench-mv-profiles-2016.csv`).
//!
//! Format: a header `time,<col>,<col>,...`, then one row per interval of one calendar
//! year, `time` being the interval's start in ISO 8601 local time (`2016-01-01T00:15`).
//! The reader checks what a silently shifted profile would hide:
//! - every row has as many fields as the header;
//! - the first row is January 1, 00:00, and each row is exactly one step after the
//!   previous one;
//! - the rows cover the whole year: 366 · 96 = 35,136 rows for 2016 at 15 min;
//! - every value of a requested column is a finite number.
//!
//! Only the requested columns are kept. Errors give the line (header = line 1).
//!
//! ## Clock
//!
//! The SimBench file's stamps are German local time: on 2016-03-27 the labels jump from
//! 01:45 to 03:00 and on 2016-10-30 the hour 02:00–02:45 appears twice, yet the rows are
//! 35,136 consecutive 15-minute intervals. With [`Clock::EuSummerTime`] row k is the
//! interval starting k·15 min after January 1, 00:00 *standard* time (CET, UTC+1), and its
//! expected label is that time plus one hour while EU summer time is in force (from the
//! last Sunday of March, 02:00 CET, to the last Sunday of October, 02:00 CET). A "day" of
//! the environment is therefore 96 consecutive rows from 00:00 CET; in summer its rows are
//! labelled 01:00 … 00:45 (next day) in the file. The tariff windows are read on the same
//! standard-time clock. [`Clock::Fixed`] expects labels without any shift.

use std::path::Path;

use super::days::{days_in_year, Day};
use super::error::EnvError;

/// The requested columns of a profile file, one value per step of the year.
#[derive(Clone, Debug)]
pub struct ProfileTable {
    /// The day of the first row (January 1 of the file's year).
    pub first_day: Day,
    /// Whole days covered (366 for 2016).
    pub n_days: usize,
    /// Rows per day (96 at 15 min).
    pub steps_per_day: usize,
    columns: Vec<(String, Vec<f64>)>,
}

impl ProfileTable {
    /// The values of a column that was requested when reading, one per row.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.columns
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }
}

/// How the time stamps of the file relate to the row index (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Clock {
    /// Labels are the row's time with no daylight-saving shift.
    Fixed,
    /// Labels are CET/CEST local time (EU rule), rows are consecutive in CET.
    EuSummerTime,
}

/// The last Sunday of a 31-day month (March, October).
fn last_sunday(year: i32, month: u32) -> Day {
    let first = Day::from_ymd(year, month, 1).unwrap_or(Day::EPOCH);
    let last = first.offset(30);
    // 1970-01-04 was a Sunday.
    let weekday = last.days_since(Day::EPOCH.offset(3)).rem_euclid(7) as i32;
    last.offset(-weekday)
}

/// The expected label (day, minute of day) of the interval starting `minute_cet` minutes
/// after January 1, 00:00 CET of `jan1`'s year.
fn expected_label(jan1: Day, minute_cet: i64, clock: Clock) -> (Day, u32) {
    let mut m = minute_cet;
    if clock == Clock::EuSummerTime {
        let year = jan1.ymd().0;
        let start = last_sunday(year, 3).days_since(jan1) * 1440 + 120;
        let end = last_sunday(year, 10).days_since(jan1) * 1440 + 120;
        if (start..end).contains(&m) {
            m += 60;
        }
    }
    (
        jan1.offset(m.div_euclid(1440) as i32),
        m.rem_euclid(1440) as u32,
    )
}

/// A column to read, with the scenario field that asked for it (named in the error when
/// the column does not exist).
pub struct ColumnRequest<'a> {
    pub field: &'a str,
    pub column: &'a str,
}

/// Reads a profile file at `steps_per_day` rows per day. `scenario_path` is the file whose
/// field requested each column (for the missing-column error).
pub fn read_profiles(
    path: &Path,
    scenario_path: &Path,
    requests: &[ColumnRequest<'_>],
    steps_per_day: usize,
    clock: Clock,
) -> Result<ProfileTable, EnvError> {
    let text = std::fs::read_to_string(path).map_err(|source| EnvError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_profiles(&text, path, scenario_path, requests, steps_per_day, clock)
}

/// As [`read_profiles`], each column from the first of `paths` whose header has it: files
/// with the same time column, read as one table. Every file is checked row by row; the
/// files must cover the same year.
pub fn read_profile_files(
    paths: &[std::path::PathBuf],
    scenario_path: &Path,
    requests: &[ColumnRequest<'_>],
    steps_per_day: usize,
    clock: Clock,
) -> Result<ProfileTable, EnvError> {
    if let [one] = paths {
        return read_profiles(one, scenario_path, requests, steps_per_day, clock);
    }
    let mut texts = Vec::with_capacity(paths.len());
    for path in paths {
        let text = std::fs::read_to_string(path).map_err(|source| EnvError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        texts.push(text);
    }
    let headers: Vec<Vec<&str>> = texts
        .iter()
        .map(|t| {
            t.lines()
                .next()
                .unwrap_or("")
                .split(',')
                .map(str::trim)
                .collect()
        })
        .collect();
    let mut per_file: Vec<Vec<ColumnRequest<'_>>> = paths.iter().map(|_| Vec::new()).collect();
    for r in requests {
        let Some(k) = headers
            .iter()
            .position(|h| h.iter().skip(1).any(|c| *c == r.column))
        else {
            let names: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
            let columns: Vec<&str> = headers
                .iter()
                .flat_map(|h| h.iter().skip(1))
                .copied()
                .collect();
            return Err(EnvError::field(
                scenario_path,
                r.field,
                format!(
                    "profile column `{}` is in none of {} (columns: {})",
                    r.column,
                    names.join(", "),
                    columns.join(", ")
                ),
            ));
        };
        per_file[k].push(ColumnRequest {
            field: r.field,
            column: r.column,
        });
    }
    let mut table: Option<ProfileTable> = None;
    for ((path, text), wanted) in paths.iter().zip(&texts).zip(&per_file) {
        let part = parse_profiles(text, path, scenario_path, wanted, steps_per_day, clock)?;
        match table.as_mut() {
            None => table = Some(part),
            Some(t) if t.first_day != part.first_day => {
                return Err(EnvError::Profile {
                    path: path.to_path_buf(),
                    line: 2,
                    message: format!(
                        "the year starts on {}, the first profile file's on {}: the files \
                         must cover the same year",
                        part.first_day, t.first_day
                    ),
                });
            }
            Some(t) => t.columns.extend(part.columns),
        }
    }
    // `paths` is not empty: the scenario refuses an empty list.
    table.ok_or_else(|| EnvError::field(scenario_path, "profiles.file", "no profile file"))
}

/// As [`read_profiles`], on text already in memory (`path` is used in messages only).
pub fn parse_profiles(
    text: &str,
    path: &Path,
    scenario_path: &Path,
    requests: &[ColumnRequest<'_>],
    steps_per_day: usize,
    clock: Clock,
) -> Result<ProfileTable, EnvError> {
    let err = |line: usize, message: String| EnvError::Profile {
        path: path.to_path_buf(),
        line,
        message,
    };
    if steps_per_day == 0 || 1440 % steps_per_day != 0 {
        return Err(err(
            1,
            format!("{steps_per_day} steps per day do not divide a day into whole minutes"),
        ));
    }
    let step_min = (1440 / steps_per_day) as u32;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::trim)
        .collect();
    if header.first() != Some(&"time") {
        return Err(err(
            1,
            "the header must start with the column `time`".into(),
        ));
    }
    let mut wanted: Vec<(usize, Vec<f64>)> = Vec::with_capacity(requests.len());
    for r in requests {
        let Some(col) = header.iter().position(|h| *h == r.column) else {
            return Err(EnvError::field(
                scenario_path,
                r.field,
                format!(
                    "profile column `{}` is not in {} (columns: {})",
                    r.column,
                    path.display(),
                    header[1..].join(", ")
                ),
            ));
        };
        wanted.push((col, Vec::with_capacity(366 * steps_per_day)));
    }

    let mut first_day: Option<Day> = None;
    let mut n_rows = 0usize;
    for (k, row) in lines.enumerate() {
        let line = k + 2;
        if row.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = row.split(',').collect();
        if fields.len() != header.len() {
            return Err(err(
                line,
                format!("{} fields, the header has {}", fields.len(), header.len()),
            ));
        }
        let (day, minute) = parse_time(fields[0].trim()).ok_or_else(|| {
            err(
                line,
                format!("time `{}` is not YYYY-MM-DDTHH:MM", fields[0]),
            )
        })?;
        let start = *first_day.get_or_insert(day);
        if n_rows == 0 && (minute != 0 || day.ymd().1 != 1 || day.ymd().2 != 1) {
            return Err(err(
                line,
                format!(
                    "the first row must be January 1 at 00:00, found `{}`",
                    fields[0]
                ),
            ));
        }
        let (expect_day, expect_min) =
            expected_label(start, n_rows as i64 * i64::from(step_min), clock);
        if day != expect_day || minute != expect_min {
            let clock_name = if clock == Clock::EuSummerTime {
                ", CET/CEST labels"
            } else {
                ""
            };
            return Err(err(
                line,
                format!(
                    "time `{}` out of sequence: expected {expect_day}T{:02}:{:02} ({step_min}-minute steps{clock_name})",
                    fields[0],
                    expect_min / 60,
                    expect_min % 60
                ),
            ));
        }
        for ((col, values), r) in wanted.iter_mut().zip(requests) {
            let cell = fields[*col].trim();
            match cell.parse::<f64>() {
                Ok(v) if v.is_finite() => values.push(v),
                _ => {
                    return Err(err(
                        line,
                        format!("column `{}`: `{cell}` is not a finite number", r.column),
                    ))
                }
            }
        }
        n_rows += 1;
    }
    let Some(first_day) = first_day else {
        return Err(err(2, "the file has no data rows".into()));
    };
    let year = first_day.ymd().0;
    let expected_rows = days_in_year(year) * steps_per_day;
    if n_rows != expected_rows {
        return Err(err(
            n_rows + 1,
            format!("{n_rows} data rows, expected {expected_rows} (the whole year {year} at {step_min} min)"),
        ));
    }
    let columns = requests
        .iter()
        .map(|r| r.column.to_string())
        .zip(wanted.into_iter().map(|(_, v)| v))
        .collect();
    Ok(ProfileTable {
        first_day,
        n_days: days_in_year(year),
        steps_per_day,
        columns,
    })
}

/// `YYYY-MM-DDTHH:MM` (optionally `:00` seconds) → (day, minute of day).
fn parse_time(s: &str) -> Option<(Day, u32)> {
    let (date, time) = s.split_once('T')?;
    let day = Day::parse(date).ok()?;
    let mut parts = time.split(':');
    let h: u32 = parts.next()?.parse().ok()?;
    let m: u32 = parts.next()?.parse().ok()?;
    if let Some(sec) = parts.next() {
        if sec != "00" || parts.next().is_some() {
            return None;
        }
    }
    (h < 24 && m < 60).then_some((day, h * 60 + m))
}

/// Divides every value by the column's maximum (the spec's "x(t) / max over 2016").
pub(crate) fn normalise_by_max(values: &[f64]) -> Option<Vec<f64>> {
    let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (max > 0.0).then(|| values.iter().map(|v| v / max).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tiny "year" file at 4 steps per day (6-hour steps) for a given year.
    fn year_file(year: i32, steps: usize) -> String {
        let mut s = String::from("time,load,PV1\n");
        let jan1 = Day::from_ymd(year, 1, 1).unwrap();
        for d in 0..days_in_year(year) {
            for k in 0..steps {
                let min = k * 1440 / steps;
                s += &format!(
                    "{}T{:02}:{:02},{},{}\n",
                    jan1.offset(d as i32),
                    min / 60,
                    min % 60,
                    d + 1,
                    k
                );
            }
        }
        s
    }

    fn req<'a>(cols: &'a [&'a str]) -> Vec<ColumnRequest<'a>> {
        cols.iter()
            .map(|c| ColumnRequest {
                field: "profiles.load_column",
                column: c,
            })
            .collect()
    }

    fn parse(text: &str, cols: &[&str]) -> Result<ProfileTable, EnvError> {
        parse_profiles(
            text,
            Path::new("p.csv"),
            Path::new("s.json"),
            &req(cols),
            4,
            Clock::Fixed,
        )
    }

    #[test]
    fn reads_a_whole_year() {
        let t = parse(&year_file(2016, 4), &["PV1", "load"]).unwrap();
        assert_eq!(t.n_days, 366);
        assert_eq!(t.column("load").unwrap().len(), 366 * 4);
        assert_eq!(t.column("load").unwrap()[4 * 34], 35.0); // Feb 4 = day 35
        assert_eq!(t.column("PV1").unwrap()[3], 3.0);
        assert!(t.column("nope").is_none());
    }

    #[test]
    fn names_the_malformed_line() {
        let good = year_file(2016, 4);
        let mut lines: Vec<String> = good.lines().map(String::from).collect();
        lines[10] = "2016-01-03T12:00,1.0".into(); // too few fields
        let e = parse(&lines.join("\n"), &["load"]).unwrap_err().to_string();
        assert!(e.contains("line 11") && e.contains("2 fields"), "{e}");

        let mut lines: Vec<String> = good.lines().map(String::from).collect();
        lines[10] = lines[10].replace(",3,", ",x,");
        let e = parse(&lines.join("\n"), &["load"]).unwrap_err().to_string();
        assert!(
            e.contains("line 11") && e.contains("`x` is not a finite number"),
            "{e}"
        );

        let mut lines: Vec<String> = good.lines().map(String::from).collect();
        lines.remove(20); // a gap in the time stamps
        let e = parse(&lines.join("\n"), &["load"]).unwrap_err().to_string();
        assert!(
            e.contains("line 21") && e.contains("out of sequence"),
            "{e}"
        );

        let short: String = good.lines().take(100).collect::<Vec<_>>().join("\n");
        let e = parse(&short, &["load"]).unwrap_err().to_string();
        assert!(e.contains("99 data rows, expected 1464"), "{e}");
    }

    #[test]
    fn eu_summer_time_labels() {
        let jan1 = Day::from_ymd(2016, 1, 1).unwrap();
        let at = |m: i64| {
            let (d, min) = expected_label(jan1, m, Clock::EuSummerTime);
            format!("{d}T{:02}:{:02}", min / 60, min % 60)
        };
        let mar27 = 86 * 1440;
        assert_eq!(at(mar27 + 105), "2016-03-27T01:45");
        assert_eq!(at(mar27 + 120), "2016-03-27T03:00"); // clocks jump forward
        let oct30 = 303 * 1440;
        assert_eq!(at(oct30 + 60), "2016-10-30T02:00"); // summer time, first 02:00
        assert_eq!(at(oct30 + 105), "2016-10-30T02:45");
        assert_eq!(at(oct30 + 120), "2016-10-30T02:00"); // back to CET: 02:00 again
        assert_eq!(at(200 * 1440 + 23 * 60 + 30), "2016-07-20T00:30"); // summer day labels
        assert_eq!(at(365 * 1440 + 23 * 60 + 45), "2016-12-31T23:45");
        assert_eq!(last_sunday(2016, 3).to_string(), "2016-03-27");
        assert_eq!(last_sunday(2016, 10).to_string(), "2016-10-30");
        assert_eq!(last_sunday(2017, 3).to_string(), "2017-03-26");
    }

    #[test]
    fn missing_column_names_the_scenario_field() {
        let e = parse(&year_file(2016, 4), &["PV9"])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("s.json") && e.contains("profiles.load_column") && e.contains("PV9"),
            "{e}"
        );
    }

    #[test]
    fn normalises_by_the_maximum() {
        assert_eq!(
            normalise_by_max(&[1.0, 4.0, 2.0]).unwrap(),
            vec![0.25, 1.0, 0.5]
        );
        assert!(normalise_by_max(&[0.0, 0.0]).is_none());
    }

    #[test]
    fn several_files_are_one_table_and_their_faults_are_named() {
        let dir = std::env::temp_dir().join(format!("rl2-profiles-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let write = |name: &str, text: &str| {
            let path = dir.join(name);
            std::fs::write(&path, text).unwrap();
            path
        };
        let loads = write("loads.csv", &year_file(2016, 4));
        let res = write(
            "res.csv",
            &year_file(2016, 4).replace("time,load,PV1", "time,WP,PV2"),
        );
        let read = |paths: &[std::path::PathBuf], cols: &[&str]| {
            read_profile_files(paths, Path::new("s.json"), &req(cols), 4, Clock::Fixed)
        };
        let both = [loads.clone(), res.clone()];
        let t = read(&both, &["PV2", "load", "WP"]).unwrap();
        assert_eq!(t.column("load").unwrap()[4 * 34], 35.0);
        assert_eq!(t.column("PV2").unwrap()[3], 3.0);
        assert_eq!(t.column("WP").unwrap().len(), 366 * 4);
        // A column in two files comes from the first that has it (PV2 is dup.csv's
        // first column, the day's number, and res.csv's second, the step's).
        let dup = write(
            "dup.csv",
            &year_file(2016, 4).replace("time,load,PV1", "time,PV2,z"),
        );
        let first = |paths: &[std::path::PathBuf]| {
            read(paths, &["PV2"]).unwrap().column("PV2").unwrap()[..4].to_vec()
        };
        assert_eq!(first(&[res.clone(), dup.clone()]), [0.0, 1.0, 2.0, 3.0]);
        assert_eq!(first(&[dup, res.clone()]), [1.0; 4]);
        let e = read(&both, &["nope"]).unwrap_err().to_string();
        assert!(
            e.contains("`nope` is in none of") && e.contains("res.csv") && e.contains("WP"),
            "{e}"
        );
        // Every file is checked, also one no column is read from.
        let mut broken: Vec<String> = year_file(2016, 4).lines().map(String::from).collect();
        broken[7] = "2016-01-02T12:00,1.0".into();
        let bad = write("bad.csv", &broken.join("\n"));
        let e = read(&[loads.clone(), bad], &["load"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.csv") && e.contains("line 8"), "{e}");
        let other_year = write("2015.csv", &year_file(2015, 4).replace("load,PV1", "x,y"));
        let e = read(&[loads, other_year], &["load", "x"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("2015.csv") && e.contains("same year"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
