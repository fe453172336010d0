//! The report's figures, drawn with plotters into SVG: the accuracy per scene and system
//! (`accuracy.svg`), one trial's errors over time (`STEM-errors.svg`) and the avoidance
//! experiment's paths and separations (`avoidance.svg`). Text is escaped by plotters' SVG
//! backend (scene and system names are the user's).

use plotters::element::DashedPathElement;
use plotters::prelude::*;

use crate::avoid::AvoidanceRecord;
use crate::picture::{FrameErrors, TrialViews};
use crate::report::{mean_sd, paper_column, Summary, PAPER_TABLE2};

/// Paul Tol's bright qualitative scheme: one colour per system.
const COLOURS: [RGBColor; 6] = [
    RGBColor(0x44, 0x77, 0xaa),
    RGBColor(0xee, 0x66, 0x77),
    RGBColor(0x22, 0x88, 0x33),
    RGBColor(0xcc, 0xbb, 0x44),
    RGBColor(0x66, 0xcc, 0xee),
    RGBColor(0xaa, 0x33, 0x77),
];

/// A drawing error as an I/O error (the report's writer returns those).
fn failed<E: std::fmt::Debug>(e: E) -> std::io::Error {
    std::io::Error::other(format!("cannot draw the figure: {e:?}"))
}

/// How a legend entry shows its series.
#[derive(Clone, Copy)]
enum Swatch {
    /// A filled square (bars, groups of lines).
    Square,
    /// A short stroke (a line).
    Line,
    /// A dashed stroke.
    Dashed,
}

/// A legend beside a chart, in `area` (its own drawing area): a swatch and a name per entry.
fn draw_legend(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    entries: &[(&str, RGBColor, Swatch)],
) -> std::io::Result<()> {
    let style = ("sans-serif", 12).into_font().color(&BLACK);
    for (i, (name, colour, swatch)) in entries.iter().enumerate() {
        let y = 12 + 18 * i as i32;
        match swatch {
            Swatch::Line => area
                .draw(&PathElement::new(
                    vec![(6, y), (22, y)],
                    colour.stroke_width(2),
                ))
                .map_err(failed)?,
            Swatch::Dashed => area
                .draw(&DashedPathElement::new(
                    vec![(6, y), (22, y)],
                    3,
                    2,
                    colour.stroke_width(2),
                ))
                .map_err(failed)?,
            Swatch::Square => area
                .draw(&Rectangle::new([(8, y - 5), (18, y + 5)], colour.filled()))
                .map_err(failed)?,
        }
        area.draw(&Text::new(name.to_string(), (28, y - 6), style.clone()))
            .map_err(failed)?;
    }
    Ok(())
}

/// The accuracy figure: grouped bars per scene and for the total (mean ± sd over trials per
/// system), the paper's value as a dashed tick where it has one.
pub fn accuracy_svg(summary: &Summary) -> std::io::Result<String> {
    let groups: Vec<Option<&str>> = summary
        .scenes
        .iter()
        .map(|s| Some(s.as_str()))
        .chain([None])
        .collect();
    let n = groups.len() as f64;
    let nsys = summary.systems.len().max(1) as f64;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (760, 400)).into_drawing_area();
        root.fill(&WHITE).map_err(failed)?;
        let (plot, side) = root.split_horizontally(600);
        let mut legend: Vec<(&str, RGBColor, Swatch)> = summary
            .systems
            .iter()
            .enumerate()
            .map(|(k, s)| (s.as_str(), COLOURS[k % COLOURS.len()], Swatch::Square))
            .collect();
        legend.push(("the paper", BLACK, Swatch::Dashed));
        draw_legend(&side.margin(30, 0, 0, 0), &legend)?;
        let mut chart = ChartBuilder::on(&plot)
            .caption(
                "keypart recognition accuracy (mean ± sd over trials; dashed: paper)",
                ("sans-serif", 14),
            )
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(45)
            .build_cartesian_2d(0.0..n, 0.0..1.0)
            .map_err(failed)?;
        // Ticks every half group (2n + 1 of them: plotters' step 0.5), the centres named.
        let label = |x: &f64| {
            let g = (x - 0.5).round();
            if (x - 0.5 - g).abs() < 1e-6 && g >= 0.0 {
                groups
                    .get(g as usize)
                    .map_or(String::new(), |s| s.unwrap_or("total").to_owned())
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(2 * groups.len() + 1)
            .x_label_formatter(&label)
            .y_desc("accuracy")
            .y_labels(6)
            .draw()
            .map_err(failed)?;
        let bw = 0.8 / nsys;
        for (k, sy) in summary.systems.iter().enumerate() {
            let colour = COLOURS[k % COLOURS.len()];
            let mut bars = Vec::new();
            let mut whiskers = Vec::new();
            let mut paper = Vec::new();
            for (g, scene) in groups.iter().enumerate() {
                let Some((m, sd)) = mean_sd(&summary.accuracies(*scene, sy)) else {
                    continue;
                };
                let x = g as f64 + 0.1 + k as f64 * bw;
                bars.push(Rectangle::new(
                    [(x, 0.0), (x + 0.9 * bw, m.clamp(0.0, 1.0))],
                    colour.filled(),
                ));
                let xm = x + 0.45 * bw;
                whiskers.push(PathElement::new(
                    vec![(xm, (m - sd).max(0.0)), (xm, (m + sd).min(1.0))],
                    BLACK,
                ));
                let col = paper_column(*scene, &summary.scenes);
                if let (Some(col), Some((_, row))) =
                    (col, PAPER_TABLE2.iter().find(|(name, _)| name == sy))
                {
                    if let Some(p) = row.get(col) {
                        paper.push((x, x + 0.9 * bw, *p));
                    }
                }
            }
            chart.draw_series(bars).map_err(failed)?;
            chart.draw_series(whiskers).map_err(failed)?;
            chart
                .draw_series(paper.into_iter().map(|(x0, x1, p)| {
                    DashedPathElement::new(vec![(x0, p), (x1, p)], 3, 2, BLACK.stroke_width(2))
                }))
                .map_err(failed)?;
        }
        root.present().map_err(failed)?;
    }
    Ok(svg)
}

