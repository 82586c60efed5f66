//! The `trainer` command line, end to end: every subcommand on tiny runs, and every bad
//! input a user can hit, each with a clear message, a non-zero exit and no panic.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use trainer::rundir::checkpoint::Checkpoint;
use trainer::rundir::CHECKPOINT_FILE;

mod common;
use common::trainer;

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[track_caller]
fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "expected success, stderr:\n{}",
        stderr(o)
    );
    stdout(o)
}

/// Fails with a message containing `needle` (and no panic).
#[track_caller]
fn fails_with(o: &Output, needle: &str) {
    let err = stderr(o);
    assert!(
        !o.status.success(),
        "expected failure mentioning {needle:?}; stdout:\n{}",
        stdout(o)
    );
    assert!(
        matches!(o.status.code(), Some(1 | 2)),
        "a clean error exit (1, or 2 for usage), not a crash: {err}"
    );
    assert!(
        !err.contains("panicked"),
        "panic instead of an error: {err}"
    );
    assert!(err.contains(needle), "stderr lacks {needle:?}:\n{err}");
}

/// Options of a tiny run: 512-step iterations, 4 minibatches, 2 epochs.
const TINY: [&str; 10] = [
    "--num-steps",
    "512",
    "--num-minibatches",
    "4",
    "--update-epochs",
    "2",
    "--eval-episodes",
    "3",
    "--no-progress",
    "--checkpoint-every",
];

fn train_tiny(dir: &Path, out: &str, steps: u64, every: u64, extra: &[&str]) -> Output {
    let steps = steps.to_string();
    let every = every.to_string();
    let mut args = vec!["train", "--out", out, "--steps", &steps];
    args.extend_from_slice(&TINY);
    args.push(&every);
    args.extend_from_slice(extra);
    trainer(&args, dir)
}

fn trainer_bytes(ck: &Checkpoint) -> Vec<u8> {
    trainer::rundir::container::encode(&ck.trainer).unwrap()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn simulate_prints_a_hand_checkable_episode() {
    let dir = tempfile::tempdir().unwrap();
    // A lone swimmer (rho = 0) moves v*dt = 1 um per step along theta_m = pi/2 (+y).
    // Target centre (0, 6), r = 1.5: y = 5 is the first position inside (6 - 5 <= 1.5).
    let p = write(
        dir.path(),
        "s.json",
        r#"{"swimmers": [[0, 0, 3]], "target": [0, 6, 1.5], "actions": [1.5707964, 1.5707964, 1.5707964, 1.5707964, 1.5707964, 1.5707964, 1.5707964]}"#,
    );
    let out = ok(&trainer(
        &["simulate", "--scenario", p.to_str().unwrap()],
        dir.path(),
    ));
    let lines: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(
        lines.len(),
        5,
        "the episode terminates when the swimmer is absorbed"
    );
    for (k, l) in lines.iter().enumerate() {
        assert_eq!(l["step"], k as u64 + 1);
        let y = l["positions"][0][1].as_f64().unwrap();
        assert!((y - (k + 1) as f64).abs() < 1e-5, "step {k}: y = {y}");
        assert!(l["positions"][0][0].as_f64().unwrap().abs() < 1e-6);
        assert_eq!(
            l["orientations"][0].as_f64().unwrap() as f32,
            core::f32::consts::FRAC_PI_2
        );
        let last = k == 4;
        assert_eq!(l["absorbed"][0], last);
        assert_eq!(l["reward"], if last { 1 } else { 0 });
        assert_eq!(l["terminated"], last);
        assert_eq!(l["truncated"], false);
    }
}

#[test]
fn simulate_rejects_malformed_scenarios() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases = [
        ("{not json", "malformed scenario JSON"),
        (
            r#"{"target": [0, 6, 1], "actions": []}"#,
            "missing field `swimmers`",
        ),
        (
            r#"{"swimmers": [], "target": [0, 6, 1], "actions": [0]}"#,
            "at least 1 swimmer",
        ),
        (
            r#"{"swimmers": [[0, 0, 0]], "target": [0, 6, -2], "actions": [0]}"#,
            "radius must be positive",
        ),
        (
            r#"{"swimmers": [[0, "NaN", 0]], "target": [0, 6, 1], "actions": [0]}"#,
            "invalid type: string",
        ),
        (
            r#"{"swimmers": [[0, 0, 0]], "target": [0, 6, 1], "actions": [null]}"#,
            "invalid type: null",
        ),
        (
            r#"{"swimmers": [[0, 0, 0]], "target": [0, 6, 1], "actions": [1e39]}"#,
            "action 0 (theta_m)",
        ),
        (
            r#"{"swimmers": [[0, 0, 0]], "target": [0, 6, 1], "actions": [0], "params": {"gravity": 1}}"#,
            "unknown field `gravity`",
        ),
        (
            r#"{"swimmers": [[0, 0, 0]], "target": [0, 6, 1], "actions": [0], "params": {"rho_cap": 2}}"#,
            "rho_cap",
        ),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        let p = write(d, &format!("bad{i}.json"), text);
        let o = trainer(&["simulate", "--scenario", p.to_str().unwrap()], d);
        fails_with(&o, needle);
        assert!(o.stdout.is_empty(), "nothing is printed for a bad scenario");
    }
    fails_with(
        &trainer(&["simulate", "--scenario", "no/such/file.json"], d),
        "cannot read scenario file",
    );
}

