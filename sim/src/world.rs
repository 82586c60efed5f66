//! A realistic world: thermal noise, unequal swimmers, drift, and a camera that
//! sees the swarm late and blurred (issue 11; SPEC section 6).
//!
//! # Why
//!
//! The paper's world is ideal: every swimmer moves exactly `v dt` along its
//! field-locked heading and the controller sees the exact state at once. A policy
//! trained there meets a different world on the bench. This module adds the
//! effects a coil driver meets, each one **off by default**; with all of them off,
//! [`crate::SwarmEnv`] runs exactly the code path of the paper's model, draws no
//! random number beyond the paper's, and gives the same bits (the golden digests
//! of `sim/tests/determinism.rs` check this).
//!
//! # The model (SPEC's notation), per step `dt`, for each free swimmer `i`
//!
//! - Heading: `theta_i = theta_m - rho_i pi/2 + eta_i`, `eta_i ~ N(0, 2 D_r dt)`
//!   drawn afresh each step: jitter about the field-locked heading, not a random
//!   walk (the field pulls the helix back every step). The deterministic part is
//!   computed exactly as [`crate::State::step`] does,
//!   `rho_i (theta_m - pi/2) + (1 - rho_i) theta_m`; `eta_i` is added only when
//!   `D_r > 0`. The orientation becomes `phi_i = wrap(theta_i)`.
//! - Position: `x_i += (s_i v cos theta_i + u_x) dt + sqrt(2 D_t dt) xi_x`, `y`
//!   likewise with `sin` and `xi_y`, `xi ~ N(0, 1)`. In f32, in this order:
//!   `x' = ((x + (s_i (v dt)) cos theta_i) + u_x dt) + sqrt(2 dt D_t) xi_x`, where
//!   each of the last two terms is added only when its effect is on.
//! - `s_i ~ U(1 - delta, 1 + delta)`, drawn at reset: the fabrication spread of
//!   propulsion, `delta` in `[0, 1)`. `s_i = 1` exactly when `delta = 0`.
//! - `u = (u_x, u_y)` (um/s): a uniform background drift, fixed ([`Drift::Fixed`])
//!   or drawn at reset ([`Drift::Random`]: direction `U(-pi, pi)`, speed from a
//!   [`Level`]). It moves free swimmers only: absorbed ones are stuck.
//! - Absorption, reward and the end of the episode are as in SPEC section 1, on
//!   the true state.
//!
//! # The camera: what the controller sees
//!
//! Positions with Gaussian tracking noise `sigma_obs` (um), orientations with
//! noise `sigma_phi` (rad, wrapped into `(-pi, pi]`), and all of it `L` steps late:
//! the camera at step `t` shows the frame captured at step `max(0, t - L)`, so
//! before `L` steps have passed since reset it shows the (noisy) reset frame.
//! Absorbed flags are those of that frame; the target is known exactly. A frame's
//! noise is drawn once, when it is captured (at reset and after every step), so
//! looking at the camera twice gives the same picture. Frames sit in a ring of
//! [`MAX_LATENCY`]` + 1` slots. A reading that would overflow f32 (only for
//! absurd noise levels near `f32::MAX`) is reported as the true value.
//! [`crate::SwarmEnv::observe`] encodes the camera's view, and
//! [`crate::SwarmEnv::camera_view`] lends it: that is what a policy or the
//! baseline must act on. Physics and reward use the true state.
//!
//! # Randomness
//!
//! Every draw comes from a [`Noise`] generator, separate from the episode RNG that
//! draws orientations and targets, so that RNG's stream is the paper's in every
//! configuration. [`Noise::new`]`(seed)` is PCG32 (`rand_pcg::Pcg32::new`) with
//! state `seed` on the fixed stream [`NOISE_STREAM`]; `SwarmEnv::reset(Some(seed))`
//! seeds it with the reset seed, `reset(None)` continues its stream.
//!
//! - Uniforms: [`crate::rng::uniform`] (24 bits, fixed arithmetic).
//! - Normals: Box-Muller in pairs, `u_1 = 1 - unit`, `u_2 = unit` (two `next_u32`),
//!   `r = sqrtf(-2 logf(u_1))`, `(s, c) = sincosf(2 pi u_2)` (f32's `2 pi` times
//!   `u_2`), giving `r c` first and `r s` next; all from `libm`, so host and MCU
//!   agree bit for bit. The second of a pair is kept for the next normal; reset
//!   discards it.
//!
//! Order of the draws. Reset: the per-episode levels in the order of [`World`]'s
//! fields (a [`Level`] with `lo < hi` draws one uniform `lo + (hi - lo) unit`, a
//! fixed one draws nothing; a latency range draws `lo + next_u32 % (hi - lo + 1)`),
//! where [`Drift::Random`] draws its speed and then, when that speed is not 0, the
//! direction; then, when `delta > 0`, `s_i` for every swimmer in index order; then
//! the camera's reset frame. Step: for each free swimmer in index order, `eta_i`
//! (if `D_r > 0`), then `xi_x, xi_y` (if `D_t > 0`); then the camera's frame of the
//! new state, for every swimmer in index order, `x, y` noise (if `sigma_obs > 0`)
//! then `phi` noise (if `sigma_phi > 0`). An effect at level 0 draws nothing.
//!
//! # Physical levels and their sources
//!
//! - Thermal noise, Stokes-Einstein for a sphere of radius `a = 1 um` in water at
//!   25 C (`eta = 0.89 mPa s`, `kT = 4.11e-21 J`): `D_t = kT / (6 pi eta a) = 0.25
//!   um^2/s` and `D_r = kT / (8 pi eta a^3) = 0.18 1/s`. A helix of a few um has a
//!   larger drag, so 0.25 um^2/s is an upper value for translation. A helix locked
//!   to a rotating field turns far less than a free sphere: the magnetic torque
//!   `m B` (about `1e-17 J` for a Ni-coated helix in 5-10 mT) holds it to the field
//!   with an equipartition spread `kT / (m B)`, under `1e-3 rad^2`; what remains is
//!   wobble and field error of a few degrees. `D_r = 0.05 1/s` gives
//!   `sd(eta) = sqrt(2 D_r dt) = 0.1 rad` (5.7 degrees) per step, the level of
//!   `env-3`; the free-sphere 0.18 1/s (0.19 rad, 11 degrees) is the harsh bound.
//! - Propulsion spread: helices of one fabrication batch differ in speed by about
//!   10-20 percent: `delta = 0.1` (`env-3`) and 0.2 (harsh).
//! - Drift: residual flows in a sealed chamber (evaporation, convection, a slight
//!   tilt) run at 0.1-1 um/s, up to several um/s in open wells: up to 1 um/s
//!   (`env-3`, a tenth of `v`) and 2-4 um/s (harsh).
//! - Tracking: published closed-loop tracking errors of magnetic micro-robots run
//!   from below 1 um to several um: `sigma_obs = 0.5 um` (`env-3`) and 3 um (harsh);
//!   a helix's axis estimated from a few-um image: `sigma_phi = 0.1` and 0.3 rad.
//! - Latency: a camera pipeline (exposure, transfer, segmentation) adds one frame
//!   of delay or more: `L = 1` step of 0.1 s (`env-3`); 5 steps (harsh) for a
//!   slow pipeline (two frames of exposure and transfer at 10 fps, segmentation
//!   on a PC, the link to the coil driver).
//!
//! What the levels do to the classical baseline (`controller::Baseline`, fed the
//! camera; `cargo run --release -p controller --example baseline_world 200`, the
//! paper's random target): in `env-3` it still delivers every swimmer of 4-16 in
//! all 200 episodes and of 25 in 190; in `env-3-harsh` it delivers all 25 in only
//! 98 of 200 episodes (all 16 in 171), 22.2 on average; every failure is a
//! truncation at 500 steps with the last swimmers not yet delivered (ideal world:
//! all 25 in 200 of 200).
//!
//! # Cost
//!
//! With every effect off: two comparisons per step and nothing else (the ideal
//! step and reset cost what they did). Otherwise, per step, up to three normals
//! per free swimmer and three per swimmer for the camera (one `logf`, `sqrtf` and
//! `sincosf` per two normals), plus the copy of one frame. Measured on the
//! development host for 25 swimmers with every effect on (`World::LAB`, the best
//! of 300 runs of 200 steps): 2.1 us against 0.61 us for the ideal step, 3.4
//! times; criterion's `step/world/n=25` gave 2.8-3.3 times `step/n=25` on the
//! loaded shared cores. The floor is the 150 normals: a Box-Muller pair costs
//! about 18 ns there (`logf` 6 ns, `sincosf` 5.6 ns), 1.35 us per step. A
//! table-driven ziggurat would be, by estimate, about three times cheaper per
//! normal, at the price of another documented transform. Storage: [`WorldState`] holds [`MAX_LATENCY`]` + 1` frames of
//! [`crate::MAX_SWIMMERS`] swimmers (about 7.6 KiB) and the speeds. No allocation,
//! no panic.

