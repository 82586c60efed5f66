//! Runs on the host: picks the memory map for the target core, and writes the
//! recorded cases (fixed-point states along `sim` episodes of the quantised
//! policy, plus hostile ones) with the integer answers the host computes for
//! them, so that the firmware can check it computes the same bits.

use std::fmt::Write as _;
use std::path::PathBuf;

use controller::quant::fixed::fixed_from_f32;
use controller::quant::policies;
use controller::quant::quantise::{eval_env, record_states};
use controller::quant::{FixedTarget, FixedView, QAction};
use controller::Controller;

/// A fixed-point state: x, y, phi, absorbed, target (x, y, r).
type State = (Vec<i32>, Vec<i32>, Vec<i32>, Vec<bool>, [i32; 3]);

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=../src");
    println!("cargo:rerun-if-changed=../../sim/src");
    println!("cargo:rerun-if-env-changed=SWARMNAV_INT_POLICY");
    println!("cargo:rerun-if-env-changed=SWARMNAV_INT_SWIMMERS");
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    let target = std::env::var("TARGET").unwrap();
    // qemu's memory maps: microbit (nRF51822: 256 KiB flash, 16 KiB RAM) for
    // the Cortex-M0, mps2-an385 (4 MiB each) for the Cortex-M3.
    let memory = if target.starts_with("thumbv6m") {
        "MEMORY\n{\n  FLASH : ORIGIN = 0x00000000, LENGTH = 256K\n  RAM : ORIGIN = 0x20000000, LENGTH = 16K\n}\n"
    } else {
        "MEMORY\n{\n  FLASH : ORIGIN = 0x00000000, LENGTH = 4M\n  RAM : ORIGIN = 0x20000000, LENGTH = 4M\n}\n"
    };
    std::fs::write(out.join("memory.x"), memory).unwrap();
    println!("cargo:rustc-link-search={}", out.display());

    let name = std::env::var("SWARMNAV_INT_POLICY")
        .unwrap_or_else(|_| "env_2_omc_n25_rpo_ego_s1_int8".into());
    // A per-N quantised policy, or an any-size one (then at SWARMNAV_INT_SWIMMERS
    // swimmers, default its reference's 25).
    let anysize = policies::find_anysize(&name);
    let (controller, act, source): (&dyn Controller, Box<dyn Fn(&FixedView) -> QAction>, _) =
        match (policies::find(&name), anysize) {
            (Some(q), _) => (q, Box::new(|v| q.policy.act_fixed(v)), q.meta.source),
            (None, Some(q)) => (q, Box::new(|v| q.policy.act_fixed(v)), q.meta.source),
            _ => panic!("SWARMNAV_INT_POLICY={name}: no such quantised policy"),
        };
    // Both kinds of exported policy carry the same metadata.
    let m = match anysize {
        Some(_) => controller::policies::find_anysize(source).map(|p| p.meta),
        None => controller::policies::find(source).map(|p| p.meta),
    }
    .expect("source policy");
    let (preset, reference_n, encoding, half_width, float_path) = (
        m.preset,
        m.swimmers,
        m.encoding,
        m.reference.target_half_width,
        m.name,
    );
    let n: usize = match (anysize, std::env::var("SWARMNAV_INT_SWIMMERS")) {
        (Some(_), Ok(v)) => v.parse().expect("SWARMNAV_INT_SWIMMERS"),
        _ => reference_n,
    };
    // What a swarm of 65 gets: too many for the any-size policy, the wrong size
    // for a per-N one.
    let oversize = if anysize.is_some() {
        "TooManySwimmers"
    } else {
        "SwarmSizeMismatch"
    };
    std::fs::write(
        out.join("policy.rs"),
        format!(
            "pub use controller::quant::policies::{name}::{{META, POLICY}};\n\
             pub use controller::policies::{float_path}::POLICY as FLOAT_POLICY;\n\
             /// Swarm size of this image.\npub const SWIMMERS: usize = {n};\n\
             /// Swarm size of the reference episode.\npub const REFERENCE_SWIMMERS: usize = {reference_n};\n\
             /// Observation encoding.\npub const ENCODING: controller::sim::obs::Encoding = \
             controller::sim::obs::Encoding::{encoding:?};\n\
             /// Observation length.\npub const OBS: usize = {obs};\n\
             /// Status for 65 swimmers.\npub const OVERSIZE: controller::Status = controller::Status::{oversize};\n",
            obs = encoding.len(n),
        ),
    )
    .unwrap();

    // States along two episodes of the integer policy, every 10th step.
    let mut env = eval_env(preset, n, encoding, half_width).unwrap();
    let recorded = record_states(controller, &mut env, 7_000_000, 2).unwrap();
    let fx = |v: &[f32], f| {
        v.iter()
            .map(|&x| fixed_from_f32(x, f).unwrap())
            .collect::<Vec<_>>()
    };
    let mut states: Vec<State> = recorded
        .iter()
        .step_by(10)
        .take(40)
        .map(|s| {
            let t = s.target;
            let t = [t.x, t.y, t.r].map(|v| fixed_from_f32(v, 8).unwrap());
            (
                fx(&s.x, 8),
                fx(&s.y, 8),
                fx(&s.phi, 16),
                s.absorbed.clone(),
                t,
            )
        })
        .collect();
    let base = states[0].clone();
    let mut hostile = |f: &dyn Fn(&mut State)| {
        let mut s = base.clone();
        f(&mut s);
        states.push(s);
    };
    hostile(&|s| s.0.iter_mut().for_each(|v| *v = i32::MAX));
    hostile(&|s| s.1.iter_mut().for_each(|v| *v = i32::MIN));
    hostile(&|s| s.2.iter_mut().for_each(|v| *v = i32::MIN));
    hostile(&|s| s.4 = [i32::MAX, i32::MIN, i32::MAX]);
    hostile(&|s| s.4[2] = 0);
    hostile(&|s| s.4[2] = -5);
    hostile(&|s| s.3.iter_mut().for_each(|a| *a = true));
    hostile(&|s| {
        s.0.iter_mut().for_each(|v| *v = 0);
        s.1.iter_mut().for_each(|v| *v = 0);
        s.4 = [0, 0, 1];
    });

    let mut src = String::new();
    let _ = writeln!(
        src,
        "// Generated by build.rs: fixed-point cases and the host's answers."
    );
    let _ = writeln!(
        src,
        "pub const N: usize = {n};\npub const K: usize = {};",
        states.len()
    );
    for (name, pick) in [("X", 0usize), ("Y", 1), ("PHI", 2)] {
        let _ = write!(src, "pub static {name}: [[i32; N]; K] = [");
        for s in &states {
            let v = [&s.0, &s.1, &s.2][pick];
            let _ = write!(src, "{v:?},");
        }
        src.push_str("];\n");
    }
    let _ = write!(src, "pub static ABSORBED: [[bool; N]; K] = [");
    for s in &states {
        let _ = write!(src, "{:?},", s.3);
    }
    let _ = write!(src, "];\npub static TARGET: [[i32; 3]; K] = [");
    for s in &states {
        let _ = write!(src, "{:?},", s.4);
    }
    src.push_str("];\n");
    let (mut theta, mut status) = (String::new(), String::new());
    for s in &states {
        let view = FixedView {
            x: &s.0,
            y: &s.1,
            phi: &s.2,
            absorbed: &s.3,
            target: FixedTarget {
                x: s.4[0],
                y: s.4[1],
                r: s.4[2],
            },
        };
        let a = act(&view);
        let _ = write!(theta, "{},", a.theta_m);
        let _ = write!(status, "{},", a.status as u8);
    }
    let _ = writeln!(src, "pub static THETA: [i32; K] = [{theta}];");
    let _ = writeln!(src, "pub static STATUS: [u8; K] = [{status}];");
    std::fs::write(out.join("cases.rs"), src).unwrap();
}
