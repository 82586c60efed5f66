//! The environments of an any-size run (`--net anysize`): the swarm size drawn per
//! episode (`--swimmers-range`), swimmers that drop out of tracking and come back
//! (`--dropout`, `--dropout-return`), and the padded observation the set network
//! reads.
//!
//! # Tracking dropouts
//!
//! Each swimmer is tracked or not; every step, a tracked swimmer is lost with
//! probability `dropout` and a lost one found again with probability
//! `dropout_return` (a two-state Markov chain per swimmer: a loss lasts
//! `1 / dropout_return` steps on average, and in the long run a share
//! `dropout / (dropout + dropout_return)` of the swarm is missing). When every
//! swimmer would be lost, the first one stays tracked: the camera always shows
//! something. The controller (and the baseline) see only the tracked swimmers: the
//! view handed to them ([`Tracking::view`]) is the swarm without the lost ones, and
//! the `ego` frame is taken from that view, as it would be on a rig. Physics and
//! reward use the whole swarm. Episodes start with every swimmer tracked.
//!
//! The draws come from a generator of each environment's own (`Pcg64`, seeded from the
//! episode's reset seed), so runs and evaluations repeat bit for bit.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};
use sim::obs::SwarmView;
use sim::SimError;

pub use controller::anysize::FEATURES;

/// Values per slot of the padded observation: the features and the presence flag.
pub const SLOT: usize = FEATURES + 1;

/// Largest swarm: the controller's capacity.
pub const CAPACITY: usize = controller::anysize::CAPACITY;

/// What an any-size run's environments do.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AnySizeEnv {
    /// Fewest swimmers of an episode.
    pub min_swimmers: usize,
    /// Most swimmers of an episode (also the observation's capacity).
    pub max_swimmers: usize,
    /// Per-step probability that a tracked swimmer is lost (0: no dropouts).
    pub dropout: f32,
    /// Per-step probability that a lost swimmer is found again.
    pub dropout_return: f32,
}

impl AnySizeEnv {
    /// Length of the padded observation: `max_swimmers` slots of [`SLOT`] values.
    pub fn obs_len(&self) -> usize {
        self.max_swimmers * SLOT
    }

    /// Checks the ranges; the error names the option.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if self.min_swimmers == 0 || self.min_swimmers > self.max_swimmers {
            return Err((
                "--swimmers-range",
                format!(
                    "must be LO..HI with 1 <= LO <= HI, got {}..{}",
                    self.min_swimmers, self.max_swimmers
                ),
            ));
        }
        if self.max_swimmers > CAPACITY {
            return Err((
                "--swimmers-range",
                format!("must end at most at {CAPACITY}, got {}", self.max_swimmers),
            ));
        }
        for (flag, p) in [
            ("--dropout", self.dropout),
            ("--dropout-return", self.dropout_return),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err((flag, format!("must be a probability in [0, 1], got {p}")));
            }
        }
        if self.dropout > 0.0 && self.dropout_return == 0.0 {
            return Err((
                "--dropout-return",
                "must be positive when --dropout is (a lost swimmer would never come back)".into(),
            ));
        }
        Ok(())
    }

    /// The swarm size of the next episode, uniform in the range.
    pub fn draw_swimmers(&self, rng: &mut Pcg64) -> usize {
        rng.random_range(self.min_swimmers..=self.max_swimmers)
    }
}

/// Which swimmers the camera tracks, and the generator of the dropouts and the swarm
/// sizes of one environment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tracking {
    rng: Pcg64,
    tracked: Vec<bool>,
}

/// The stream of the tracking generator of an episode reset with `seed`.
const TRACKING_STREAM: u64 = 0x7472_6163_6b69_6e67;

impl Tracking {
    /// Seeded from a reset seed.
    pub fn new(seed: u64) -> Self {
        Tracking {
            rng: Pcg64::seed_from_u64(seed ^ TRACKING_STREAM),
            tracked: Vec::new(),
        }
    }

    /// The generator (swarm sizes are drawn from it too).
    pub fn rng(&mut self) -> &mut Pcg64 {
        &mut self.rng
    }

    /// A new episode of `n` swimmers, all tracked.
    pub fn start(&mut self, n: usize) {
        self.tracked.clear();
        self.tracked.resize(n, true);
    }

    /// One step of every swimmer's chain ([module docs](self)); nothing is drawn when
    /// `dropout` is 0.
    pub fn step(&mut self, spec: &AnySizeEnv) {
        if spec.dropout <= 0.0 {
            return;
        }
        for t in self.tracked.iter_mut() {
            let u: f32 = self.rng.random();
            *t = if *t {
                u >= spec.dropout
            } else {
                u < spec.dropout_return
            };
        }
        if !self.tracked.iter().any(|&t| t) {
            if let Some(first) = self.tracked.first_mut() {
                *first = true;
            }
        }
    }

    /// Swimmers tracked now.
    pub fn tracked_count(&self) -> usize {
        self.tracked.iter().filter(|&&t| t).count()
    }