#[test]
fn resume_ends_bit_for_bit_where_a_straight_run_ends() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // 3 iterations straight.
    ok(&train_tiny(d, "straight", 1536, 25, &[]));
    // 1 iteration, stop, resume for the other 2.
    let o = ok(&train_tiny(d, "split", 1536, 25, &["--stop-after", "1"]));
    assert!(o.contains("stopped"), "{o}");
    let mid = Checkpoint::load(&d.join("split")).unwrap();
    assert_eq!(mid.trainer.iteration(), 1);
    assert_eq!(mid.iterations.len(), 1);
    // What a writer killed between create and rename leaves behind; a resume clears it
    // and leaves every other file alone.
    let stale = d.join("split/.checkpoint.bin.4242.tmp");
    std::fs::write(&stale, b"half a checkpoint").unwrap();
    std::fs::write(d.join("split/.notes.tmp"), b"not ours").unwrap();
    ok(&trainer(
        &["train", "--resume", "split", "--no-progress"],
        d,
    ));
    assert!(!stale.exists(), "stale temporary file left behind");
    assert!(d.join("split/.notes.tmp").exists());

    let a = Checkpoint::load(&d.join("straight")).unwrap();
    let b = Checkpoint::load(&d.join("split")).unwrap();
    assert_eq!(a.trainer.iteration(), 3);
    assert_eq!(b.trainer.iteration(), 3);
    assert_eq!(
        a.trainer.actor().params().len(),
        b.trainer.actor().params().len()
    );
    for (x, y) in a
        .trainer
        .actor()
        .params()
        .iter()
        .zip(b.trainer.actor().params())
    {
        assert_eq!(x.to_bits(), y.to_bits());
    }
    assert_eq!(
        trainer_bytes(&a),
        trainer_bytes(&b),
        "the whole trainer state matches bit for bit"
    );
    assert_eq!(a.episodes, b.episodes);
    let strip = |ck: &Checkpoint| {
        ck.iterations
            .iter()
            .map(|r| {
                let mut r = r.clone();
                r.steps_per_second = 0.0;
                format!("{r:?}")
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(strip(&a), strip(&b));
    // The exported controllers are identical, byte for byte.
    assert_eq!(
        std::fs::read(d.join("straight/policy.rs")).unwrap(),
        std::fs::read(d.join("split/policy.rs")).unwrap()
    );
    // metrics.csv has a header and one row per iteration; episodes.csv one per episode.
    let metrics = std::fs::read_to_string(d.join("split/metrics.csv")).unwrap();
    assert_eq!(metrics.lines().count(), 4);
    let episodes = std::fs::read_to_string(d.join("split/episodes.csv")).unwrap();
    assert_eq!(episodes.lines().count(), b.episodes.len() + 1);
    // A finished run cannot be resumed into more work, and nothing breaks.
    let again = ok(&trainer(
        &["train", "--resume", "split", "--no-progress"],
        d,
    ));
    assert!(again.contains("complete"), "{again}");
}

#[test]
fn a_killed_run_resumes_to_the_same_bits() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Long enough (100+ checkpoints) that the kill lands mid-run on a loaded machine.
    ok(&train_tiny(
        d,
        "straight",
        204800,
        2,
        &["--eval-episodes", "1"],
    ));
    let steps = "204800";
    let mut args = vec!["train", "--out", "killed", "--steps", steps];
    args.extend_from_slice(&TINY);
    args.extend_from_slice(&["2", "--eval-episodes", "1"]);
    let mut child = Command::new(env!("CARGO_BIN_EXE_trainer"))
        .args(&args)
        .current_dir(d)
        .stderr(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Kill it once its first checkpoint after the start is there (or it has finished).
    let ck = d.join("killed").join(CHECKPOINT_FILE);
    let t0 = std::time::Instant::now();
    while t0.elapsed() < std::time::Duration::from_secs(60) {
        if let Ok(c) = Checkpoint::load(&d.join("killed")) {
            if c.trainer.iteration() >= 2 {
                break;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let _ = child.kill(); // SIGKILL on Unix
    let _ = child.wait();
    let at_kill = Checkpoint::load(&d.join("killed")).unwrap();
    assert!(
        !at_kill.trainer.done(),
        "killed before the end (at iteration {})",
        at_kill.trainer.iteration()
    );
    assert!(ck.exists());
    // Whatever moment it died at, the files are whole and the run resumes.
    for f in ["metrics.csv", "episodes.csv", "config.json"] {
        let text = std::fs::read_to_string(d.join("killed").join(f)).unwrap();
        assert!(text.ends_with('\n') || text.ends_with('}'), "{f} is whole");
    }
    ok(&trainer(
        &["train", "--resume", "killed", "--no-progress"],
        d,
    ));
    let a = Checkpoint::load(&d.join("straight")).unwrap();
    let b = Checkpoint::load(&d.join("killed")).unwrap();
    assert_eq!(trainer_bytes(&a), trainer_bytes(&b));
    assert_eq!(a.episodes, b.episodes);
    let rows = std::fs::read_to_string(d.join("killed/metrics.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(rows, 1 + b.iterations.len());
    assert_eq!(b.iterations.len() as u64, b.trainer.iteration());
}

#[test]
fn run_directory_holds_config_metrics_checkpoint_and_controller() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let o = ok(&train_tiny(
        d,
        "r",
        1024,
        1,
        &[
            "--preset",
            "env-2-omc",
            "--swimmers",
            "2",
            "--algo",
            "rpo",
            "--seed",
            "3",
        ],
    ));
    assert!(o.contains("exported controller"), "{o}");
    assert!(o.contains("training return"), "{o}");
    let r = d.join("r");
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(r.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["preset"], "env-2-omc");
    assert_eq!(config["swimmers"], 2);
    assert_eq!(config["trainer_version"], env!("CARGO_PKG_VERSION"));
    assert!(config["train"]["curriculum"].is_object());
    let metrics = std::fs::read_to_string(r.join("metrics.csv")).unwrap();
    let header = metrics.lines().next().unwrap();
    for col in [
        "global_step",
        "mean_return",
        "mean_length",
        "policy_loss",
        "value_loss",
        "approx_kl",
        "clipfrac",
        "steps_per_second",
        "learning_rate",
    ] {
        assert!(
            header.split(',').any(|c| c == col),
            "metrics.csv lacks {col}"
        );
    }
    // env-2-omc runs 2 envs: 1024 steps = 1 iteration of 2 x 512.
    assert_eq!(metrics.lines().count(), 2);
    let policy = std::fs::read_to_string(r.join("policy.rs")).unwrap();
    assert!(policy.contains("preset: \"env-2-omc\""));
    assert!(policy.contains("algorithm: controller::Algorithm::Rpo"));
    assert!(policy.contains("target_half_width: Some(100.0)"));
    assert!(policy.contains("seed: 3,"));
    // The same options again refuse to overwrite the run.
    let again = train_tiny(
        d,
        "r",
        1024,
        1,
        &[
            "--preset",
            "env-2-omc",
            "--swimmers",
            "2",
            "--algo",
            "rpo",
            "--seed",
            "3",
        ],
    );
    fails_with(&again, "already holds a run");
    ok(&train_tiny(
        d,
        "r",
        1024,
        1,
        &["--preset", "env-2-omc", "--swimmers", "2", "--force"],
    ));
}

#[test]
fn eval_prints_policy_and_baseline_and_writes_eval_json() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&train_tiny(d, "r", 512, 1, &[]));
    let out = ok(&trainer(
        &["eval", "--run", "r", "--episodes", "4", "--seed", "2"],
        d,
    ));
    assert!(
        out.contains("policy") && out.contains("baseline") && out.contains("success rate"),
        "{out}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("r/eval.json")).unwrap()).unwrap();
    assert_eq!(report["episodes"], 4);
    assert_eq!(report["first_seed"], 1_020_000);
    assert_eq!(report["policy"]["absorbed"].as_array().unwrap().len(), 4);
    // The baseline solves env-0 with 4 swimmers.
    assert_eq!(report["baseline"]["success_rate"], 1.0);
    fails_with(
        &trainer(&["eval", "--run", "r", "--episodes", "0"], d),
        "at least 1",
    );
    fails_with(
        &trainer(&["eval", "--run", "nothing-here"], d),
        "cannot read checkpoint",
    );
}

#[test]
fn export_registers_once_and_writes_the_controller_format() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&train_tiny(d, "r", 512, 1, &[]));
    let policies = d.join("policies");
    std::fs::create_dir(&policies).unwrap();
    let mod_rs = "//! test registry\n// BEGIN EXPORTED MODULES (edited by controller::export::register_policy)\n\
                  // END EXPORTED MODULES\npub static ALL: &[ExportedPolicy] = &[\n    // BEGIN EXPORTED ENTRIES\n    \
                  // END EXPORTED ENTRIES\n];\n";
    write(&policies, "mod.rs", mod_rs);
    let out = ok(&trainer(
        &[
            "export",
            "--run",
            "r",
            "--out",
            "policies/tiny_env0.rs",
            "--eval-episodes",
            "2",
        ],
        d,
    ));
    assert!(out.contains("registered in"), "{out}");
    let registered = std::fs::read_to_string(policies.join("mod.rs")).unwrap();
    assert_eq!(registered.matches("pub mod tiny_env0;").count(), 1);
    assert_eq!(registered.matches("exported!(tiny_env0),").count(), 1);
    let src = std::fs::read_to_string(policies.join("tiny_env0.rs")).unwrap();
    assert!(src.contains("pub static POLICY: controller::Policy<OBS, 64>"));
    assert!(src.contains("name: \"tiny_env0\""));
    // Exporting again replaces the file and leaves the registry as it was.
    ok(&trainer(
        &[
            "export",
            "--run",
            "r",
            "--out",
            "policies/tiny_env0.rs",
            "--eval-episodes",
            "2",
        ],
        d,
    ));
    assert_eq!(
        std::fs::read_to_string(policies.join("mod.rs")).unwrap(),
        registered
    );
    assert_eq!(
        std::fs::read_to_string(policies.join("tiny_env0.rs")).unwrap(),
        src
    );
    let leftovers: Vec<_> = std::fs::read_dir(&policies)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers.len(), 2, "no temporary files left: {leftovers:?}");

    fails_with(
        &trainer(
            &["export", "--run", "r", "--out", "policies/Bad-Name.rs"],
            d,
        ),
        "must match [a-z][a-z0-9_]*",
    );
    fails_with(
        &trainer(&["export", "--run", "r", "--out", "policies/x.txt"], d),
        "Rust source file",
    );
    fails_with(
        &trainer(
            &[
                "export",
                "--run",
                "r",
                "--out",
                "no/such/dir/p.rs",
                "--eval-episodes",
                "1",
            ],
            d,
        ),
        "cannot write",
    );
    write(&policies, "mod.rs", "// no markers\n");
    fails_with(
        &trainer(
            &[
                "export",
                "--run",
                "r",
                "--out",
                "policies/other.rs",
                "--eval-episodes",
                "1",
            ],
            d,
        ),
        "markers",
    );
}

#[test]
fn damaged_or_foreign_checkpoints_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&train_tiny(d, "r", 512, 1, &[]));
    let good = std::fs::read(d.join("r").join(CHECKPOINT_FILE)).unwrap();
    let case = |name: &str, bytes: &[u8]| {
        let run = d.join(name);
        std::fs::create_dir_all(&run).unwrap();
        std::fs::write(run.join(CHECKPOINT_FILE), bytes).unwrap();
        name.to_string()
    };
    let truncated = case("truncated", &good[..good.len() / 2]);
    fails_with(&trainer(&["eval", "--run", &truncated], d), "truncated");
    fails_with(&trainer(&["train", "--resume", &truncated], d), "truncated");
    let mut v = good.clone();
    v[8..12].copy_from_slice(&99u32.to_le_bytes());
    let other = case("other-version", &v);
    fails_with(
        &trainer(&["export", "--run", &other, "--out", "p.rs"], d),
        "format version 99",
    );
    let mut c = good.clone();
    let mid = c.len() - 100;
    c[mid] ^= 0xff;
    let corrupt = case("corrupt", &c);
    fails_with(&trainer(&["train", "--resume", &corrupt], d), "corrupt");
    let json = case("json", b"{\"not\": \"a checkpoint\"}");
    fails_with(
        &trainer(&["eval", "--run", &json], d),
        "not a swarmnav checkpoint",
    );
    // A checkpoint whose configuration no longer fits its policy.
    let mut ck = Checkpoint::load(&d.join("r")).unwrap();
    ck.config.swimmers = 9;
    let run = d.join("misfit");
    std::fs::create_dir_all(&run).unwrap();
    ck.save(&run).unwrap();
    fails_with(&trainer(&["eval", "--run", "misfit"], d), "does not fit");
    let mut ck = Checkpoint::load(&d.join("r")).unwrap();
    ck.config.train.env.encoding = sim::obs::Encoding::Mean;
    ck.save(&run).unwrap();
    fails_with(
        &trainer(&["export", "--run", "misfit", "--out", "p.rs"], d),
        "inputs",
    );
    // A checkpoint whose policy no longer acts as recorded at save time (a trainer build
    // whose state layout changed decodes other weights).
    let (ck, mut probe): (Checkpoint, Vec<u32>) =
        trainer::rundir::container::load(&d.join("r").join(CHECKPOINT_FILE)).unwrap();
    assert_eq!(probe.len(), 8);
    probe[0] ^= 1;
    trainer::rundir::container::save(&run.join(CHECKPOINT_FILE), &(&ck, probe)).unwrap();
    fails_with(
        &trainer(&["eval", "--run", "misfit"], d),
        "incompatible trainer build",
    );
}

