//! The report folder: `report.md` (tables), `accuracy.svg` (the paper's accuracy figure:
//! mean and standard deviation over trials per scene and system), `results.json` (every
//! trial's counts and settings, for replay and further analysis).

use std::fmt::Write as _;
use std::path::Path;

use hct_core::body::Keypart;

use plotters::element::DashedPathElement;
use plotters::prelude::{
    ChartBuilder, Color, IntoDrawingArea, PathElement, RGBColor, Rectangle, SVGBackend, BLACK,
    WHITE,
};

use crate::experiment::{mean, Metrics, TrialResult};
use crate::figure::{draw_legend, failed, Swatch, COLOURS};
use crate::picture::{FrameErrors, TrialViews};
use crate::stats::Sample;

/// The paper's Table 2 (average accuracy): system, scenes 1–3, total.
pub const PAPER_TABLE2: [(&str, [f64; 4]); 4] = [
    ("multi-active", [0.9721, 0.9398, 0.9300, 0.9473]),
    ("multi-fixed", [0.9413, 0.8749, 0.8477, 0.8880]),
    ("single-active", [0.8901, 0.8651, 0.8738, 0.8763]),
    ("single-fixed", [0.8339, 0.8024, 0.7583, 0.7982]),
];

/// Mean and (sample) standard deviation.
pub fn mean_sd(x: &[f64]) -> Option<(f64, f64)> {
    let m = mean(x)?;
    let sd = if x.len() > 1 {
        (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (x.len() - 1) as f64).sqrt()
    } else {
        0.0
    };
    Some((m, sd))
}

/// Results grouped for the tables.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    /// Scene names in run order.
    pub scenes: Vec<String>,
    /// System names in run order.
    pub systems: Vec<String>,
    /// Every trial.
    pub trials: Vec<TrialResult>,
}

impl Summary {
    /// Trials of one scene and system.
    pub fn cell(&self, scene: &str, system: &str) -> Vec<&TrialResult> {
        self.trials
            .iter()
            .filter(|t| t.scene == scene && t.system == system)
            .collect()
    }

    /// Per-trial accuracies of a system in a scene (`None` scene: all scenes, the per-trial
    /// total being the mean over scenes of that trial index).
    pub fn accuracies(&self, scene: Option<&str>, system: &str) -> Vec<f64> {
        match scene {
            Some(s) => self
                .cell(s, system)
                .iter()
                .filter_map(|t| t.metrics.accuracy())
                .collect(),
            None => {
                let per: Vec<Vec<f64>> = self
                    .scenes
                    .iter()
                    .map(|s| self.accuracies(Some(s), system))
                    .collect();
                let n = per.iter().map(Vec::len).min().unwrap_or(0);
                (0..n)
                    .map(|i| per.iter().map(|v| v[i]).sum::<f64>() / per.len() as f64)
                    .collect()
            }
        }
    }

    /// Pooled metrics of a system in a scene (all scenes when `None`).
    pub fn pooled(&self, scene: Option<&str>, system: &str) -> Metrics {
        let mut m = Metrics::default();
        for t in self
            .trials
            .iter()
            .filter(|t| t.system == system && scene.is_none_or(|s| s == t.scene))
        {
            m.merge(&t.metrics);
        }
        m
    }
}

/// `x` with `digits` decimals, or "–" for an empty sample (never "NaN").
pub fn fmt_opt(x: Option<f64>, digits: usize) -> String {
    x.filter(|v| v.is_finite())
        .map_or("–".into(), |v| format!("{v:.digits$}"))
}

/// The paper's scene names, in its Table 2's column order.
pub const PAPER_SCENES: [&str; 3] = ["scene1-assembly", "scene2-reach", "scene3-enter-leave"];

/// The column of the paper's Table 2 to draw for `scene` (`None`: the total): a paper
/// scene's own column by its name, the total only when the run holds exactly the paper's
/// three scenes; `None` for any other scene, whatever its position in the run.
pub fn paper_column(scene: Option<&str>, scenes: &[String]) -> Option<usize> {
    match scene {
        Some(sc) => PAPER_SCENES.iter().position(|p| *p == sc),
        None => {
            let all = scenes.len() == PAPER_SCENES.len()
                && PAPER_SCENES.iter().all(|p| scenes.iter().any(|s| s == p));
            all.then_some(3)
        }
    }
}

