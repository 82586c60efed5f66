//! Runs a quantised policy (`controller::quant`) on an emulated FPU-less
//! Cortex-M0 (qemu `microbit`) or Cortex-M3 (qemu `mps2-an385`):
//!
//! - the checking image (default) recomputes every recorded and hostile case
//!   of build.rs with the integer controller and compares `theta_m` (Q16) and
//!   status bit for bit; replays the quantised policy's reference episode
//!   entirely on the MCU (`sim` in soft-float is the test harness; the
//!   controller's conversion of the float state to fixed point is bit
//!   operations and its forward pass integer-only) and compares digest, steps,
//!   absorbed count and the first actions; measures the peak stack of one call;
//! - the footprint image (feature `footprint`) holds only the integer
//!   controller on one fixed-point state in RAM (no float at all), and
//!   measures stack and instructions per call (qemu `-icount shift=0`,
//!   SysTick, calibrated against a loop of known length); feature `float`
//!   does the same for the f32 policy, for comparison.
//!
//! Exits qemu with status 0 when everything matches, 1 otherwise. No
//! core::fmt: output through a tiny integer printer.
#![no_std]
#![no_main]

use cortex_m_rt::entry;

#[allow(dead_code, unused_imports)]
mod policy {
    include!(concat!(env!("OUT_DIR"), "/policy.rs"));
}

#[cfg(not(feature = "footprint"))]
mod cases {
    include!(concat!(env!("OUT_DIR"), "/cases.rs"));
}

/// Bytes painted below the stack pointer (the M0 board has 16 KiB of RAM).
const PAINT_BYTES: usize = 8 * 1024;

/// Output, exit and stack painting, shared with the M4F image.
#[allow(dead_code)]
#[path = "../../firmware/src/harness.rs"]
mod harness;
use harness::{exit, paint, print, print_i32, print_u32, used};

/// The deployment call, never inlined (its whole frame is measured).
#[cfg(not(any(feature = "float", feature = "encoder")))]
#[inline(never)]
fn act(view: &controller::quant::FixedView<'_>) -> controller::quant::QAction {
    policy::POLICY.act_fixed(view)
}

#[cfg(feature = "footprint")]
mod footprint {
    use super::*;
    use cortex_m::peripheral::{syst::SystClkSource, SYST};

    /// `n` iterations of a two-instruction loop (`subs`, `bne`).
    #[inline(never)]
    fn known_loop(n: u32) {
        // SAFETY: register-only loop.
        unsafe {
            core::arch::asm!("2:", "subs r0, #1", "bne 2b", inout("r0") n => _, options(nomem, nostack));
        }
    }

    /// SysTick ticks taken by `f` (24-bit down-counter from its reload).
    fn ticks(f: &mut dyn FnMut()) -> u32 {
        SYST::get_current();
        let start = SYST::get_current();
        f();
        let end = SYST::get_current();
        start.wrapping_sub(end) & 0x00ff_ffff
    }