use core::f32::consts::PI;

use heapless::Vec;
use rand_core::RngCore;

use crate::obs::SwarmView;
use crate::{angle, rng, Params, SimError, State, StepResult, MAX_SWIMMERS};

/// Largest camera latency in steps: the ring holds this many past frames plus the
/// current one.
pub const MAX_LATENCY: usize = 8;

/// Slots of the camera ring.
const RING: usize = MAX_LATENCY + 1;

/// The PCG32 stream of every [`Noise`] generator (ASCII "noise v1"): the episode
/// RNG's stream comes from its seed, so the two never share a sequence.
pub const NOISE_STREAM: u64 = 0x6e6f_6973_6520_7631;

/// A level of one effect: fixed (`lo == hi`) or drawn uniformly from `[lo, hi]`
/// at every reset (domain randomisation).
///
/// ```
/// use sim::world::Level;
/// assert_eq!(Level::fixed(0.5), Level { lo: 0.5, hi: 0.5 });
/// assert!(Level::OFF.is_off() && !Level::range(0.0, 1.0).is_off());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Level {
    /// Lowest value.
    pub lo: f32,
    /// Highest value, at least `lo`.
    pub hi: f32,
}

impl Level {
    /// The effect is off: `[0, 0]`.
    pub const OFF: Level = Level { lo: 0.0, hi: 0.0 };

