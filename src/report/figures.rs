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

/// One policy's day for the dispatch figure: per step (x = hour of the day at the step's
/// start), per device in scenario order.
#[derive(Clone, Debug, Default)]
pub struct DispatchDay {
    pub name: String,
    pub hour: Vec<f64>,
    pub dg_p_mw: Vec<Vec<f64>>,
    pub bess_p_mw: Vec<Vec<f64>>,
    pub soc_frac: Vec<Vec<f64>>,
    pub min_vm_pu: Vec<f64>,
}

/// The dispatch figure: the buy price, then each DG's P, each battery's P and SOC and
/// the feeder's minimum voltage, one colour per policy, device k > 1 dashed.
pub fn dispatch_charts(
    title: &str,
    price_per_kwh: &[(f64, f64)],
    days: &[DispatchDay],
    v_band: (f64, f64),
) -> Vec<Chart> {
    let color = |k: usize| PALETTE[k % PALETTE.len()].to_string();
    let per_device = |y_label: &str, pick: &dyn Fn(&DispatchDay) -> &Vec<Vec<f64>>| {
        let mut series = Vec::new();
        for (k, d) in days.iter().enumerate() {
            for (j, values) in pick(d).iter().enumerate() {
                series.push(Series {
                    name: format!("{} #{}", d.name, j + 1),
                    points: d.hour.iter().copied().zip(values.iter().copied()).collect(),
                    color: color(k),
                    dashed: j > 0,
                    ..Default::default()
                });
            }
        }
        Chart {
            title: String::new(),
            x_label: "hour of the day".into(),
            y_label: y_label.into(),
            series,
            ..Default::default()
        }
    };
    let price = Chart {
        title: title.to_string(),
        x_label: "hour of the day".into(),
        y_label: "buy price (per kWh)".into(),
        series: vec![Series {
            name: "buy price".into(),
            points: price_per_kwh.to_vec(),
            color: PALETTE[6].to_string(),
            ..Default::default()
        }],
        ..Default::default()
    };
    let mut voltage = Chart {
        title: String::new(),
        x_label: "hour of the day".into(),
        y_label: "min voltage (pu)".into(),
        series: days
            .iter()
            .enumerate()
            .map(|(k, d)| Series {
                name: d.name.clone(),
                points: d
                    .hour
                    .iter()
                    .copied()
                    .zip(d.min_vm_pu.iter().copied())
                    .collect(),
                color: color(k),
                ..Default::default()
            })
            .collect(),
        ..Default::default()
    };
    voltage.series.push(Series {
        name: format!("V_min {:.2} pu", v_band.0),
        points: vec![(0.0, v_band.0), (24.0, v_band.0)],
        color: PALETTE[6].to_string(),
        dashed: true,
        ..Default::default()
    });
    vec![
        price,
        per_device("DG P (MW)", &|d| &d.dg_p_mw),
        per_device("battery P (MW, + = discharge)", &|d| &d.bess_p_mw),
        per_device("battery SOC", &|d| &d.soc_frac),
        voltage,
    ]
}

/// One design's evaluations: per seed, `(episode, value)` points.
pub type SeedEvaluations = (String, Vec<Vec<(f64, f64)>>);

/// The deterministic policy's test-day figure at the evaluation episodes: per design the
/// mean over seeds (band min to max) of `(episode, value)` points taken at the same
/// episodes by every seed, with horizontal reference lines (`(caption, value)`: the
/// MISOCP optimum, the rule policy).
pub fn evaluation_chart(
    title: &str,
    y_label: &str,
    designs: &[SeedEvaluations],
    references: &[(String, f64)],
) -> Chart {
    let mut series: Vec<Series> = designs
        .iter()
        .enumerate()
        .map(|(k, (name, seeds))| {
            let n = seeds.iter().map(Vec::len).min().unwrap_or(0);
            let values: Vec<Vec<f64>> = seeds
                .iter()
                .map(|s| s[..n].iter().map(|p| p.1).collect())
                .collect();
            let b = band(&values);
            let x = |i: usize| seeds.first().map_or(i as f64, |s| s[i].0);
            Series {
                name: format!("{name} ({} seeds)", seeds.len()),
                points: b.iter().map(|p| (x(p.index), p.mean)).collect(),
                band: b.iter().map(|p| (x(p.index), p.min, p.max)).collect(),
                color: PALETTE[k % PALETTE.len()].to_string(),
                dashed: false,
            }
        })
        .collect();
    let x_max = series
        .iter()
        .flat_map(|s| s.points.last().map(|p| p.0))
        .fold(1.0, f64::max);
    for (k, (caption, value)) in references.iter().enumerate() {
        series.push(Series {
            name: caption.clone(),
            points: vec![(0.0, *value), (x_max, *value)],
            color: PALETTE[(6 + k) % PALETTE.len()].to_string(),
            dashed: true,
            ..Default::default()
        });
    }
    Chart {
        title: title.to_string(),
        x_label: "episode".into(),
        y_label: y_label.into(),
        series,
        ..Default::default()
    }
}
