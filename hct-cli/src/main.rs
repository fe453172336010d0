//! `hct`: runs the perception pipeline on the simulated cell and writes a report.
//!
//! ```text
//! hct [--scene FILE]... [--system NAME]... [--seed N] [--trials N] [--duration S]
//!     [--resolution-scale X] [--out DIR] [--paper-masks] [--paper-lift]
//!     [--lift-floor CONFIDENCE] [--fixed-model] [--no-refine] [--no-background] [--no-pointing]
//!     [--no-refine-fixed] [--calibration-error DEG] [--quiet]
//! ```
//!
//! Without `--scene` it runs the paper's three embedded scenes; without `--system`, every
//! system this build knows (`single-fixed`, `multi-fixed`). Trial `i` of a run with seed
//! `s` uses seed `trial_seed(s, i)` (a mixing function), the same for every system, so
//! systems see the same person. Every scene and system name is checked before any trial runs.
//! `--paper-masks` draws masks from Eq. 12 exactly as written (absent keypoints keep the
//! detector's guess) instead of the previous estimate below confidence 0.1. `--paper-lift`
//! lifts keypoints at the depth read (Eq. 7 as written) instead of a limb radius behind it,
//! and lifts a present keypoint whatever this frame's confidence (not only from 0.1), and
//! does not triangulate lifts hidden behind an occluder;
//! `--lift-floor C` sets that confidence floor (default 0.1; the later of it and
//! `--paper-lift` wins); `--fixed-model` fits the 1.75 m default body instead of the
//! person's estimated one; `--no-refine` keeps the hierarchical estimate without the joint
//! 24-DOF refinement. `--no-background` keeps the points on the scene's static boxes in
//! the keypart clouds (and no longer stands up a leg estimated through one). `--no-pointing`
//! trusts an active camera's encoders instead of refining its pointing against the room and
//! the scene's boxes every frame; `--no-refine-fixed` keeps refining the active cameras but
//! trusts the fixed cameras' extrinsics (by default they are refined too: a fixed camera's
//! calibration error is a constant offset the same fit finds once). `--calibration-error DEG` gives every camera, fixed or
//! active, an extrinsic calibration error of that standard deviation per axis, drawn once
//! per trial and invisible to its reported pose (default: the scenes' figure, 0).
//! `hct recognise …` is the same run.
//!
//! ```text
//! hct avoid [--system NAME]... [--trials N] [--seed N] [--scene FILE] [--resolution-scale X]
//!     [--lift-floor C] [--true-person] [--no-pointing] [--no-refine-fixed]
//!     [--calibration-error DEG] [--out DIR] [--quiet]
//! ```
//!
//! runs the avoidance experiment (the closed loop of the paper's section 5.4) on the embedded
//! avoidance scene (or `--scene`, which needs an `[avoidance]` table): every phase, `--trials`
//! trials per phase and system, and writes `avoidance.md` (Table 4 beside the paper's) and
//! `avoidance.json` into `--out`. `--true-person` gives the controller the simulator's true
//! person (padded by the body-shape margins) instead of the estimate: the loop's ceiling with
//! a perfect estimate.

use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use hct_cli::experiment::{run_trial, trial_seed, TrialOptions, VisualSystem};
use hct_cli::report::{self, fmt_opt, mean_sd, Summary};
use hct_sim::scene::Scene;

struct Args {
    scenes: Vec<PathBuf>,
    systems: Vec<String>,
    seed: u64,
    trials: usize,
    duration: Option<f64>,
    scale: Option<f64>,
    calibration: Option<f64>,
    out: PathBuf,
    quiet: bool,
    options: TrialOptions,
}

/// Prints one line on stdout. A closed pipe (`hct … | head -n1`) silences the rest of the
/// output instead of panicking, and the run goes on (the report is still written); any other
/// write error is said once on stderr.
fn say_line(line: std::fmt::Arguments<'_>) {
    use std::sync::atomic::{AtomicBool, Ordering};
    static SILENT: AtomicBool = AtomicBool::new(false);
    if SILENT.load(Ordering::Relaxed) {
        return;
    }
    if let Err(e) = writeln!(std::io::stdout().lock(), "{line}") {
        SILENT.store(true, Ordering::Relaxed);
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            eprintln!("hct: cannot write to stdout: {e}");
        }
    }
}

/// `println!` through [`say_line`].
macro_rules! say {
    ($($t:tt)*) => {
        say_line(format_args!($($t)*))
    };
}

const USAGE: &str =
    "usage: hct [--scene FILE]... [--system {single,multi}-{fixed,active,greedy,torso}]... \
[--seed N] [--trials N] [--duration SECONDS] [--resolution-scale X] [--out DIR] [--paper-masks] \
[--paper-lift] [--lift-floor CONFIDENCE] [--fixed-model] [--no-refine] [--no-background] [--no-pointing] \
[--no-refine-fixed] [--calibration-error DEG] [--quiet]";

