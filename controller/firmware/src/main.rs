//! Runs a compiled-in policy on the emulated Cortex-M4F and checks every
//! `theta_m` against the bits the host computed (see build.rs):
//!
//! 1. each recorded state (and each hostile one): learned policy and baseline,
//!    bits and status;
//! 2. the reference rollout of the policy's `META` and one of the baseline, run
//!    entirely on the MCU (the `sim` crate is no_std too): digest, steps and
//!    absorbed count;
//! 3. peak stack of one `act` call, by stack painting.
//!
//! Exits qemu with status 0 when everything matches, 1 otherwise. No core::fmt:
//! output is written with a tiny integer printer, so the image has no
//! formatting machinery (and no panic path: see check-no-panic.sh).
#![no_std]
#![no_main]

use cortex_m_rt::entry;

use controller::sim::Target;
#[cfg(not(feature = "footprint"))]
use controller::sim::{EnvConfig, Preset, SwarmEnv};
// `act` (raw slices in, `Action` out) is the `Controller` trait's.
use controller::{Baseline, Controller};
#[cfg(not(feature = "footprint"))]
use controller::{rollout, Action};

#[allow(dead_code, clippy::approx_constant, clippy::excessive_precision)]
mod policy {
    include!(concat!(env!("OUT_DIR"), "/policy.rs"));
}

#[cfg(not(feature = "footprint"))]
mod cases {
    include!(concat!(env!("OUT_DIR"), "/cases.rs"));
}

/// Bytes painted below the current stack pointer (see `harness`).
const PAINT_BYTES: usize = 16 * 1024;

#[allow(dead_code)]
mod harness;
use harness::{exit, paint, print, print_hex, print_u32, used};

#[cfg(not(feature = "footprint"))]
fn state(
    k: usize,
) -> (
    &'static [f32],
    &'static [f32],
    &'static [f32],
    &'static [bool],
    Target,
) {
    let t = cases::TARGET[k];
    (
        &cases::X[k],
        &cases::Y[k],
        &cases::PHI[k],
        &cases::ABSORBED[k],
        Target {
            x: t[0],
            y: t[1],
            r: t[2],
        },
    )
}

/// `POLICY.act`, never inlined (its whole frame is measured).
#[cfg(not(feature = "footprint"))]
#[inline(never)]
fn policy_act(x: &[f32], y: &[f32], phi: &[f32], ab: &[bool], t: Target) -> Action {
    policy::POLICY.act(x, y, phi, ab, t)
}

/// `Baseline::act`, never inlined.
#[cfg(not(feature = "footprint"))]
#[inline(never)]
fn baseline_act(x: &[f32], y: &[f32], phi: &[f32], ab: &[bool], t: Target) -> Action {
    Baseline::default().act(x, y, phi, ab, t)
}

#[cfg(not(feature = "footprint"))]
fn check(what: &str, k: usize, a: Action, bits: u32, status: u8) -> bool {
    let ok = a.theta_m.to_bits() == bits && a.status as u8 == status;
    if !ok {
        print("MISMATCH ");
        print(what);
        print(" case ");
        print_u32(k as u32);
        print(": got ");
        print_hex(a.theta_m.to_bits() as u64);
        print(" status ");
        print_u32(a.status as u32);
        print(", host ");
        print_hex(bits as u64);
        print(" status ");
        print_u32(status as u32);
        print("\n");
    }
    ok
}

/// What a coil driver runs each control period: the learned policy, and the
/// baseline when the policy cannot answer. Not inlined, so that its frame is
/// below the painted stack pointer and the measurement sees all of it.
#[cfg(feature = "footprint")]
#[inline(never)]
fn act_with_fallback(
    x: &[f32],
    y: &[f32],
    phi: &[f32],
    ab: &[bool],
    t: Target,
) -> controller::Action {
    let a = policy::POLICY.act(x, y, phi, ab, t);
    if a.is_ok() {
        a
    } else {
        Baseline::default().act(x, y, phi, ab, t)
    }
}

/// The deployment footprint: only what a coil driver needs (learned policy,
/// baseline fallback, the encoder), on a state in RAM. Prints the answer's
/// bits and the peak stack of the call.
#[cfg(feature = "footprint")]
#[entry]
fn main() -> ! {
    // The policy's swarm size (an any-size policy: its reference episode's).
    const N: usize = policy::META.swimmers;
    let mut x = [0.0f32; N];
    let mut y = [0.0f32; N];
    for (i, (x, y)) in x.iter_mut().zip(y.iter_mut()).enumerate() {
        *x = (i % 5) as f32 * 6.0;
        *y = (i / 5) as f32 * 6.0;
    }
    let (x, y) = (core::hint::black_box(x), core::hint::black_box(y));
    let phi = core::hint::black_box([0.5f32; N]);
    let ab = core::hint::black_box([false; N]);
    let t = core::hint::black_box(Target {
        x: 40.0,
        y: -30.0,
        r: 8.0,
    });
    let sp = cortex_m::register::msp::read() as usize;
    let bottom = paint(sp);
    let a = act_with_fallback(&x, &y, &phi, &ab, t);
    let stack = used(sp, bottom);
    // SysTick on the core clock around one more call: under qemu with
    // `-icount shift=0` virtual time advances 1 ns per instruction, so the ticks
    // (25 MHz on mps2-an386) count instructions in units of 40.
    let ticks = cortex_m::Peripherals::take().map(|p| {
        let mut syst = p.SYST;
        syst.set_clock_source(cortex_m::peripheral::syst::SystClkSource::Core);
        syst.set_reload(0x00ff_ffff);
        syst.clear_current();
        syst.enable_counter();
        let start = cortex_m::peripheral::SYST::get_current();
        let again = act_with_fallback(&x, &y, &phi, &ab, t);
        let end = cortex_m::peripheral::SYST::get_current();
        let _ = core::hint::black_box(again);
        start.wrapping_sub(end) & 0x00ff_ffff
    });
    print("footprint: theta_m bits ");
    print_hex(u64::from(a.theta_m.to_bits()));
    print(", status ");
    print_u32(a.status as u32);
    print(", peak stack of act ");
    print_u32(stack as u32);
    print(" B (policy + fallback), systick ticks per act ");
    print_u32(ticks.unwrap_or(0));
    print("\n");
    exit(u32::from(!a.is_ok()))
}

