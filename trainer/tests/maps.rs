//! A user's own map file, end to end: `train`, `eval`, `render` and `simulate` take
//! `--map FILE` as they take a built-in map, and bad map files are clear errors.

use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::trainer;

#[track_caller]
fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "expected success, stderr:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[track_caller]
fn fails_with(o: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "expected failure");
    assert!(err.contains(needle), "stderr lacks {needle:?}:\n{err}");
    assert!(!err.contains("panicked"), "{err}");
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("swarmnav-maps-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The example map shipped with the repository.
fn narrows() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../sim/maps/narrows.json")
        .display()
        .to_string()
}

#[test]
fn a_user_map_trains_evaluates_and_renders_like_a_built_in_one() {
    let dir = scratch("run");
    let map = narrows();
    ok(&trainer(
        &[
            "train",
            "--preset",
            "env-4-bend",
            "--swimmers",
            "4",
            "--map",
            &map,
            "--steps",
            "512",
            "--num-steps",
            "256",
            "--eval-episodes",
            "2",
            "--out",
            "run",
            "--no-progress",
        ],
        &dir,
    ));
    // The run stores the map itself: its two posts and two wall segments.
    let config = std::fs::read_to_string(dir.join("run/config.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&config).unwrap();
    let env = &v["train"]["env"];
    assert_eq!(
        env["map"]["bounds"],
        serde_json::json!([-30.0, -40.0, 230.0, 40.0])
    );
    assert_eq!(env["map"]["obstacles"].as_array().unwrap().len(), 4);
    assert_eq!(
        env["params"]["max_steps"], 1200,
        "the preset's episode limit"
    );
    let out = ok(&trainer(&["eval", "--run", "run", "--episodes", "2"], &dir));
    assert!(out.contains("planner") && out.contains("baseline"), "{out}");
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run/eval.json")).unwrap()).unwrap();
    assert!(eval["plain_baseline"]["absorbed"].is_array());
    // The same run in a built-in map file's place: the maze, written out as JSON.
    let maze = serde_json::to_string(&sim::Map::MAZE).unwrap();
    std::fs::write(dir.join("maze.json"), maze).unwrap();
    ok(&trainer(
        &[
            "eval",
            "--run",
            "run",
            "--episodes",
            "1",
            "--map",
            "maze.json",
        ],
        &dir,
    ));
    let other: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run/eval-maze.json")).unwrap())
            .unwrap();
    assert_eq!(other["map_file"], "maze.json");
    ok(&trainer(
        &["render", "--run", "run", "--out", "ep.png"],
        &dir,
    ));
    assert!(std::fs::metadata(dir.join("ep.png")).unwrap().len() > 1000);
    ok(&trainer(
        &[
            "render",
            "--run",
            "run",
            "--out",
            "maze.png",
            "--map",
            "maze.json",
        ],
        &dir,
    ));
}

#[test]
fn simulate_runs_a_scenario_among_a_map_files_walls() {
    let dir = scratch("sim");
    // Heading +x from x = 215 at 1 um a step: the bound at x = 230 stops the swimmer.
    std::fs::write(
        dir.join("s.json"),
        r#"{"swimmers": [[215, 30, 0]], "target": [200, 0, 5], "actions": [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]}"#,
    )
    .unwrap();
    let out = ok(&trainer(
        &["simulate", "--scenario", "s.json", "--map", &narrows()],
        &dir,
    ));
    let last: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    let x = last["positions"][0][0].as_f64().unwrap();
    assert!(x < 230.0 && x > 229.99, "{x}");
    fails_with(
        &trainer(
            &["simulate", "--scenario", "s.json", "--map", "missing.json"],
            &dir,
        ),
        "cannot read missing.json",
    );
}

#[test]
fn bad_map_files_are_clear_errors() {
    let dir = scratch("bad");
    let write = |name: &str, text: &str| std::fs::write(dir.join(name), text).unwrap();
    let base = std::fs::read_to_string(narrows()).unwrap();
    write("overlap.json", &base.replace("[80, 28, 16]", "[-10, 0, 6]"));
    write(
        "wall.json",
        &base.replace("[140, -40, 150, 10]", "[140, -40, 140, 40]"),
    );
    write("inf.json", &base.replace("230", "1e39"));
    write("junk.json", "{\"bounds\": [0, 0, 1, 1]}");
    for (file, needle) in [
        ("overlap.json", "start centre is within 1 um of obstacle 0"),
        ("wall.json", "no point of the map's target box is reachable"),
        ("inf.json", "non-finite"),
        (
            "junk.json",
            "junk.json is not a map file: missing field `start`",
        ),
        ("nope.json", "cannot read nope.json"),
    ] {
        fails_with(
            &trainer(
                &[
                    "train",
                    "--preset",
                    "env-4-posts",
                    "--map",
                    file,
                    "--steps",
                    "512",
                ],
                &dir,
            ),
            needle,
        );
    }
    fails_with(
        &trainer(&["train", "--preset", "env-2", "--map", &narrows()], &dir),
        "--map applies to the env-4-* presets",
    );
}
