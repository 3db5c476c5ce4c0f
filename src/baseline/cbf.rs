//! CBF (Conic Benchmark Format, version 3) writer, for MOSEK. SCIP's wheel cannot read
//! CBF (its reader lives in SCIP-SDP), so this format is checked for syntax only.
//!
//! CBF states every constraint as `A x + b ∈ K`. Linear rows become `L=`, `L-`, `L+`
//! rows (`a·x − rhs`); bounds become rows too (variables are declared free); binaries go
//! to `INT` with their [0, 1] bounds as rows. Quadratic rows must be one of the two cone
//! shapes the DistFlow model writes, recognised from their terms:
//!
//! - rotated: `Σ x_k² − c·a·b ≤ 0` → `(c/2·a, b, x_1, …) ∈ QR`, since CBF's `QR` is
//!   `2·y_1·y_2 ≥ Σ y_k²` with `y_1, y_2 ≥ 0` (mind the 2);
//! - ball: `Σ x_k² ≤ r²` → `(r, x_1, …) ∈ Q`.

use std::io::{self, Write};

use super::lp::num;
use super::model::{Problem, QuadRow, Sense, VarId, VarType};
use super::BaselineError;

/// One conic row: its affine entries `(Σ a x) + b`.
struct Row {
    terms: Vec<(VarId, f64)>,
    b: f64,
}

/// The cone of a quadratic row, or why it is not one CBF can say.
fn cone_rows(q: &QuadRow) -> Result<(&'static str, Vec<Row>), String> {
    if !q.linear.is_empty() {
        return Err("has a linear part".into());
    }
    let squares: Vec<VarId> = q
        .quad
        .iter()
        .filter(|t| t.0 == t.1 && t.2 == 1.0)
        .map(|t| t.0)
        .collect();
    let others: Vec<_> = q
        .quad
        .iter()
        .filter(|t| !(t.0 == t.1 && t.2 == 1.0))
        .collect();
    let scalar = |terms: Vec<(VarId, f64)>, b: f64| Row { terms, b };
    match others.as_slice() {
        [] if q.rhs >= 0.0 => {
            let mut rows = vec![scalar(vec![], q.rhs.sqrt())];
            rows.extend(squares.iter().map(|&x| scalar(vec![(x, 1.0)], 0.0)));
            Ok(("Q", rows))
        }
        [&(a, b, c)] if a != b && c < 0.0 && q.rhs == 0.0 => {
            let mut rows = vec![
                scalar(vec![(a, -c / 2.0)], 0.0),
                scalar(vec![(b, 1.0)], 0.0),
            ];
            rows.extend(squares.iter().map(|&x| scalar(vec![(x, 1.0)], 0.0)));
            Ok(("QR", rows))
        }
        _ => Err("is not of the form Σx² ≤ r² or Σx² ≤ c·a·b".into()),
    }
}

