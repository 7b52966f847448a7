//! The optimisation study's summary: the fronts (the surrogate's, the
//! direct search's at the same budget and at its full budget) as CSV and
//! one figure with every evaluation as a dot, the distances between them
//! (hypervolume, IGD), the chosen points (the ends of the surrogate's
//! front and its knee) with their coefficients, and their joint angles
//! against the base's (thesis Figure 7.4 form).

use super::OptimiseStudy;
use super::pareto::{hypervolume_2d, igd, non_dominated};
use super::problem::History;
use crate::study::{Evaluation, StudyError};
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

use crate::plot_font::FONT;
const W: u32 = 1600;
const H: u32 = 1100;

/// The chosen points of a history's front: the best of objective 1, the
/// best of objective 2 and the knee (the front point farthest from the
/// line through the two ends, objectives scaled to the front's range).
/// Indices into the history.
pub fn chosen(h: &History) -> Vec<(&'static str, usize)> {
    let ok: Vec<usize> = (0..h.len()).filter(|&i| h.f[i].is_some()).collect();
    let fs: Vec<Vec<f64>> = ok
        .iter()
        .map(|&i| h.f[i].clone().unwrap_or_default())
        .collect();
    let front: Vec<usize> = non_dominated(&fs).into_iter().map(|k| ok[k]).collect();
    if front.is_empty() {
        return Vec::new();
    }
    let f = |i: usize, k: usize| h.f[i].as_ref().map_or(f64::NAN, |v| v[k]);
    let best = |k: usize| {
        *front
            .iter()
            .min_by(|&&a, &&b| f(a, k).total_cmp(&f(b, k)))
            .unwrap_or(&front[0])
    };
    let (a, b) = (best(0), best(1));
    let (lo0, hi0, lo1, hi1) = (f(a, 0), f(b, 0), f(b, 1), f(a, 1));
    let s = |i: usize| {
        [
            (f(i, 0) - lo0) / (hi0 - lo0).max(1e-300),
            (f(i, 1) - lo1) / (hi1 - lo1).max(1e-300),
        ]
    };
    // Line from a (0, 1) to b (1, 0): distance ∝ x + y − 1 below it.
    let knee = *front
        .iter()
        .max_by(|&&p, &&q| {
            let (sp, sq) = (s(p), s(q));
            (1.0 - sp[0] - sp[1]).total_cmp(&(1.0 - sq[0] - sq[1]))
        })
        .unwrap_or(&a);
    vec![("best_first", a), ("best_second", b), ("knee", knee)]
}

/// Evaluations of an index range, in order: (index, point, objectives).
type Rows = Vec<(usize, Vec<f64>, Option<Vec<f64>>)>;

fn rows(st: &OptimiseStudy, done: &[Evaluation], r: std::ops::Range<usize>) -> Rows {
    let mut v: Vec<&Evaluation> = done.iter().filter(|e| r.contains(&e.index)).collect();
    v.sort_by_key(|e| e.index);
    v.into_iter()
        .filter_map(|e| {
            Some((
                e.index,
                st.problem.point_of(&e.inputs)?,
                st.problem.objectives_of(e),
            ))
        })
        .collect()
}

fn history_of(r: &Rows, n: usize) -> History {
    let mut h = History::default();
    for (_, x, f) in r.iter().take(n) {
        h.push(x.clone(), f.clone());
    }
    h
}

/// Front members (row positions) of the first `n` rows.
fn front_of(r: &Rows, n: usize) -> Vec<usize> {
    let ok: Vec<usize> = (0..r.len().min(n)).filter(|&i| r[i].2.is_some()).collect();
    let fs: Vec<Vec<f64>> = ok
        .iter()
        .map(|&i| r[i].2.clone().unwrap_or_default())
        .collect();
    let mut f: Vec<usize> = non_dominated(&fs).into_iter().map(|k| ok[k]).collect();
    f.sort_by(|&a, &b| {
        r[a].2
            .as_ref()
            .map_or(0.0, |v| v[0])
            .total_cmp(&r[b].2.as_ref().map_or(0.0, |v| v[0]))
    });
    f
}

/// Hypervolume and IGD of fronts against a reference front, all scaled to
/// the reference's ideal–nadir box (reference point 1.1, 1.1).
pub struct Comparison {
    pub hv_reference: f64,
    pub rows: Vec<(String, usize, usize, f64, f64)>,
}

