//! `hct`: runs the perception pipeline and the closed loop on the simulated cell and writes a
//! report.
//!
//! ```text
//! hct                          both experiments, short (the README's main command)
//! hct [recognise] [OPTIONS]    the recognition experiment (paper section 5.2)
//! hct avoid [OPTIONS]          the avoidance experiment (paper section 5.4)
//! hct --help, hct avoid --help every option, its meaning and its default
//! ```
//!
//! The command line is clap's: every value is checked while parsing (an unknown system, a
//! trial count of 0, a confidence outside `[0, 1]`, an empty `--out`, a misspelt flag are
//! errors before any trial runs). `--config FILE` reads a TOML file whose `[recognise]` and
//! `[avoid]` tables hold the same settings by the same names (`scenes` and `systems` as
//! lists); a value on the command line wins. Its other tables hold every library setting of
//! both experiments, one table per stage (`hct_cli::settings::RunSettings`: `[body]` the body
//! estimate's `BodySettings`, `[padding]`, `[shape]`, `[pointing]`, `[triangulation]`,
//! `[horizon]`, `[command]`, `[belief]`, `[controller]`, `[planner]`, `[tracker]`), each by its
//! settings struct's field names and checked by its `validate`; the experiments apply the
//! scene and the switches over them. Trial `i` of a run with seed `s` uses seed
//! `trial_seed(s, i)` (a mixing function), the same for every system, so systems see the
//! same person. `--lift-floor` wins over `--paper-lift`'s floor of 0.

use std::io::{IsTerminal as _, Write as _};
use std::path::PathBuf;
use std::process::ExitCode;

use hct_cli::experiment::{run_trial, trial_seed, TrialOptions, VisualSystem};
use hct_cli::report::{self, fmt_opt, mean_sd, Summary};
use hct_cli::settings::RunSettings;
use hct_sim::scene::Scene;

use clap::{Parser, Subcommand};
use serde::Deserialize;

/// `hct`'s command line (clap). Every value is checked while parsing, before any work.
#[derive(Parser, Debug)]
#[command(
    name = "hct",
    version,
    about = "Runs hct's perception and closed loop on the simulated robot cell and writes a report",
    long_about = "Runs hct's perception and closed loop on the simulated robot cell and writes a \
report.\n\nPlain `hct` (no arguments) runs both experiments short: the recognition experiment \
on the first 12 s of the paper's three scenes, then the avoidance experiment (multi-active, one \
trial per phase), into target/hct-report. `hct [OPTIONS]` and `hct recognise [OPTIONS]` run \
the recognition experiment; `hct avoid [OPTIONS]` the avoidance experiment. A value given on \
the command line wins over the same one in `--config FILE`. Beside its `[recognise]` and \
`[avoid]` tables, that file sets every library setting of both experiments, one table per \
stage, each by its settings struct's field names (hct_cli::settings::RunSettings): `[body]`, \
`[padding]`, `[shape]`, `[pointing]`, `[triangulation]`, `[horizon]`, `[command]`, `[belief]`, \
`[controller]`, `[planner]`, `[tracker]`; results.json records them all.\n\nThe library's \
warnings go to stderr; `RUST_LOG=debug hct ...` also shows its diagnostics (replans that \
failed, cameras whose pointing could not be refined), `RUST_LOG=hct_control=debug` one \
crate's.",
    args_conflicts_with_subcommands = true,
    allow_negative_numbers = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    recognise: RecogniseArgs,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The recognition experiment (paper section 5.2): every scene × system × trial.
    #[command(allow_negative_numbers = true)]
    Recognise(RecogniseArgs),
    /// The avoidance experiment (the closed loop of the paper's section 5.4): every phase of
    /// the avoidance scene, `--trials` trials per phase and system.
    #[command(allow_negative_numbers = true)]
    Avoid(AvoidArgs),
}