/// A picked series of a trial's timeline.
type Pick = fn(&FrameErrors) -> Option<f64>;

/// The errors of one trial over time (two panels: millimetres, degrees); each panel's scale
/// spans 1.2 times the 2nd to the 98th percentile of its values (and 0), values beyond are
/// drawn at its edge; a frame without a value breaks its line.
pub fn timeline_svg(views: &TrialViews, title: &str) -> std::io::Result<String> {
    let tl = &views.timeline;
    let t0 = tl.first().map_or(0.0, |f| f.time);
    let t1 = tl.last().map_or(1.0, |f| f.time).max(t0 + 1e-9);
    let mm: [(&str, RGBColor, Pick); 3] = [
        ("fused keypoints", RGBColor(0x44, 0x77, 0xaa), |f| {
            f.fused_mm
        }),
        ("tree keypoints", RGBColor(0xee, 0x33, 0x22), |f| f.tree_mm),
        ("separation error", RGBColor(0x22, 0x22, 0x22), |f| {
            f.separation_error_mm
        }),
    ];
    let deg: [(&str, RGBColor, Pick); 1] =
        [("keypart axis", RGBColor(0x22, 0x88, 0x33), |f| f.axis_deg)];
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (760, 440)).into_drawing_area();
        root.fill(&WHITE).map_err(failed)?;
        let root = root.titled(title, ("sans-serif", 14)).map_err(failed)?;
        let (plots, side) = root.split_horizontally(620);
        let panels = plots.split_evenly((2, 1));
        let sides = side.split_evenly((2, 1));
        for ((panel, side), (series, unit)) in panels
            .iter()
            .zip(&sides)
            .zip([(&mm[..], "error (mm)"), (&deg[..], "axis error (°)")])
        {
            let entries: Vec<_> = series
                .iter()
                .map(|(n, c, _)| (*n, *c, Swatch::Line))
                .collect();
            draw_legend(&side.margin(10, 0, 0, 0), &entries)?;
            let values: Vec<f64> = series
                .iter()
                .flat_map(|(_, _, f)| tl.iter().filter_map(f))
                .filter(|v| v.is_finite())
                .collect();
            let lo = (1.2 * crate::stats::quantile(&values, 0.02).unwrap_or(0.0)).min(0.0);
            let hi = (1.2 * crate::stats::quantile(&values, 0.98).unwrap_or(1.0)).max(lo + 1.0);
            let mut chart = ChartBuilder::on(panel)
                .margin(8)
                .x_label_area_size(38)
                .y_label_area_size(50)
                .build_cartesian_2d(t0..t1, lo..hi)
                .map_err(failed)?;
            chart
                .configure_mesh()
                .x_desc("time (s)")
                .y_desc(unit)
                .draw()
                .map_err(failed)?;
            for (_, colour, pick) in series {
                // One line per run of frames with a value.
                let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
                for f in tl {
                    match pick(f).filter(|v| v.is_finite()) {
                        Some(v) => runs
                            .last_mut()
                            .map_or((), |r| r.push((f.time, v.clamp(lo, hi)))),
                        None if runs.last().is_some_and(|r| !r.is_empty()) => {
                            runs.push(Vec::new());
                        }
                        None => {}
                    }
                }
                let colour = *colour;
                chart
                    .draw_series(
                        runs.into_iter()
                            .filter(|r| !r.is_empty())
                            .map(|r| PathElement::new(r, colour.stroke_width(1))),
                    )
                    .map_err(failed)?;
            }
        }
        root.present().map_err(failed)?;
    }
    Ok(svg)
}