pub fn compare(
    reference: &[Vec<f64>],
    fronts: &[(String, usize, Vec<Vec<f64>>)],
) -> Option<Comparison> {
    if reference.len() < 2 {
        return None;
    }
    let lo: Vec<f64> = (0..2)
        .map(|k| reference.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min))
        .collect();
    let hi: Vec<f64> = (0..2)
        .map(|k| {
            reference
                .iter()
                .map(|p| p[k])
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect();
    let sc = |p: &Vec<f64>| -> Vec<f64> {
        (0..2)
            .map(|k| (p[k] - lo[k]) / (hi[k] - lo[k]).max(1e-300))
            .collect()
    };
    let hv = |f: &[Vec<f64>]| {
        hypervolume_2d(
            &f.iter()
                .map(|p| {
                    let s = sc(p);
                    [s[0], s[1]]
                })
                .collect::<Vec<_>>(),
            [1.1, 1.1],
        )
    };
    let rs: Vec<Vec<f64>> = reference.iter().map(sc).collect();
    Some(Comparison {
        hv_reference: hv(reference),
        rows: fronts
            .iter()
            .map(|(name, budget, f)| {
                let fsc: Vec<Vec<f64>> = f.iter().map(sc).collect();
                (name.clone(), *budget, f.len(), hv(f), igd(&fsc, &rs))
            })
            .collect(),
    })
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> StudyError + '_ {
    move |source| StudyError::Io {
        path: path.to_path_buf(),
        source,
    }
}

pub fn write(st: &OptimiseStudy, done: &[Evaluation], dir: &Path) -> Result<String, StudyError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let p = st.phases();
    let sur = rows(st, done, 0..p.surrogate_end);
    let dir_rows = rows(st, done, p.surrogate_end..p.nsga2_end);
    let obj = &st.problem.objectives;
    let nat = |k: usize, v: f64| obj[k].natural(v);
    let s_front = front_of(&sur, usize::MAX);
    let same = sur.len();
    let d_same = front_of(&dir_rows, same);
    let d_full = front_of(&dir_rows, usize::MAX);
    let pts = |r: &Rows, f: &[usize]| -> Vec<Vec<f64>> {
        f.iter().filter_map(|&i| r[i].2.clone()).collect()
    };

    // Tables.
    let mut csv = String::from("index,case,");
    let _ = writeln!(
        csv,
        "{},{},verdict,error,seconds",
        obj[0].figure, obj[1].figure
    );
    let mut all: Vec<&Evaluation> = done.iter().collect();
    all.sort_by_key(|e| e.index);
    for e in &all {
        let v = |k: usize| {
            e.outputs
                .get(&obj[k].figure)
                .map_or(String::new(), |x| format!("{x}"))
        };
        let err = e
            .error
            .clone()
            .unwrap_or_default()
            .replace([',', '\n'], ";");
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{:.4}",
            e.index,
            e.case,
            v(0),
            v(1),
            e.verdict,
            err,
            e.seconds
        );
    }
    let path = dir.join("evaluations.csv");
    std::fs::write(&path, csv).map_err(io(&path))?;

    let mut fcsv = format!("front,index,{},{}\n", obj[0].figure, obj[1].figure);
    for (name, r, f) in [
        ("surrogate", &sur, &s_front),
        ("nsga2_same_budget", &dir_rows, &d_same),
        ("nsga2_full", &dir_rows, &d_full),
    ] {
        for &i in f.iter() {
            if let Some(v) = &r[i].2 {
                let _ = writeln!(fcsv, "{name},{},{},{}", r[i].0, nat(0, v[0]), nat(1, v[1]));
            }
        }
    }
    let path = dir.join("fronts.csv");
    std::fs::write(&path, fcsv).map_err(io(&path))?;

    // Chosen points of the surrogate's front.
    let h = history_of(&sur, usize::MAX);
    let chosen = chosen(&h);
    let names = st.problem.params.names();
    let mut ccsv = format!("point,index,{},{}", obj[0].figure, obj[1].figure);
    for n in &names {
        let _ = write!(ccsv, ",{n}_deg");
    }
    ccsv.push('\n');
    let (bf, _) = st.problem.base.figures();
    let _ = write!(
        ccsv,
        "base,,{},{}",
        bf.get(&obj[0].figure).copied().unwrap_or(f64::NAN),
        bf.get(&obj[1].figure).copied().unwrap_or(f64::NAN)
    );
    for c in st.problem.params.base.iter().flatten() {
        let _ = write!(ccsv, ",{:.4}", c.to_degrees());
    }
    ccsv.push('\n');
    let label = |n: &str| match n {
        "best_first" => format!(
            "{} {}",
            if obj[0].maximise { "most" } else { "least" },
            obj[0].figure
        ),
        "best_second" => format!(
            "{} {}",
            if obj[1].maximise { "most" } else { "least" },
            obj[1].figure
        ),
        _ => "knee of the front".to_string(),
    };
    for (n, i) in &chosen {
        let f = h.f[*i].clone().unwrap_or_default();
        let _ = write!(ccsv, "{n},{},{},{}", sur[*i].0, nat(0, f[0]), nat(1, f[1]));
        for c in st.problem.params.coefficients(&h.x[*i]).iter().flatten() {
            let _ = write!(ccsv, ",{:.4}", c.to_degrees());
        }
        ccsv.push('\n');
    }
    let path = dir.join("chosen.csv");
    std::fs::write(&path, ccsv).map_err(io(&path))?;

    // Distances against the direct search's full-budget front.
    let cmp = compare(
        &pts(&dir_rows, &d_full),
        &[
            ("surrogate".into(), same, pts(&sur, &s_front)),
            (
                "nsga2 (same budget)".into(),
                same.min(dir_rows.len()),
                pts(&dir_rows, &d_same),
            ),
            (
                "nsga2 (full budget)".into(),
                dir_rows.len(),
                pts(&dir_rows, &d_full),
            ),
        ],
    );

    // Figures.
    let base_pt = (
        bf.get(&obj[0].figure).copied(),
        bf.get(&obj[1].figure).copied(),
    );
    let fr = FrontFigure {
        x_label: obj[0].figure.clone(),
        y_label: obj[1].figure.clone(),
        clouds: vec![
            (
                "surrogate evaluations",
                RGBColor(120, 150, 200),
                sur.iter()
                    .filter_map(|r| r.2.as_ref().map(|v| (nat(0, v[0]), nat(1, v[1]))))
                    .collect(),
            ),
            (
                "NSGA-II evaluations",
                RGBColor(235, 190, 140),
                dir_rows
                    .iter()
                    .filter_map(|r| r.2.as_ref().map(|v| (nat(0, v[0]), nat(1, v[1]))))
                    .collect(),
            ),
        ],
        fronts: vec![
            (
                "surrogate front",
                RGBColor(20, 60, 200),
                pts(&sur, &s_front)
                    .iter()
                    .map(|v| (nat(0, v[0]), nat(1, v[1])))
                    .collect(),
            ),
            (
                "NSGA-II front, same budget",
                RGBColor(230, 120, 0),
                pts(&dir_rows, &d_same)
                    .iter()
                    .map(|v| (nat(0, v[0]), nat(1, v[1])))
                    .collect(),
            ),
            (
                "NSGA-II front, full budget",
                RGBColor(0, 0, 0),
                pts(&dir_rows, &d_full)
                    .iter()
                    .map(|v| (nat(0, v[0]), nat(1, v[1])))
                    .collect(),
            ),
        ],
        base: match base_pt {
            (Some(a), Some(b)) => Some((a, b)),
            _ => None,
        },
    };
    let mut files = Vec::new();
    for ext in ["png", "svg"] {
        let path = dir.join(format!("front.{ext}"));
        draw_file(&path, &fr).map_err(StudyError::Store)?;
        files.push(path);
    }
    let kin = st.chosen_kinematics(done);
    for ext in ["png", "svg"] {
        let path = dir.join(format!("angles.{ext}"));
        draw_file(
            &path,
            &AnglesFigure {
                joints: &st.problem.params.joints,
                series: &kin,
                labels: chosen.iter().map(|(n, _)| label(n)).collect(),
            },
        )
        .map_err(StudyError::Store)?;
        files.push(path);
    }

    // Summary.
    let mut md = String::from("# Optimisation (thesis ch. 7)\n\n");
    let ok = |r: &Rows| r.iter().filter(|x| x.2.is_some()).count();
    let _ = writeln!(
        md,
        "Objectives: {} and {}; joints {}; {} coefficients ({:?} form); kick frequency {:.3} Hz.\n",
        obj[0].spec(),
        obj[1].spec(),
        st.settings.joints.join(", "),
        names.len(),
        st.problem.params.form,
        st.problem.params.frequency_hz
    );
    let _ = writeln!(
        md,
        "Surrogate loop: {} evaluations ({} succeeded; {} Latin hypercube, the rest expected-hypervolume-improvement infill, {} per batch). Direct NSGA-II: {} evaluations ({} succeeded, population {}).\n",
        sur.len(),
        ok(&sur),
        st.settings.initial.min(sur.len()),
        st.settings.batch,
        dir_rows.len(),
        ok(&dir_rows),
        st.settings.nsga2_population
    );
    let speed = match &st.problem.drag {
        Some(d) => format!(
            "each kick's speed iterated until its mean thrust meets the base's drag (eq. 5.1, C_D = {:.3} on S = {:.4} m², from the base's {:.2} N at {:.3} m/s) within 0.003 m/s, as the thesis did; a kick whose iteration fails is a failed evaluation",
            d.drag_coefficient, d.area_m2, d.base_thrust_n, d.base_velocity_m_s
        ),
        None => "every kick solved at the base run's measured speed (--velocity base): its thrust is not balanced against drag".into(),
    };
    let _ = writeln!(md, "Speed: {speed}.\n");
    let invalid = done
        .iter()
        .filter(|e| e.error.is_none() && e.verdict == "invalid")
        .count();
    let _ = writeln!(
        md,
        "Verdicts: {invalid} of the {} solved kicks are invalid by the solver's own checks; {}.\n",
        done.iter().filter(|e| e.error.is_none()).count(),
        if st.problem.reject_invalid {
            "they count as failed evaluations, off the fronts (--keep-invalid keeps them)"
        } else {
            "they are on the fronts like any other (reject_invalid is off)"
        }
    );
    let secs: f64 = done.iter().map(|e| e.seconds).sum();
    let _ = writeln!(md, "Solve time (sum over evaluations): {secs:.1} s.\n");
    match &cmp {
        Some(c) => {
            let _ = writeln!(md, "Fronts against the NSGA-II full-budget front (objectives scaled to its ideal–nadir box, reference point 1.1, 1.1; its own hypervolume {:.4}):\n", c.hv_reference);
            md.push_str("| front | evaluations | points | hypervolume | IGD |\n|---|---|---|---|---|\n");
            for (n, b, k, hv, d) in &c.rows {
                let _ = writeln!(md, "| {n} | {b} | {k} | {hv:.4} | {d:.4} |");
            }
            md.push('\n');
        }
        None => md.push_str("No direct-search front to compare with (nsga2_evaluations = 0 or too few successes).\n\n"),
    }
    md.push_str("Chosen points of the surrogate's front:\n\n");
    let _ = writeln!(
        md,
        "| point | evaluation | {} | {} |\n|---|---|---|---|",
        obj[0].figure, obj[1].figure
    );
    if let (Some(a), Some(b)) = base_pt {
        let _ = writeln!(md, "| base run | — | {a:.4} | {b:.4} |");
    }
    for (n, i) in &chosen {
        let f = h.f[*i].clone().unwrap_or_default();
        let _ = writeln!(
            md,
            "| {} | {} | {:.4} | {:.4} |",
            label(n),
            sur[*i].0,
            nat(0, f[0]),
            nat(1, f[1])
        );
    }
    md.push_str("\nFiles: evaluations.csv, fronts.csv, chosen.csv (coefficients in degrees), front.png/svg, angles.png/svg.\n");
    let path = dir.join("summary.md");
    std::fs::write(&path, &md).map_err(io(&path))?;
    Ok(md)
}

