//! Runs on the host: generates the compiled-in test policy (in the exported-file
//! format, through `controller::export`) and the recorded cases with the bits the
//! host computes for them, so the firmware can check it computes the same.

#[path = "../tests/support/test_policy.rs"]
mod support;

use std::fmt::Write as _;
use std::path::PathBuf;

use controller::sim::obs::Encoding;
use controller::sim::{EnvConfig, Preset, SwarmEnv, Target};
use controller::{
    rollout, Algorithm, Baseline, Bf16, Controller, EvalSummary, PolicyMeta, PolicyParts,
    PolicyRef, ReferenceRollout,
};

const PRESET: Preset = Preset::Env2Om;
const ROLLOUT_SEED: u64 = 2026;
const FIRST_ACTIONS: usize = 8;

fn bits_array(out: &mut String, v: &[f32]) {
    out.push('[');
    for x in v {
        let _ = write!(out, "f32::from_bits(0x{:08x}),", x.to_bits());
    }
    out.push(']');
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=../tests/support/test_policy.rs");
    println!("cargo:rerun-if-changed=../src");
    println!("cargo:rerun-if-changed=../../sim/src");
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    std::fs::copy("memory.x", out.join("memory.x")).unwrap();
    println!("cargo:rustc-link-search={}", out.display());

    println!("cargo:rerun-if-env-changed=SWARMNAV_FIRMWARE_POLICY");
    if let Ok(name) = std::env::var("SWARMNAV_FIRMWARE_POLICY") {
        exported(&name, &out);
        return;
    }
    let n = if std::env::var_os("CARGO_FEATURE_N25").is_some() {
        25
    } else {
        16
    };
    let encoding = Encoding::FullBearing;
    let tp = support::test_policy(encoding, n, 64, 2026);
    let bf16 = std::env::var_os("CARGO_FEATURE_BF16").is_some();
    let (w1, w2): (Vec<Bf16>, Vec<Bf16>) = (
        tp.w1.iter().map(|&w| Bf16::round(w)).collect(),
        tp.w2.iter().map(|&w| Bf16::round(w)).collect(),
    );
    let exact = PolicyRef::new(tp.parts()).expect("test policy is valid");
    let p = tp.parts();
    let compact = PolicyRef::new_bf16(PolicyParts {
        encoding: p.encoding,
        swimmers: p.swimmers,
        hidden: p.hidden,
        w1: &w1,
        b1: p.b1,
        w2: &w2,
        b2: p.b2,
        w3: p.w3,
        b3: p.b3,
        obs_mean: p.obs_mean,
        obs_var: p.obs_var,
    })
    .expect("rounded test policy is valid");
    let policy: &dyn Controller = if bf16 { &compact } else { &exact };

    // The reference rollout, as an export records it.
    let config = EnvConfig::preset(PRESET, n);
    let mut env = SwarmEnv::new(config.clone()).unwrap();
    let mut first = [0u32; FIRST_ACTIONS];
    let reference = rollout(policy, &mut env, ROLLOUT_SEED, &mut first).unwrap();

    let meta = PolicyMeta {
        name: "lcg_test_policy",
        preset: PRESET.name(),
        swimmers: n,
        encoding,
        hidden: 64,
        algorithm: Algorithm::Ppo,
        seed: 2026,
        total_steps: 0, // untrained: LCG weights
        train_return: 0.0,
        eval: EvalSummary {
            episodes: 0,
            first_seed: 0,
            mean_absorbed: 0.0,
            success_rate: 0.0,
        },
        reference: ReferenceRollout {
            seed: ROLLOUT_SEED,
            target_half_width: None,
            world: config.world,
            steps: reference.steps,
            absorbed: reference.absorbed,
            digest: reference.digest,
            first_actions: &first,
        },
    };
    let source = if bf16 {
        controller::export::write_policy_source(&compact, &meta)
    } else {
        controller::export::write_policy_source(&exact, &meta)
    }
    .unwrap();
    std::fs::write(out.join("policy.rs"), source).unwrap();

    write_cases(&out, PRESET, n, policy, &config);
}

