//! CPLEX LP writer, as SCIP 10 reads it (see `shared/spec/solver-files.md`):
//!
//! - quadratic terms only inside `[ ]`, squares as `x ^2` (no space after `^`), products
//!   as `x * y`, the bracket joined with `+ [` (`- [` is rejected);
//! - every constant on the right-hand side; no ranged rows (the model has none);
//! - `free` for variables without bounds (the default lower bound is 0);
//! - a `Binaries` section (without it binaries are silently continuous).
//!
//! Numbers are written with Rust's shortest round-trip formatting, so the file holds
//! exactly the model's coefficients.

use std::io::{self, Write};

use super::model::{Problem, VarId, VarType};

/// Terms per line: LP readers accept long lines; short ones keep the file readable.
const TERMS_PER_LINE: usize = 8;

/// A number as the LP and MPS writers print it: shortest round trip, `-0` as `0`,
/// infinities as `inf`/`-inf`.
pub(crate) fn num(x: f64) -> String {
    if x == f64::INFINITY {
        "inf".into()
    } else if x == f64::NEG_INFINITY {
        "-inf".into()
    } else if x == 0.0 {
        "0".into()
    } else {
        format!("{x}")
    }
}

impl Problem {
    /// Writes the model in CPLEX LP format. Call [`Problem::validate`] first (the
    /// DistFlow builder does): the writer assumes valid names and finite numbers.
    pub fn write_lp(&self, w: &mut dyn Write) -> io::Result<()> {
        writeln!(w, "\\ Problem: {}", self.name)?;
        writeln!(
            w,
            "\\ Written by rl2 {} (CPLEX LP format with quadratic rows)",
            crate::VERSION
        )?;
        writeln!(w, "Minimize")?;
        let obj: Vec<(VarId, f64)> = (0..self.vars().len())
            .map(VarId)
            .filter(|&k| self.var(k).obj != 0.0)
            .map(|k| (k, self.var(k).obj))
            .collect();
        write!(w, " obj:")?;
        if obj.is_empty() && !self.vars().is_empty() {
            write!(w, " 0 {}", self.vars()[0].name)?;
        }
        self.write_terms(w, &obj)?;
        writeln!(w)?;
        writeln!(w, "Subject To")?;
        for r in self.rows() {
            write!(w, " {}:", r.name)?;
            if r.terms.is_empty() && !self.vars().is_empty() {
                write!(w, " 0 {}", self.vars()[0].name)?;
            }
            self.write_terms(w, &r.terms)?;
            writeln!(w, " {} {}", r.sense.symbol(), num(r.rhs))?;
        }
        for q in self.quad_rows() {
            write!(w, " {}:", q.name)?;
            self.write_terms(w, &q.linear)?;
            if !q.quad.is_empty() {
                write!(w, "{} [", if q.linear.is_empty() { "" } else { " +" })?;
                for (n, &(i, j, h)) in q.quad.iter().enumerate() {
                    let sign = if h < 0.0 {
                        " -"
                    } else if n > 0 {
                        " +"
                    } else {
                        ""
                    };
                    let mag = h.abs();
                    let coef = if mag == 1.0 {
                        String::new()
                    } else {
                        format!(" {}", num(mag))
                    };
                    let (a, b) = (&self.var(i).name, &self.var(j).name);
                    if i == j {
                        write!(w, "{sign}{coef} {a} ^2")?;
                    } else {
                        write!(w, "{sign}{coef} {a} * {b}")?;
                    }
                }
                write!(w, " ]")?;
            }
            writeln!(w, " <= {}", num(q.rhs))?;
        }
        writeln!(w, "Bounds")?;
        for v in self.vars() {
            let (lb, ub) = (v.lb, v.ub);
            if v.kind == VarType::Binary && lb == 0.0 && ub == 1.0 {
                continue;
            }
            let n = &v.name;
            match (lb.is_finite(), ub.is_finite()) {
                _ if lb == ub => writeln!(w, " {n} = {}", num(lb))?,
                (false, false) => writeln!(w, " {n} free")?,
                (true, false) => writeln!(w, " {n} >= {}", num(lb))?,
                _ => writeln!(w, " {} <= {n} <= {}", num(lb), num(ub))?,
            }
        }
        let binaries: Vec<&str> = self
            .vars()
            .iter()
            .filter(|v| v.kind == VarType::Binary)
            .map(|v| v.name.as_str())
            .collect();
        if !binaries.is_empty() {
            writeln!(w, "Binaries")?;
            for chunk in binaries.chunks(TERMS_PER_LINE) {
                writeln!(w, " {}", chunk.join(" "))?;
            }
        }
        writeln!(w, "End")
    }

