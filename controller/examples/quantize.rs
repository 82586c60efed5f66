//! Quantises every compiled-in f32 policy (`controller::policies::ALL`) to the
//! integer controller, evaluates both on the float policy's 100 evaluation
//! episodes, records the integer policy's reference rollout, and with
//! `--write` writes `controller/src/quant/policies/NAME_int8.rs`.
//!
//!     cargo run --release -p controller --example quantize [-- --write] [--episodes N]
//!
//! `--episodes N` also evaluates both policies on `N` episodes (seeds from
//! the evaluation's first seed), printed only; the files record the 100.
//!
//! Calibration: 16 episodes of the float policy, seeds 5_000_000 + k
//! (disjoint from training's and the evaluation's), at the evaluation's
//! target half-width.

use controller::policies::StoredPolicy;
use controller::quant::quantise::{
    angle_distance, eval_env, evaluate, quantise, record_states, write_quant_source,
};
use controller::quant::QuantMeta;
use controller::{rollout, Controller, ReferenceRollout};

const CALIBRATION_FIRST_SEED: u64 = 5_000_000;
const CALIBRATION_EPISODES: u32 = 16;
const FIRST_ACTIONS: usize = 16;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let write = args.iter().any(|a| a == "--write");
    let more: Option<u32> = args
        .iter()
        .position(|a| a == "--episodes")
        .and_then(|i| args.get(i + 1))
        .map(|n| n.parse().expect("--episodes N"));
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
        let (q, cal) = quantise(&float, &calib).unwrap_or_else(|err| panic!("{}: {err}", m.name));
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
            reference: ReferenceRollout {
                seed: r.seed,
                target_half_width: r.target_half_width,
                world: r.world,
                steps: reference.steps,
                absorbed: reference.absorbed,
                digest: reference.digest,
                first_actions: &first,
            },
        };
        if write {
            let path = dir.join(format!("{name}.rs"));
            std::fs::write(&path, write_quant_source(&qr, &meta)).unwrap();
            println!("wrote {}", path.display());
        }
    }
}
