//! The paper's figures as charts: training curves over seeds (Figs. 4–5) and the
//! penalty functions of each round (Fig. 3).

use super::stats::{band, moving_average};
use super::svg::{Chart, Series, PALETTE};

/// A training-curve panel (x: episode or day number, from 1): for each design, the per-episode values of every seed;
/// the line is the mean over seeds and the band spans min to max over seeds, after a
/// centred moving average of `smooth` episodes on each seed's curve.
pub fn training_chart(
    title: &str,
    x_label: &str,
    y_label: &str,
    designs: &[(String, Vec<Vec<f64>>)],
    smooth: usize,
) -> Chart {
    let series = designs
        .iter()
        .enumerate()
        .map(|(k, (name, seeds))| {
            let smoothed: Vec<Vec<f64>> = seeds.iter().map(|s| moving_average(s, smooth)).collect();
            let b = band(&smoothed);
            Series {
                name: format!("{name} ({} seeds)", seeds.len()),
                // Episodes are numbered from 1 in logs and in the paper's axes.
                points: b.iter().map(|p| ((p.index + 1) as f64, p.mean)).collect(),
                band: b
                    .iter()
                    .map(|p| ((p.index + 1) as f64, p.min, p.max))
                    .collect(),
                color: PALETTE[k % PALETTE.len()].to_string(),
                dashed: false,
            }
        })
        .collect();
    Chart {
        title: title.to_string(),
        x_label: x_label.to_string(),
        y_label: y_label.to_string(),
        series,
        ..Default::default()
    }
}

/// One round's penalty sampled over its input.
#[derive(Clone, Debug)]
pub struct PenaltyCurve {
    /// E.g. "round 2 (bad)".
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// Penalty functions of every round over their input, one colour per round, with the
/// allowed region shaded (`allowed` = (lo, hi, caption)) or a limit marked.
pub fn penalty_evolution_chart(
    title: &str,
    x_label: &str,
    y_label: &str,
    curves: &[PenaltyCurve],
    allowed: Option<(f64, f64, String)>,
    limit_marker: Option<(f64, String)>,
) -> Chart {
    Chart {
        title: title.to_string(),
        x_label: x_label.to_string(),
        y_label: y_label.to_string(),
        series: curves
            .iter()
            .enumerate()
            .map(|(k, c)| Series {
                name: c.label.clone(),
                points: c
                    .points
                    .iter()
                    .copied()
                    .filter(|(_, y)| y.is_finite())
                    .collect(),
                band: Vec::new(),
                color: PALETTE[k % PALETTE.len()].to_string(),
                dashed: false,
            })
            .collect(),
        x_shade: allowed,
        x_marker: limit_marker,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn training_chart_mean_and_band_over_seeds() {
        let c = training_chart(
            "cost",
            "episode",
            "cost (k)",
            &[("Fin.".into(), vec![vec![1.0, 2.0], vec![3.0, 4.0]])],
            1,
        );
        let s = &c.series[0];
        assert_eq!(s.points, vec![(1.0, 2.0), (2.0, 3.0)]);
        assert_eq!(s.band, vec![(1.0, 1.0, 3.0), (2.0, 2.0, 4.0)]);
        assert!(s.name.contains("2 seeds"));
    }

    #[test]
    fn penalty_chart_drops_non_finite_points() {
        let c = penalty_evolution_chart(
            "V",
            "V (pu)",
            "penalty",
            &[PenaltyCurve {
                label: "round 1 (bad)".into(),
                points: vec![(0.9, f64::NAN), (1.0, 0.0)],
            }],
            Some((0.95, 1.05, "allowed band".into())),
            None,
        );
        assert_eq!(c.series[0].points, vec![(1.0, 0.0)]);
    }
}
