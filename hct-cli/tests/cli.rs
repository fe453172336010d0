//! The `hct` program on the bugs found by hand (issue 18, part 3): a huge seed, a scene name
//! with XML's special characters, a custom scene drawn against the paper, a misspelt system.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::path::PathBuf;
use std::process::{Command, Output};

use hct_cli::experiment::trial_seed;
use hct_cli::report::{accuracy_svg, paper_column, Summary};

fn hct() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hct"))
}

/// `hct ARGS --quiet --scene SCENE --out OUT`, which must succeed.
fn run_quietly_on(scene: &std::path::Path, out: &std::path::Path, args: &[&str]) -> Output {
    let o = hct()
        .args(args)
        .args(["--quiet", "--scene"])
        .arg(scene)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hct-cli-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn the_largest_seed_runs_and_trial_seeds_do_not_collide() {
    let out = out_dir("seed");
    let o = hct()
        .args([
            "--seed",
            "18446744073709551615",
            "--system",
            "single-fixed",
            "--duration",
        ])
        .args(["0.3", "--resolution-scale", "0.25", "--quiet", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("report.md").exists());
    // Seeds 1 and 2^61 + 1 gave the same trials with `seed * 1000 + i` (it wraps).
    let a: Vec<u64> = (0..4).map(|i| trial_seed(1, i)).collect();
    let b: Vec<u64> = (0..4)
        .map(|i| trial_seed(2_305_843_009_213_693_953, i))
        .collect();
    assert!(a.iter().all(|x| !b.contains(x)));
    assert_eq!(trial_seed(7, 3), trial_seed(7, 3));
    assert_ne!(trial_seed(7, 3), trial_seed(7, 4));
}

#[test]
fn a_negative_calibration_error_fails_before_any_trial() {
    for sub in [&[][..], &["avoid"][..]] {
        let out = out_dir("calibration");
        let o = hct()
            .args(sub)
            .args(["--calibration-error", "-0.5", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("--calibration-error: -0.5"), "{err}");
        assert!(!out.exists());
    }
}

#[test]
fn a_misspelt_system_fails_before_any_trial_and_writes_no_report() {
    let out = out_dir("system");
    let o = hct()
        .args([
            "--system",
            "single-fixed",
            "--system",
            "multi-psychic",
            "--duration",
            "0.3",
        ])
        .args(["--resolution-scale", "0.25", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("unknown system `multi-psychic`"), "{err}");
    assert!(!err.contains("frame"), "a trial ran first: {err}");
    assert!(!out.exists());
}

#[test]
fn scene_names_are_escaped_in_the_figure_and_custom_scenes_get_no_paper_value() {
    let dir = out_dir("scene");
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../hct-sim/scenes/scene1_assembly.toml"),
    )
    .unwrap()
    .replace("name = \"scene1-assembly\"", "name = \"a<b & c\"");
    let scene = dir.join("odd.toml");
    std::fs::write(&scene, text).unwrap();
    let out = dir.join("report");
    run_quietly_on(
        &scene,
        &out,
        &[
            "--system",
            "single-fixed",
            "--duration",
            "0.3",
            "--resolution-scale",
            "0.25",
        ],
    );
    let svg = std::fs::read_to_string(out.join("accuracy.svg")).unwrap();
    assert!(
        svg.contains("a&lt;b &amp; c") && !svg.contains("a<b"),
        "{svg}"
    );
    roxmltree::Document::parse(&svg).unwrap();
    // One custom scene in the first position is not the paper's scene 1.
    assert_eq!(paper_column(Some("a<b & c"), &["a<b & c".into()]), None);
    assert_eq!(paper_column(None, &["a<b & c".into()]), None);
    let paper: Vec<String> = ["scene3-enter-leave", "scene1-assembly", "scene2-reach"]
        .map(String::from)
        .to_vec();
    assert_eq!(paper_column(Some("scene3-enter-leave"), &paper), Some(2));
    assert_eq!(paper_column(None, &paper), Some(3));
    let empty = Summary {
        scenes: vec!["a<b & c".into()],
        systems: vec!["single-fixed".into()],
        trials: Vec::new(),
    };
    let svg = accuracy_svg(&empty).unwrap();
    assert!(!svg.contains("a<b"));
    roxmltree::Document::parse(&svg).unwrap();
}

#[test]
fn avoid_checks_its_arguments_before_any_trial_and_writes_table_4() {
    for bad in [
        &["avoid", "--system", "nope"][..],
        &["avoid", "--trials", "0"][..],
        &["avoid", "--bogus"][..],
        &["avoid", "--lift-floor", "1.5"][..],
        &["avoid", "--lift-floor", "high"][..],
        &["avoid", "--scene", "/nonexistent/scene.toml"][..],
        // `--out ''` wrote into the current directory (issue 19).
        &["avoid", "--out", ""][..],
        &["--out", ""][..],
    ] {
        let o = hct().args(bad).output().unwrap();
        assert!(!o.status.success(), "{bad:?} succeeded");
        assert!(!String::from_utf8_lossy(&o.stderr).is_empty());
    }
    // A recognition scene has no phases: a clear error, not an empty report.
    let dir = out_dir("avoid-scene");
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("s.toml");
    std::fs::write(
        &scene,
        include_str!("../../hct-sim/scenes/scene1_assembly.toml"),
    )
    .unwrap();
    let o = hct()
        .args(["avoid", "--scene"])
        .arg(&scene)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no [avoidance] phases"));
    // The records' writer: Table 4 beside the paper's, and the JSON keys the issue names.
    let base = hct_sim::scene::Scene::avoidance_scene().unwrap();
    assert_eq!(hct_cli::avoid::phase_names(&base).len(), 4);
    let record = hct_cli::avoid::AvoidanceRecord {
        system: "multi-active".into(),
        phase: "pick_descent".into(),
        trial: 0,
        seed: 1,
        height: 1.7,
        success: true,
        contact: false,
        contact_moving: false,
        contact_joint_speed: 0.0,
        min_true_separation_m: 0.2,
        nominal_s: 2.0,
        completed_s: Some(2.5),
        time_lost_s: 0.5,
        replans: 1,
        ee_path_m: 0.6,
        limit_ratio: [0.5, 0.5, 0.5],
        cycle_ms_p50: 3.0,
        cycle_ms_p99: 9.0,
        cycle_ms: vec![3.0, 9.0],
        stage_ms: Default::default(),
        ee_yz: vec![[0.0, 1.0]],
        separation: vec![[0.0, 0.2]],
        wrist: [0.6, 0.1, 1.2],
        trace: vec![
            hct_cli::avoid::CycleTrace {
                t: 0.8,
                status: hct_control::ControlStatus::Waiting,
                blocked: false,
                plan: Some(hct_plan::PlanStatus::InvalidGoal),
                speed_scale: None,
                clearance: None,
                binding: None,
                true_separation: 0.3,
            },
            hct_cli::avoid::CycleTrace {
                t: 0.9,
                status: hct_control::ControlStatus::Moving,
                blocked: false,
                plan: None,
                speed_scale: Some(0.2),
                clearance: Some(0.1),
                binding: Some((1, 0.33)),
                true_separation: 0.3,
            },
        ],
    };
    let out = out_dir("avoid-report");
    hct_cli::avoid::write_report(
        &out,
        std::slice::from_ref(&record),
        "hct avoid",
        &Default::default(),
    )
    .unwrap();
    let md = std::fs::read_to_string(out.join("avoidance.md")).unwrap();
    assert!(md.contains("| multi-active | 1/1 | 12 | 0 | 0 |"), "{md}");
    assert!(md.contains("p50 3.0 ms, p99 9.0 ms"), "{md}");
    // What held the arm: one frame waiting, one slowed by the head padded 330 mm.
    assert!(
        md.contains("| multi-active | 2 | 50 % | 0 % | 50 % | head 100 % (330 mm) |"),
        "{md}"
    );
    let svg = std::fs::read_to_string(out.join("avoidance.svg")).unwrap();
    assert!(
        svg.contains("<circle") && svg.contains("<polyline"),
        "{svg}"
    );
    // Plain `hct` adds the records to the recognition's results.json and report.
    std::fs::write(
        out.join("results.json"),
        r#"{"command": "hct", "trials": [], "avoidance": []}"#,
    )
    .unwrap();
    std::fs::write(out.join("report.md"), "# hct\n").unwrap();
    hct_cli::avoid::merge_into_results(&out, std::slice::from_ref(&record)).unwrap();
    let merged: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(merged["avoidance"][0]["phase"], "pick_descent");
    assert!(std::fs::read_to_string(out.join("report.md"))
        .unwrap()
        .contains("avoidance.md"));
    std::fs::write(out.join("results.json"), "[]").unwrap();
    assert!(hct_cli::avoid::merge_into_results(&out, &[record]).is_err());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("avoidance.json")).unwrap())
            .unwrap();
    let r = &json["avoidance"][0];
    for key in [
        "system",
        "phase",
        "trial",
        "success",
        "contact",
        "min_true_separation_m",
        "time_lost_s",
        "replans",
        "ee_path_m",
        "cycle_ms_p50",
        "cycle_ms_p99",
    ] {
        assert!(!r[key].is_null(), "{key} missing");
    }
}

/// `hct … | head -n1`: a closed stdout is a quiet exit with the report still written, not a
/// panic (issue 19, P5).
#[test]
fn a_closed_stdout_is_a_quiet_exit() {
    let out = out_dir("closed-pipe");
    let mut child = hct()
        .args([
            "--duration",
            "0.3",
            "--resolution-scale",
            "0.25",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Close the reading end before the run prints its table.
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    assert!(
        o.status.success(),
        "exit {:?}: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).trim().is_empty());
    assert!(out.join("report.md").exists());
}

/// Scene 3's first half second has nobody to measure: empty samples print as "–" on the
/// console and in the report, never as NaN (issue 19).
#[test]
fn empty_samples_print_as_a_dash_not_nan() {
    let out = out_dir("empty-samples");
    let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../hct-sim/scenes/scene3_enter_leave.toml");
    let o = run_quietly_on(
        &scene,
        &out,
        &["--duration", "0.5", "--resolution-scale", "0.25"],
    );
    let console = String::from_utf8_lossy(&o.stdout);
    assert!(
        console.contains('–') && !console.contains("NaN"),
        "{console}"
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(!report.contains("NaN"), "{report}");
}

/// `--config FILE` (issue 18, part 3): a TOML file's `[recognise]` table sets the run, the
/// command line wins over it, and a misspelt key or a bad value in it — in its `[body]`
/// table too — is an error that names the file before any trial runs; `hct recognise` is
/// the same run as plain flags.
#[test]
fn a_config_file_sets_the_run_and_the_command_line_wins() {
    let dir = out_dir("config");
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("run.toml");
    std::fs::write(
        &config,
        "[recognise]\nsystems = [\"single-fixed\"]\nduration = 0.3\nresolution-scale = 0.25\nquiet = true\n\
         [belief]\nmeasurement_sigma = 0.05\n[controller.ssm]\nintrusion = 0.2\n",
    )
    .unwrap();
    let out = dir.join("a");
    let o = hct()
        .arg("recognise")
        .arg("--config")
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let results = std::fs::read_to_string(out.join("results.json")).unwrap();
    assert!(results.contains("single-fixed") && !results.contains("multi-fixed"));
    // The library's tables reach the run and its record.
    let json: serde_json::Value = serde_json::from_str(&results).unwrap();
    assert_eq!(json["settings"]["belief"]["measurement_sigma"], 0.05);
    assert_eq!(json["settings"]["controller"]["ssm"]["intrusion"], 0.2);
    assert_eq!(json["settings"]["command"]["cycles"], 3, "a default kept");
    // The command line's system wins.
    let out = dir.join("b");
    let o = hct()
        .args(["--system", "multi-fixed", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let results = std::fs::read_to_string(out.join("results.json")).unwrap();
    assert!(results.contains("multi-fixed") && !results.contains("single-fixed"));
    // A misspelt key, a bad value: errors naming the file, no report.
    for (name, text) in [
        ("typo.toml", "[recognise]\nsytems = [\"single-fixed\"]\n"),
        ("bad.toml", "[recognise]\nsystems = [\"multi-psychic\"]\n"),
        ("zero.toml", "[avoid]\ntrials = 0\n"),
        ("body_typo.toml", "[body]\ninside_torsoo = 0.1\n"),
        ("body_bad.toml", "[body]\ninside_torso = -1.0\n"),
        ("planner_typo.toml", "[planner]\ngoal_biass = 0.1\n"),
        ("planner_bad.toml", "[planner]\ngoal_bias = 2.0\n"),
        ("ssm_typo.toml", "[controller.ssm]\nreaction = 0.1\n"),
        ("table_typo.toml", "[horizons]\nbeam = 4\n"),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let out = dir.join(format!("out-{name}"));
        let o = hct()
            .arg("--config")
            .arg(&path)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(!o.status.success(), "{name} succeeded");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("--config") && err.contains(name), "{err}");
        assert!(!out.exists());
    }
}

/// `--help` lists every option with its default, for the run and for `avoid`.
#[test]
fn help_lists_every_option_and_its_default() {
    for (sub, flags) in [
        (
            &[][..],
            &[
                "--scene",
                "--system",
                "--seed",
                "--trials",
                "--duration",
                "--resolution-scale",
                "--calibration-error",
                "--out",
                "--quiet",
                "--paper-masks",
                "--paper-lift",
                "--lift-floor",
                "--fixed-model",
                "--no-refine",
                "--no-background",
                "--no-pointing",
                "--no-refine-fixed",
                "--config",
                "[default: 1]",
            ][..],
        ),
        (
            &["avoid"][..],
            &[
                "--system",
                "--trials",
                "--seed",
                "--scene",
                "--true-person",
                "--config",
                "[default: 1]",
            ][..],
        ),
    ] {
        let o = hct().args(sub).arg("--help").output().unwrap();
        assert!(o.status.success());
        let text = String::from_utf8_lossy(&o.stdout);
        for f in flags {
            assert!(text.contains(f), "{sub:?} --help lacks {f}:\n{text}");
        }
    }
}