/// A figure drawn the same through the PNG and the SVG backend.
trait Figure {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static;
}

fn draw_file(path: &Path, fig: &impl Figure) -> Result<(), String> {
    crate::plot_font::register();
    let e = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    if path.extension().is_some_and(|x| x == "svg") {
        let root = SVGBackend::new(path, (W, H)).into_drawing_area();
        fig.draw(&root).map_err(|x| e(&x))?;
        root.present().map_err(|x| e(&x))
    } else {
        let root = BitMapBackend::new(path, (W, H)).into_drawing_area();
        fig.draw(&root).map_err(|x| e(&x))?;
        root.present().map_err(|x| e(&x))
    }
}

type Cloud = (&'static str, RGBColor, Vec<(f64, f64)>);

struct FrontFigure {
    x_label: String,
    y_label: String,
    clouds: Vec<Cloud>,
    fronts: Vec<Cloud>,
    base: Option<(f64, f64)>,
}

fn span(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9 + lo.abs() * 1e-3);
    (lo - pad, hi + pad)
}

impl Figure for FrontFigure {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let err = |e: &dyn std::fmt::Display| e.to_string();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let all = || {
            self.clouds
                .iter()
                .chain(&self.fronts)
                .flat_map(|c| c.2.iter().copied())
                .chain(self.base)
        };
        let (x0, x1) = span(all().map(|p| p.0));
        let (y0, y1) = span(all().map(|p| p.1));
        let mut chart = ChartBuilder::on(root)
            .caption(
                "Pareto fronts: surrogate loop and direct NSGA-II",
                (FONT, 40),
            )
            .margin(30)
            .x_label_area_size(90)
            .y_label_area_size(130)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .label_style((FONT, 26))
            .axis_desc_style((FONT, 30))
            .draw()
            .map_err(|e| err(&e))?;
        for (name, c, p) in &self.clouds {
            let c = *c;
            chart
                .draw_series(p.iter().map(move |&q| Circle::new(q, 4, c.filled())))
                .map_err(|e| err(&e))?
                .label(*name)
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, c.filled()));
        }
        for (name, c, p) in &self.fronts {
            let c = *c;
            let mut q = p.clone();
            q.sort_by(|a, b| a.0.total_cmp(&b.0));
            chart
                .draw_series(LineSeries::new(q.iter().copied(), c.stroke_width(3)))
                .map_err(|e| err(&e))?
                .label(*name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3))
                });
            chart
                .draw_series(q.iter().map(move |&r| Circle::new(r, 7, c.stroke_width(2))))
                .map_err(|e| err(&e))?;
        }
        if let Some(b) = self.base {
            chart
                .draw_series(std::iter::once(TriangleMarker::new(b, 12, RED.filled())))
                .map_err(|e| err(&e))?
                .label("base run")
                .legend(|(x, y)| TriangleMarker::new((x + 10, y), 8, RED.filled()));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 24))
            .draw()
            .map_err(|e| err(&e))?;
        Ok(())
    }
}

