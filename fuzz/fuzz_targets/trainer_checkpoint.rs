//! The checkpoint reader, `trainer::run::Checkpoint::load` (what
//! `train --resume`, `eval` and `export` read) and what those commands do next
//! with an accepted checkpoint.
//!
//! Input: first byte odd: the rest is a payload, wrapped here in a valid header
//! with the right length and CRC so that mutations reach the postcard decoder
//! and the checks after it (a fuzzer never forges a CRC on its own); even: the
//! rest is the whole file, header included.
//!
//! The file goes through `Checkpoint::load` (magic, version, length, CRC,
//! postcard, shape check, probe), exactly what the commands call.
//!
//! Checks: no panic on decode, on `check_shapes`, on turning the actor into a
//! controller policy, on the metrics files and, for cheap configurations, on
//! one training iteration and one deterministic action (what a resume does).
#![no_main]

use libfuzzer_sys::fuzz_target;
use trainer::algo::policy::owned_policy;
use trainer::rundir::checkpoint::Checkpoint;
use trainer::rundir::container::{decode, FORMAT_VERSION, MAGIC};
use trainer::rundir::metrics::{episodes_csv, metrics_csv};
use trainer::rundir::CHECKPOINT_FILE;

/// A folder of this process's own in memory (or /tmp), made once.
fn scratch_dir() -> &'static std::path::Path {
    static DIR: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let base = if std::path::Path::new("/dev/shm").is_dir() {
            "/dev/shm"
        } else {
            "/tmp"
        };
        let d =
            std::path::Path::new(base).join(format!("swarmnav-fuzz-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("scratch dir");
        d
    })
}

fn wrap(payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(24 + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let bytes = if mode & 1 == 1 {
        wrap(rest)
    } else {
        rest.to_vec()
    };
    // The container alone, then the real reader on a real file.
    if let Err(e) = decode::<(Checkpoint, Vec<u32>)>(&bytes) {
        let _ = e.to_string();
    }
    let dir = scratch_dir();
    std::fs::write(dir.join(CHECKPOINT_FILE), &bytes).expect("scratch file");
    let ck = match Checkpoint::load(dir) {
        Ok(ck) => ck,
        Err(e) => {
            let _ = format!("{e:#}");
            return;
        }
    };
    let _ = metrics_csv(&ck.iterations);
    let _ = episodes_csv(&ck.episodes);
    let _ = ck.return_last100();
    // A loaded checkpoint is consistent with its configuration (`Checkpoint::load`
    // runs `Trainer::check_consistency`; before that fix, one with an unusable
    // policy panicked in `iterate`), so every one may be exported and iterated.
    if let Err(e) = owned_policy(&ck.trainer) {
        let _ = format!("{e:#}");
    }
    let obs = vec![0.5f32; ck.config.train.env.obs_len()];
    let _ = ck.trainer.act_deterministic(&obs);
    // One iteration, as `train --resume` would run, when it is cheap.
    let ppo = ck.config.train.algo.ppo();
    if ppo.batch_size() <= 64 && ppo.update_epochs <= 4 && !ck.trainer.done() {
        let mut t = ck.trainer.clone();
        let _ = t.iterate();
    }
});