/// The recognition experiment's settings: on the command line, or in the `[recognise]`
/// table of a `--config` file (the same names).
#[derive(clap::Args, Debug, Default, Clone, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
struct RecogniseArgs {
    /// A scene file (TOML, `hct-sim/scenes/`); repeat for several. Default: the paper's three.
    #[arg(long = "scene", value_name = "FILE")]
    #[serde(rename = "scenes")]
    scenes: Vec<PathBuf>,
    /// A visual system, `{single,multi}-{fixed,active,greedy,torso}`; repeat for several.
    /// Default: single-fixed, single-active, multi-fixed, multi-active.
    #[arg(long = "system", value_name = "NAME", value_parser = system_name)]
    #[serde(rename = "systems")]
    systems: Vec<String>,
    /// The run's seed; trial i uses a mix of it and i, the same for every system [default: 1].
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
    /// Trials per scene and system, at least 1 [default: 1].
    #[arg(long, value_name = "N", value_parser = trials)]
    trials: Option<usize>,
    /// Seconds of each scene [default: the scene's; plain `hct`: 12].
    #[arg(long, value_name = "SECONDS", value_parser = positive("--duration"))]
    duration: Option<f64>,
    /// Scales every camera's resolution [default: the scene's, 1].
    #[arg(long = "resolution-scale", value_name = "X", value_parser = positive("--resolution-scale"))]
    resolution_scale: Option<f64>,
    /// Every camera's extrinsic calibration error, σ per axis in degrees, drawn once per
    /// trial and invisible to its reported pose [default: the scene's, 0].
    #[arg(long = "calibration-error", value_name = "DEG", value_parser = calibration_error)]
    calibration_error: Option<f64>,
    /// Where the report goes [default: target/hct-report].
    #[arg(long, value_name = "DIR", value_parser = out_dir)]
    out: Option<PathBuf>,
    /// No progress on stderr.
    #[arg(long)]
    quiet: bool,
    /// Masks from Eq. 12 as written (absent keypoints keep the detector's guess) instead of
    /// the previous estimate below confidence 0.1.
    #[arg(long = "paper-masks")]
    paper_masks: bool,
    /// Lifts at the depth read (Eq. 7 as written), whatever the confidence, without
    /// triangulating hidden lifts.
    #[arg(long = "paper-lift")]
    paper_lift: bool,
    /// Lift a present keypoint only from this frame's confidence (in [0, 1]) [default: 0.1].
    #[arg(long = "lift-floor", value_name = "CONFIDENCE", value_parser = lift_floor)]
    lift_floor: Option<f64>,
    /// Fit the 1.75 m default body instead of the person's estimated one.
    #[arg(long = "fixed-model")]
    fixed_model: bool,
    /// Keep the hierarchical estimate without the joint 24-DOF refinement.
    #[arg(long = "no-refine")]
    no_refine: bool,
    /// Keep the points on the scene's static boxes in the keypart clouds.
    #[arg(long = "no-background")]
    no_background: bool,
    /// Trust the active cameras' encoders instead of refining their pointing.
    #[arg(long = "no-pointing")]
    no_pointing: bool,
    /// Refine the active cameras' pointing but trust the fixed cameras' extrinsics.
    #[arg(long = "no-refine-fixed")]
    no_refine_fixed: bool,
    /// A TOML file whose `[recognise]` table holds any of these settings (kebab-case names;
    /// `scenes` and `systems` are lists).
    #[arg(long, value_name = "FILE")]
    #[serde(skip)]
    config: Option<PathBuf>,
}

/// The avoidance experiment's settings: on the command line, or in the `[avoid]` table of a
/// `--config` file.
#[derive(clap::Args, Debug, Default, Clone, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
struct AvoidArgs {
    /// A visual system; repeat for several. Default: multi-active, single-active,
    /// multi-fixed, single-fixed.
    #[arg(long = "system", value_name = "NAME", value_parser = system_name)]
    #[serde(rename = "systems")]
    systems: Vec<String>,
    /// Trials per phase and system, at least 1 [default: 1].
    #[arg(long, value_name = "N", value_parser = trials)]
    trials: Option<usize>,
    /// The run's seed [default: 1].
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
    /// A scene file with an `[avoidance]` table [default: the embedded avoidance scene].
    #[arg(long, value_name = "FILE")]
    scene: Option<PathBuf>,
    /// Scales every camera's resolution [default: the scene's, 1].
    #[arg(long = "resolution-scale", value_name = "X", value_parser = positive("--resolution-scale"))]
    resolution_scale: Option<f64>,
    /// Lift a present keypoint only from this frame's confidence (in [0, 1]) [default: 0.1].
    #[arg(long = "lift-floor", value_name = "CONFIDENCE", value_parser = lift_floor)]
    lift_floor: Option<f64>,
    /// Give the controller the simulator's true person (padded by the body-shape margins)
    /// instead of the estimate: the loop's ceiling with a perfect estimate.
    #[arg(long = "true-person")]
    true_person: bool,
    /// Trust the active cameras' encoders instead of refining their pointing.
    #[arg(long = "no-pointing")]
    no_pointing: bool,
    /// Refine the active cameras' pointing but trust the fixed cameras' extrinsics.
    #[arg(long = "no-refine-fixed")]
    no_refine_fixed: bool,
    /// Every camera's extrinsic calibration error, σ per axis in degrees [default: 0].
    #[arg(long = "calibration-error", value_name = "DEG", value_parser = calibration_error)]
    calibration_error: Option<f64>,
    /// Where `avoidance.md` and `avoidance.json` go [default: target/hct-report].
    #[arg(long, value_name = "DIR", value_parser = out_dir)]
    out: Option<PathBuf>,
    /// No per-trial lines on stderr.
    #[arg(long)]
    quiet: bool,
    /// A TOML file whose `[avoid]` table holds any of these settings.
    #[arg(long, value_name = "FILE")]
    #[serde(skip)]
    config: Option<PathBuf>,
}