/// Thesis Figure 7.4: each searched joint's angle, the base's against
/// the chosen points'.
struct AnglesFigure<'a> {
    joints: &'a [crate::body::Joint],
    /// `base` first, then the chosen points in [`chosen`]'s order.
    series: &'a [(String, crate::model::kinematics::JointSeries)],
    labels: Vec<String>,
}

impl Figure for AnglesFigure<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let err = |e: &dyn std::fmt::Display| e.to_string();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let colours = [
            BLACK,
            RGBColor(20, 60, 200),
            RGBColor(0, 150, 60),
            RGBColor(210, 30, 30),
        ];
        let panels = root.split_evenly((self.joints.len().max(1), 1));
        for (j, area) in self.joints.iter().zip(panels.iter()) {
            let lines: Vec<Vec<(f64, f64)>> = self
                .series
                .iter()
                .map(|(_, s)| {
                    let t0 = s.t_s.first().copied().unwrap_or(0.0);
                    s.t_s
                        .iter()
                        .zip(s.series(*j))
                        .map(|(t, v)| (t - t0, v.to_degrees()))
                        .collect()
                })
                .collect();
            let (x0, x1) = span(lines.iter().flatten().map(|p| p.0));
            let (y0, y1) = span(lines.iter().flatten().map(|p| p.1));
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{} angle", j.name()), (FONT, 30))
                .margin(15)
                .x_label_area_size(50)
                .y_label_area_size(110)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| err(&e))?;
            chart
                .configure_mesh()
                .x_desc("time, s")
                .y_desc("deg")
                .label_style((FONT, 22))
                .axis_desc_style((FONT, 24))
                .draw()
                .map_err(|e| err(&e))?;
            for (k, l) in lines.iter().enumerate() {
                let c = colours[k % colours.len()];
                let name = if k == 0 {
                    "base".to_string()
                } else {
                    self.labels.get(k - 1).cloned().unwrap_or_default()
                };
                chart
                    .draw_series(LineSeries::new(
                        l.iter().copied(),
                        c.stroke_width(if k == 0 { 3 } else { 2 }),
                    ))
                    .map_err(|e| err(&e))?
                    .label(name)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3))
                    });
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((FONT, 20))
                .draw()
                .map_err(|e| err(&e))?;
        }
        Ok(())
    }
}