    /// Always `v`.
    pub const fn fixed(v: f32) -> Level {
        Level { lo: v, hi: v }
    }

    /// Drawn from `[lo, hi]` at every reset.
    pub const fn range(lo: f32, hi: f32) -> Level {
        Level { lo, hi }
    }

    /// True when the level is 0 in every episode.
    pub fn is_off(&self) -> bool {
        self.lo == 0.0 && self.hi == 0.0
    }

    /// This episode's value: `lo` when fixed (no draw), else one uniform, kept
    /// within `[lo, hi]` against rounding.
    fn draw(&self, noise: &mut Noise) -> f32 {
        if self.lo < self.hi {
            noise.uniform(self.lo, self.hi).max(self.lo).min(self.hi)
        } else {
            self.lo
        }
    }

    /// Checks finiteness, `lo <= hi` and that both lie in `[0, max)` (or
    /// `[0, inf)` when `max` is infinite).
    fn validate(&self, name: &'static str, max: f32, why: &'static str) -> Result<(), SimError> {
        let (lo, hi) = (self.lo, self.hi);
        let bad = |why| Err(SimError::BadLevel { name, lo, hi, why });
        if !(lo.is_finite() && hi.is_finite()) {
            return bad("both ends must be finite");
        }
        if lo > hi {
            return bad("lo must not exceed hi");
        }
        if !(lo >= 0.0 && hi < max) {
            return bad(why);
        }
        Ok(())
    }
}

impl Default for Level {
    fn default() -> Self {
        Level::OFF
    }
}

/// The camera latency in steps: fixed (`lo == hi`) or drawn from `lo..=hi` at
/// every reset; at most [`MAX_LATENCY`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Latency {
    /// Fewest steps.
    pub lo: u32,
    /// Most steps.
    pub hi: u32,
}

impl Latency {
    /// Always `steps`.
    pub const fn fixed(steps: u32) -> Latency {
        Latency {
            lo: steps,
            hi: steps,
        }
    }
}

/// The uniform background drift `u` (um/s).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum Drift {
    /// The same `(u_x, u_y)` every episode; `(0, 0)` is off.
    Fixed {
        /// `u_x` (um/s).
        x: f32,
        /// `u_y` (um/s).
        y: f32,
    },
    /// Drawn at reset: speed from `speed` (um/s), direction uniform in `(-pi, pi]`.
    Random {
        /// The drift's speed (um/s), non-negative.
        speed: Level,
    },
}

impl Default for Drift {
    fn default() -> Self {
        Drift::Fixed { x: 0.0, y: 0.0 }
    }
}

/// The realistic world's configuration; [`Default`] (= [`World::OFF`]) is the
/// paper's ideal world. See the [module docs](self) for the model.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct World {
    /// Translational diffusion `D_t` (um^2/s); Stokes-Einstein for 1 um in water: 0.25.
    pub translational_diffusion: Level,
    /// Rotational diffusion `D_r` (1/s) of the heading jitter `eta ~ N(0, 2 D_r dt)`.
    pub rotational_diffusion: Level,
    /// Fabrication spread `delta` of the propulsion factors `s_i ~ U(1 - delta, 1 + delta)`, in `[0, 1)`.
    pub speed_spread: Level,
    /// Background drift `u` (um/s).
    pub drift: Drift,
    /// Camera tracking noise `sigma_obs` on positions (um).
    pub tracking_noise: Level,
    /// Camera noise `sigma_phi` on orientations (rad).
    pub heading_noise: Level,
    /// Camera latency `L` (steps).
    pub latency: Latency,
}