/// A `--config` file: a `[recognise]` and an `[avoid]` table with the command lines'
/// settings, and the library's settings for both experiments in the tables of
/// [`RunSettings`] (`[body]`, `[padding]`, `[shape]`, `[pointing]`, `[triangulation]`,
/// `[horizon]`, `[command]`, `[belief]`, `[controller]`, `[planner]`, `[tracker]`: each
/// settings struct by its field names; a table or field left out keeps its default).
#[derive(Debug, Default)]
struct ConfigFile {
    recognise: RecogniseArgs,
    avoid: AvoidArgs,
    settings: RunSettings,
}

/// The config file at `path`; errors name the file (and the table).
fn read_config(path: &std::path::Path) -> Result<ConfigFile, String> {
    let in_file = |e: String| format!("--config {}: {e}", path.display());
    let text = std::fs::read_to_string(path).map_err(|e| in_file(e.to_string()))?;
    // The command lines' tables apart, the rest is the library's (unknown tables and keys
    // are errors in both).
    let mut table: toml::Table = toml::from_str(&text).map_err(|e| in_file(e.to_string()))?;
    let mut take = |name: &str| table.remove(name);
    let recognise: RecogniseArgs = take("recognise")
        .map(|v| v.try_into())
        .transpose()
        .map_err(|e| in_file(format!("[recognise]: {e}")))?
        .unwrap_or_default();
    let avoid: AvoidArgs = take("avoid")
        .map(|v| v.try_into())
        .transpose()
        .map_err(|e| in_file(format!("[avoid]: {e}")))?
        .unwrap_or_default();
    // Each table alone first, so an error names its table.
    for (name, value) in &table {
        let one = toml::Table::from_iter([(name.clone(), value.clone())]);
        toml::Value::Table(one)
            .try_into::<RunSettings>()
            .map_err(|e| in_file(format!("[{name}]: {e}")))?;
    }
    let settings: RunSettings = toml::Value::Table(table)
        .try_into()
        .map_err(|e| in_file(e.to_string()))?;
    settings.validate().map_err(in_file)?;
    let c = ConfigFile {
        recognise,
        avoid,
        settings,
    };
    // The file's values get the command line's checks.
    for name in c.recognise.systems.iter().chain(&c.avoid.systems) {
        system_name(name).map_err(in_file)?;
    }
    for t in [c.recognise.trials, c.avoid.trials].into_iter().flatten() {
        trials(&t.to_string()).map_err(in_file)?;
    }
    for d in [c.recognise.calibration_error, c.avoid.calibration_error]
        .into_iter()
        .flatten()
    {
        calibration_error(&d.to_string()).map_err(in_file)?;
    }
    for l in [c.recognise.lift_floor, c.avoid.lift_floor]
        .into_iter()
        .flatten()
    {
        lift_floor(&l.to_string()).map_err(in_file)?;
    }
    for (name, v) in [
        ("duration", c.recognise.duration),
        ("resolution-scale", c.recognise.resolution_scale),
        ("resolution-scale", c.avoid.resolution_scale),
    ] {
        if let Some(v) = v {
            positive(name)(&v.to_string()).map_err(in_file)?;
        }
    }
    for o in [&c.recognise.out, &c.avoid.out].into_iter().flatten() {
        out_dir(&o.to_string_lossy()).map_err(in_file)?;
    }
    Ok(c)
}