/// `--hidden` trains networks of that width from the start, `config.json` names it (and
/// reads back as the checkpoint's configuration), a resume keeps it, and the exported
/// controller has it; a default run's `config.json` does not name a width.
#[test]
fn a_wider_run_keeps_its_width_from_start_to_export() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let width = |ck: &Checkpoint| ck.trainer.actor().as_mlp().map(|m| m.hidden());
    ok(&train_tiny(
        d,
        "wide",
        1536,
        25,
        &["--hidden", "32", "--stop-after", "1"],
    ));
    let mid = Checkpoint::load(&d.join("wide")).unwrap();
    assert_eq!((width(&mid), mid.trainer.iteration()), (Some(32), 1));
    let text = std::fs::read_to_string(d.join("wide/config.json")).unwrap();
    assert!(text.contains("\"hidden\": 32"), "{text}");
    let config: trainer::rundir::config::RunConfig = serde_json::from_str(&text).unwrap();
    assert_eq!(config, mid.config);
    ok(&trainer(&["train", "--resume", "wide", "--no-progress"], d));
    let end = Checkpoint::load(&d.join("wide")).unwrap();
    assert_eq!((width(&end), end.trainer.iteration()), (Some(32), 3));
    let policy = std::fs::read_to_string(d.join("wide/policy.rs")).unwrap();
    assert!(policy.contains("controller::Policy<OBS, 32>"), "{policy}");
    ok(&train_tiny(d, "plain", 512, 25, &[]));
    let plain = std::fs::read_to_string(d.join("plain/config.json")).unwrap();
    assert!(!plain.contains("\"hidden\""), "{plain}");
    let ck = Checkpoint::load(&d.join("plain")).unwrap();
    assert_eq!(width(&ck), Some(64));
}