    pub fn run() -> ! {
        const N: usize = policy::SWIMMERS;
        // A 5-column grid 6 um apart, target at (40, -30) um, radius 8 um.
        let mut x = [0i32; N];
        let mut y = [0i32; N];
        for (i, (x, y)) in x.iter_mut().zip(y.iter_mut()).enumerate() {
            *x = (i % 5) as i32 * 6 * 256;
            *y = (i / 5) as i32 * 6 * 256;
        }
        // Through black_box by reference: the compiler cannot see the values,
        // and nothing is copied.
        let phi = [32768i32; N];
        let ab = [false; N];
        let (x, y, phi, ab) = core::hint::black_box((&x, &y, &phi, &ab));
        #[cfg(not(feature = "float"))]
        let call = || {
            let t = controller::quant::FixedTarget {
                x: 40 * 256,
                y: -30 * 256,
                r: 8 * 256,
            };
            let view = controller::quant::FixedView {
                x,
                y,
                phi,
                absorbed: ab,
                target: t,
            };
            #[cfg(not(feature = "encoder"))]
            let a = act(&view);
            #[cfg(feature = "encoder")]
            let a = encode_only(&view);
            (a.theta_m, a.status)
        };
        #[cfg(feature = "float")]
        let (xf, yf, pf) = (
            core::hint::black_box(x.map(|v| v as f32 / 256.0)),
            core::hint::black_box(y.map(|v| v as f32 / 256.0)),
            core::hint::black_box(phi.map(|v| v as f32 / 65536.0)),
        );
        #[cfg(feature = "float")]
        let call = || {
            let t = controller::sim::Target {
                x: 40.0,
                y: -30.0,
                r: 8.0,
            };
            let a = float_act(&xf, &yf, &pf, ab, t);
            (a.theta_m.to_bits() as i32, a.status)
        };
        let sp = cortex_m::register::msp::read() as usize;
        let bottom = paint(sp);
        let (theta, status) = call();
        let stack = used(sp, bottom);
        let Some(p) = cortex_m::Peripherals::take() else {
            exit(2)
        };
        let mut syst = p.SYST;
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(0x00ff_ffff);
        syst.clear_current();
        syst.enable_counter();
        // Calibration: instructions per tick from a loop of known length.
        const LOOP: u32 = 200_000;
        let cal = ticks(&mut || known_loop(LOOP)).max(1);
        const REPS: u32 = 8;
        let t = ticks(&mut || {
            for _ in 0..REPS {
                core::hint::black_box(call());
            }
        });
        // ticks * (2 LOOP / cal) / REPS, in u32: t < 2^24, 2 LOOP / cal is the
        // board's instructions per tick (40 or 62.5), so scale by 8 first.
        let per_call = t * (16 * LOOP / cal) / (8 * REPS);
        print(if cfg!(feature = "encoder") {
            "footprint (integer encoder only): "
        } else if cfg!(feature = "float") {
            "footprint (f32 policy): theta_m bits "
        } else {
            "footprint: theta_m q16 "
        });
        print_i32(theta);
        print(", status ");
        print_u32(status as u32);
        print(", peak stack of act ");
        print_u32(stack as u32);
        print(" B, instructions per act ");
        print_u32(per_call);
        print(" (systick ticks per 8 acts ");
        print_u32(t);
        print(", per 400000-instruction loop ");
        print_u32(cal);
        print(")\n");
        exit(u32::from(!status.is_ok()))
    }

    /// Only the integer encoder of the deployment call (its frame bearing
    /// as `theta_m`), never inlined: the encoder's share of the cost.
    #[cfg(feature = "encoder")]
    #[inline(never)]
    fn encode_only(view: &controller::quant::FixedView<'_>) -> controller::quant::QAction {
        const OBS: usize = policy::OBS;
        let mut q = [0i32; OBS];
        match controller::quant::encode::encode(policy::ENCODING, view, &mut q) {
            Some((_, turn)) => controller::quant::QAction {
                theta_m: turn.wrapping_add(core::hint::black_box(&q)[0]),
                status: controller::Status::Ok,
            },
            None => controller::quant::QAction::failed(controller::Status::InvalidPolicy),
        }
    }

    /// The f32 policy's deployment call, never inlined.
    #[cfg(feature = "float")]
    #[inline(never)]
    fn float_act(
        x: &[f32],
        y: &[f32],
        phi: &[f32],
        ab: &[bool],
        t: controller::sim::Target,
    ) -> controller::Action {
        controller::Controller::act(&policy::FLOAT_POLICY, x, y, phi, ab, t)
    }
}

#[cfg(feature = "footprint")]
#[entry]
fn main() -> ! {
    footprint::run()
}

#[cfg(not(feature = "footprint"))]
fn view(k: usize) -> controller::quant::FixedView<'static> {
    let t = cases::TARGET[k];
    controller::quant::FixedView {
        x: &cases::X[k],
        y: &cases::Y[k],
        phi: &cases::PHI[k],
        absorbed: &cases::ABSORBED[k],
        target: controller::quant::FixedTarget {
            x: t[0],
            y: t[1],
            r: t[2],
        },
    }
}

#[cfg(not(feature = "footprint"))]
fn check(what: &str, k: usize, a: controller::quant::QAction, theta: i32, status: u8) -> bool {
    let ok = a.theta_m == theta && a.status as u8 == status;
    if !ok {
        print("MISMATCH ");
        print(what);
        print(" case ");
        print_u32(k as u32);
        print(": got ");
        print_i32(a.theta_m);
        print(" status ");
        print_u32(a.status as u32);
        print(", host ");
        print_i32(theta);
        print(" status ");
        print_u32(u32::from(status));
        print("\n");
    }
    ok
}

