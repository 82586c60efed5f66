//! Fault injection: a training run is killed with SIGKILL at seeded random
//! moments, at least [`KILLS`] times, and resumed after each kill. It must end
//! with the same bits as an uninterrupted run of the same seed (whole trainer
//! state, every episode, every metric but the wall-clock rate, the exported
//! controller byte for byte), and after every kill every file of the run must
//! be whole: the checkpoint loads, the metrics files are complete CSV that agree
//! with it, and no checkpoint ever goes back in time.
//!
//! Most of a tiny run's wall time is spent writing checkpoints (one per
//! iteration here, with fsync), so most kills land inside a checkpoint or
//! metrics write: the moments where a non-atomic write would show.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use trainer::rundir::checkpoint::Checkpoint;
use trainer::rundir::config::RunConfig;
use trainer::rundir::metrics::metrics_csv;
use trainer::rundir::{CHECKPOINT_FILE, CONFIG_FILE, EPISODES_FILE, METRICS_FILE, POLICY_FILE};

/// Kills per test run (the issue asks for at least 10).
const KILLS: usize = 20;

/// A run of 60 iterations of 128 steps, checkpointed after every iteration.
const RUN: &[&str] = &[
    "--preset",
    "env-0",
    "--swimmers",
    "4",
    "--seed",
    "3",
    "--steps",
    "7680",
    "--num-steps",
    "128",
    "--num-minibatches",
    "4",
    "--update-epochs",
    "2",
    "--checkpoint-every",
    "1",
    "--eval-episodes",
    "2",
    "--no-progress",
];

fn trainer() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_trainer"));
    c.stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

/// `train` into `dir`: a fresh run (replacing one whose first checkpoint never
/// got written) or a resume.
fn start(dir: &Path) -> Child {
    let mut c = trainer();
    if dir.join(CHECKPOINT_FILE).exists() {
        c.args(["train", "--resume"]).arg(dir).arg("--no-progress");
    } else {
        c.arg("train")
            .args(RUN)
            .arg("--out")
            .arg(dir)
            .arg("--force");
    }
    c.spawn().expect("the trainer binary starts")
}