#[test]
fn bad_training_options_are_rejected_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let t = |extra: &[&str]| {
        let mut args = vec!["train", "--out", "never", "--steps", "512", "--no-progress"];
        args.extend_from_slice(&TINY[..6]);
        args.extend_from_slice(extra);
        trainer(&args, d)
    };
    fails_with(&t(&["--swimmers", "0"]), "--swimmers must be at least 1");
    fails_with(&t(&["--swimmers", "65"]), "at most 64");
    fails_with(
        &t(&["--preset", "env-9"]),
        "invalid value 'env-9' for '--preset <PRESET>'",
    );
    fails_with(&t(&["--target-r", "-1"]), "--target-r must be positive");
    fails_with(
        &t(&["--preset", "env-2", "--r-min", "-3"]),
        "--r-min must be positive",
    );
    fails_with(&t(&["--learning-rate", "NaN"]), "must be a finite number");
    fails_with(&t(&["--gamma", "inf"]), "must be a finite number");
    fails_with(&t(&["--gamma", "1.5"]), "gamma");
    fails_with(&t(&["--speed", "-1"]), "speed");
    fails_with(&t(&["--dt", "0"]), "dt");
    fails_with(&t(&["--half-width", "50"]), "random-target presets");
    fails_with(
        &t(&["--preset", "env-2", "--target-x", "5"]),
        "fixed-target presets",
    );
    fails_with(&t(&["--preset", "env-2", "--d-s", "5"]), "env-2-omc only");
    fails_with(&t(&["--preset", "env-2-omc", "--t-d", "0"]), "t_d");
    fails_with(
        &t(&["--preset", "env-2-omc", "--half-width", "10"]),
        "curriculum",
    );
    fails_with(&t(&["--num-minibatches", "0"]), "num_minibatches");
    fails_with(&t(&["--steps", "100"]), "less than one batch");
    fails_with(
        &t(&["--target-x", "0", "--target-y", "0", "--target-r", "5"]),
        "contains swimmer",
    );
    fails_with(&t(&["--rpo-alpha", "0.3"]), "--algo rpo only");
    fails_with(&t(&["--checkpoint-every", "0"]), "at least 1");
    fails_with(&t(&["--hidden", "100"]), "must be one of [32, 64, 96, 128]");
    fails_with(
        &t(&["--preset", "env-2", "--net", "anysize", "--hidden", "96"]),
        "--hidden applies to the MLP only",
    );
    fails_with(
        &t(&["--preset", "env-4-maze", "--shaping-metric", "path"]),
        "give --shaping a coefficient above 0",
    );
    fails_with(
        &t(&[
            "--preset",
            "env-2",
            "--shaping",
            "0.1",
            "--shaping-metric",
            "path",
        ]),
        "env-2 is open space",
    );
    fails_with(
        &t(&["--shaping-metric", "crow"]),
        "invalid value 'crow' for '--shaping-metric",
    );
    fails_with(&t(&["--obs-norm", "frozen"]), "a new run starts with none");
    fails_with(
        &t(&["--obs-norm", "thawed"]),
        "invalid value 'thawed' for '--obs-norm",
    );
    assert!(
        !d.join("never").exists(),
        "nothing is written for a bad configuration"
    );
    // An output folder that cannot be created: its parent is a file.
    write(d, "afile", "x");
    let mut args = vec![
        "train",
        "--out",
        "afile/run",
        "--steps",
        "512",
        "--no-progress",
    ];
    args.extend_from_slice(&TINY[..6]);
    fails_with(&trainer(&args, d), "cannot create run directory");
    fails_with(
        &trainer(&["train", "--resume", "r", "--preset", "env-2"], d),
        "cannot be combined with --preset",
    );
    fails_with(
        &trainer(&["train", "--resume", "missing-run"], d),
        "cannot read checkpoint",
    );
}