impl World {
    /// Every effect off: the paper's world.
    pub const OFF: World = World {
        translational_diffusion: Level::OFF,
        rotational_diffusion: Level::OFF,
        speed_spread: Level::OFF,
        drift: Drift::Fixed { x: 0.0, y: 0.0 },
        tracking_noise: Level::OFF,
        heading_noise: Level::OFF,
        latency: Latency { lo: 0, hi: 0 },
    };

    /// The realistic levels of `env-3` (module docs): thermal noise of a 1 um body
    /// with a field-locked heading, 10 percent speed spread, a drift of up to
    /// 1 um/s in a random direction, a camera with 0.5 um / 0.1 rad noise, one step late.
    pub const LAB: World = World {
        translational_diffusion: Level::fixed(0.25),
        rotational_diffusion: Level::fixed(0.05),
        speed_spread: Level::fixed(0.1),
        drift: Drift::Random {
            speed: Level::range(0.0, 1.0),
        },
        tracking_noise: Level::fixed(0.5),
        heading_noise: Level::fixed(0.1),
        latency: Latency::fixed(1),
    };

    /// The harsh levels of `env-3-harsh`, where the classical baseline starts to
    /// fail: free-sphere heading noise, 20 percent spread, a drift of 2-4 um/s in
    /// a random direction, 3 um / 0.3 rad tracking noise, 5 steps late.
    pub const HARSH: World = World {
        translational_diffusion: Level::fixed(0.25),
        rotational_diffusion: Level::fixed(0.18),
        speed_spread: Level::fixed(0.2),
        drift: Drift::Random {
            speed: Level::range(2.0, 4.0),
        },
        tracking_noise: Level::fixed(3.0),
        heading_noise: Level::fixed(0.3),
        latency: Latency::fixed(5),
    };

    /// True when every effect is off in every episode.
    ///
    /// ```
    /// assert!(sim::World::default().is_off() && !sim::World::LAB.is_off());
    /// ```
    pub fn is_off(&self) -> bool {
        self.translational_diffusion.is_off()
            && self.rotational_diffusion.is_off()
            && self.speed_spread.is_off()
            && drift_is_off(&self.drift)
            && self.tracking_noise.is_off()
            && self.heading_noise.is_off()
            && self.latency.hi == 0
    }

    /// Checks every level: all values finite, `lo <= hi`, diffusions, noises and
    /// the drift speed non-negative, `speed_spread` in `[0, 1)`, a fixed drift
    /// finite, latency `lo <= hi <= MAX_LATENCY`.
    ///
    /// ```
    /// use sim::{world::Level, SimError, World};
    /// assert!(World::LAB.validate().is_ok());
    /// let w = World { speed_spread: Level::fixed(1.0), ..World::OFF };
    /// assert!(matches!(w.validate(), Err(SimError::BadLevel { name: "speed_spread", .. })));
    /// ```
    pub fn validate(&self) -> Result<(), SimError> {
        const NON_NEGATIVE: &str = "must be non-negative";
        let inf = f32::INFINITY;
        self.translational_diffusion
            .validate("translational_diffusion", inf, NON_NEGATIVE)?;
        self.rotational_diffusion
            .validate("rotational_diffusion", inf, NON_NEGATIVE)?;
        self.speed_spread
            .validate("speed_spread", 1.0, "must lie in [0, 1)")?;
        match self.drift {
            Drift::Fixed { x, y } => {
                for (name, value) in [("drift.x", x), ("drift.y", y)] {
                    if !value.is_finite() {
                        return Err(SimError::BadParameter {
                            name,
                            value,
                            why: "must be finite",
                        });
                    }
                }
            }
            Drift::Random { speed } => speed.validate("drift.speed", inf, NON_NEGATIVE)?,
        }
        self.tracking_noise
            .validate("tracking_noise", inf, NON_NEGATIVE)?;
        self.heading_noise
            .validate("heading_noise", inf, NON_NEGATIVE)?;
        let Latency { lo, hi } = self.latency;
        if lo > hi || hi as usize > MAX_LATENCY {
            return Err(SimError::BadLatency { lo, hi });
        }
        Ok(())
    }

    /// [`World::validate`], and that the per-step scales under `params` are
    /// finite: `2 dt D` for both diffusions, `(1 + delta) v dt`, `|u| dt`.
    pub fn validate_with(&self, params: &Params) -> Result<(), SimError> {
        self.validate()?;
        let dt = params.dt;
        let drift_hi = match self.drift {
            Drift::Fixed { x, y } => x.abs().max(y.abs()),
            Drift::Random { speed } => speed.hi,
        };
        for (name, value, scale) in [
            (
                "translational_diffusion",
                self.translational_diffusion.hi,
                2.0 * dt * self.translational_diffusion.hi,
            ),
            (
                "rotational_diffusion",
                self.rotational_diffusion.hi,
                2.0 * dt * self.rotational_diffusion.hi,
            ),
            (
                "speed_spread",
                self.speed_spread.hi,
                (1.0 + self.speed_spread.hi) * (params.speed * dt),
            ),
            ("drift", drift_hi, drift_hi * dt),
        ] {
            if !scale.is_finite() {
                return Err(SimError::BadParameter {
                    name,
                    value,
                    why: "its step under this dt must be finite",
                });
            }
        }
        Ok(())
    }
}