    /// The tracked swimmers of `view`, copied into `buf`.
    pub fn view<'a>(&self, view: &SwarmView<'_>, buf: &'a mut ViewBuf) -> SwarmView<'a> {
        let mut k = 0;
        for i in 0..view.x.len().min(CAPACITY) {
            if self.tracked.get(i).copied().unwrap_or(true) {
                buf.x[k] = view.x[i];
                buf.y[k] = view.y[i];
                buf.phi[k] = view.phi[i];
                buf.absorbed[k] = view.absorbed[i];
                k += 1;
            }
        }
        SwarmView {
            x: &buf.x[..k],
            y: &buf.y[..k],
            phi: &buf.phi[..k],
            absorbed: &buf.absorbed[..k],
            target: view.target,
        }
    }
}

/// Storage of a view of at most [`CAPACITY`] swimmers.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewBuf {
    x: [f32; CAPACITY],
    y: [f32; CAPACITY],
    phi: [f32; CAPACITY],
    absorbed: [bool; CAPACITY],
}

impl Default for ViewBuf {
    fn default() -> Self {
        ViewBuf {
            x: [0.0; CAPACITY],
            y: [0.0; CAPACITY],
            phi: [0.0; CAPACITY],
            absorbed: [false; CAPACITY],
        }
    }
}

/// Writes the padded observation of `view` into `out` (`capacity` slots of [`SLOT`]:
/// the features of [`controller::anysize::features`], the controller's own encoder,
/// and a presence flag; absent slots all 0).
pub fn write_padded(view: &SwarmView<'_>, out: &mut [f32]) -> Result<(), SimError> {
    let mut rows = [[0.0f32; FEATURES]; CAPACITY];
    let n = controller::anysize::features(view, &mut rows).map_err(|status| {
        SimError::BadParameter {
            name: "anysize observation",
            value: status as u8 as f32,
            why: "the swarm cannot be encoded (controller status code)",
        }
    })?;
    if n * SLOT > out.len() {
        return Err(SimError::TooManySwimmers { got: n });
    }
    out.fill(0.0);
    for (slot, row) in out.chunks_exact_mut(SLOT).zip(&rows[..n]) {
        slot[..FEATURES].copy_from_slice(row);
        slot[FEATURES] = 1.0;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dropouts_follow_their_rates_and_never_hide_everyone() {
        let spec = AnySizeEnv {
            min_swimmers: 4,
            max_swimmers: 25,
            dropout: 0.1,
            dropout_return: 0.3,
        };
        let mut t = Tracking::new(3);
        t.start(20);
        let (mut lost, mut steps) = (0usize, 0usize);
        for _ in 0..5000 {
            t.step(&spec);
            assert!(t.tracked_count() >= 1);
            lost += 20 - t.tracked_count();
            steps += 1;
        }
        // Stationary share lost: 0.1 / (0.1 + 0.3) = 0.25.
        let share = lost as f64 / (20 * steps) as f64;
        assert!((share - 0.25).abs() < 0.02, "{share}");
        // Everyone lost: the first stays.
        let all = AnySizeEnv {
            dropout: 1.0,
            dropout_return: 0.0001,
            ..spec
        };
        t.start(5);
        t.step(&all);
        assert_eq!(t.tracked, [true, false, false, false, false]);
        // Swarm sizes cover the range.
        let mut seen = [false; 26];
        for _ in 0..2000 {
            seen[spec.draw_swimmers(t.rng())] = true;
        }
        assert!(seen[4..=25].iter().all(|&s| s) && !seen[3]);
        assert!(AnySizeEnv {
            min_swimmers: 0,
            ..spec
        }
        .validate()
        .is_err());
        assert!(AnySizeEnv {
            max_swimmers: 65,
            ..spec
        }
        .validate()
        .is_err());
        assert!(AnySizeEnv {
            dropout: 1.5,
            ..spec
        }
        .validate()
        .is_err());
        assert!(AnySizeEnv {
            dropout_return: 0.0,
            ..spec
        }
        .validate()
        .is_err());
        assert!(spec.validate().is_ok());
    }

    #[test]
    fn the_view_holds_the_tracked_swimmers_and_the_padding_marks_them() {
        let x = [1.0, 2.0, 3.0];
        let view = SwarmView {
            x: &x,
            y: &[0.0; 3],
            phi: &[0.0; 3],
            absorbed: &[false, true, false],
            target: sim::Target {
                x: 50.0,
                y: 0.0,
                r: 4.0,
            },
        };
        let mut t = Tracking::new(1);
        t.start(3);
        t.tracked[1] = false;
        let mut buf = ViewBuf::default();
        let v = t.view(&view, &mut buf);
        assert_eq!((v.x, v.absorbed), (&[1.0, 3.0][..], &[false, false][..]));
        let mut out = vec![9.0; 4 * SLOT];
        write_padded(&v, &mut out).unwrap();
        // Frame from swimmer 1 of the view (x = 3, nearest free): u = x - 50.
        assert_eq!(&out[..SLOT], &[-49.0 / 64.0, 0.0, 0.0, 0.5, 1.0]);
        assert_eq!(&out[SLOT..2 * SLOT], &[-47.0 / 64.0, 0.0, 0.0, 0.5, 1.0]);
        assert!(out[2 * SLOT..].iter().all(|&v| v == 0.0));
        let mut short = vec![0.0; SLOT];
        assert!(write_padded(&v, &mut short).is_err());
    }
}