/// Waits for `child`; panics with its stderr unless it succeeded.
fn finish(child: Child, what: &str) {
    let out = child.wait_with_output().expect("wait for the trainer");
    assert!(
        out.status.success(),
        "{what} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Seeded delays (SplitMix64), so a failure is reproducible.
struct Delays(u64);

impl Delays {
    fn next(&mut self, max: Duration) -> Duration {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d1_049e_b133_111b);
        z ^= z >> 31;
        max.mul_f64((z >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// The iteration rows without the one wall-clock figure.
fn rows_without_timing(ck: &Checkpoint) -> Vec<String> {
    ck.iterations
        .iter()
        .map(|r| {
            let mut r = r.clone();
            r.steps_per_second = 0.0;
            format!("{r:?}")
        })
        .collect()
}

/// Every file of the run in `dir` right after a kill. Returns the
/// checkpoint's iteration (0 when none is written yet).
fn check_files_whole(dir: &Path, kill: usize) -> u64 {
    let ck_path = dir.join(CHECKPOINT_FILE);
    if !ck_path.exists() {
        // Killed before the first checkpoint: nothing was trained yet. Then
        // there is no metrics file either.
        assert!(
            !dir.join(METRICS_FILE).exists(),
            "kill {kill}: metrics without a checkpoint"
        );
        if let Ok(text) = std::fs::read_to_string(dir.join(CONFIG_FILE)) {
            serde_json::from_str::<RunConfig>(&text)
                .unwrap_or_else(|e| panic!("kill {kill}: config.json is not whole: {e}"));
        }
        return 0;
    }
    let ck = Checkpoint::load(dir)
        .unwrap_or_else(|e| panic!("kill {kill}: checkpoint does not load: {e:#}"));
    let text = std::fs::read_to_string(dir.join(CONFIG_FILE))
        .expect("config.json exists beside a checkpoint");
    let config: RunConfig =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("kill {kill}: config.json: {e}"));
    assert_eq!(
        config, ck.config,
        "kill {kill}: config.json and the checkpoint disagree"
    );

    // The metrics files are rewritten from the checkpoint right after it: they
    // hold the checkpoint's rows, or (killed between the two writes) the rows
    // of the checkpoint before it, which a resume rewrites first. Killed right
    // after the run's very first checkpoint (no iteration yet) they may not
    // exist at all: no row is lost then.
    if ck.iterations.is_empty()
        && !dir.join(METRICS_FILE).exists()
        && !dir.join(EPISODES_FILE).exists()
    {
        return 0;
    }
    let whole_csv = |name: &str| -> Vec<String> {
        let text = std::fs::read_to_string(dir.join(name))
            .unwrap_or_else(|e| panic!("kill {kill}: {name} is missing next to a checkpoint: {e}"));
        assert!(text.ends_with('\n'), "kill {kill}: {name} ends mid-line");
        let lines: Vec<String> = text.lines().map(str::to_owned).collect();
        let fields = lines[0].split(',').count();
        for (i, l) in lines.iter().enumerate() {
            assert_eq!(
                l.split(',').count(),
                fields,
                "kill {kill}: {name} line {i} is cut: {l:?}"
            );
        }
        lines
    };
    let metrics = whole_csv(METRICS_FILE);
    let expected = metrics_csv(&ck.iterations).unwrap();
    let expected: Vec<&str> = expected.lines().collect();
    let rows = metrics.len() - 1;
    let done = ck.iterations.len();
    assert!(
        rows == done || rows + 1 == done,
        "kill {kill}: metrics.csv has {rows} rows, the checkpoint {done}"
    );
    assert_eq!(
        metrics[..],
        expected[..metrics.len()],
        "kill {kill}: metrics.csv disagrees with the checkpoint"
    );
    let episodes = whole_csv(EPISODES_FILE);
    assert!(
        episodes.len() - 1 <= ck.episodes.len(),
        "kill {kill}: episodes.csv is ahead of the checkpoint"
    );
    assert_eq!(ck.iterations.len() as u64, ck.trainer.iteration());
    ck.trainer.iteration()
}

#[test]
fn sigkill_at_random_moments_then_resume_gives_the_same_bits() {
    let root = tempfile::tempdir().unwrap();
    let straight = root.path().join("straight");
    let killed = root.path().join("killed");

    let t0 = Instant::now();
    finish(start(&straight), "the uninterrupted run");
    let full = t0.elapsed();

    // Each attempt runs for a random part of about one KILLS-th of a whole run
    // (and at least one process start), so the run is still unfinished at the
    // last kill and the kills are spread over all of it.
    let mut window = full.mul_f64(1.2 / KILLS as f64) + Duration::from_millis(20);
    let mut delays = Delays(0x5eed_f00d);
    let mut last_iteration = 0u64;
    let mut kills = 0usize;
    let mut finished_early = 0usize;
    let mut progress = Vec::new();
    while kills < KILLS {
        let mut child = start(&killed);
        std::thread::sleep(delays.next(window));
        match child.try_wait().expect("poll the trainer") {
            None => {
                child.kill().expect("SIGKILL"); // SIGKILL on Unix
                child.wait().expect("reap the killed trainer");
                kills += 1;
            }
            Some(status) => {
                // It finished the whole run before the kill (the machine was
                // faster than when `full` was measured): check it, then start
                // again from scratch so that the run compared below has been
                // killed KILLS times.
                assert!(status.success(), "an attempt failed on its own");
                // The window is too long for this machine now (the first run was
                // measured slower, e.g. on a cold cache): halve it and start over.
                finished_early += 1;
                assert!(
                    finished_early < 8,
                    "the run keeps finishing before the kill: window {window:?}"
                );
                window /= 2;
                check_files_whole(&killed, kills);
                std::fs::remove_dir_all(&killed).unwrap();
                last_iteration = 0;
                kills = 0;
                progress.clear();
                continue;
            }
        }
        let it = check_files_whole(&killed, kills);
        assert!(
            it >= last_iteration,
            "kill {kills}: the checkpoint went back from iteration {last_iteration} to {it}"
        );
        last_iteration = it;
        progress.push(it);
    }
    // Run to the end.
    finish(start(&killed), "the final resume");
    eprintln!(
        "{KILLS} kills, checkpointed iteration after each: {progress:?} (whole run {full:?})"
    );

    let a = Checkpoint::load(&straight).unwrap();
    let b = Checkpoint::load(&killed).unwrap();
    assert!(a.trainer.done() && b.trainer.done());
    let bits = |ck: &Checkpoint| trainer::rundir::container::encode(&ck.trainer).unwrap();
    assert!(
        bits(&a) == bits(&b),
        "the trainer state differs from the uninterrupted run's"
    );
    assert_eq!(a.episodes, b.episodes);
    assert_eq!(rows_without_timing(&a), rows_without_timing(&b));
    let policy = |dir: &Path| std::fs::read(dir.join(POLICY_FILE)).unwrap();
    assert!(
        policy(&straight) == policy(&killed),
        "the exported controllers differ"
    );
    assert_eq!(
        std::fs::read(straight.join(EPISODES_FILE)).unwrap(),
        std::fs::read(killed.join(EPISODES_FILE)).unwrap()
    );
    check_files_whole(&killed, KILLS + 1);
    // A kill inside a write leaves its temporary file behind (harmless: never
    // read, and named per process); say how many.
    let leftovers = std::fs::read_dir(&killed)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        })
        .count();
    eprintln!("temporary files left by kills inside a write: {leftovers}");
}

/// The checks above can fail: a half-written checkpoint or metrics file, or a
/// metrics file that disagrees with the checkpoint, is caught.
#[test]
fn the_file_checks_catch_half_written_files() {
    // The checks below panic on purpose: keep their messages out of the log.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if std::thread::current().name() != Some("the_file_checks_catch_half_written_files") {
            default_hook(info);
        }
    }));
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("run");
    finish(start(&dir), "a run");
    assert_eq!(check_files_whole(&dir, 0), 60);
    let caught = |damage: &dyn Fn(&Path)| {
        let copy = root.path().join("copy");
        let _ = std::fs::remove_dir_all(&copy);
        std::fs::create_dir(&copy).unwrap();
        for e in std::fs::read_dir(&dir).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), copy.join(e.file_name())).unwrap();
        }
        damage(&copy);
        std::panic::catch_unwind(|| check_files_whole(&copy, 0)).is_err()
    };
    let cut = |name: &'static str, keep: f64| {
        move |d: &Path| {
            let bytes = std::fs::read(d.join(name)).unwrap();
            std::fs::write(d.join(name), &bytes[..(bytes.len() as f64 * keep) as usize]).unwrap();
        }
    };
    assert!(!caught(&|_: &Path| {}), "an intact copy passes");
    assert!(caught(&cut(CHECKPOINT_FILE, 0.5)), "half a checkpoint");
    assert!(
        caught(&cut(METRICS_FILE, 0.7)),
        "a metrics file cut mid-row"
    );
    assert!(
        caught(&cut(EPISODES_FILE, 0.5)),
        "an episodes file cut mid-row"
    );
    assert!(caught(&cut(CONFIG_FILE, 0.5)), "half a config.json");
    assert!(
        caught(&|d: &Path| {
            let text = std::fs::read_to_string(d.join(METRICS_FILE)).unwrap();
            let mut lines: Vec<&str> = text.lines().collect();
            lines.truncate(lines.len() - 3);
            std::fs::write(d.join(METRICS_FILE), lines.join("\n") + "\n").unwrap();
        }),
        "a metrics file three checkpoints behind"
    );
    assert!(
        caught(&|d: &Path| std::fs::remove_file(d.join(METRICS_FILE)).unwrap()),
        "a lost metrics file"
    );
}