fn drift_is_off(d: &Drift) -> bool {
    match *d {
        Drift::Fixed { x, y } => x == 0.0 && y == 0.0,
        Drift::Random { speed } => speed.is_off(),
    }
}

/// The levels in force in one episode, drawn at reset from a [`World`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Conditions {
    /// `D_t` (um^2/s).
    pub translational_diffusion: f32,
    /// `D_r` (1/s).
    pub rotational_diffusion: f32,
    /// `delta`.
    pub speed_spread: f32,
    /// `(u_x, u_y)` (um/s).
    pub drift: (f32, f32),
    /// `sigma_obs` (um).
    pub tracking_noise: f32,
    /// `sigma_phi` (rad).
    pub heading_noise: f32,
    /// `L` (steps).
    pub latency: u32,
}

impl Conditions {
    /// Draws this episode's levels from `world`, in the order of its fields.
    pub fn draw(world: &World, noise: &mut Noise) -> Conditions {
        let translational_diffusion = world.translational_diffusion.draw(noise);
        let rotational_diffusion = world.rotational_diffusion.draw(noise);
        let speed_spread = world.speed_spread.draw(noise);
        let drift = match world.drift {
            Drift::Fixed { x, y } => (x, y),
            Drift::Random { speed } => {
                let v = speed.draw(noise);
                if v == 0.0 {
                    (0.0, 0.0)
                } else {
                    let (s, c) = libm::sincosf(noise.uniform(-PI, PI));
                    (v * c, v * s)
                }
            }
        };
        let tracking_noise = world.tracking_noise.draw(noise);
        let heading_noise = world.heading_noise.draw(noise);
        let Latency { lo, hi } = world.latency;
        let latency = if lo < hi {
            lo + noise.next_u32() % (hi - lo).saturating_add(1)
        } else {
            lo
        };
        Conditions {
            translational_diffusion,
            rotational_diffusion,
            speed_spread,
            drift,
            tracking_noise,
            heading_noise,
            latency: latency.min(MAX_LATENCY as u32),
        }
    }

    /// True when the swimmers move as in the paper's model.
    pub fn moves_ideally(&self) -> bool {
        self.translational_diffusion == 0.0
            && self.rotational_diffusion == 0.0
            && self.speed_spread == 0.0
            && self.drift == (0.0, 0.0)
    }

    /// True when the camera shows the true state.
    pub fn camera_is_ideal(&self) -> bool {
        self.tracking_noise == 0.0 && self.heading_noise == 0.0 && self.latency == 0
    }
}

/// The world's own random generator (see the [module docs](self#randomness)):
/// PCG32 on [`NOISE_STREAM`] and the spare normal of the last Box-Muller pair.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Noise {
    rng: rng::EpisodeRng,
    spare: Option<f32>,
}

impl Noise {
    /// The generator for `seed`: `Pcg32::new(seed, NOISE_STREAM)`.
    ///
    /// ```
    /// use sim::world::Noise;
    /// let (mut a, mut b) = (Noise::new(3), Noise::new(3));
    /// assert_eq!(a.normal().to_bits(), b.normal().to_bits());
    /// assert_ne!(Noise::new(4).normal(), Noise::new(3).normal());
    /// ```
    pub fn new(seed: u64) -> Noise {
        Noise {
            rng: rng::EpisodeRng::new(seed, NOISE_STREAM),
            spare: None,
        }
    }

    /// The next raw 32 bits.
    fn next_u32(&mut self) -> u32 {
        self.rng.next_u32()
    }

