//! Quantises every compiled-in f32 policy (`controller::policies::ALL`) to the
//! integer controller, evaluates both on the float policy's 100 evaluation
//! episodes, records the integer policy's reference rollout, and with
//! `--write` writes `controller/src/quant/policies/NAME_int8.rs`.
//!
//!     cargo run --release -p controller --example quantize [-- --write] [--episodes N]
//!     cargo run --release -p controller --example quantize -- --anysize [--write]
//!
//! `--episodes N` also evaluates both policies on `N` episodes (seeds from
//! the evaluation's first seed), printed only; the files record the 100.
//!
//! Calibration: 16 episodes of the float policy, seeds 5_000_000 + k
//! (disjoint from training's and the evaluation's), at the evaluation's
//! target half-width.
//!
//! `--anysize` does the same for the any-size policies
//! (`controller::policies::ANYSIZE`, `controller::quant::anysize`) instead:
//! calibration on 4 episodes at each of 4, 9, 16 and 25 swimmers (seeds
//! 5_000_000 + k), evaluation of both on the same 100 episodes per swarm size
//! (seeds from the exported evaluation's first seed) at every size of
//! `ANYSIZE_SIZES`, written with `--write` to `results/anysize/anysize_int8.csv`
//! beside `src/quant/policies/NAME_int8.rs`; the reference rollout at the
//! exported reference's size (25).

use controller::policies::StoredPolicy;
use controller::quant::quantise::{
    angle_distance, eval_env, evaluate, quantise, quantise_anysize, record_states,
    write_quant_anysize_source, write_quant_source, QuantiseError,
};
use controller::quant::QuantMeta;
use controller::sim::obs::Encoding;
use controller::{rollout, Controller, ReferenceRollout, RolloutSummary};

const CALIBRATION_FIRST_SEED: u64 = 5_000_000;
const CALIBRATION_EPISODES: u32 = 16;
const FIRST_ACTIONS: usize = 16;

/// Swarm sizes of the any-size calibration.
const ANYSIZE_CALIBRATION_SIZES: [usize; 4] = [4, 9, 16, 25];
/// Calibration episodes per size.
const ANYSIZE_CALIBRATION_EPISODES: u32 = 4;
/// Swarm sizes of the any-size evaluation: the trained ones, then unseen ones.
const ANYSIZE_SIZES: [usize; 7] = [4, 9, 16, 25, 36, 49, 64];

/// Writes `text` to `path` through a temporary file and a rename.
fn write_atomic(path: &std::path::Path, text: &str) {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).unwrap_or_else(|e| panic!("{}: {e}", tmp.display()));
    std::fs::rename(&tmp, path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    println!("wrote {}", path.display());
}

/// The exported reference `r` replayed by the quantised policy: its episode (seed,
/// target, world) with the quantised run's steps, absorbed swimmers, digest and first
/// actions.
fn replayed<'a>(
    r: &ReferenceRollout<'_>,
    run: &RolloutSummary,
    first: &'a [u32],
) -> ReferenceRollout<'a> {
    ReferenceRollout {
        seed: r.seed,
        target_half_width: r.target_half_width,
        world: r.world,
        steps: run.steps,
        absorbed: run.absorbed,
        digest: run.digest,
        first_actions: first,
    }
}