/// A table header with one column per keypart after a `system` column.
fn keypart_header(s: &mut String) {
    let _ = write!(s, "| system |");
    for p in Keypart::ALL {
        let _ = write!(s, " {} |", p.name());
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "|---|{}", "---|".repeat(Keypart::COUNT));
}

/// The Markdown report.
pub fn markdown(summary: &Summary, command: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# hct on the simulated cell\n");
    let _ = writeln!(s, "Command: `{command}`\n");
    let trials = summary
        .scenes
        .first()
        .and_then(|sc| summary.systems.first().map(|sy| summary.cell(sc, sy).len()))
        .unwrap_or(0);
    let _ = writeln!(
        s,
        "{trials} trial(s) per scene and system. Accuracy = (TP + TN) / N over keypart presence \
         decisions against ground truth (paper section 5.2); mean ± standard deviation over trials.\n"
    );
    let header = |s: &mut String, first: &str| {
        let _ = write!(s, "| {first} |");
        for sc in &summary.scenes {
            let _ = write!(s, " {sc} |");
        }
        let _ = writeln!(s, " total |");
        let _ = write!(s, "|---|");
        for _ in 0..=summary.scenes.len() {
            let _ = write!(s, "---|");
        }
        let _ = writeln!(s);
    };
    let _ = writeln!(s, "## Keypart recognition accuracy (Table 2)\n");
    header(&mut s, "system");
    for sy in &summary.systems {
        let _ = write!(s, "| {sy} |");
        for sc in summary.scenes.iter().map(Some).chain([None]) {
            let a = summary.accuracies(sc.map(String::as_str), sy);
            let cell = mean_sd(&a).map_or("–".into(), |(m, sd)| format!("{m:.4} ± {sd:.4}"));
            let _ = write!(s, " {cell} |");
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(
        s,
        "\nThe paper's Table 2 (real rig, HRNet, manual annotation):\n"
    );
    let _ = writeln!(
        s,
        "| system | scene 1 | scene 2 | scene 3 | total |\n|---|---|---|---|---|"
    );
    for (name, v) in PAPER_TABLE2 {
        let _ = writeln!(
            s,
            "| {name} | {:.4} | {:.4} | {:.4} | {:.4} |",
            v[0], v[1], v[2], v[3]
        );
    }
    let _ = writeln!(s, "\n## Recall, TP / (TP + FN)\n");
    header(&mut s, "system");
    for sy in &summary.systems {
        let _ = write!(s, "| {sy} |");
        for sc in summary.scenes.iter().map(Some).chain([None]) {
            let m = summary.pooled(sc.map(String::as_str), sy);
            let _ = write!(s, " {} |", fmt_opt(m.recall(), 4));
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "\n## 3D errors (recognised and present keyparts)\n");
    let _ = writeln!(
        s,
        "| scene | system | fused keypoints median / p95 / mean (mm) | tree keypoints median / p95 / mean (mm) | axis angle median / p95 / mean (°) |\n|---|---|---|---|---|"
    );
    let three = |x: &Sample, d: usize| {
        format!(
            "{} / {} / {}",
            fmt_opt(x.quantile(0.5), d),
            fmt_opt(x.quantile(0.95), d),
            fmt_opt(x.mean(), d)
        )
    };
    for sc in &summary.scenes {
        for sy in &summary.systems {
            let m = summary.pooled(Some(sc), sy);
            let _ = writeln!(
                s,
                "| {sc} | {sy} | {} | {} | {} |",
                three(&m.lifted_mm, 1),
                three(&m.tree_mm, 1),
                three(&m.axis_deg, 1),
            );
        }
    }
    let _ = writeln!(
        s,
        "\n## Safety: the estimate against the true person\n\nSeparation error `d_est − d_true` (mm) over the frames with the true person within {:.1} m of the arm's unpadded envelopes (positive: the estimate claims clearance that is not there; a frame without an estimate counts as above +20 mm); coverage of the true surface by the padded estimate, per frame; the paddings of the recognised keyparts.\n",
        crate::experiment::NEAR_ARM
    );
    let _ = writeln!(
        s,
        "| scene | system | near frames | separation error median / p95 / p99 / max | > +20 mm | no estimate | coverage mean / p1 | padding median (mm) |\n|---|---|---|---|---|---|---|---|"
    );
    for sc in &summary.scenes {
        for sy in &summary.systems {
            let m = summary.pooled(Some(sc), sy);
            let e = &m.separation_error_mm;
            let _ = writeln!(
                s,
                "| {sc} | {sy} | {} | {} / {} / {} / {} | {} | {} | {} / {} | {} |",
                e.len() + m.separation_missing,
                fmt_opt(e.quantile(0.5), 0),
                fmt_opt(e.quantile(0.95), 0),
                fmt_opt(e.quantile(0.99), 0),
                fmt_opt(e.max(), 0),
                fmt_opt(m.separation_exceeding(20.0), 3),
                m.separation_missing,
                fmt_opt(m.coverage.mean(), 4),
                fmt_opt(m.coverage.quantile(0.01), 4),
                fmt_opt(m.padding_mm.quantile(0.5), 0),
            );
        }
    }
    let _ = writeln!(
        s,
        "\n## Errors per keypart (all scenes): tree keypoints median / p95 (mm), axis median / p95 (°)\n"
    );
    keypart_header(&mut s);
    for sy in &summary.systems {
        let m = summary.pooled(None, sy);
        let _ = write!(s, "| {sy} |");
        for j in 0..Keypart::COUNT {
            let (t, a) = (&m.part_tree_mm[j], &m.part_axis_deg[j]);
            let _ = write!(
                s,
                " {} / {} mm, {} / {}° |",
                fmt_opt(t.quantile(0.5), 0),
                fmt_opt(t.quantile(0.95), 0),
                fmt_opt(a.quantile(0.5), 1),
                fmt_opt(a.quantile(0.95), 1)
            );
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "\n## Cameras\n");
    let _ = writeln!(
        s,
        "| scene | system | visible keypoints per camera and frame | servo travel (°/s per camera) | gaze decision (ms) | pointing error used, median / p95 (°) |\n|---|---|---|---|---|---|"
    );
    for sc in &summary.scenes {
        for sy in &summary.systems {
            let t = summary.cell(sc, sy);
            let avg =
                |f: &dyn Fn(&TrialResult) -> f64| mean(&t.iter().map(|x| f(x)).collect::<Vec<_>>());
            let mut pointing = crate::stats::Sample::default();
            for x in &t {
                pointing.merge(&x.metrics.pointing_deg);
            }
            let _ = writeln!(
                s,
                "| {sc} | {sy} | {} | {} | {} | {} / {} |",
                fmt_opt(avg(&|x| x.visible_keypoints), 1),
                fmt_opt(avg(&|x| x.travel_deg_s), 1),
                fmt_opt(avg(&|x| x.gaze_ms), 3),
                fmt_opt(pointing.quantile(0.5), 3),
                fmt_opt(pointing.quantile(0.95), 3),
            );
        }
    }
    let _ = writeln!(
        s,
        "\n## Keyparts seen (all scenes): the fraction of its present frames in which some camera saw at least half of a keypart's keypoints (ground truth)\n"
    );
    keypart_header(&mut s);
    for sy in &summary.systems {
        let m = summary.pooled(None, sy);
        let _ = write!(s, "| {sy} |");
        for part in Keypart::ALL {
            let _ = write!(s, " {} |", fmt_opt(m.seen_fraction(part), 2));
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "\n## Accuracy per keypart (all scenes)\n");
    keypart_header(&mut s);
    for sy in &summary.systems {
        let m = summary.pooled(None, sy);
        let _ = write!(s, "| {sy} |");
        for (ok, n) in m.per_part {
            let v = (n > 0).then(|| ok as f64 / n as f64);
            let _ = write!(s, " {} |", fmt_opt(v, 3));
        }
        let _ = writeln!(s);
    }
    let secs: f64 = summary.trials.iter().map(|t| t.seconds).sum();
    let frames: usize = summary.trials.iter().map(|t| t.frames).sum();
    let _ = writeln!(
        s,
        "\n{frames} frames in {secs:.1} s ({:.1} frames/s, simulation included).\n\n![accuracy](accuracy.svg)",
        frames as f64 / secs.max(1e-9)
    );
    let viewed = viewed_trials(summary);
    if !viewed.is_empty() {
        let _ = writeln!(
            s,
            "\n## What the estimate looks like (each scene's and system's first trial)\n\nPer frame: the median fused and tree keypoint errors, the separation error where the true person is near the arm (mm), the median axis error (°). Pictures: the first camera's depth image (near bright) with the estimated keypart cylinders (red; hands, feet, neck and girdles orange) and the true skeleton (green), at the frame of the largest median tree keypoint error and at a frame whose error lies near the trial's median.\n"
        );
        for (t, stem) in viewed {
            let _ = writeln!(
                s,
                "### {} — {}\n\n![errors over time]({stem}-errors.svg)\n",
                t.scene, t.system
            );
            if let Some(v) = &t.views {
                for (what, shot) in [("worst", &v.worst), ("typical", &v.typical)] {
                    if let Some(shot) = shot {
                        let _ = writeln!(
                            s,
                            "![{what}]({stem}-{what}.png) {what}: t = {:.1} s, median tree keypoint error {:.0} mm\n",
                            shot.time, shot.error_mm
                        );
                    }
                }
            }
        }
    }
    s
}

/// The trials that kept their views, each with the stem of its files: [`picture_stem`],
/// with `-2`, `-3`, … appended where two trials' names would give the same stem.
pub fn viewed_trials(summary: &Summary) -> Vec<(&TrialResult, String)> {
    let mut out: Vec<(&TrialResult, String)> = Vec::new();
    for t in summary.trials.iter().filter(|t| t.views.is_some()) {
        let base = picture_stem(&t.scene, &t.system);
        let mut stem = base.clone();
        let mut k = 1;
        while out.iter().any(|(_, s)| *s == stem) {
            k += 1;
            stem = format!("{base}-{k}");
        }
        out.push((t, stem));
    }
    out
}

/// The file-name stem of a trial's pictures: the scene's and the system's names with every
/// character other than an ASCII letter, digit, `-` or `_` replaced by `_`.
pub fn picture_stem(scene: &str, system: &str) -> String {
    format!("{scene}-{system}")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Writes `report.md`, `accuracy.svg`, `results.json` (`{"command", "settings": every
/// library setting of the run, "trials": [one record per recognition trial],
/// "avoidance": []}`; plain `hct` fills `avoidance`) and,
/// for each trial that kept its views, `STEM-errors.svg`, `STEM-worst.png` and
/// `STEM-typical.png` ([`picture_stem`]) into `dir` (created).
pub fn write(
    dir: &Path,
    summary: &Summary,
    command: &str,
    settings: &crate::settings::RunSettings,
) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join("report.md"), markdown(summary, command))?;
    std::fs::write(dir.join("accuracy.svg"), accuracy_svg(summary)?)?;
    for (t, stem) in viewed_trials(summary) {
        let Some(views) = &t.views else { continue };
        let title = format!("{} — {}: errors per frame", t.scene, t.system);
        std::fs::write(
            dir.join(format!("{stem}-errors.svg")),
            timeline_svg(views, &title)?,
        )?;
        for (what, shot) in [("worst", &views.worst), ("typical", &views.typical)] {
            if let Some(shot) = shot {
                let img = crate::picture::render(shot);
                crate::picture::write_png(&dir.join(format!("{stem}-{what}.png")), &img)?;
            }
        }
    }
    let json = serde_json::to_string_pretty(&serde_json::json!({
        "command": command,
        "settings": settings,
        "trials": summary.trials,
        "avoidance": [],
    }))
    .map_err(std::io::Error::other)?;
    std::fs::write(dir.join("results.json"), json)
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
