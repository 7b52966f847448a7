//! `study sweep`: the base run re-solved over a grid of solve settings
//! (muscle strength scale, smoothing cutoff per kick frequency, water
//! density: their cartesian product), the batch study a researcher runs to
//! see how much a result leans on a setting. Its summary is a table and a
//! line plot of one figure against the first varied setting.

use super::{BaseRun, Evaluation, Plan, Study, StudyError, Task, seed_for};
use crate::model::chain::Smoothing;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// The settings a sweep can vary, in grid order (the first is outermost
/// and the plot's x axis when it varies).
pub const AXES: [&str; 3] = ["strength_scale", "cutoff_per_kick", "rho_kg_m3"];

/// Largest grid: a typo like `--rho 1,1000` × … must not plan millions.
const MAX_GRID: usize = 100_000;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SweepSettings {
    /// Multipliers of the muscle strengths (empty: the base's).
    pub strength_scale: Vec<f64>,
    /// Smoothing cutoffs in multiples of the kick frequency (empty: the
    /// base's smoothing).
    pub cutoff_per_kick: Vec<f64>,
    /// Water densities, kg/m³ (empty: the base's).
    pub rho_kg_m3: Vec<f64>,
    /// The figure of the summary's plot (any of [`super::figures_of`]).
    pub figure: String,
}

impl Default for SweepSettings {
    fn default() -> Self {
        Self {
            strength_scale: Vec::new(),
            cutoff_per_kick: Vec::new(),
            rho_kg_m3: Vec::new(),
            figure: "mean_thrust_n".into(),
        }
    }
}

impl SweepSettings {
    fn axis(&self, name: &str) -> &[f64] {
        match name {
            "strength_scale" => &self.strength_scale,
            "cutoff_per_kick" => &self.cutoff_per_kick,
            _ => &self.rho_kg_m3,
        }
    }

    /// The grid's points: each a setting → value map, first axis outermost.
    pub fn grid(&self) -> Vec<BTreeMap<String, f64>> {
        let mut out = vec![BTreeMap::new()];
        for name in AXES {
            let vals = self.axis(name);
            if vals.is_empty() {
                continue;
            }
            out = out
                .into_iter()
                .flat_map(|p| {
                    vals.iter().map(move |&v| {
                        let mut q = p.clone();
                        q.insert(name.to_string(), v);
                        q
                    })
                })
                .collect();
        }
        out
    }

    /// The plot's x axis: the first setting with more than one value, else
    /// the first given.
    pub fn x_axis(&self) -> Option<&'static str> {
        AXES.into_iter()
            .find(|a| self.axis(a).len() > 1)
            .or_else(|| AXES.into_iter().find(|a| !self.axis(a).is_empty()))
    }

    fn check(&self) -> Result<(), StudyError> {
        let mut size = 1usize;
        for name in AXES {
            let vals = self.axis(name);
            if let Some(v) = vals.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
                return Err(StudyError::Settings(format!(
                    "sweep: {name} must be positive, got {v}"
                )));
            }
            size = size.saturating_mul(vals.len().max(1));
        }
        if self.x_axis().is_none() {
            return Err(StudyError::Settings(
                "sweep: nothing to vary: give --strength-scale, --cutoff-per-kick and/or --rho (comma-separated values)".into(),
            ));
        }
        if size > MAX_GRID {
            return Err(StudyError::Settings(format!(
                "sweep: the grid has {size} points, more than {MAX_GRID}"
            )));
        }
        Ok(())
    }
}

/// The command line's sweep options (with the common study options).
#[derive(clap::Args, Debug, Clone)]
pub struct SweepArgs {
    /// Muscle strength multipliers, comma-separated (e.g. 0.8,1,1.2).
    #[arg(long, value_delimiter = ',')]
    pub strength_scale: Vec<f64>,
    /// Smoothing cutoffs in multiples of the kick frequency (e.g. 2,3,4).
    #[arg(long, value_delimiter = ',')]
    pub cutoff_per_kick: Vec<f64>,
    /// Water densities, kg/m³ (e.g. 998,1000).
    #[arg(long, value_delimiter = ',')]
    pub rho: Vec<f64>,
    /// The figure the summary plots against the first varied setting.
    #[arg(long, default_value = "mean_thrust_n")]
    pub figure: String,
}

impl SweepArgs {
    pub fn settings(&self) -> SweepSettings {
        SweepSettings {
            strength_scale: self.strength_scale.clone(),
            cutoff_per_kick: self.cutoff_per_kick.clone(),
            rho_kg_m3: self.rho.clone(),
            figure: self.figure.clone(),
        }
    }

    pub fn settings_json(&self) -> serde_json::Value {
        serde_json::to_value(self.settings()).unwrap_or_default()
    }
}

/// The sweep study.
pub struct Sweep {
    pub settings: SweepSettings,
    pub base: Arc<BaseRun>,
    pub seed: u64,
    grid: Vec<BTreeMap<String, f64>>,
}