fn anysize(write: bool, episodes: u32) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    for e in controller::policies::ANYSIZE {
        let m = e.meta;
        let float = &e.policy;
        let r = &m.reference;
        let env = |n: usize| eval_env(m.preset, n, Encoding::Ego, r.target_half_width).unwrap();
        let mut calib = Vec::new();
        for n in ANYSIZE_CALIBRATION_SIZES {
            calib.extend(
                record_states(
                    float,
                    &mut env(n),
                    CALIBRATION_FIRST_SEED,
                    ANYSIZE_CALIBRATION_EPISODES,
                )
                .unwrap(),
            );
        }
        let (q, cal) =
            quantise_anysize(float, &calib).unwrap_or_else(|err| panic!("{}: {err}", m.name));
        let qr = q.as_ref();
        let (mut max_err, mut sum_err) = (0.0f64, 0.0f64);
        for s in &calib {
            let d = angle_distance(
                float.act_view(&s.view()).theta_m,
                Controller::act_view(&qr, &s.view()).theta_m,
            );
            max_err = max_err.max(d);
            sum_err += d;
        }
        let mean_err = sum_err / calib.len() as f64;
        let name = format!("{}_int8", m.name);
        println!("== {} -> {name}", m.name);
        println!(
            "calibration: {} states at N = {ANYSIZE_CALIBRATION_SIZES:?} ({} used, {} swimmer rows), max |feature| {:.2}, max |pre1| {:.2}, max |pre2| {:.2}, max |pre3| {:.2}, max |out| {:.2}",
            calib.len(), cal.states, cal.rows, cal.max_feature, cal.max_pre1, cal.max_pre2, cal.max_pre3, cal.max_out
        );
        println!(
            "theta_m error (int vs f32) over the calibration states: max {max_err:.2e} rad, mean {mean_err:.2e} rad"
        );
        let mut csv = String::from(
            "swimmers,episodes,first_seed,f32_mean_absorbed,int8_mean_absorbed,difference_pct,f32_all_in,int8_all_in\n",
        );
        let mut reference_evals = None;
        for n in ANYSIZE_SIZES {
            let f = evaluate(float, &mut env(n), m.eval.first_seed, episodes).unwrap();
            let i = evaluate(&qr, &mut env(n), m.eval.first_seed, episodes).unwrap();
            let diff = 100.0 * (f64::from(i.mean_absorbed) - f64::from(f.mean_absorbed))
                / f64::from(f.mean_absorbed);
            println!(
                "N = {n}: {episodes} episodes (seeds {}..): f32 mean absorbed {:.2} (all-in {:.2}), int8 {:.2} (all-in {:.2}), difference {diff:+.2} %",
                m.eval.first_seed, f.mean_absorbed, f.success_rate, i.mean_absorbed, i.success_rate
            );
            csv.push_str(&format!(
                "{n},{episodes},{},{},{},{diff:.3},{},{}\n",
                m.eval.first_seed, f.mean_absorbed, i.mean_absorbed, f.success_rate, i.success_rate
            ));
            if n == m.swimmers {
                reference_evals = Some((i, f));
            }
        }
        let (int_eval, float_eval) =
            reference_evals.expect("the reference's swarm size is among ANYSIZE_SIZES");
        let mut first = [0u32; FIRST_ACTIONS];
        let reference = rollout(&qr, &mut env(m.swimmers), r.seed, &mut first).unwrap();
        println!(
            "reference ({} swimmers, seed {}): {} steps, {} absorbed, digest 0x{:016x}",
            m.swimmers, r.seed, reference.steps, reference.absorbed, reference.digest
        );
        let meta = QuantMeta {
            name: &name,
            source: m.name,
            preset: m.preset,
            calibration_episodes: ANYSIZE_CALIBRATION_EPISODES
                * ANYSIZE_CALIBRATION_SIZES.len() as u32,
            calibration_first_seed: CALIBRATION_FIRST_SEED,
            calibration_max_error: max_err as f32,
            calibration_mean_error: mean_err as f32,
            eval: int_eval,
            float_eval,
            reference: replayed(r, &reference, &first),
        };
        if write {
            let path = root.join(format!("src/quant/policies/{name}.rs"));
            write_atomic(&path, &write_quant_anysize_source(&qr, &meta));
            write_atomic(&root.join("../results/anysize/anysize_int8.csv"), &csv);
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let write = args.iter().any(|a| a == "--write");
    let more: Option<u32> = args
        .iter()
        .position(|a| a == "--episodes")
        .and_then(|i| args.get(i + 1))
        .map(|n| n.parse().expect("--episodes N"));
    if args.iter().any(|a| a == "--anysize") {
        anysize(write, more.unwrap_or(100));
        return;
    }
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/quant/policies");
    for e in controller::policies::ALL {
        let m = e.meta;
        let StoredPolicy::F32(float) = e.policy else {
            println!("{}: bf16 storage, skipped", m.name);
            continue;
        };
        let r = &m.reference;
        let env = || eval_env(m.preset, m.swimmers, m.encoding, r.target_half_width).unwrap();
        let calib = record_states(
            &float,
            &mut env(),
            CALIBRATION_FIRST_SEED,
            CALIBRATION_EPISODES,
        )
        .unwrap();
        let (q, cal) = match quantise(&float, &calib) {
            Ok(qc) => qc,
            Err(err @ QuantiseError::UnsupportedEncoding(_)) => {
                println!("{}: {err}, skipped", m.name);
                continue;
            }
            Err(err) => panic!("{}: {err}", m.name),
        };
        let qr = q.as_ref();
        let (mut max_err, mut sum_err) = (0.0f64, 0.0f64);
        for s in &calib {
            let d = angle_distance(
                float.act_view(&s.view()).theta_m,
                Controller::act_view(&qr, &s.view()).theta_m,
            );
            max_err = max_err.max(d);
            sum_err += d;
        }
        let mean_err = sum_err / calib.len() as f64;
        let episodes = m.eval.episodes.max(100);
        let float_eval = evaluate(&float, &mut env(), m.eval.first_seed, episodes).unwrap();
        let int_eval = evaluate(&qr, &mut env(), m.eval.first_seed, episodes).unwrap();
        if let Some(k) = more {
            let f = evaluate(&float, &mut env(), m.eval.first_seed, k).unwrap();
            let i = evaluate(&qr, &mut env(), m.eval.first_seed, k).unwrap();
            println!(
                "eval ({k} episodes, seeds {}..): f32 mean absorbed {:.3} (success {:.3}), int {:.3} (success {:.3}), difference {:+.2} %",
                m.eval.first_seed,
                f.mean_absorbed,
                f.success_rate,
                i.mean_absorbed,
                i.success_rate,
                100.0 * (i.mean_absorbed - f.mean_absorbed) / f.mean_absorbed
            );
        }
        let mut first = [0u32; FIRST_ACTIONS];
        let reference = rollout(&qr, &mut env(), r.seed, &mut first).unwrap();
        let name = format!("{}_int8", m.name);
        println!("== {} -> {name}", m.name);
        println!(
            "calibration: {} states ({} used), max |z| {:.2} ({:.2}% clipped), max |pre1| {:.2}, max |pre2| {:.2}, max |out| {:.2}",
            calib.len(),
            cal.samples,
            cal.max_z,
            100.0 * cal.clipped_z,
            cal.max_pre1,
            cal.max_pre2,
            cal.max_out
        );
        println!(
            "theta_m error (int vs f32) over the {} calibration states: max {max_err:.2e} rad, mean {mean_err:.2e} rad",
            calib.len()
        );
        println!(
            "eval ({episodes} episodes, seeds {}..): f32 mean absorbed {:.2} (success {:.2}; exported record {:.2}), int {:.2} (success {:.2}), difference {:+.2} %",
            m.eval.first_seed,
            float_eval.mean_absorbed,
            float_eval.success_rate,
            m.eval.mean_absorbed,
            int_eval.mean_absorbed,
            int_eval.success_rate,
            100.0 * (int_eval.mean_absorbed - float_eval.mean_absorbed) / float_eval.mean_absorbed
        );
        println!(
            "reference (seed {}): {} steps, {} absorbed, digest 0x{:016x}",
            r.seed, reference.steps, reference.absorbed, reference.digest
        );
        let meta = QuantMeta {
            name: &name,
            source: m.name,
            preset: m.preset,
            calibration_episodes: CALIBRATION_EPISODES,
            calibration_first_seed: CALIBRATION_FIRST_SEED,
            calibration_max_error: max_err as f32,
            calibration_mean_error: mean_err as f32,
            eval: int_eval,
            float_eval,
            reference: replayed(r, &reference, &first),
        };
        if write {
            let path = dir.join(format!("{name}.rs"));
            write_atomic(&path, &write_quant_source(&qr, &meta));
        }
    }
}