impl RecogniseArgs {
    /// The command line's values, the file's where the command line has none.
    fn or(mut self, file: RecogniseArgs) -> Self {
        if self.scenes.is_empty() {
            self.scenes = file.scenes;
        }
        if self.systems.is_empty() {
            self.systems = file.systems;
        }
        self.seed = self.seed.or(file.seed);
        self.trials = self.trials.or(file.trials);
        self.duration = self.duration.or(file.duration);
        self.resolution_scale = self.resolution_scale.or(file.resolution_scale);
        self.calibration_error = self.calibration_error.or(file.calibration_error);
        self.out = self.out.or(file.out);
        self.lift_floor = self.lift_floor.or(file.lift_floor);
        self.quiet |= file.quiet;
        self.paper_masks |= file.paper_masks;
        self.paper_lift |= file.paper_lift;
        self.fixed_model |= file.fixed_model;
        self.no_refine |= file.no_refine;
        self.no_background |= file.no_background;
        self.no_pointing |= file.no_pointing;
        self.no_refine_fixed |= file.no_refine_fixed;
        self
    }

    /// The trial options these settings ask for.
    fn options(&self) -> TrialOptions {
        let mut o = TrialOptions::default();
        if self.paper_masks {
            o.prior_below_confidence = None;
        }
        // `--lift-floor` wins over `--paper-lift`'s floor of 0.
        if self.paper_lift {
            o.surface_lift = false;
            o.min_lift_confidence = 0.0;
            o.triangulate = false;
        }
        if let Some(c) = self.lift_floor {
            o.min_lift_confidence = c;
        }
        o.person_model = !self.fixed_model;
        o.refine = !self.no_refine;
        o.background = !self.no_background;
        o.pointing = !self.no_pointing;
        o.refine_fixed = !self.no_refine_fixed;
        o
    }
}

