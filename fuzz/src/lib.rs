//! Helpers shared by the fuzz targets: a byte reader that turns libFuzzer's
//! input into the values the targets need, and the invariant checks several
//! targets assert.
//!
//! The reader never fails: past the end of the input every read gives zero, so
//! every byte string is a valid (if short) test case and the fuzzer spends no
//! time on rejected inputs.

use core::f32::consts::PI;

use sim::obs::{Encoding, ObsError, SwarmView};
use sim::{Params, State, Target};

/// Reads values from the fuzzer's bytes, front to back.
pub struct Input<'a> {
    bytes: &'a [u8],
}

/// Floats that break naive code: non-finite, signed zero, extremes, angle
/// boundaries. Chosen by a tag byte so the fuzzer reaches them often instead of
/// once in 2^32 raw bit patterns.
const SPECIAL: [f32; 16] = [
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    0.0,
    -0.0,
    f32::MAX,
    f32::MIN,
    f32::MIN_POSITIVE,
    -f32::MIN_POSITIVE,
    PI,
    -PI,
    1.0e-40, // subnormal
    1.0e30,
    -1.0e30,
    f32::EPSILON,
    1.0,
];

impl<'a> Input<'a> {
    /// A reader over `bytes`.
    pub fn new(bytes: &'a [u8]) -> Self {
        Input { bytes }
    }

    /// True when every byte has been read.
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    /// The next byte, or 0 past the end.
    pub fn u8(&mut self) -> u8 {
        match self.bytes.split_first() {
            Some((&b, rest)) => {
                self.bytes = rest;
                b
            }
            None => 0,
        }
    }

    /// The next little-endian u16.
    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }

    /// The next little-endian u32.
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }

    /// The next little-endian u64.
    pub fn u64(&mut self) -> u64 {
        (self.u32() as u64) | ((self.u32() as u64) << 32)
    }

    /// A value in `0..=max`.
    pub fn upto(&mut self, max: usize) -> usize {
        self.u8() as usize % (max + 1)
    }

    /// Any f32: a tag byte picks raw bits, a special value, a small
    /// fixed-point number or a small integer (integers make coincident
    /// swimmers and exact boundary hits likely).
    pub fn f32(&mut self) -> f32 {
        match self.u8() % 4 {
            0 => f32::from_bits(self.u32()),
            1 => SPECIAL[self.u8() as usize % SPECIAL.len()],
            2 => self.u16() as i16 as f32 / 16.0,
            _ => self.u8() as i8 as f32,
        }
    }

    /// A finite f32 mostly in a physically plausible range; raw finite bits
    /// sometimes.
    pub fn finite_f32(&mut self) -> f32 {
        let v = self.f32();
        if v.is_finite() {
            v
        } else {
            self.u16() as i16 as f32 / 64.0
        }
    }

    /// Params: the defaults with each field replaced by an arbitrary value when
    /// its bit in a mask byte is set (so valid parameter sets stay common).
    pub fn params(&mut self) -> Params {
        let mask = self.u8();
        let mut p = Params::default();
        let fields: [&mut f32; 6] = [
            &mut p.spacing,
            &mut p.speed,
            &mut p.dt,
            &mut p.hyd_coeff,
            &mut p.rho_cap,
            &mut p.max_distance,
        ];
        for (bit, field) in fields.into_iter().enumerate() {
            if mask & (1 << bit) != 0 {
                *field = self.f32();
            }
        }
        if mask & 0x40 != 0 {
            p.max_steps = self.u16() as u32 % 1000;
        }
        p
    }

    /// A target with arbitrary fields.
    pub fn target(&mut self) -> Target {
        Target {
            x: self.f32(),
            y: self.f32(),
            r: self.f32(),
        }
    }
}

/// True when `a` is an orientation as the simulator promises: in `(-pi, pi]`.
pub fn in_angle_range(a: f32) -> bool {
    a > -PI && a <= PI
}

/// Bit-exact equality of two states (NaN-safe, unlike `PartialEq`).
pub fn same_bits(a: &State, b: &State) -> bool {
    let bits = |s: &[f32]| s.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    bits(a.x()) == bits(b.x())
        && bits(a.y()) == bits(b.y())
        && bits(a.phi()) == bits(b.phi())
        && a.absorbed() == b.absorbed()
        && a.target.x.to_bits() == b.target.x.to_bits()
        && a.target.y.to_bits() == b.target.y.to_bits()
        && a.target.r.to_bits() == b.target.r.to_bits()
        && a.steps == b.steps
}

/// Panics unless every value of `s` is finite, every orientation is in
/// `(-pi, pi]` and the target is valid.
pub fn assert_state_sane(s: &State) {
    assert!(!s.is_empty() && s.len() <= sim::MAX_SWIMMERS);
    assert_eq!(s.y().len(), s.len());
    assert_eq!(s.phi().len(), s.len());
    assert_eq!(s.absorbed().len(), s.len());
    for i in 0..s.len() {
        assert!(s.x()[i].is_finite(), "x[{i}] = {}", s.x()[i]);
        assert!(s.y()[i].is_finite(), "y[{i}] = {}", s.y()[i]);
        assert!(in_angle_range(s.phi()[i]), "phi[{i}] = {}", s.phi()[i]);
    }
    assert!(s.target.validate().is_ok(), "target {:?}", s.target);
}

/// Size of the observation buffers the targets use: the longest encoding of
/// 64 swimmers, plus room to see writes past the end.
pub const BUF: usize = Encoding::max_len(sim::MAX_SWIMMERS) + 8;

