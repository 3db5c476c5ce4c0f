//! Calendar days without a date library: a [`Day`] is a count of days since 1970-01-01
//! (proleptic Gregorian), converted to and from `YYYY-MM-DD` with Howard Hinnant's
//! `days_from_civil` / `civil_from_days` algorithms.

use std::fmt;

use super::error::EnvError;

/// One calendar day. `Display` prints `2016-02-04`. Obtain days of a scenario through
/// [`Scenario::day`](super::Scenario::day), `test_day`, `validation_days` or
/// `training_days`, which check that the profile data covers them.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Debug)]
pub struct Day {
    days_since_epoch: i32,
}

impl Day {
    /// 1970-01-01.
    pub const EPOCH: Day = Day {
        days_since_epoch: 0,
    };

    /// The day of a civil date, or `None` if the month or day is out of range.
    pub fn from_ymd(year: i32, month: u32, day: u32) -> Option<Day> {
        if !(1..=12).contains(&month) || day == 0 || day > days_in_month(year, month) {
            return None;
        }
        Some(Day {
            days_since_epoch: days_from_civil(year, month, day),
        })
    }

    /// Parses `YYYY-MM-DD`.
    pub fn parse(text: &str) -> Result<Day, EnvError> {
        let bad = |m: &str| EnvError::Day {
            date: text.to_string(),
            message: m.to_string(),
        };
        let b = text.as_bytes();
        if b.len() != 10 || b[4] != b'-' || b[7] != b'-' {
            return Err(bad("expected a date written YYYY-MM-DD"));
        }
        let num = |s: &str| {
            s.parse::<u32>()
                .map_err(|_| bad("expected a date written YYYY-MM-DD"))
        };
        let (y, m, d) = (num(&text[0..4])?, num(&text[5..7])?, num(&text[8..10])?);
        Day::from_ymd(y as i32, m, d).ok_or_else(|| bad("no such calendar date"))
    }

    /// (year, month 1–12, day 1–31).
    pub fn ymd(self) -> (i32, u32, u32) {
        civil_from_days(self.days_since_epoch)
    }

    /// The day `n` days later (earlier for negative `n`).
    pub fn offset(self, n: i32) -> Day {
        Day {
            days_since_epoch: self.days_since_epoch + n,
        }
    }

    /// Number of days from `earlier` to `self` (negative if `self` is before).
    pub fn days_since(self, earlier: Day) -> i64 {
        i64::from(self.days_since_epoch) - i64::from(earlier.days_since_epoch)
    }

    /// 0 = Monday … 6 = Sunday (1970-01-01 was a Thursday).
    pub fn weekday(self) -> u32 {
        (i64::from(self.days_since_epoch) + 3).rem_euclid(7) as u32
    }

    /// Saturday or Sunday.
    pub fn is_weekend(self) -> bool {
        self.weekday() >= 5
    }

    /// How far through its year the day starts: 0 on January 1, (n−1)/n on December 31.
    pub fn year_fraction(self) -> f64 {
        let (y, _, _) = self.ymd();
        let jan1 = Day::from_ymd(y, 1, 1).unwrap_or(Day::EPOCH);
        self.days_since(jan1) as f64 / days_in_year(y) as f64
    }
}

impl fmt::Display for Day {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (y, m, d) = self.ymd();
        write!(f, "{y:04}-{m:02}-{d:02}")
    }
}

pub(crate) fn is_leap(year: i32) -> bool {
    (year % 4 == 0 && year % 100 != 0) || year % 400 == 0
}

pub(crate) fn days_in_year(year: i32) -> usize {
    if is_leap(year) {
        366
    } else {
        365
    }
}

fn days_in_month(year: i32, month: u32) -> u32 {
    match month {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        _ if is_leap(year) => 29,
        _ => 28,
    }
}

// H. Hinnant, "chrono-Compatible Low-Level Date Algorithms".
fn days_from_civil(y: i32, m: u32, d: u32) -> i32 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let m = m as i32;
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + d as i32 - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

fn civil_from_days(z: i32) -> (i32, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i32::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_known_offsets() {
        let d = Day::parse("2016-02-04").unwrap();
        assert_eq!(d.to_string(), "2016-02-04");
        let jan1 = Day::parse("2016-01-01").unwrap();
        assert_eq!(d.days_since(jan1), 34);
        assert_eq!(jan1.offset(365).to_string(), "2016-12-31"); // leap year
        assert_eq!(jan1.offset(366).to_string(), "2017-01-01");
        assert_eq!(
            Day::parse("2016-02-29").unwrap().offset(1).to_string(),
            "2016-03-01"
        );
        assert_eq!(Day::parse("1970-01-01").unwrap().days_since_epoch, 0);
        for n in -1000..1000 {
            let day = jan1.offset(n);
            assert_eq!(Day::parse(&day.to_string()).unwrap(), day);
        }
    }

    #[test]
    fn weekdays_of_known_dates() {
        // 2016-02-04 was a Thursday, 2016-01-10 a Sunday (calendar).
        assert_eq!(Day::from_ymd(2016, 2, 4).unwrap().weekday(), 3);
        assert!(Day::from_ymd(2016, 1, 10).unwrap().is_weekend());
        assert!(!Day::from_ymd(2016, 1, 11).unwrap().is_weekend());
    }

    #[test]
    fn rejects_bad_dates() {
        for bad in [
            "2016-2-04",
            "2015-02-29",
            "2016-13-01",
            "2016-00-10",
            "20160204",
            "2016-02-4x",
        ] {
            assert!(Day::parse(bad).is_err(), "{bad}");
        }
    }
}