impl AvoidArgs {
    /// The command line's values, the file's where the command line has none.
    fn or(mut self, file: AvoidArgs) -> Self {
        if self.systems.is_empty() {
            self.systems = file.systems;
        }
        self.trials = self.trials.or(file.trials);
        self.seed = self.seed.or(file.seed);
        self.scene = self.scene.or(file.scene);
        self.resolution_scale = self.resolution_scale.or(file.resolution_scale);
        self.lift_floor = self.lift_floor.or(file.lift_floor);
        self.calibration_error = self.calibration_error.or(file.calibration_error);
        self.out = self.out.or(file.out);
        self.true_person |= file.true_person;
        self.no_pointing |= file.no_pointing;
        self.no_refine_fixed |= file.no_refine_fixed;
        self.quiet |= file.quiet;
        self
    }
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

/// `--trials`' value: at least 1.
fn trials(v: &str) -> Result<usize, String> {
    match v.parse::<usize>() {
        Ok(0) => Err("--trials must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(format!("--trials: {e}")),
    }
}

/// A parser of a finite, positive value named `name`.
fn positive(name: &'static str) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync {
    move |v: &str| match v.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        Ok(x) => Err(format!("{name}: {x} is not finite and > 0")),
        Err(e) => Err(format!("{name}: {e}")),
    }
}

/// A visual system's name, checked against the ones this build knows.
fn system_name(v: &str) -> Result<String, String> {
    if VisualSystem::NAMES.contains(&v) {
        Ok(v.to_owned())
    } else {
        Err(format!(
            "unknown system `{v}` (known: {})",
            VisualSystem::NAMES.join(", ")
        ))
    }
}

/// The recognition experiment; `short` (plain `hct`): the first `SHORT_DURATION` seconds of
/// each scene unless `--duration` says otherwise.
fn run(args: RecogniseArgs, short: bool) -> Result<(), String> {
    let (args, settings) = match &args.config {
        Some(path) => {
            let c = read_config(path)?;
            (args.clone().or(c.recognise), c.settings)
        }
        None => (args, RunSettings::default()),
    };
    let mut options = args.options();
    *options.settings = settings;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(REPORT_DIR));
    let (seed, n_trials) = (args.seed.unwrap_or(1), args.trials.unwrap_or(1));
    let duration = args.duration.or(short.then_some(SHORT_DURATION));
    let mut scenes = if args.scenes.is_empty() {
        Scene::paper_scenes().map_err(|e| e.to_string())?
    } else {
        args.scenes
            .iter()
            .map(|p| Scene::load(p).map_err(|e| e.to_string()))
            .collect::<Result<Vec<_>, _>>()?
    };
    for s in &mut scenes {
        if let Some(d) = duration {
            s.duration = d;
        }
        if let Some(x) = args.resolution_scale {
            s.resolution_scale = x;
        }
        if let Some(x) = args.calibration_error {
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
        for trial in 0..n_trials {
            let seed = trial_seed(seed, trial as u64);
            let quiet = args.quiet;
            let label = format!(
                "{} | {} | trial {}/{}",
                scene.name,
                name,
                trial + 1,
                n_trials
            );
            // A progress bar on a terminal; plain lines every 100 frames otherwise (a log).
            let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
                let b = indicatif::ProgressBar::new(0);
                b.set_style(
                    indicatif::ProgressStyle::with_template(
                        "[{msg}] {bar:30} frame {pos}/{len} {elapsed}",
                    )
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
                );
                b.set_message(label.clone());
                b
            });
            let mut progress = |f: usize, n: usize| {
                if let Some(b) = &bar {
                    b.set_length(n as u64);
                    b.set_position(f as u64);
                } else if !quiet && (f.is_multiple_of(100) || f == n) {
                    eprintln!("[{label}] frame {f}/{n}");
                }
            };
            // The report's pictures come from each scene's and system's first trial.
            let options = TrialOptions {
                pictures: trial == 0,
                ..options.clone()
            };
            let r = run_trial(scene, system, seed, &options, &mut progress)
                .map_err(|e| format!("{label}: {e}"))?;
            if let Some(b) = &bar {
                b.finish();
            }
            if !quiet {
                eprintln!("[{label}] done in {:.1} s", r.seconds);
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
    report::write(&out, &summary, &command, &options.settings)
        .map_err(|e| format!("cannot write the report to {}: {e}", out.display()))?;
    say!("report: {}", out.join("report.md").display());
    Ok(())
}

/// `hct avoid`: the avoidance experiment (the closed loop, paper section 5.4): every phase
/// of the avoidance scene, `--trials` trials per phase and system.
fn run_avoid(args: AvoidArgs) -> Result<Vec<hct_cli::avoid::AvoidanceRecord>, String> {
    let (args, settings) = match &args.config {
        Some(path) => {
            let c = read_config(path)?;
            (args.clone().or(c.avoid), c.settings)
        }
        None => (args, RunSettings::default()),
    };
    let mut systems = args.systems.clone();
    let (trials, seed, quiet) = (args.trials.unwrap_or(1), args.seed.unwrap_or(1), args.quiet);
    let (scene_file, scale, calibration) =
        (&args.scene, args.resolution_scale, args.calibration_error);
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(REPORT_DIR));
    let mut options = TrialOptions {
        settings: Box::new(settings),
        ..TrialOptions::default()
    };
    if let Some(c) = args.lift_floor {
        options.min_lift_confidence = c;
    }
    options.true_person = args.true_person;
    options.pointing = !args.no_pointing;
    options.refine_fixed = !args.no_refine_fixed;
    let mut base = match scene_file {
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
    // A progress bar over the trials on a terminal (each trial's line printed above it);
    // the lines alone otherwise (a log).
    let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
        let b = indicatif::ProgressBar::new((resolved.len() * phases.len() * trials) as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("[avoid] {bar:30} trial {pos}/{len} {elapsed}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    });
    for system in &resolved {
        for (p, phase) in phases.iter().enumerate() {
            for trial in 0..trials {
                let s = trial_seed(seed, (p * trials + trial) as u64);
                let r = hct_cli::avoid::run_avoidance_trial(&base, p, system, trial, s, &options)
                    .map_err(|e| format!("{} | {phase} | trial {trial}: {e}", system.name))?;
                let line = format!(
                    "[{} | {phase} | trial {}/{trials}] success {} contact {} least separation {:.3} m",
                    system.name,
                    trial + 1,
                    r.success,
                    r.contact,
                    r.min_true_separation_m
                );
                match &bar {
                    Some(b) => {
                        b.println(line);
                        b.inc(1);
                    }
                    None if !quiet => eprintln!("{line}"),
                    None => {}
                }
                records.push(r);
            }
        }
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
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
    hct_cli::avoid::write_report(&out, &records, &command, &options.settings)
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
    run(RecogniseArgs::default(), true)?;
    let out = PathBuf::from(REPORT_DIR);
    let records = run_avoid(AvoidArgs {
        systems: vec!["multi-active".into()],
        out: Some(out.clone()),
        ..AvoidArgs::default()
    })?;
    hct_cli::avoid::merge_into_results(&out, &records)
        .map_err(|e| format!("cannot add the avoidance to {}: {e}", out.display()))
}

fn main() -> ExitCode {
    // The library's warnings (and, with `RUST_LOG`, its diagnostics) on stderr.
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let plain = std::env::args_os().len() == 1;
    let cli = Cli::parse();
    let result = match cli.command {
        Some(Command::Avoid(a)) => run_avoid(a).map(|_| ()),
        Some(Command::Recognise(r)) => run(r, false),
        None if plain => run_both(),
        None => run(cli.recognise, false),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hct: {e}");
            ExitCode::FAILURE
        }
    }
}