#[cfg(not(feature = "footprint"))]
#[entry]
fn main() -> ! {
    #[cfg(not(feature = "no-episode"))]
    use controller::sim::{EnvConfig, Preset, SwarmEnv};
    let mut failures = 0u32;
    let p = &policy::POLICY;
    if p.check().is_err() {
        print("compiled-in quantised policy fails its check\n");
        exit(1);
    }
    let sp = cortex_m::register::msp::read() as usize;
    let bottom = paint(sp);
    let a = act(&view(0));
    let stack = used(sp, bottom);
    failures += u32::from(!check("policy", 0, a, cases::THETA[0], cases::STATUS[0]));
    for k in 0..cases::K {
        let v = view(k);
        failures += u32::from(!check(
            "policy",
            k,
            p.act_fixed(&v),
            cases::THETA[k],
            cases::STATUS[k],
        ));
        let short = controller::quant::FixedView {
            x: v.x.split_last().map_or(v.x, |(_, r)| r),
            ..v
        };
        let want = controller::Status::LengthMismatch as u8;
        failures += u32::from(!check("short", k, p.act_fixed(&short), 0, want));
    }

    // No swimmer, and 65 swimmers (one more than any controller takes).
    static ZEROS: [i32; 65] = [0; 65];
    static FREE: [bool; 65] = [false; 65];
    for (n, want) in [(0, controller::Status::NoSwimmers), (65, policy::OVERSIZE)] {
        let z = ZEROS.get(..n).unwrap_or(&[]);
        let v = controller::quant::FixedView {
            x: z,
            y: z,
            phi: z,
            absorbed: FREE.get(..n).unwrap_or(&[]),
            target: view(0).target,
        };
        failures += u32::from(!check("size", n, p.act_fixed(&v), 0, want as u8));
    }

    // The reference episode, entirely on the MCU (not on the 16 KiB-RAM M0 board:
    // `SwarmEnv` with the realistic world's camera frames does not fit there).
    #[cfg(not(feature = "no-episode"))]
    let meta = &policy::META;
    #[cfg(not(feature = "no-episode"))]
    let r = &meta.reference;
    #[cfg(not(feature = "no-episode"))]
    let preset = Preset::from_name(meta.preset).unwrap_or(Preset::Env2Omc);
    #[cfg(not(feature = "no-episode"))]
    let mut config = EnvConfig::preset(preset, policy::SWIMMERS);
    #[cfg(not(feature = "no-episode"))]
    {
        config.encoding = policy::ENCODING;
    }
    #[cfg(feature = "no-episode")]
    let same = {
        print("reference rollout: not on this board (RAM)\n");
        true
    };
    #[cfg(not(feature = "no-episode"))]
    let same = if policy::SWIMMERS != policy::REFERENCE_SWIMMERS {
        print("reference rollout: recorded at another swarm size\n");
        true
    } else {
        match SwarmEnv::new(config) {
            Ok(mut env) => {
                if let Some(w) = r.target_half_width {
                    failures += u32::from(env.set_target_half_width(w).is_err());
                }
                let mut first = [0u32; 16];
                match controller::rollout(p, &mut env, r.seed, &mut first) {
                    Ok(got) => {
                        let same = got.digest == r.digest
                            && got.steps == r.steps
                            && got.absorbed == r.absorbed
                            && first.iter().zip(r.first_actions).all(|(a, b)| a == b);
                        print("reference rollout: ");
                        print_u32(got.steps);
                        print(" steps, ");
                        print_u32(got.absorbed);
                        print(" absorbed, digest ");
                        harness::print_hex(got.digest);
                        print(if same {
                            " (matches host)\n"
                        } else {
                            " (DIFFERS from host)\n"
                        });
                        same
                    }
                    Err(_) => false,
                }
            }
            Err(_) => false,
        }
    };
    failures += u32::from(!same);
    print("swimmers ");
    print_u32(cases::N as u32);
    print(", cases ");
    print_u32(cases::K as u32);
    print(", peak stack of act_fixed ");
    print_u32(stack as u32);
    print(" B\n");
    if failures == 0 {
        print("firmware-int: all theta_m match the host\n");
        exit(0);
    }
    print("firmware-int: ");
    print_u32(failures);
    print(" mismatches\n");
    exit(1)
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    print("panic\n");
    exit(101)
}