/// Firmware for the exported policy `name` of `controller::policies`: the file
/// is used as it is, the cases come from its preset, the baseline's rollout runs
/// in the policy's reference environment (its world, noise on, included).
fn exported(name: &str, out: &std::path::Path) {
    // A per-N policy of `policies::ALL`, or an any-size one of `policies::ANYSIZE`
    // (its cases and rollouts at its reference episode's swarm size).
    let (meta, policy): (&controller::PolicyMeta<'static>, &dyn Controller) =
        match controller::policies::find(name) {
            Some(p) => (p.meta, &p.policy),
            None => match controller::policies::find_anysize(name) {
                Some(p) => (p.meta, p),
                None => panic!("SWARMNAV_FIRMWARE_POLICY={name}: no such exported policy"),
            },
        };
    let preset = Preset::from_name(meta.preset).expect("exported preset name");
    std::fs::write(
        out.join("policy.rs"),
        format!("pub use controller::policies::{name}::{{META, POLICY}};\n"),
    )
    .unwrap();
    let config = meta.reference_config().expect("exported preset name");
    write_cases(out, preset, meta.swimmers, policy, &config);
}

/// Recorded and hostile states with the host's answers, into `cases.rs`.
fn write_cases(
    out: &std::path::Path,
    preset: Preset,
    n: usize,
    policy: &dyn Controller,
    config: &EnvConfig,
) {
    // Recorded states along real episodes, then hostile ones.
    let mut states = support::recorded_states(preset, n, 2, 25);
    states.truncate(20);
    let base = states[0].clone();
    let mut hostile = |f: &dyn Fn(&mut support::RawState)| {
        let mut s = base.clone();
        f(&mut s);
        states.push(s);
    };
    hostile(&|s| s.0[1] = f32::NAN);
    hostile(&|s| s.2[n - 1] = f32::INFINITY);
    hostile(&|s| s.1[0] = f32::NEG_INFINITY);
    hostile(&|s| s.4 = Target { r: 0.0, ..s.4 });
    hostile(&|s| s.4 = Target { x: f32::NAN, ..s.4 });
    hostile(&|s| s.0.iter_mut().for_each(|v| *v = f32::MAX));
    hostile(&|s| s.0.iter_mut().for_each(|v| *v = 1e30));
    hostile(&|s| s.3.iter_mut().for_each(|a| *a = true));
    hostile(&|s| {
        s.4 = Target {
            x: 1e-40,
            y: -1e-40,
            r: 1e-40,
        }
    });

    let baseline = Baseline::from_params(&config.params);
    let mut env = SwarmEnv::new(config.clone()).unwrap();
    let baseline_ref = rollout(&baseline, &mut env, ROLLOUT_SEED, &mut []).unwrap();
    let mut src = String::new();
    let _ = writeln!(
        src,
        "// Generated by build.rs: recorded cases and the host's answers."
    );
    let _ = writeln!(
        src,
        "pub const N: usize = {n};\npub const K: usize = {};",
        states.len()
    );
    for (name, pick) in [("X", 0usize), ("Y", 1), ("PHI", 2)] {
        let _ = write!(src, "pub static {name}: [[f32; N]; K] = [");
        for s in &states {
            let v = match pick {
                0 => &s.0,
                1 => &s.1,
                _ => &s.2,
            };
            bits_array(&mut src, v);
            src.push(',');
        }
        src.push_str("];\n");
    }
    let _ = write!(src, "pub static ABSORBED: [[bool; N]; K] = [");
    for s in &states {
        let _ = write!(src, "{:?},", s.3);
    }
    src.push_str("];\npub static TARGET: [[f32; 3]; K] = [");
    for s in &states {
        bits_array(&mut src, &[s.4.x, s.4.y, s.4.r]);
        src.push(',');
    }
    src.push_str("];\n");
    let mut answers = |name: &str, act: &dyn Fn(&support::RawState) -> controller::Action| {
        let (mut bits, mut status) = (String::new(), String::new());
        for s in &states {
            let a = act(s);
            let _ = write!(bits, "0x{:08x},", a.theta_m.to_bits());
            let _ = write!(status, "{},", a.status as u8);
        }
        let _ = writeln!(src, "pub static {name}_BITS: [u32; K] = [{bits}];");
        let _ = writeln!(src, "pub static {name}_STATUS: [u8; K] = [{status}];");
    };
    answers("POLICY", &|s| {
        policy.act_view(&controller::sim::obs::SwarmView {
            x: &s.0,
            y: &s.1,
            phi: &s.2,
            absorbed: &s.3,
            target: s.4,
        })
    });
    answers("BASELINE", &|s| baseline.act(&s.0, &s.1, &s.2, &s.3, s.4));
    let _ = writeln!(
        src,
        "pub const BASELINE_ROLLOUT_SEED: u64 = {ROLLOUT_SEED};\npub const BASELINE_ROLLOUT_DIGEST: u64 = 0x{:016x};\npub const BASELINE_ROLLOUT_STEPS: u32 = {};",
        baseline_ref.digest, baseline_ref.steps
    );
    std::fs::write(out.join("cases.rs"), src).unwrap();
}