/// The figure of `avoidance.md`: one panel per phase with the end effector's `y–z` path of
/// every trial (a colour per system; y to the right as seen from the person) and the held
/// wrist as a circle of a forearm's radius, as in the paper's figure; below, the least true
/// separation over time of every trial.
pub fn avoidance_svg(records: &[AvoidanceRecord]) -> std::io::Result<String> {
    let mut systems: Vec<&str> = Vec::new();
    let mut phases: Vec<&str> = Vec::new();
    for r in records {
        if !systems.contains(&r.system.as_str()) {
            systems.push(&r.system);
        }
        if !phases.contains(&r.phase.as_str()) {
            phases.push(&r.phase);
        }
    }
    let colour =
        |sys: &str| COLOURS[systems.iter().position(|s| *s == sys).unwrap_or(0) % COLOURS.len()];
    let finite = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
    let w = 40 + phases.len().max(1) as u32 * 240;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w.max(520), 560)).into_drawing_area();
        root.fill(&WHITE).map_err(failed)?;
        let (top, bottom) = root.split_vertically(300);
        let (bottom, side) = bottom.split_horizontally(bottom.dim_in_pixel().0.saturating_sub(150));
        let entries: Vec<_> = systems
            .iter()
            .map(|s| (*s, colour(s), Swatch::Square))
            .collect();
        draw_legend(&side.margin(30, 0, 0, 0), &entries)?;
        let panels = top.split_evenly((1, phases.len().max(1)));
        for (panel, phase) in panels.iter().zip(&phases) {
            let rs: Vec<&AvoidanceRecord> = records.iter().filter(|r| r.phase == *phase).collect();
            // A square window around every path and the wrist, equal scales on y and z.
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for r in &rs {
                for p in r.ee_yz.iter().chain([&[r.wrist[1], r.wrist[2]]]) {
                    if finite(p) {
                        for a in 0..2 {
                            lo[a] = lo[a].min(p[a]);
                            hi[a] = hi[a].max(p[a]);
                        }
                    }
                }
            }
            if !(lo[0].is_finite() && hi[0].is_finite()) {
                continue;
            }
            let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(0.1) * 1.15;
            let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
            // −y on the right: the person's view.
            let mut chart = ChartBuilder::on(panel)
                .caption(*phase, ("sans-serif", 12))
                .margin(8)
                .x_label_area_size(24)
                .y_label_area_size(36)
                .build_cartesian_2d(
                    (c[0] + span / 2.0)..(c[0] - span / 2.0),
                    (c[1] - span / 2.0)..(c[1] + span / 2.0),
                )
                .map_err(failed)?;
            chart
                .configure_mesh()
                .x_desc("y (m)")
                .y_desc("z (m)")
                // (+ 0.0: no "-0.0")
                .x_label_formatter(&|v| format!("{:.1}", v + 0.0))
                .x_labels(4)
                .y_labels(4)
                .draw()
                .map_err(failed)?;
            for r in &rs {
                let pts: Vec<(f64, f64)> = r
                    .ee_yz
                    .iter()
                    .filter(|p| finite(p))
                    .map(|p| (p[0], p[1]))
                    .collect();
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        pts,
                        colour(&r.system).mix(0.8).stroke_width(1),
                    )))
                    .map_err(failed)?;
            }
            if let Some(r) = rs.first() {
                // A forearm's radius (4 cm) in pixels of this panel.
                let (px, _) = panel.dim_in_pixel();
                let radius = (0.04 / span * f64::from(px.saturating_sub(44))).max(1.0) as i32;
                let (y, z) = (r.wrist[1], r.wrist[2]);
                chart
                    .draw_series([
                        Circle::new((y, z), radius, RGBColor(0xbb, 0xbb, 0xbb).filled()),
                        Circle::new((y, z), radius, RGBColor(0x33, 0x33, 0x33)),
                    ])
                    .map_err(failed)?;
            }
        }
        let t_max = records
            .iter()
            .flat_map(|r| r.separation.iter().map(|p| p[0]))
            .filter(|t| t.is_finite())
            .fold(1.0f64, f64::max);
        let d_max = 0.6;
        let mut chart = ChartBuilder::on(&bottom)
            .caption("least true separation over time", ("sans-serif", 12))
            .margin(10)
            .x_label_area_size(28)
            .y_label_area_size(45)
            .build_cartesian_2d(0.0..t_max, 0.0..d_max)
            .map_err(failed)?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc("separation (m)")
            .draw()
            .map_err(failed)?;
        for sys in &systems {
            let c = colour(sys);
            let lines = records.iter().filter(|r| r.system == *sys).map(|r| {
                let pts: Vec<(f64, f64)> = r
                    .separation
                    .iter()
                    .filter(|p| finite(p))
                    .map(|p| (p[0], p[1].clamp(0.0, d_max)))
                    .collect();
                PathElement::new(pts, c.mix(0.6).stroke_width(1))
            });
            chart.draw_series(lines).map_err(failed)?;
        }
        root.present().map_err(failed)?;
    }
    Ok(svg)
}