    /// A uniform float in `[lo, hi)`, as [`crate::rng::uniform`].
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        rng::uniform(&mut self.rng, lo, hi)
    }

    /// A standard normal by Box-Muller (module docs), in f32 with `libm`.
    #[inline]
    pub fn normal(&mut self) -> f32 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let (c, s) = self.pair();
        self.spare = Some(s);
        c
    }

    /// Fills `out` with the next `out.len()` values of [`Noise::normal`]'s
    /// stream, the same values in the same order, a pair at a time (a tight loop
    /// the CPU overlaps better than draws spread over the physics).
    pub fn fill(&mut self, out: &mut [f32]) {
        let mut rest = out;
        if let Some(z) = self.spare.take() {
            match rest.split_first_mut() {
                Some((first, tail)) => {
                    *first = z;
                    rest = tail;
                }
                None => {
                    self.spare = Some(z);
                    return;
                }
            }
        }
        let mut pairs = rest.chunks_exact_mut(2);
        for pair in &mut pairs {
            if let [a, b] = pair {
                (*a, *b) = self.pair();
            }
        }
        if let [last] = pairs.into_remainder() {
            let (c, s) = self.pair();
            *last = c;
            self.spare = Some(s);
        }
    }

    /// One Box-Muller pair `(r cos, r sin)`.
    #[inline]
    fn pair(&mut self) -> (f32, f32) {
        let u1 = 1.0 - rng::unit(&mut self.rng);
        let u2 = rng::unit(&mut self.rng);
        let r = libm::sqrtf(-2.0 * libm::logf(u1));
        let (s, c) = libm::sincosf(2.0 * PI * u2);
        (r * c, r * s)
    }
}

/// One camera frame: what the camera captured of every swimmer.
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
struct Frame {
    x: Vec<f32, MAX_SWIMMERS>,
    y: Vec<f32, MAX_SWIMMERS>,
    phi: Vec<f32, MAX_SWIMMERS>,
    absorbed: Vec<bool, MAX_SWIMMERS>,
}

/// The world of one episode: its [`Conditions`], the propulsion factors `s_i`, the
/// [`Noise`] generator and the camera's ring of frames.
///
/// [`crate::SwarmEnv`] holds one; `trainer simulate` drives one by hand:
///
/// ```
/// use sim::world::{Level, WorldState};
/// use sim::{Params, State, Target, World};
/// let world = World { tracking_noise: Level::fixed(0.5), ..World::OFF };
/// let mut s = State::new(&[0.0], &[0.0], &[0.0], Target { x: 50.0, y: 0.0, r: 1.0 }).unwrap();
/// let mut w = WorldState::off();
/// w.reset(&world, Some(7), &s);
/// w.step(&mut s, &Params::default(), 0.0).unwrap();
/// assert_eq!(s.x()[0], 1.0); // the physics is ideal
/// assert_ne!(w.camera_view(&s).x[0], 1.0); // the camera is not
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct WorldState {
    now: Conditions,
    speeds: Vec<f32, MAX_SWIMMERS>,
    noise: Noise,
    frames: [Frame; RING],
    /// Frames captured since reset, minus one (the step of the newest frame).
    newest: u32,
}

impl Default for WorldState {
    fn default() -> Self {
        WorldState::off()
    }
}

impl WorldState {
    /// The ideal world, before any reset: nothing drawn, nothing captured.
    pub fn off() -> WorldState {
        WorldState {
            now: Conditions::default(),
            speeds: Vec::new(),
            noise: Noise::new(0),
            frames: Default::default(),
            newest: 0,
        }
    }

    /// Starts an episode on the reset `state`: reseeds the noise generator with
    /// `seed` (`None` continues its stream), draws the [`Conditions`] and the `s_i`,
    /// and captures the camera's reset frame. `world` must be valid
    /// ([`World::validate`]); this cannot fail.
    pub fn reset(&mut self, world: &World, seed: Option<u64>, state: &State) {
        if let Some(s) = seed {
            self.noise = Noise::new(s);
        }
        self.noise.spare = None;
        self.now = Conditions::draw(world, &mut self.noise);
        let n = state.len();
        self.speeds.clear();
        // n <= MAX_SWIMMERS: a State holds no more.
        let _ = self.speeds.resize(n, 1.0);
        let delta = self.now.speed_spread;
        if delta > 0.0 {
            let (lo, hi) = (1.0 - delta, 1.0 + delta);
            for s in self.speeds.iter_mut() {
                *s = self.noise.uniform(lo, hi).max(lo).min(hi);
            }
        }
        self.newest = 0;
        if !self.now.camera_is_ideal() {
            let (now, noise) = (self.now, &mut self.noise);
            if let Some(frame) = self.frames.get_mut(0) {
                capture(frame, &now, noise, state);
            }
        }
    }

    /// One step of the world with field angle `theta_m`: the paper's
    /// [`State::step`] when the swimmers move ideally, [`step_world`] otherwise;
    /// then the camera captures the new state. On error nothing changes (state,
    /// noise generator, camera).
    pub fn step(
        &mut self,
        state: &mut State,
        params: &Params,
        theta_m: f32,
    ) -> Result<StepResult, SimError> {
        self.step_with(state, params, theta_m, |_, _, x, y| (x, y))
    }

