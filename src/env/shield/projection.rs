//! The nearest point of a polyhedron: min ½‖z − z₀‖² subject to G z ≤ h and
//! lo ≤ z ≤ hi, by Hildreth's dual coordinate ascent (Hildreth 1957; the method of the
//! small QPs in model-predictive control). With an identity Hessian the dual step of
//! row i is closed-form: λ_i ← max(0, λ_i + (g_i·z − h_i)/‖g_i‖²), z ← z₀ − Σ λ_i g_i.
//! The problems here have at most a dozen variables and a few dozen rows, so a few
//! hundred sweeps cost microseconds; no factorisation, no allocation per sweep.
//!
//! When the rows and the box have no common point the duals grow without bound; the
//! sweeps stop at their limit and the point returned is clamped into the box, which the
//! caller then checks with the full power flow anyway.

/// One linear constraint g·z ≤ h.
#[derive(Clone, Debug, PartialEq)]
pub struct HalfSpace {
    pub g: Vec<f64>,
    pub h: f64,
}

/// Sweeps before giving up on convergence.
const MAX_SWEEPS: usize = 500;
/// Largest dual change of a sweep at which the point counts as converged.
const TOLERANCE: f64 = 1e-13;

/// The point of {G z ≤ h, lo ≤ z ≤ hi} nearest to `z0` (see the module doc); `z0`,
/// `lo` and `hi` have one entry per variable, `lo ≤ hi`.
pub fn nearest_point(z0: &[f64], rows: &[HalfSpace], lo: &[f64], hi: &[f64]) -> Vec<f64> {
    let n = z0.len();
    // The box as 2n further rows, kept implicit: row n_rows + 2k is z_k ≤ hi_k,
    // n_rows + 2k + 1 is −z_k ≤ −lo_k.
    let norms: Vec<f64> = rows
        .iter()
        .map(|r| r.g.iter().map(|x| x * x).sum())
        .collect();
    let mut lambda = vec![0.0; rows.len() + 2 * n];
    let mut z = z0.to_vec();
    for _ in 0..MAX_SWEEPS {
        let mut change = 0.0f64;
        for (i, row) in rows.iter().enumerate() {
            if norms[i] <= 0.0 {
                continue;
            }
            let r = dot(&row.g, &z) - row.h;
            let new = (lambda[i] + r / norms[i]).max(0.0);
            let d = new - lambda[i];
            if d != 0.0 {
                for (zk, gk) in z.iter_mut().zip(&row.g) {
                    *zk -= d * gk;
                }
                lambda[i] = new;
                change = change.max(d.abs());
            }
        }
        for k in 0..n {
            let up = rows.len() + 2 * k;
            let new = (lambda[up] + (z[k] - hi[k])).max(0.0);
            let d = new - lambda[up];
            z[k] -= d;
            lambda[up] = new;
            let down = up + 1;
            let new = (lambda[down] + (lo[k] - z[k])).max(0.0);
            let d2 = new - lambda[down];
            z[k] += d2;
            lambda[down] = new;
            change = change.max(d.abs()).max(d2.abs());
        }
        if change <= TOLERANCE {
            break;
        }
    }
    for k in 0..n {
        z[k] = super::super::devices::clamp(z[k], lo[k], hi[k]);
    }
    z
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projects_onto_a_half_plane_and_a_box() {
        // Nearest point of {x + y ≥ 2} to the origin is (1, 1).
        let rows = [HalfSpace {
            g: vec![-1.0, -1.0],
            h: -2.0,
        }];
        let z = nearest_point(&[0.0, 0.0], &rows, &[-5.0, -5.0], &[5.0, 5.0]);
        assert!(
            (z[0] - 1.0).abs() < 1e-9 && (z[1] - 1.0).abs() < 1e-9,
            "{z:?}"
        );
        // With y ≤ 0.5 the constraint needs x ≥ 1.5: the corner (1.5, 0.5).
        let z = nearest_point(&[0.0, 0.0], &rows, &[-5.0, -5.0], &[5.0, 0.5]);
        assert!(
            (z[0] - 1.5).abs() < 1e-9 && (z[1] - 0.5).abs() < 1e-9,
            "{z:?}"
        );
        // An inactive row leaves the point where it is.
        let z = nearest_point(&[3.0, 0.0], &rows, &[-5.0, -5.0], &[5.0, 5.0]);
        assert_eq!(z, vec![3.0, 0.0]);
    }

    #[test]
    fn matches_brute_force_on_two_rows() {
        // min (x−0.2)² + (y+0.1)² s.t. 2x − y ≥ 1, x + 3y ≤ 1, box [−1, 1]².
        let rows = [
            HalfSpace {
                g: vec![-2.0, 1.0],
                h: -1.0,
            },
            HalfSpace {
                g: vec![1.0, 3.0],
                h: 1.0,
            },
        ];
        let z0 = [0.2, -0.1];
        let z = nearest_point(&z0, &rows, &[-1.0, -1.0], &[1.0, 1.0]);
        let dist = |p: &[f64]| (p[0] - z0[0]).powi(2) + (p[1] - z0[1]).powi(2);
        let mut best = f64::INFINITY;
        for i in 0..=400 {
            for j in 0..=400 {
                let p = [-1.0 + i as f64 / 200.0, -1.0 + j as f64 / 200.0];
                if 2.0 * p[0] - p[1] >= 1.0 && p[0] + 3.0 * p[1] <= 1.0 {
                    best = best.min(dist(&p));
                }
            }
        }
        assert!(2.0 * z[0] - z[1] >= 1.0 - 1e-9 && z[0] + 3.0 * z[1] <= 1.0 + 1e-9);
        assert!(dist(&z) <= best + 1e-9, "{} vs grid {best}", dist(&z));
    }

    #[test]
    fn an_empty_set_returns_a_point_of_the_box() {
        // x ≥ 2 inside the box [−1, 1]: no feasible point; the answer stays in the box.
        let rows = [HalfSpace {
            g: vec![-1.0],
            h: -2.0,
        }];
        let z = nearest_point(&[0.0], &rows, &[-1.0], &[1.0]);
        assert!(z[0] <= 1.0 && z[0] >= -1.0);
        assert!((z[0] - 1.0).abs() < 1e-9, "{z:?}");
    }
}