impl Sweep {
    pub fn new(settings: SweepSettings, base: Arc<BaseRun>, seed: u64) -> Result<Self, StudyError> {
        settings.check()?;
        let (figs, _) = base.figures();
        if !figs.contains_key(&settings.figure) {
            return Err(StudyError::Settings(format!(
                "sweep: the base run has no figure '{}'; it has {}",
                settings.figure,
                figs.keys().cloned().collect::<Vec<_>>().join(", ")
            )));
        }
        let grid = settings.grid();
        Ok(Self {
            settings,
            base,
            seed,
            grid,
        })
    }

    pub fn from_settings(
        settings: serde_json::Value,
        base: Arc<BaseRun>,
        seed: u64,
    ) -> Result<Self, StudyError> {
        let s: SweepSettings = serde_json::from_value(settings)
            .map_err(|e| StudyError::Settings(format!("sweep settings: {e}")))?;
        Self::new(s, base, seed)
    }

    fn task(&self, index: usize) -> Task {
        Task {
            index,
            case: "grid".into(),
            seed: seed_for(self.seed, index),
            inputs: self.grid[index].clone(),
        }
    }
}

impl Study for Sweep {
    fn kind(&self) -> &'static str {
        "sweep"
    }

    fn settings_json(&self) -> serde_json::Value {
        serde_json::to_value(&self.settings).unwrap_or_default()
    }

    fn budget(&self) -> Option<usize> {
        Some(self.grid.len())
    }

    /// One batch: the whole grid (so every shard gets a share of it).
    fn plan(&self, done: &[Evaluation]) -> Plan {
        let have: std::collections::BTreeSet<usize> = done.iter().map(|e| e.index).collect();
        if (0..self.grid.len()).all(|i| have.contains(&i)) {
            Plan::Finished
        } else {
            Plan::Evaluate((0..self.grid.len()).map(|i| self.task(i)).collect())
        }
    }

    fn evaluate(&self, task: &Task) -> Evaluation {
        let mut input = self.base.input.clone();
        let s = &mut input.settings;
        for (k, &v) in &task.inputs {
            match k.as_str() {
                "strength_scale" => s.strength_scale = v,
                "rho_kg_m3" => s.rho_kg_m3 = v,
                "cutoff_per_kick" => {
                    // The kick-relative filter the base uses, else the
                    // default fourth-order one at this cutoff.
                    s.smoothing = match s.smoothing {
                        Smoothing::KickButterworth { .. } => {
                            Smoothing::KickButterworth { cutoff_per_kick: v }
                        }
                        _ => Smoothing::KickButterworth4 { cutoff_per_kick: v },
                    }
                }
                other => return task.failed(format!("sweep: unknown setting '{other}'")),
            }
        }
        task.solve(&input)
    }

    fn summarise(&self, done: &[Evaluation], dir: &Path) -> Result<String, StudyError> {
        let fig = &self.settings.figure;
        let varied: Vec<&str> = AXES
            .into_iter()
            .filter(|a| !self.settings.axis(a).is_empty())
            .collect();
        let (base_figs, base_verdict) = self.base.figures();
        let mut md = format!(
            "# Sweep of {}\n\n{} solves of the base run ({}) over {}.\nBase run: {fig} = {} ({base_verdict}).\n\n",
            varied.join(" × "),
            done.len(),
            self.base.input.source,
            varied
                .iter()
                .map(|a| format!("{a} ∈ {{{}}}", join_nums(self.settings.axis(a))))
                .collect::<Vec<_>>()
                .join(", "),
            base_figs
                .get(fig)
                .map(|v| format!("{v:.6}"))
                .unwrap_or_default()
        );
        md.push_str(&format!(
            "| # | {} | {fig} | verdict |\n",
            varied.join(" | ")
        ));
        md.push_str(&format!("|---|{}---|---|\n", "---|".repeat(varied.len())));
        for e in done {
            let cells: Vec<String> = varied
                .iter()
                .map(|a| e.inputs.get(*a).map(|v| format!("{v}")).unwrap_or_default())
                .collect();
            let value = match (&e.error, e.outputs.get(fig)) {
                (Some(err), _) => format!("failed: {err}"),
                (None, Some(v)) => format!("{v:.6}"),
                (None, None) => "—".into(),
            };
            md.push_str(&format!(
                "| {} | {} | {value} | {} |\n",
                e.index,
                cells.join(" | "),
                e.verdict
            ));
        }
        let lines = self.plot_lines(done);
        if let Some(x) = self.settings.x_axis() {
            for (name, backend) in [("sweep.png", Backend::Png), ("sweep.svg", Backend::Svg)] {
                plot(&dir.join(name), backend, x, fig, &lines)?;
            }
            md.push_str(&format!(
                "\n![{fig} against {x}](sweep.png) (also sweep.svg)\n"
            ));
        }
        let p = dir.join("summary.md");
        crate::files::write_atomic(&p, md.as_bytes())
            .map_err(|e| StudyError::Store(e.to_string()))?;
        Ok(md)
    }
}

