//! Tables and figures of the paper from rl2's results: Table III (Markdown and CSV),
//! training curves in the style of Figs. 4–5 (mean line and a band over seeds) and the
//! evolution of the penalty functions over the rounds (Fig. 3).
//!
//! This module knows nothing of grids or learning: it turns plain numbers into text and
//! SVG. The `reproduce` pipeline that produces the numbers lives in `refine`.

pub mod figures;
pub mod stats;
pub mod svg;
pub mod table;

pub use figures::{
    dispatch_charts, evaluation_chart, penalty_evolution_chart, training_chart, DispatchDay,
    PenaltyCurve, SeedEvaluations,
};
pub use svg::{render, Chart, Series};
pub use table::{csv, markdown, TableRow};
