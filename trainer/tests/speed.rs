//! `trainer speed` end to end on tiny runs, and its bad inputs.

use std::process::Output;

mod common;
use common::trainer;

#[track_caller]
fn fails_with(o: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "expected failure");
    assert!(err.contains(needle), "expected {needle:?} in:\n{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn speed_trains_what_it_needs_once_and_writes_the_table() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "speed",
        "--only",
        "env-0-n4",
        "--train-steps",
        "2048",
        "--episodes",
        "3",
        "--out",
        "out",
    ];
    let o = trainer(&args, dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(dir.path().join("out/speed.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "preset,swimmers,method,all_in,steps");
    let methods: Vec<&str> = lines[1..]
        .iter()
        .map(|l| l.split(',').nth(2).unwrap())
        .collect();
    assert_eq!(
        methods,
        ["lower_bound", "planner", "baseline", "paper", "best"]
    );
    for f in ["speed.md", "speed.png", "episodes.csv"] {
        assert!(dir.path().join("out").join(f).exists(), "{f}");
    }
    let md = std::fs::read_to_string(dir.path().join("out/speed.md")).unwrap();
    assert!(md.contains("after training 2 run(s)"), "{md}");
    // A rerun reuses both runs and writes the same table.
    let o = trainer(&args, dir.path());
    assert!(o.status.success());
    let again = std::fs::read_to_string(dir.path().join("out/speed.csv")).unwrap();
    assert_eq!(csv, again);
    let md = std::fs::read_to_string(dir.path().join("out/speed.md")).unwrap();
    assert!(!md.contains("after training"), "{md}");
    // A folder that holds another run is refused, not overwritten.
    let o = trainer(
        &[
            "speed",
            "--only",
            "env-0-n4",
            "--episodes",
            "1",
            "--train-steps",
            "2048",
            "--out",
            "other",
            "--paper-runs",
            "out/runs/best",
        ],
        dir.path(),
    );
    fails_with(&o, "holds a env-0 run of 4 swimmers (ppo, encoding ego)");
}

#[test]
fn bad_speed_options_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&[&str], &str); 5] = [
        (&["speed", "--jobs", "0"], "--jobs must be at least 1"),
        (
            &["speed", "--episodes", "0"],
            "--episodes must be at least 1",
        ),
        (&["speed", "--hold", "0"], "--hold must be at least 1"),
        (&["speed", "--only", "env-9"], "matches no cell"),
        (&["speed", "--fan-step", "NaN"], "must be a finite number"),
    ];
    for (args, needle) in cases {
        fails_with(&trainer(args, dir.path()), needle);
    }
    fails_with(
        &trainer(&["speed", "--out", "/proc/nope/speed"], dir.path()),
        "cannot create the output folder /proc/nope/speed",
    );
    // Nothing was written for any of them.
    assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none());
}