    /// [`WorldState::step`] among `obstacles` (and inside `bounds`, when given):
    /// the contact rule of [`crate::obstacles::slide`] applied to every swimmer's
    /// whole displacement. With no obstacle and no bounds it gives
    /// [`WorldState::step`]'s bits. This is `trainer simulate`'s path for a
    /// scenario with obstacles; environments on a map use [`crate::SwarmEnv`].
    pub fn step_among(
        &mut self,
        state: &mut State,
        params: &Params,
        obstacles: &[crate::obstacles::Obstacle],
        bounds: Option<&[f32; 4]>,
        theta_m: f32,
    ) -> Result<StepResult, SimError> {
        self.step_with(state, params, theta_m, |x0, y0, x1, y1| {
            crate::obstacles::slide(obstacles, bounds, x0, y0, x1, y1)
        })
    }

    /// [`WorldState::step`] with the contact rule `contact` applied to every
    /// swimmer's whole displacement (see [`State::step_with`]).
    #[inline(always)]
    pub(crate) fn step_with(
        &mut self,
        state: &mut State,
        params: &Params,
        theta_m: f32,
        contact: impl Fn(f32, f32, f32, f32) -> (f32, f32),
    ) -> Result<StepResult, SimError> {
        if self.now.moves_ideally() {
            if self.now.camera_is_ideal() {
                return state.step_with(params, theta_m, contact);
            }
            let result = state.step_with(params, theta_m, contact)?;
            self.capture_next(state);
            return Ok(result);
        }
        let mut noise = self.noise.clone();
        let result = step_world_with(
            state,
            params,
            &self.now,
            &self.speeds,
            &mut noise,
            theta_m,
            contact,
        )?;
        self.noise = noise;
        if !self.now.camera_is_ideal() {
            self.capture_next(state);
        }
        Ok(result)
    }

    fn capture_next(&mut self, state: &State) {
        self.newest = self.newest.saturating_add(1);
        let slot = self.newest as usize % RING;
        let (now, noise) = (self.now, &mut self.noise);
        if let Some(frame) = self.frames.get_mut(slot) {
            capture(frame, &now, noise, state);
        }
    }

    /// What the camera shows now: the frame of step `max(0, t - L)` (noisy), with
    /// the exact target; `state`'s own view when the camera is ideal.
    pub fn camera_view<'a>(&'a self, state: &'a State) -> SwarmView<'a> {
        if self.now.camera_is_ideal() {
            return state.view();
        }
        let shown = self.newest.saturating_sub(self.now.latency) as usize % RING;
        match self.frames.get(shown) {
            Some(f) => SwarmView {
                x: &f.x,
                y: &f.y,
                phi: &f.phi,
                absorbed: &f.absorbed,
                target: state.target,
            },
            None => state.view(),
        }
    }

    /// This episode's levels.
    pub fn conditions(&self) -> &Conditions {
        &self.now
    }

    /// The propulsion factors `s_i` of this episode (1 each without spread).
    pub fn speeds(&self) -> &[f32] {
        &self.speeds
    }
}

/// Writes the camera's picture of `state` into `frame`, drawing its noise.
fn capture(frame: &mut Frame, now: &Conditions, noise: &mut Noise, state: &State) {
    let n = state.len();
    // n <= MAX_SWIMMERS: the resizes cannot fail.
    let _ = frame.x.resize(n, 0.0);
    let _ = frame.y.resize(n, 0.0);
    let _ = frame.phi.resize(n, 0.0);
    let _ = frame.absorbed.resize(n, false);
    // zip, not copy_from_slice: no length-mismatch panic path, even for a
    // deserialized state whose columns disagree.
    for (f, &a) in frame.absorbed.iter_mut().zip(state.absorbed()) {
        *f = a;
    }
    let (sigma_xy, sigma_phi) = (now.tracking_noise, now.heading_noise);
    // A reading that overflows (absurd noise levels only) is the true value.
    let read = |v: f32, noisy: f32| if noisy.is_finite() { noisy } else { v };
    let per = 2 * usize::from(sigma_xy > 0.0) + usize::from(sigma_phi > 0.0);
    let mut z = [0.0f32; 3 * MAX_SWIMMERS];
    let z = z.get_mut(..per * n).unwrap_or(&mut []);
    noise.fill(z);
    let mut z = z.iter().copied();
    let mut normal = || z.next().unwrap_or(0.0);
    let rows = frame
        .x
        .iter_mut()
        .zip(frame.y.iter_mut())
        .zip(frame.phi.iter_mut())
        .zip(state.x().iter().zip(state.y()).zip(state.phi()));
    for (((fx, fy), fphi), ((&x, &y), &phi)) in rows {
        (*fx, *fy, *fphi) = (x, y, phi);
        if sigma_xy > 0.0 {
            *fx = read(x, x + sigma_xy * normal());
            *fy = read(y, y + sigma_xy * normal());
        }
        if sigma_phi > 0.0 {
            let p = angle::wrap(phi + sigma_phi * normal());
            *fphi = if p.is_finite() { p } else { phi };
        }
    }
}

