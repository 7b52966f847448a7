//! The Monte Carlo study's figure: per case, bars of the SD of T̄ (left)
//! and of the mean largest muscle activity (right), as PNG and SVG, drawn
//! with plotters and the embedded font (as the feedback figure is: no font
//! lookup on the machine).

use super::CaseStats;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

use crate::plot_font::FONT;
const WIDTH: u32 = 1800;
const HEIGHT: u32 = 700;

/// Writes the bars to `png` and `svg`.
pub(super) fn draw_sd_bars(stats: &[CaseStats], png: &Path, svg: &Path) -> Result<(), String> {
    crate::plot_font::register();
    {
        let root = BitMapBackend::new(png, (WIDTH, HEIGHT)).into_drawing_area();
        draw(stats, &root)?;
        root.present().map_err(|e| format!("PNG: {e}"))?;
    }
    let root = SVGBackend::new(svg, (WIDTH, HEIGHT)).into_drawing_area();
    draw(stats, &root)?;
    root.present().map_err(|e| format!("SVG: {e}"))?;
    Ok(())
}

fn draw<DB: DrawingBackend>(
    stats: &[CaseStats],
    root: &DrawingArea<DB, Shift>,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (left, right) = root.split_horizontally(WIDTH / 2);
    let panels = [
        (
            &left,
            "mean_thrust_n",
            "SD of mean thrust (N)",
            RGBColor(40, 90, 170),
        ),
        (
            &right,
            "mean_max_activity",
            "SD of the mean largest activity",
            RGBColor(200, 90, 40),
        ),
    ];
    for (area, figure, label, colour) in panels {
        panel(stats, area, figure, label, colour).map_err(e)?;
    }
    Ok(())
}

fn panel<DB: DrawingBackend>(
    stats: &[CaseStats],
    area: &DrawingArea<DB, Shift>,
    figure: &str,
    label: &str,
    colour: RGBColor,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let names: Vec<String> = stats.iter().map(|c| c.case.clone()).collect();
    let sds: Vec<f64> = stats
        .iter()
        .map(|c| c.sd(figure).filter(|v| v.is_finite()).unwrap_or(0.0))
        .collect();
    let top = sds.iter().copied().fold(0.0, f64::max);
    let top = if top > 0.0 { top * 1.12 } else { 1.0 };
    let n = names.len().max(1);
    let mut chart = ChartBuilder::on(area)
        .margin(20)
        .caption(label, (FONT, 34))
        .x_label_area_size(70)
        .y_label_area_size(110)
        .build_cartesian_2d((0..n).into_segmented(), 0.0..top)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n)
        .x_label_formatter(&|v| match v {
            SegmentValue::CenterOf(i) => names.get(*i).cloned().unwrap_or_default(),
            _ => String::new(),
        })
        .label_style((FONT, 24))
        .axis_desc_style((FONT, 26))
        .x_desc("node with the error")
        .light_line_style(RGBColor(240, 240, 240))
        .draw()?;
    chart.draw_series(sds.iter().enumerate().map(|(i, v)| {
        let mut bar = Rectangle::new(
            [
                (SegmentValue::Exact(i), 0.0),
                (SegmentValue::Exact(i + 1), *v),
            ],
            colour.filled(),
        );
        bar.set_margin(0, 0, 12, 12);
        bar
    }))?;
    Ok(())
}