#[test]
fn non_finite_training_stops_cleanly_and_keeps_a_good_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // An absurd learning rate drives the networks to overflow within a few iterations.
    let o = train_tiny(
        d,
        "r",
        512 * 20,
        5,
        &["--learning-rate", "1e30", "--anneal-lr", "false"],
    );
    fails_with(&o, "non-finite");
    fails_with(&o, "last good state is checkpointed");
    let ck = Checkpoint::load(&d.join("r")).unwrap();
    assert!(ck.trainer.actor().params().iter().all(|p| p.is_finite()));
    assert_eq!(ck.iterations.len() as u64, ck.trainer.iteration());
}

#[test]
fn table_sweeps_one_cell_reuses_finished_runs_and_fills_the_best_columns() {
    let dir = tempfile::tempdir().unwrap();
    // `trainer table` on the one cell, 2 seeds, tiny runs; `flags`, then the tiny-run
    // options of every run, then `extra` (more train options).
    let table = |flags: &[&str], extra: &[&str]| {
        let mut args = vec![
            "table",
            "--only",
            "env-0-n4-ppo",
            "--seeds",
            "2",
            "--steps",
            "1024",
        ];
        args.extend_from_slice(flags);
        args.extend_from_slice(&TINY[..6]);
        args.extend_from_slice(extra);
        trainer(&args, dir.path())
    };
    let sweep = |out: &str, extra: &[&str]| {
        table(
            &["--jobs", "2", "--eval-episodes", "2", "--out", out],
            extra,
        )
    };
    ok(&sweep("paper", &[]));
    let p = dir.path().join("paper");
    for f in ["table1.md", "runs.csv", "settings.json", "fig2_env0.png"] {
        assert!(p.join(f).is_file(), "{f} missing");
    }
    let csv = std::fs::read_to_string(p.join("runs.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 2, "{csv}");
    assert!(rows[0].starts_with("env-0,4,ppo,1,4,") && rows[1].starts_with("env-0,4,ppo,2,4,"));
    assert!(
        csv.starts_with(
            "preset,swimmers,algo,seed,paper,return_last100,eval_absorbed,eval_success,\
             baseline_absorbed,baseline_success,eval_steps,baseline_steps,steps,train_seconds\n"
        ),
        "{csv}"
    );
    let result = p.join("runs/env-0-n4-ppo-s1/table-result.json");
    let before = std::fs::read(&result).unwrap();
    // Running the finished sweep again reuses every run: nothing is retrained and its
    // wall time, which counts only invocations that trained, stays as it was.
    let settings = std::fs::read_to_string(p.join("settings.json")).unwrap();
    let wall: serde_json::Value = serde_json::from_str(&settings).unwrap();
    assert!(wall["wall_seconds"].as_f64().unwrap() > 0.0, "{settings}");
    ok(&sweep("paper", &[]));
    assert_eq!(std::fs::read(&result).unwrap(), before);
    assert_eq!(
        std::fs::read_to_string(p.join("settings.json")).unwrap(),
        settings
    );

    // The best sweep: our own settings, passed to every run.
    ok(&sweep("best", &["--encoding", "ego"]));
    let cfg =
        std::fs::read_to_string(dir.path().join("best/runs/env-0-n4-ppo-s1/config.json")).unwrap();
    assert!(
        cfg.contains("\"ego\""),
        "the extra option reached the run: {cfg}"
    );

    // The report pass trains nothing, keeps the finished runs and adds the best columns.
    let report = |best: &str| {
        table(
            &["--out", "paper", "--report-only", "--best-from", best],
            &[],
        )
    };
    ok(&report("best"));
    assert_eq!(std::fs::read(&result).unwrap(), before);
    let md = std::fs::read_to_string(p.join("table1.md")).unwrap();
    assert!(md.contains("best: episode steps (baseline)"), "{md}");
    assert!(md.contains("--encoding ego"), "{md}");
    let row = md
        .lines()
        .find(|l| l.starts_with("| env-0 | 4 | PPO | 4 |"))
        .expect("the cell's row");
    assert_eq!(row.matches('|').count(), 16, "every column filled: {row}");

    // A report of a folder with no finished run is an error that writes nothing.
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(empty.join("table1.md"), "kept").unwrap();
    let mut args = vec!["table", "--out", "empty", "--report-only"];
    args.extend_from_slice(&TINY[..6]);
    fails_with(&trainer(&args, dir.path()), "no finished run");
    assert_eq!(
        std::fs::read_to_string(empty.join("table1.md")).unwrap(),
        "kept"
    );

    // A best folder that is not a sweep's output is a clear error.
    fails_with(&report("nowhere"), "nowhere");

    // The cells on another preset, in a world set by the options: recorded, and the
    // rows name the preset the runs ran on.
    ok(&sweep("world", &["--preset", "env-3", "--latency", "0..2"]));
    let w = dir.path().join("world");
    let csv = std::fs::read_to_string(w.join("runs.csv")).unwrap();
    assert!(
        csv.lines().nth(1).unwrap().starts_with("env-3,4,ppo,1,4,"),
        "{csv}"
    );
    let settings = std::fs::read_to_string(w.join("settings.json")).unwrap();
    assert!(
        settings.contains("\"--preset\",\n    \"env-3\""),
        "{settings}"
    );
    let cfg = std::fs::read_to_string(w.join("runs/env-3-n4-ppo-s1/config.json")).unwrap();
    assert!(
        cfg.contains("\"hi\": 2"),
        "the world option reached the run: {cfg}"
    );
    let md = std::fs::read_to_string(w.join("table1.md")).unwrap();
    assert!(
        md.contains(" --preset env-3 ") && md.contains(" --latency 0..2"),
        "{md}"
    );
    assert!(md.starts_with("# Table 1's cells on env-3"), "{md}");
}

#[test]
fn robustness_evaluates_a_compiled_policy_beside_the_baseline() {
    let dir = tempfile::tempdir().unwrap();
    fails_with(
        &trainer(&["robustness", "--out", "r"], dir.path()),
        "at least one policy",
    );
    fails_with(
        &trainer(
            &["robustness", "--policy", "no_such", "--out", "r"],
            dir.path(),
        ),
        "no such compiled-in policy",
    );
    let out = ok(&trainer(
        &[
            "robustness",
            "--policy",
            "env_2_omc_n25_rpo_ego_s1",
            "--episodes",
            "1",
            "--jobs",
            "2",
            "--out",
            "r",
        ],
        dir.path(),
    ));
    assert!(out.contains("Where the baseline breaks"), "{out}");
    let r = dir.path().join("r");
    for f in [
        "robustness.csv",
        "robustness.md",
        "robustness_all_in.png",
        "robustness_steps.png",
    ] {
        assert!(r.join(f).is_file(), "{f} missing");
    }
    let csv = std::fs::read_to_string(r.join("robustness.csv")).unwrap();
    assert!(csv.starts_with("policy,swimmers,effect,level,episodes,all_in,mean_absorbed,steps\n"));
    // Two controllers, 8 effects of 6 levels each.
    assert_eq!(csv.lines().count(), 1 + 2 * 8 * 6, "{csv}");
    assert!(csv.contains("\nbaseline,25,all,0,1,"), "{csv}");
}