/// One step of the realistic physics (module docs) on `state`, with this episode's
/// `now` levels, propulsion factors `speeds` (one per swimmer) and `noise`.
///
/// The same contract as [`State::step`]: a non-finite `theta_m`, invalid `params`,
/// `speeds` of the wrong length or a move out of f32's range is an error and
/// changes nothing in `state` (`noise` may have advanced: pass a copy to keep it).
///
/// ```
/// use sim::world::{step_world, Conditions, Noise};
/// use sim::{Params, State, Target};
/// let mut s = State::new(&[0.0], &[0.0], &[0.0], Target { x: 50.0, y: 0.0, r: 1.0 }).unwrap();
/// let now = Conditions { drift: (0.0, 2.0), ..Conditions::default() };
/// step_world(&mut s, &Params::default(), &now, &[1.0], &mut Noise::new(0), 0.0).unwrap();
/// assert_eq!((s.x()[0], s.y()[0]), (1.0, 0.2));
/// ```
pub fn step_world(
    state: &mut State,
    params: &Params,
    now: &Conditions,
    speeds: &[f32],
    noise: &mut Noise,
    theta_m: f32,
) -> Result<StepResult, SimError> {
    step_world_with(state, params, now, speeds, noise, theta_m, |_, _, x, y| {
        (x, y)
    })
}

/// [`step_world`] with the contact rule `contact` applied to every swimmer's
/// whole displacement (propulsion, drift and diffusion together).
#[inline(always)]
pub(crate) fn step_world_with(
    state: &mut State,
    params: &Params,
    now: &Conditions,
    speeds: &[f32],
    noise: &mut Noise,
    theta_m: f32,
    contact: impl Fn(f32, f32, f32, f32) -> (f32, f32),
) -> Result<StepResult, SimError> {
    if !theta_m.is_finite() {
        return Err(SimError::NonFiniteAction(theta_m));
    }
    params.validate()?;
    let n = state.len();
    if state.y().len() != n
        || state.phi().len() != n
        || state.absorbed().len() != n
        || speeds.len() != n
    {
        return Err(SimError::LengthMismatch {
            x: n,
            y: state.y().len(),
            phi: state.phi().len(),
        });
    }
    let mut rho = [0.0f32; MAX_SWIMMERS];
    state.rho(params, &mut rho);

    let step_len = params.speed * params.dt;
    let theta_hyd = theta_m - core::f32::consts::FRAC_PI_2;
    let dt = params.dt;
    let sigma_r = libm::sqrtf(2.0 * dt * now.rotational_diffusion);
    let sigma_t = libm::sqrtf(2.0 * dt * now.translational_diffusion);
    let (drift_x, drift_y) = (now.drift.0 * dt, now.drift.1 * dt);
    let drifts = now.drift != (0.0, 0.0);
    // Every normal of the step in one batch, in the order they are used.
    let per = usize::from(sigma_r > 0.0) + 2 * usize::from(sigma_t > 0.0);
    let free = state.absorbed().iter().filter(|&&a| !a).count();
    let mut z = [0.0f32; 3 * MAX_SWIMMERS];
    let z = z.get_mut(..per * free).unwrap_or(&mut []);
    noise.fill(z);
    let mut z = z.iter().copied();
    let mut normal = || z.next().unwrap_or(0.0);
    let mut moved = [(0.0f32, 0.0f32, 0.0f32); MAX_SWIMMERS];
    let rows = state
        .x()
        .iter()
        .zip(state.y())
        .zip(state.absorbed())
        .zip(&rho)
        .zip(speeds)
        .zip(&mut moved);
    for (i, (((((&x, &y), &absorbed), &rho_i), &s_i), next)) in rows.enumerate() {
        if absorbed {
            continue;
        }
        let mut theta_i = rho_i * theta_hyd + (1.0 - rho_i) * theta_m;
        if sigma_r > 0.0 {
            theta_i += sigma_r * normal();
        }
        let (sin, cos) = libm::sincosf(theta_i);
        let len = s_i * step_len;
        let (mut nx, mut ny) = (x + len * cos, y + len * sin);
        if drifts {
            nx += drift_x;
            ny += drift_y;
        }
        if sigma_t > 0.0 {
            nx += sigma_t * normal();
            ny += sigma_t * normal();
        }
        let (nx, ny) = contact(x, y, nx, ny);
        *next = (nx, ny, angle::wrap(theta_i));
        if !(next.0.is_finite() && next.1.is_finite() && next.2.is_finite()) {
            return Err(SimError::OutOfRange { index: i });
        }
    }
    Ok(state.commit(&moved, params))
}