/// `--out`'s directory; an empty one is an error (`--out ''` wrote into the current
/// directory).
fn out_dir(v: &str) -> Result<PathBuf, String> {
    if v.trim().is_empty() {
        return Err("--out needs a directory, got an empty path".into());
    }
    Ok(PathBuf::from(v))
}

/// `--calibration-error`'s value: a standard deviation in degrees, finite and `>= 0`.
fn calibration_error(v: &str) -> Result<f64, String> {
    match v.parse::<f64>() {
        Ok(d) if d.is_finite() && d >= 0.0 => Ok(d),
        Ok(d) => Err(format!(
            "--calibration-error: {d} is not a standard deviation in degrees (finite, >= 0)"
        )),
        Err(e) => Err(format!("--calibration-error: {e}")),
    }
}

/// `--lift-floor`'s value: a detection confidence in `[0, 1]`.
fn lift_floor(v: &str) -> Result<f64, String> {
    match v.parse::<f64>() {
        Ok(c) if (0.0..=1.0).contains(&c) => Ok(c),
        Ok(c) => Err(format!("--lift-floor: {c} is not a confidence in [0, 1]")),
        Err(e) => Err(format!("--lift-floor: {e}")),
    }
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        scenes: Vec::new(),
        systems: Vec::new(),
        seed: 1,
        trials: 1,
        duration: None,
        scale: None,
        calibration: None,
        out: PathBuf::from(REPORT_DIR),
        quiet: false,
        options: TrialOptions::default(),
    };
    let mut it = std::env::args().skip(1).skip_while(|a| a == "recognise");
    while let Some(flag) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value"));
        match flag.as_str() {
            "--scene" => a.scenes.push(PathBuf::from(value("--scene")?)),
            "--system" => a.systems.push(value("--system")?),
            "--seed" => {
                a.seed = value("--seed")?
                    .parse()
                    .map_err(|e| format!("--seed: {e}"))?
            }
            "--trials" => {
                a.trials = value("--trials")?
                    .parse()
                    .map_err(|e| format!("--trials: {e}"))?;
                if a.trials == 0 {
                    return Err("--trials must be at least 1".into());
                }
            }
            "--duration" => {
                let d: f64 = value("--duration")?
                    .parse()
                    .map_err(|e| format!("--duration: {e}"))?;
                a.duration = Some(d);
            }
            "--resolution-scale" => {
                let d: f64 = value("--resolution-scale")?
                    .parse()
                    .map_err(|e| format!("--resolution-scale: {e}"))?;
                a.scale = Some(d);
            }
            "--calibration-error" => {
                a.calibration = Some(calibration_error(&value("--calibration-error")?)?)
            }
            "--out" => a.out = out_dir(&value("--out")?)?,
            "--quiet" => a.quiet = true,
            "--paper-masks" => a.options.prior_below_confidence = None,
            "--paper-lift" => {
                a.options.surface_lift = false;
                a.options.min_lift_confidence = 0.0;
                a.options.triangulate = false;
            }
            "--lift-floor" => a.options.min_lift_confidence = lift_floor(&value("--lift-floor")?)?,
            "--fixed-model" => a.options.person_model = false,
            "--no-refine" => a.options.refine = false,
            "--no-background" => a.options.background = false,
            "--no-pointing" => a.options.pointing = false,
            "--no-refine-fixed" => a.options.refine_fixed = false,
            "-h" | "--help" => {
                say!("{USAGE}");
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument `{other}`\n{USAGE}")),
        }
    }
    Ok(a)
}