    /// ` + a x - b y ...`, wrapped so that each continuation line starts with a sign
    /// (never with a name that a reader could take for a section keyword).
    fn write_terms(&self, w: &mut dyn Write, terms: &[(VarId, f64)]) -> io::Result<()> {
        for (n, &(k, a)) in terms.iter().enumerate() {
            if n > 0 && n % TERMS_PER_LINE == 0 {
                write!(w, "\n  ")?;
            }
            let sign = if a < 0.0 { '-' } else { '+' };
            write!(w, " {sign} {} {}", num(a.abs()), self.var(k).name)?;
        }
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::super::model::{Sense, VarInfo};
    use super::*;

    pub(crate) fn small() -> Problem {
        let mut p = Problem::new("small");
        let i = VarInfo::default;
        let pv = p
            .add_var(
                "pf".into(),
                f64::NEG_INFINITY,
                f64::INFINITY,
                VarType::Continuous,
                1.0,
                i(),
            )
            .unwrap();
        let q = p
            .add_var(
                "qf".into(),
                f64::NEG_INFINITY,
                0.5,
                VarType::Continuous,
                0.0,
                i(),
            )
            .unwrap();
        let l = p
            .add_var(
                "l".into(),
                0.0,
                f64::INFINITY,
                VarType::Continuous,
                0.01,
                i(),
            )
            .unwrap();
        let v = p
            .add_var("v".into(), 1.0, 1.0, VarType::Continuous, 0.0, i())
            .unwrap();
        let u = p
            .add_var("u".into(), 0.0, 1.0, VarType::Binary, 0.1, i())
            .unwrap();
        p.add_row("need".into(), vec![(pv, 1.0), (u, -0.25)], Sense::Ge, 0.5);
        p.add_row("qfix".into(), vec![(q, 1.0)], Sense::Eq, -0.3);
        p.add_quad_row(
            "cone".into(),
            vec![],
            vec![(pv, pv, 1.0), (q, q, 1.0), (l, v, -1.0)],
            0.0,
        );
        p.add_quad_row("cap".into(), vec![(l, 0.5)], vec![(pv, pv, 2.0)], 4.0);
        p
    }

    #[test]
    fn lp_text_avoids_the_reader_pitfalls() {
        let p = small();
        p.validate().unwrap();
        let mut out = Vec::new();
        p.write_lp(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(
            text.contains(" cone: [ pf ^2 + qf ^2 - l * v ] <= 0\n"),
            "{text}"
        );
        assert!(
            text.contains(" cap: + 0.5 l + [ 2 pf ^2 ] <= 4\n"),
            "{text}"
        );
        assert!(text.contains(" need: + 1 pf - 0.25 u >= 0.5\n"));
        assert!(text.contains(" qfix: + 1 qf = -0.3\n"));
        assert!(text.contains(" pf free\n") && text.contains(" -inf <= qf <= 0.5\n"));
        assert!(text.contains(" v = 1\n") && text.contains(" l >= 0\n"));
        assert!(text.contains("Binaries\n u\n") && text.ends_with("End\n"));
        assert!(!text.contains("^ ") && !text.contains("- ["), "{text}");
    }

    #[test]
    fn numbers_round_trip_and_have_no_negative_zero() {
        for x in [0.1, 1.0 / 3.0, 3e-7, 123456.789, -2.5e-12] {
            assert_eq!(num(x).parse::<f64>().unwrap(), x);
        }
        assert_eq!(num(-0.0), "0");
        assert_eq!(num(f64::NEG_INFINITY), "-inf");
    }
}