fn join_nums(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// One line of the plot: the other settings' values, (x, figure) points.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotLine {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

impl Sweep {
    /// The figure against the x axis, one line per combination of the
    /// other settings, points in grid order; failed solves left out.
    pub fn plot_lines(&self, done: &[Evaluation]) -> Vec<PlotLine> {
        let Some(x) = self.settings.x_axis() else {
            return Vec::new();
        };
        let mut lines: Vec<PlotLine> = Vec::new();
        for e in done {
            let (Some(&xv), Some(&yv)) = (e.inputs.get(x), e.outputs.get(&self.settings.figure))
            else {
                continue;
            };
            let label = e
                .inputs
                .iter()
                .filter(|(k, _)| k.as_str() != x)
                .map(|(k, v)| format!("{k}={v}"))
                .collect::<Vec<_>>()
                .join(", ");
            match lines.iter_mut().find(|l| l.label == label) {
                Some(l) => l.points.push((xv, yv)),
                None => lines.push(PlotLine {
                    label,
                    points: vec![(xv, yv)],
                }),
            }
        }
        lines
    }
}

#[derive(Clone, Copy)]
enum Backend {
    Png,
    Svg,
}

use crate::plot_font::FONT;
const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

fn plot(
    path: &Path,
    backend: Backend,
    x: &str,
    fig: &str,
    lines: &[PlotLine],
) -> Result<(), StudyError> {
    crate::plot_font::register();
    let size = (1600, 1000);
    let r = match backend {
        Backend::Png => {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            draw(&root, x, fig, lines).and_then(|()| root.present().map_err(|e| e.to_string()))
        }
        Backend::Svg => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            draw(&root, x, fig, lines).and_then(|()| root.present().map_err(|e| e.to_string()))
        }
    };
    r.map_err(|e| StudyError::Store(format!("{}: {e}", path.display())))
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    x: &str,
    fig: &str,
    lines: &[PlotLine],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let pts = lines.iter().flat_map(|l| l.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(a, b) in pts {
        (x0, x1, y0, y1) = (x0.min(a), x1.max(a), y0.min(b), y1.max(b));
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |lo: f64, hi: f64| {
        let d = if hi > lo {
            0.05 * (hi - lo)
        } else {
            0.05 * lo.abs().max(1e-9)
        };
        (lo - d, hi + d)
    };
    let ((x0, x1), (y0, y1)) = (pad(x0, x1), pad(y0, y1));
    let mut chart = ChartBuilder::on(root)
        .caption(format!("{fig} against {x}"), (FONT, 40))
        .margin(30)
        .x_label_area_size(80)
        .y_label_area_size(140)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(x)
        .y_desc(fig)
        .label_style((FONT, 26))
        .axis_desc_style((FONT, 30))
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(220, 220, 220))
        .draw()
        .map_err(e)?;
    for (k, l) in lines.iter().enumerate() {
        let c = PALETTE[k % PALETTE.len()];
        let s = chart
            .draw_series(LineSeries::new(l.points.iter().copied(), c.stroke_width(3)))
            .map_err(e)?;
        if !l.label.is_empty() {
            s.label(l.label.clone()).legend(move |(a, b)| {
                PathElement::new(vec![(a, b), (a + 30, b)], c.stroke_width(3))
            });
        }
        chart
            .draw_series(l.points.iter().map(|&p| Circle::new(p, 6, c.filled())))
            .map_err(e)?;
    }
    if lines.iter().any(|l| !l.label.is_empty()) {
        chart
            .configure_series_labels()
            .label_font((FONT, 24))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(e)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_is_the_cartesian_product_first_axis_outermost() {
        let s = SweepSettings {
            strength_scale: vec![0.8, 1.2],
            rho_kg_m3: vec![998.0, 1000.0, 1025.0],
            ..Default::default()
        };
        let g = s.grid();
        assert_eq!(g.len(), 6);
        assert_eq!(g[0]["strength_scale"], 0.8);
        assert_eq!(g[0]["rho_kg_m3"], 998.0);
        assert_eq!(g[2]["rho_kg_m3"], 1025.0);
        assert_eq!(g[3]["strength_scale"], 1.2);
        assert!(!g[0].contains_key("cutoff_per_kick"));
        assert_eq!(s.x_axis(), Some("strength_scale"));
        let one = SweepSettings {
            strength_scale: vec![1.0],
            cutoff_per_kick: vec![2.0, 3.0],
            ..Default::default()
        };
        assert_eq!(one.x_axis(), Some("cutoff_per_kick"));
        assert!(SweepSettings::default().check().is_err());
        let bad = SweepSettings {
            rho_kg_m3: vec![-1.0],
            ..Default::default()
        };
        assert!(bad.check().is_err());
    }
}