impl Problem {
    /// Writes the model in CBF 3. Fails on a quadratic row that is not a cone.
    pub fn write_cbf(&self, w: &mut dyn Write) -> Result<(), BaselineError> {
        let mut chunks: Vec<(&'static str, Vec<Row>)> = Vec::new();
        let push_scalar =
            |chunks: &mut Vec<(&'static str, Vec<Row>)>, domain: &'static str, row: Row| {
                match chunks.last_mut() {
                    Some((d, rows)) if *d == domain => rows.push(row),
                    _ => chunks.push((domain, vec![row])),
                }
            };
        for r in self.rows() {
            let domain = match r.sense {
                Sense::Eq => "L=",
                Sense::Le => "L-",
                Sense::Ge => "L+",
            };
            push_scalar(
                &mut chunks,
                domain,
                Row {
                    terms: r.terms.clone(),
                    b: -r.rhs,
                },
            );
        }
        for (k, v) in self.vars().iter().enumerate() {
            let x = vec![(VarId(k), 1.0)];
            if v.lb == v.ub {
                push_scalar(&mut chunks, "L=", Row { terms: x, b: -v.lb });
                continue;
            }
            if v.lb.is_finite() {
                push_scalar(
                    &mut chunks,
                    "L+",
                    Row {
                        terms: x.clone(),
                        b: -v.lb,
                    },
                );
            }
            if v.ub.is_finite() {
                push_scalar(&mut chunks, "L-", Row { terms: x, b: -v.ub });
            }
        }
        for q in self.quad_rows() {
            let (domain, rows) = cone_rows(q).map_err(|why| {
                BaselineError::InvalidModel(format!(
                    "quadratic row `{}` {why}: CBF cannot express it",
                    q.name
                ))
            })?;
            chunks.push((domain, rows));
        }
        self.write_cbf_sections(w, &chunks)
            .map_err(|e| BaselineError::InvalidModel(format!("writing CBF: {e}")))
    }

    fn write_cbf_sections(
        &self,
        w: &mut dyn Write,
        chunks: &[(&'static str, Vec<Row>)],
    ) -> io::Result<()> {
        let n = self.vars().len();
        let m: usize = chunks.iter().map(|(_, r)| r.len()).sum();
        writeln!(
            w,
            "# Problem: {} (written by rl2 {}, CBF 3)",
            self.name,
            crate::VERSION
        )?;
        writeln!(w, "VER\n3\n")?;
        writeln!(w, "OBJSENSE\nMIN\n")?;
        writeln!(w, "VAR\n{n} 1\nF {n}\n")?;
        let ints: Vec<usize> = (0..n)
            .filter(|&k| self.vars()[k].kind == VarType::Binary)
            .collect();
        if !ints.is_empty() {
            writeln!(w, "INT\n{}", ints.len())?;
            for k in &ints {
                writeln!(w, "{k}")?;
            }
            writeln!(w)?;
        }
        writeln!(w, "CON\n{m} {}", chunks.len())?;
        for (domain, rows) in chunks {
            writeln!(w, "{domain} {}", rows.len())?;
        }
        writeln!(w)?;
        let obj: Vec<(usize, f64)> = self
            .vars()
            .iter()
            .enumerate()
            .filter(|(_, v)| v.obj != 0.0)
            .map(|(k, v)| (k, v.obj))
            .collect();
        writeln!(w, "OBJACOORD\n{}", obj.len())?;
        for (k, c) in obj {
            writeln!(w, "{k} {}", num(c))?;
        }
        writeln!(w)?;
        let rows = chunks.iter().flat_map(|(_, r)| r.iter()).enumerate();
        let a: Vec<(usize, usize, f64)> = rows
            .clone()
            .flat_map(|(i, r)| {
                r.terms
                    .iter()
                    .filter(|t| t.1 != 0.0)
                    .map(move |&(k, v)| (i, k.0, v))
            })
            .collect();
        writeln!(w, "ACOORD\n{}", a.len())?;
        for (i, k, v) in a {
            writeln!(w, "{i} {k} {}", num(v))?;
        }
        writeln!(w)?;
        let b: Vec<(usize, f64)> = rows
            .filter(|(_, r)| r.b != 0.0)
            .map(|(i, r)| (i, r.b))
            .collect();
        writeln!(w, "BCOORD\n{}", b.len())?;
        for (i, v) in b {
            writeln!(w, "{i} {}", num(v))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::lp::tests::small;
    use super::*;

    /// The section headers and counts of a CBF file, checked for consistency.
    fn parse(text: &str) -> std::collections::HashMap<String, Vec<String>> {
        let mut sections = std::collections::HashMap::new();
        let mut lines = text.lines().filter(|l| !l.starts_with('#'));
        while let Some(head) = lines.next() {
            if head.trim().is_empty() {
                continue;
            }
            let body: Vec<String> = lines
                .by_ref()
                .take_while(|l| !l.trim().is_empty())
                .map(String::from)
                .collect();
            sections.insert(head.to_string(), body);
        }
        sections
    }

    #[test]
    fn cbf_sections_are_consistent() {
        let mut p = small();
        // `cap` has a linear part: not a cone CBF can say.
        let mut out = Vec::new();
        let e = p.write_cbf(&mut out).unwrap_err().to_string();
        assert!(e.contains("`cap`") && e.contains("linear part"), "{e}");
        p = {
            let mut q = Problem::new("c");
            for v in small().vars() {
                q.add_var(v.name.clone(), v.lb, v.ub, v.kind, v.obj, v.info.clone())
                    .unwrap();
            }
            let id = |n: &str| q.find(n).unwrap();
            let (pf, qf, l, v) = (id("pf"), id("qf"), id("l"), id("v"));
            q.add_row("need".into(), vec![(pf, 1.0)], Sense::Ge, 0.5);
            q.add_quad_row(
                "cone".into(),
                vec![],
                vec![(pf, pf, 1.0), (qf, qf, 1.0), (l, v, -1.0)],
                0.0,
            );
            q.add_quad_row(
                "cap".into(),
                vec![],
                vec![(pf, pf, 1.0), (qf, qf, 1.0)],
                4.0,
            );
            q
        };
        let mut out = Vec::new();
        p.write_cbf(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let s = parse(&text);
        assert_eq!(s["VER"], ["3"]);
        assert_eq!(s["VAR"], ["5 1", "F 5"]);
        assert_eq!(s["INT"], ["1", "4"]);
        let con = &s["CON"];
        let (m, k): (usize, usize) = {
            let mut it = con[0].split(' ').map(|x| x.parse().unwrap());
            (it.next().unwrap(), it.next().unwrap())
        };
        assert_eq!(con.len() - 1, k);
        let sizes: usize = con[1..]
            .iter()
            .map(|l| l.split(' ').nth(1).unwrap().parse::<usize>().unwrap())
            .sum();
        assert_eq!(sizes, m);
        assert_eq!(con[con.len() - 2], "QR 4");
        assert_eq!(con[con.len() - 1], "Q 3");
        for sec in ["OBJACOORD", "ACOORD", "BCOORD"] {
            let n: usize = s[sec][0].parse().unwrap();
            assert_eq!(s[sec].len() - 1, n, "{sec}");
        }
        // The rotated cone's first entry is l/2 (QR is 2·y1·y2 ≥ Σ y²); the ball's radius 2.
        let first_qr = m - 7;
        assert!(
            s["ACOORD"].contains(&format!("{first_qr} 2 0.5")),
            "{:?}",
            s["ACOORD"]
        );
        assert!(
            s["BCOORD"].contains(&format!("{} 2", m - 3)),
            "{:?}",
            s["BCOORD"]
        );
    }
}