/// The recognition experiment; `short` (plain `hct`): the first `SHORT_DURATION` seconds of
/// each scene unless `--duration` says otherwise.
fn run(short: bool) -> Result<(), String> {
    let mut args = parse()?;
    if short && args.duration.is_none() {
        args.duration = Some(SHORT_DURATION);
    }
    let mut scenes = if args.scenes.is_empty() {
        Scene::paper_scenes().map_err(|e| e.to_string())?
    } else {
        args.scenes
            .iter()
            .map(|p| Scene::load(p).map_err(|e| e.to_string()))
            .collect::<Result<Vec<_>, _>>()?
    };
    for s in &mut scenes {
        if let Some(d) = args.duration {
            s.duration = d;
        }
        if let Some(x) = args.scale {
            s.resolution_scale = x;
        }
        if let Some(x) = args.calibration {
            for c in &mut s.cameras {
                c.limits.calibration_error = x;
            }
        }
        s.validate().map_err(|e| e.to_string())?;
    }
    let names: Vec<String> = if args.systems.is_empty() {
        [
            "single-fixed",
            "single-active",
            "multi-fixed",
            "multi-active",
        ]
        .map(String::from)
        .to_vec()
    } else {
        args.systems.clone()
    };
    let mut summary = Summary {
        scenes: scenes.iter().map(|s| s.name.clone()).collect(),
        systems: names.clone(),
        trials: Vec::new(),
    };
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    // Every name is checked before any work starts.
    let mut runs = Vec::new();
    for scene in &scenes {
        for name in &names {
            let system = VisualSystem::by_name(name, scene).ok_or(format!(
                "unknown system `{name}` (known: {})",
                VisualSystem::NAMES.join(", ")
            ))?;
            system.scene_for(scene).map_err(|e| e.to_string())?;
            runs.push((scene, name, system));
        }
    }
    for (scene, name, system) in &runs {
        for trial in 0..args.trials {
            let seed = trial_seed(args.seed, trial as u64);
            let quiet = args.quiet;
            let label = format!(
                "{} | {} | trial {}/{}",
                scene.name,
                name,
                trial + 1,
                args.trials
            );
            let mut progress = |f: usize, n: usize| {
                if !quiet && (f.is_multiple_of(25) || f == n) {
                    eprint!("\r[{label}] frame {f}/{n}");
                    let _ = std::io::stderr().flush();
                }
            };
            // The report's pictures come from each scene's and system's first trial.
            let options = TrialOptions {
                pictures: trial == 0,
                ..args.options
            };
            let r = run_trial(scene, system, seed, &options, &mut progress)
                .map_err(|e| format!("{label}: {e}"))?;
            if !quiet {
                eprintln!(" ({:.1} s)", r.seconds);
            }
            summary.trials.push(r);
        }
    }
    // Console summary.
    say!(
        "{:<20} {:<14} {:>17} {:>8} {:>22} {:>22}",
        "scene",
        "system",
        "accuracy",
        "recall",
        "keypoint 3D mm (mean/p95)",
        "axis deg (mean/p95)"
    );
    for sc in summary
        .scenes
        .iter()
        .map(|s| Some(s.as_str()))
        .chain([None])
    {
        for sy in &summary.systems {
            let acc = summary.accuracies(sc, sy);
            let m = summary.pooled(sc, sy);
            let (am, asd) = mean_sd(&acc).unzip();
            say!(
                "{:<20} {:<14} {:>8} ± {:<6} {:>8} {:>10} / {:<9} {:>10} / {:<9}",
                sc.unwrap_or("total"),
                sy,
                fmt_opt(am, 4),
                fmt_opt(asd, 4),
                fmt_opt(m.recall(), 4),
                fmt_opt(m.tree_mm.mean(), 1),
                fmt_opt(m.tree_mm.quantile(0.95), 1),
                fmt_opt(m.axis_deg.mean(), 1),
                fmt_opt(m.axis_deg.quantile(0.95), 1),
            );
        }
    }
    report::write(&args.out, &summary, &command)
        .map_err(|e| format!("cannot write the report to {}: {e}", args.out.display()))?;
    say!("report: {}", args.out.join("report.md").display());
    Ok(())
}

const AVOID_USAGE: &str =
    "usage: hct avoid [--system {single,multi}-{fixed,active,greedy,torso}]... \
[--trials N] [--seed N] [--scene FILE] [--resolution-scale X] [--lift-floor CONFIDENCE] \
[--true-person] [--no-pointing] [--no-refine-fixed] [--calibration-error DEG] [--out DIR] [--quiet]";