/// Runs every encoding over `view` into buffers of the right size, one too
/// small and one of `extra_len`, and checks lengths, untouched tails and the
/// angle ranges. `n` is the swimmer count when the view is consistent.
pub fn check_encodings(view: &SwarmView<'_>, n: Option<usize>, extra_len: usize) {
    const SENTINEL: f32 = -12345.5;
    for enc in Encoding::ALL {
        let mut buf = [SENTINEL; BUF];
        let extra_len = extra_len.min(buf.len());
        let r = sim::obs::encode(enc, view, &mut buf[..extra_len]);
        match n {
            None => assert!(r.is_err(), "{enc:?} accepted an inconsistent view"),
            Some(n) => {
                let needed = enc.len(n);
                if extra_len >= needed {
                    assert_eq!(r, Ok(needed), "{enc:?}");
                    assert!(
                        buf[needed..].iter().all(|&v| v == SENTINEL),
                        "{enc:?} wrote past its length"
                    );
                    check_obs_values(enc, view, &buf[..needed]);
                } else {
                    assert_eq!(
                        r,
                        Err(ObsError::BufferTooSmall {
                            needed,
                            got: extra_len
                        }),
                        "{enc:?}"
                    );
                    assert!(
                        buf.iter().all(|&v| v == SENTINEL),
                        "{enc:?} wrote into a too-small buffer"
                    );
                }
            }
        }
    }
}

/// The rows of an `ego`-frame observation: each swimmer's offset from the target
/// centre turned (a rotation keeps its length), then its absorbed flag.
fn check_turned_rows(view: &SwarmView<'_>, obs: &[f32]) {
    for i in 0..view.x.len() {
        let (dx, dy) = (view.x[i] - view.target.x, view.y[i] - view.target.y);
        let (u, w) = (obs[3 * i], obs[3 * i + 1]);
        let (r2, q2) = (dx * dx + dy * dy, u * u + w * w);
        assert!(!r2.is_finite() || !q2.is_finite() || (r2 - q2).abs() <= 1e-5 * r2.max(1e-30) + 1e-30);
        assert_eq!(obs[3 * i + 2], if view.absorbed[i] { 1.0 } else { 0.0 });
    }
}

/// The contents of an encoded observation: positions and target are copied bit
/// for bit, orientations wrapped, and every angle (orientations, circular mean,
/// bearing) lies in `(-pi, pi]` whenever it is finite.
fn check_obs_values(enc: Encoding, view: &SwarmView<'_>, obs: &[f32]) {
    let n = view.x.len();
    let t = [view.target.x, view.target.y, view.target.r];
    let same = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(p, q)| p.to_bits() == q.to_bits());
    let xy_ok = |obs: &[f32]| (0..n).all(|i| same(&obs[2 * i..2 * i + 2], &[view.x[i], view.y[i]]));
    match enc {
        Encoding::Full | Encoding::FullBearing => {
            assert!(xy_ok(obs));
            let wrapped: Vec<f32> = view.phi.iter().map(|&p| sim::angle::wrap(p)).collect();
            assert!(same(&obs[2 * n..3 * n], &wrapped));
            assert!(obs[2 * n..3 * n]
                .iter()
                .all(|&p| !p.is_finite() || in_angle_range(p)));
            assert!(same(&obs[3 * n..3 * n + 3], &t));
            if enc == Encoding::FullBearing {
                let b = obs[3 * n + 3];
                assert!(!b.is_finite() || in_angle_range(b), "bearing {b}");
            }
        }
        Encoding::Positions => {
            assert!(xy_ok(obs));
            assert!(same(&obs[2 * n..2 * n + 3], &t));
        }
        Encoding::Relative => {
            for i in 0..n {
                let d = [view.x[i] - view.target.x, view.y[i] - view.target.y];
                assert!(same(&obs[3 * i..3 * i + 2], &d));
                assert_eq!(obs[3 * i + 2], if view.absorbed[i] { 1.0 } else { 0.0 });
            }
            assert!(same(&obs[3 * n..3 * n + 1], &t[2..]));
        }
        Encoding::Ego | Encoding::EgoRays => {
            if enc == Encoding::EgoRays {
                // No map through `encode`: open space, every ray at its range.
                let rays = &obs[3 * n + 1..];
                assert!(
                    rays.len() == sim::obs::RAYS && rays.iter().all(|&r| r == sim::obs::RAY_RANGE)
                );
            }
            check_turned_rows(view, obs);
            assert!(same(&obs[3 * n..3 * n + 1], &t[2..]));
        }
        Encoding::EgoSorted => {
            // The rows of `ego` in another order: as many absorbed flags, the free
            // ones first, then the target's radius.
            let flags: Vec<f32> = (0..n).map(|i| obs[3 * i + 2]).collect();
            let absorbed = view.absorbed.iter().filter(|&&a| a).count();
            assert!(flags.iter().all(|&f| f == 0.0 || f == 1.0));
            assert_eq!(flags.iter().filter(|&&f| f == 1.0).count(), absorbed);
            assert!(flags.windows(2).all(|w| w[0] <= w[1]), "free rows first: {flags:?}");
            assert!(same(&obs[3 * n..3 * n + 1], &t[2..]));
        }
        Encoding::EgoPath | Encoding::EgoPathLift | Encoding::EgoPathSorted => {
            // No map through `encode`: the ego-rays frame, the waypoint the target
            // centre, then minus the radius and every ray at its range.
            check_turned_rows(view, obs);
            assert!(same(&obs[3 * n..3 * n + 1], &[-t[2]]));
            let rays = &obs[3 * n + 1..];
            assert!(rays.len() == sim::obs::RAYS && rays.iter().all(|&r| r == sim::obs::RAY_RANGE));
        }
        Encoding::Mean | Encoding::MeanFree => {
            assert!(
                !obs[2].is_finite() || in_angle_range(obs[2]),
                "mean_phi {}",
                obs[2]
            );
            assert!(same(&obs[3..6], &t));
        }
    }
}
