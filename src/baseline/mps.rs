//! Free MPS writer with `QCMATRIX` sections (read by SCIP, Gurobi, CPLEX, MOSEK).
//!
//! A quadratic row `Σ a x + Σ h_ij x_i x_j ≤ b` is written as its linear part in
//! `COLUMNS` and the full symmetric matrix `H` of `xᵀ H x` in `QCMATRIX <row>`: a square
//! `h x_i²` is one entry `i i h`, a product `h x_i x_j` two entries `i j h/2` and
//! `j i h/2` (so `−l·v` becomes `l v −0.5` and `v l −0.5`). Binaries are bracketed by
//! `MARKER INTORG/INTEND` and given `BV` bounds; every other bound is explicit
//! (`FR`, `MI`, `FX`, `LO`, `UP`) because the MPS default is `[0, +inf)`.

use std::collections::BTreeMap;
use std::io::{self, Write};

use super::lp::num;
use super::model::{Problem, VarId, VarType};

const OBJ_ROW: &str = "obj";

impl Problem {
    /// Writes the model in free MPS. Call [`Problem::validate`] first.
    pub fn write_mps(&self, w: &mut dyn Write) -> io::Result<()> {
        writeln!(w, "* Problem: {}", self.name)?;
        writeln!(
            w,
            "* Written by rl2 {} (free MPS with QCMATRIX)",
            crate::VERSION
        )?;
        writeln!(w, "NAME {}", self.name)?;
        writeln!(w, "ROWS")?;
        writeln!(w, " N {OBJ_ROW}")?;
        for r in self.rows() {
            let t = match r.sense {
                super::model::Sense::Le => 'L',
                super::model::Sense::Ge => 'G',
                super::model::Sense::Eq => 'E',
            };
            writeln!(w, " {t} {}", r.name)?;
        }
        for q in self.quad_rows() {
            writeln!(w, " L {}", q.name)?;
        }

        // Column-wise entries: (row name, coefficient) per variable, in row order.
        let mut columns: Vec<Vec<(&str, f64)>> = vec![Vec::new(); self.vars().len()];
        for (k, v) in self.vars().iter().enumerate() {
            if v.obj != 0.0 {
                columns[k].push((OBJ_ROW, v.obj));
            }
        }
        let linear = self.rows().iter().map(|r| (&r.name, &r.terms));
        let quad_linear = self.quad_rows().iter().map(|q| (&q.name, &q.linear));
        for (name, terms) in linear.chain(quad_linear) {
            for &(k, a) in merge(terms).iter() {
                columns[k.0].push((name.as_str(), a));
            }
        }
        writeln!(w, "COLUMNS")?;
        let mut in_int = false;
        for (k, v) in self.vars().iter().enumerate() {
            let binary = v.kind == VarType::Binary;
            if binary != in_int {
                let marker = if binary { "INTORG" } else { "INTEND" };
                writeln!(w, "    MARKER 'MARKER' '{marker}'")?;
                in_int = binary;
            }
            if columns[k].is_empty() {
                // A variable that appears only in quadratic terms must still be declared.
                writeln!(w, "    {} {OBJ_ROW} 0", v.name)?;
            }
            for (row, a) in &columns[k] {
                writeln!(w, "    {} {row} {}", v.name, num(*a))?;
            }
        }
        if in_int {
            writeln!(w, "    MARKER 'MARKER' 'INTEND'")?;
        }

        writeln!(w, "RHS")?;
        let rhs = self.rows().iter().map(|r| (&r.name, r.rhs));
        for (name, b) in rhs.chain(self.quad_rows().iter().map(|q| (&q.name, q.rhs))) {
            if b != 0.0 {
                writeln!(w, "    RHS {name} {}", num(b))?;
            }
        }

        writeln!(w, "BOUNDS")?;
        for v in self.vars() {
            let (n, lb, ub) = (&v.name, v.lb, v.ub);
            if v.kind == VarType::Binary && lb == 0.0 && ub == 1.0 {
                writeln!(w, " BV BND {n}")?;
            } else if lb == ub {
                writeln!(w, " FX BND {n} {}", num(lb))?;
            } else if !lb.is_finite() && !ub.is_finite() {
                writeln!(w, " FR BND {n}")?;
            } else {
                if !lb.is_finite() {
                    writeln!(w, " MI BND {n}")?;
                } else {
                    writeln!(w, " LO BND {n} {}", num(lb))?;
                }
                if ub.is_finite() {
                    writeln!(w, " UP BND {n} {}", num(ub))?;
                }
            }
        }

        for q in self.quad_rows() {
            if q.quad.is_empty() {
                continue;
            }
            writeln!(w, "QCMATRIX {}", q.name)?;
            for ((i, j), h) in symmetric(&q.quad) {
                writeln!(
                    w,
                    "    {} {} {}",
                    self.var(i).name,
                    self.var(j).name,
                    num(h)
                )?;
            }
        }
        writeln!(w, "ENDATA")
    }
}

/// Sums repeated variables of a linear term list (MPS allows one entry per row and column).
fn merge(terms: &[(VarId, f64)]) -> Vec<(VarId, f64)> {
    let mut m: BTreeMap<VarId, f64> = BTreeMap::new();
    for &(k, a) in terms {
        *m.entry(k).or_insert(0.0) += a;
    }
    m.into_iter().filter(|&(_, a)| a != 0.0).collect()
}

/// The full symmetric matrix H with xᵀHx = Σ h_ij x_i x_j, entries summed and sorted.
pub(crate) fn symmetric(quad: &[(VarId, VarId, f64)]) -> Vec<((VarId, VarId), f64)> {
    let mut m: BTreeMap<(VarId, VarId), f64> = BTreeMap::new();
    for &(i, j, h) in quad {
        if i == j {
            *m.entry((i, i)).or_insert(0.0) += h;
        } else {
            *m.entry((i, j)).or_insert(0.0) += h / 2.0;
            *m.entry((j, i)).or_insert(0.0) += h / 2.0;
        }
    }
    m.into_iter().filter(|&(_, h)| h != 0.0).collect()
}

#[cfg(test)]
mod tests {
    use super::super::lp::tests::small;

    #[test]
    fn mps_has_symmetric_qcmatrix_and_explicit_bounds() {
        let p = small();
        let mut out = Vec::new();
        p.write_mps(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let cone = text.split("QCMATRIX cone\n").nth(1).unwrap();
        let cone: Vec<&str> = cone.lines().take_while(|l| l.starts_with("    ")).collect();
        assert_eq!(
            cone,
            ["    pf pf 1", "    qf qf 1", "    l v -0.5", "    v l -0.5"]
        );
        assert!(text.contains("QCMATRIX cap\n    pf pf 2\n"));
        assert!(
            text.contains(" L cone\n") && text.contains(" G need\n") && text.contains(" E qfix\n")
        );
        assert!(text.contains(" FR BND pf\n") && text.contains(" MI BND qf\n UP BND qf 0.5\n"));
        assert!(text.contains(" FX BND v 1\n") && text.contains(" BV BND u\n"));
        assert!(text.contains("    MARKER 'MARKER' 'INTORG'\n    u obj 0.1\n    u need -0.25\n    MARKER 'MARKER' 'INTEND'\n"));
        // v appears only in a quadratic term: still declared in COLUMNS.
        assert!(text.contains("    v obj 0\n"));
        assert!(text.contains("    RHS cap 4\n") && text.ends_with("ENDATA\n"));
        assert!(text.lines().all(|l| l.len() <= 1024));
    }
}
