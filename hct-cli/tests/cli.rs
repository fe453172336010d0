//! The `hct` program on the bugs found by hand (issue 18, part 3): a huge seed, a scene name
//! with XML's special characters, a custom scene drawn against the paper, a misspelt system.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::path::PathBuf;
use std::process::Command;

use hct_cli::experiment::trial_seed;
use hct_cli::report::{accuracy_svg, paper_column, xml_escape, Summary};

fn hct() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hct"))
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
    let o = hct()
        .args([
            "--system",
            "single-fixed",
            "--duration",
            "0.3",
            "--resolution-scale",
            "0.25",
        ])
        .args(["--quiet", "--scene"])
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let svg = std::fs::read_to_string(out.join("accuracy.svg")).unwrap();
    assert!(
        svg.contains("a&lt;b &amp; c") && !svg.contains("a<b"),
        "{svg}"
    );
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
    assert!(!accuracy_svg(&empty).contains("a<b"));
    assert_eq!(xml_escape("<'&\">"), "&lt;&apos;&amp;&quot;&gt;");
}