#[cfg(not(feature = "footprint"))]
#[entry]
fn main() -> ! {
    let mut failures = 0u32;
    let p = &policy::POLICY;
    if p.checked().is_err() {
        print("compiled-in policy fails its check\n");
        exit(1);
    }
    let baseline = Baseline::default();

    // Peak stack of one policy call and one baseline call.
    let sp = cortex_m::register::msp::read() as usize;
    let bottom = paint(sp);
    let (x, y, phi, ab, t) = state(0);
    let a = policy_act(x, y, phi, ab, t);
    let policy_stack = used(sp, bottom);
    let bottom = paint(sp);
    let b = baseline_act(x, y, phi, ab, t);
    let baseline_stack = used(sp, bottom);
    failures += u32::from(!check(
        "policy",
        0,
        a,
        cases::POLICY_BITS[0],
        cases::POLICY_STATUS[0],
    ));
    failures += u32::from(!check(
        "baseline",
        0,
        b,
        cases::BASELINE_BITS[0],
        cases::BASELINE_STATUS[0],
    ));

    for k in 0..cases::K {
        let (x, y, phi, ab, t) = state(k);
        let a = p.act(x, y, phi, ab, t);
        failures += u32::from(!check(
            "policy",
            k,
            a,
            cases::POLICY_BITS[k],
            cases::POLICY_STATUS[k],
        ));
        let b = baseline.act(x, y, phi, ab, t);
        failures += u32::from(!check(
            "baseline",
            k,
            b,
            cases::BASELINE_BITS[k],
            cases::BASELINE_STATUS[k],
        ));
        // Slices of different lengths: a status, never an out-of-bounds read.
        let short = p.act(x.split_last().map_or(x, |(_, rest)| rest), y, phi, ab, t);
        failures += u32::from(!check(
            "short",
            k,
            short,
            0,
            controller::Status::LengthMismatch as u8,
        ));
    }

    // The reference rollouts, entirely on the MCU, in the environment the export
    // recorded: its world's noise, drift and late camera are simulated here, drawn
    // from sim's seeded generator exactly as on the host. (On a rig the camera's
    // frames are the noise; the controller acts on them the same way.)
    let meta = &policy::META;
    let config = meta.reference_config().unwrap_or_else(|| {
        let mut c = EnvConfig::preset(Preset::Env2Om, meta.swimmers);
        c.world = meta.reference.world;
        c
    });
    let rollouts_ok = match SwarmEnv::new(config) {
        Ok(mut env) => {
            let b = rollout(&baseline, &mut env, cases::BASELINE_ROLLOUT_SEED, &mut []);
            let mut first = [0u32; 8];
            let r = rollout(p, &mut env, meta.reference.seed, &mut first);
            match (r, b) {
                (Ok(r), Ok(b)) => {
                    let same = r.digest == meta.reference.digest
                        && r.steps == meta.reference.steps
                        && r.absorbed == meta.reference.absorbed
                        && first
                            .iter()
                            .zip(meta.reference.first_actions)
                            .all(|(a, b)| a == b)
                        && b.digest == cases::BASELINE_ROLLOUT_DIGEST
                        && b.steps == cases::BASELINE_ROLLOUT_STEPS;
                    print("reference rollout: ");
                    print_u32(r.steps as u32);
                    print(" steps, ");
                    print_u32(r.absorbed as u32);
                    print(" absorbed, digest ");
                    print_hex(r.digest);
                    print(if same {
                        " (matches host)\n"
                    } else {
                        " (DIFFERS from host)\n"
                    });
                    same
                }
                _ => false,
            }
        }
        Err(_) => false,
    };
    failures += u32::from(!rollouts_ok);

    print("swimmers ");
    print_u32(cases::N as u32);
    print(", cases ");
    print_u32(cases::K as u32);
    print(", peak stack: policy act ");
    print_u32(policy_stack as u32);
    print(" B, baseline act ");
    print_u32(baseline_stack as u32);
    print(" B\n");
    if failures == 0 {
        print("firmware: all theta_m bits match the host\n");
        exit(0);
    }
    print("firmware: ");
    print_u32(failures as u32);
    print(" mismatches\n");
    exit(1)
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    print("panic\n");
    exit(101)
}