/// `hct avoid`: the avoidance experiment (the closed loop, paper section 5.4): every phase
/// of the avoidance scene, `--trials` trials per phase and system.
fn run_avoid(argv: &[String]) -> Result<Vec<hct_cli::avoid::AvoidanceRecord>, String> {
    let mut systems: Vec<String> = Vec::new();
    let (mut trials, mut seed, mut quiet) = (1usize, 1u64, false);
    let mut scene_file: Option<PathBuf> = None;
    let mut scale: Option<f64> = None;
    let mut calibration: Option<f64> = None;
    let mut out = PathBuf::from(REPORT_DIR);
    let mut options = TrialOptions::default();
    let mut it = argv.iter();
    while let Some(flag) = it.next() {
        let mut value = |name: &str| it.next().cloned().ok_or(format!("{name} needs a value"));
        match flag.as_str() {
            "--system" => systems.push(value("--system")?),
            "--trials" => {
                trials = value("--trials")?
                    .parse()
                    .map_err(|e| format!("--trials: {e}"))?;
                if trials == 0 {
                    return Err("--trials must be at least 1".into());
                }
            }
            "--seed" => {
                seed = value("--seed")?
                    .parse()
                    .map_err(|e| format!("--seed: {e}"))?
            }
            "--scene" => scene_file = Some(PathBuf::from(value("--scene")?)),
            "--resolution-scale" => {
                scale = Some(
                    value("--resolution-scale")?
                        .parse()
                        .map_err(|e| format!("--resolution-scale: {e}"))?,
                )
            }
            "--lift-floor" => options.min_lift_confidence = lift_floor(&value("--lift-floor")?)?,
            "--true-person" => options.true_person = true,
            "--calibration-error" => {
                calibration = Some(calibration_error(&value("--calibration-error")?)?)
            }
            "--no-pointing" => options.pointing = false,
            "--no-refine-fixed" => options.refine_fixed = false,
            "--out" => out = out_dir(&value("--out")?)?,
            "--quiet" => quiet = true,
            "-h" | "--help" => {
                say!("{AVOID_USAGE}");
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument `{other}`\n{AVOID_USAGE}")),
        }
    }
    let mut base = match &scene_file {
        Some(p) => Scene::load(p).map_err(|e| e.to_string())?,
        None => Scene::avoidance_scene().map_err(|e| e.to_string())?,
    };
    if let Some(x) = scale {
        base.resolution_scale = x;
    }
    if let Some(x) = calibration {
        for c in &mut base.cameras {
            c.limits.calibration_error = x;
        }
    }
    base.validate().map_err(|e| e.to_string())?;
    let phases = hct_cli::avoid::phase_names(&base);
    if phases.is_empty() {
        return Err(format!("scene `{}` has no [avoidance] phases", base.name));
    }
    if systems.is_empty() {
        systems = [
            "multi-active",
            "single-active",
            "multi-fixed",
            "single-fixed",
        ]
        .map(String::from)
        .to_vec();
    }
    let mut resolved = Vec::new();
    for name in &systems {
        let system = VisualSystem::by_name(name, &base).ok_or(format!(
            "unknown system `{name}` (known: {})",
            VisualSystem::NAMES.join(", ")
        ))?;
        system.scene_for(&base).map_err(|e| e.to_string())?;
        resolved.push(system);
    }
    let mut records = Vec::new();
    for system in &resolved {
        for (p, phase) in phases.iter().enumerate() {
            for trial in 0..trials {
                let s = trial_seed(seed, (p * trials + trial) as u64);
                let r = hct_cli::avoid::run_avoidance_trial(&base, p, system, trial, s, &options)
                    .map_err(|e| format!("{} | {phase} | trial {trial}: {e}", system.name))?;
                if !quiet {
                    eprintln!(
                        "[{} | {phase} | trial {}/{trials}] success {} contact {} least separation {:.3} m",
                        system.name,
                        trial + 1,
                        r.success,
                        r.contact,
                        r.min_true_separation_m
                    );
                }
                records.push(r);
            }
        }
    }
    for system in &resolved {
        let rs: Vec<_> = records.iter().filter(|r| r.system == system.name).collect();
        say!(
            "{:<14} success {}/{}  contacts {} (the arm moving in {})",
            system.name,
            rs.iter().filter(|r| r.success).count(),
            rs.len(),
            rs.iter().filter(|r| r.contact).count(),
            rs.iter().filter(|r| r.contact_moving).count()
        );
    }
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    hct_cli::avoid::write_report(&out, &records, &command)
        .map_err(|e| format!("cannot write the report to {}: {e}", out.display()))?;
    say!("report: {}", out.join("avoidance.md").display());
    Ok(records)
}

/// Where the reports go unless `--out` says otherwise.
const REPORT_DIR: &str = "target/hct-report";

/// The seconds of each scene plain `hct` runs.
const SHORT_DURATION: f64 = 12.0;

/// Plain `hct` (the README's main command): the recognition experiment on the first
/// [`SHORT_DURATION`] seconds of each scene, then a short avoidance experiment
/// (multi-active, one trial per phase) into the same report, its records added to
/// `results.json` as `avoidance`.
fn run_both() -> Result<(), String> {
    run(true)?;
    let out = PathBuf::from(REPORT_DIR);
    let argv: Vec<String> = ["--system", "multi-active", "--out", REPORT_DIR]
        .map(String::from)
        .to_vec();
    let records = run_avoid(&argv)?;
    hct_cli::avoid::merge_into_results(&out, &records)
        .map_err(|e| format!("cannot add the avoidance to {}: {e}", out.display()))
}

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let result = match argv.first().map(String::as_str) {
        Some("avoid") => run_avoid(&argv[1..]).map(|_| ()),
        None => run_both(),
        _ => run(false),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hct: {e}");
            ExitCode::FAILURE
        }
    }
}
