//! The observation encodings, shared by training and deployment.
//!
//! This module is the only implementation of the encodings in SPEC section 2:
//! the trainer's environments and the firmware's controller both call
//! [`encode`], so a policy always sees at deployment the very bytes it was
//! trained on. It works on a borrowed [`SwarmView`] of raw slices, because the
//! firmware holds the swarm state in its own buffers, not in a [`crate::State`].
//!
//! Cost: one pass over the swimmers, plus one `sinf` and one `cosf` per swimmer
//! for the circular mean of the `mean`/`mean-free` encodings and one `atan2f`
//! for the bearing; `ego` makes one more pass (the nearest free swimmer), one
//! `atan2f` and one `sincosf`, and [`field_angle`] repeats that pass and the
//! `atan2f`. No allocation, no panic.

use crate::nav::Navigator;
use crate::Target;

/// Which observation vector a policy sees. Sizes are for `N` swimmers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum Encoding {
    /// `x_1, y_1, ..., x_N, y_N, phi_1..phi_N, x_t, y_t, r_t`: `3N + 3` values.
    Full,
    /// `x_1, y_1, ..., x_N, y_N, x_t, y_t, r_t`: `2N + 3` values.
    Positions,
    /// `mean_x, mean_y, mean_phi` over all swimmers, then the target: 6 values.
    Mean,
    /// As [`Encoding::Mean`] over the swimmers not yet absorbed (all of them when
    /// none is left): 6 values.
    MeanFree,
    /// [`Encoding::Full`], then the bearing `atan2(y_t - mean_y, x_t - mean_x)`:
    /// `3N + 4` values.
    FullBearing,
    /// Target-relative: for each swimmer `x_i - x_t, y_i - y_t, absorbed_i` (1 or 0),
    /// then `r_t`: `3N + 1` values. Not in the paper: a translation-invariant view
    /// of the random-target task (one of the "best" settings of `trainer table`).
    Relative,
    /// Egocentric: [`Encoding::Relative`] turned by `-b`, where `b` is the bearing
    /// from the free swimmer nearest to the target centre to that centre
    /// ([`frame_bearing`]), so that this swimmer always sees the target along `+x`:
    /// for each swimmer `u_i, w_i, absorbed_i`, then `r_t`: `3N + 1` values. The
    /// policy's action is read in the same turned frame: `theta_m = wrap(a + b)`
    /// ([`field_angle`]). Not in the paper. The model is invariant under rotations
    /// (every heading is `theta_m - rho_i pi/2`, and `rho_i` depends on distances
    /// only), so in this frame a random target differs from a fixed one only in its
    /// distance and radius, and `a` is the turn the policy adds to "straight at the
    /// target" for the next swimmer to deliver. The frame knows nothing of the
    /// hydrodynamics: that turn is left to learn. Orientations are left out: they
    /// never change the dynamics.
    Ego,
    /// [`Encoding::Ego`] with the swimmers' rows in a canonical order: the free
    /// swimmers first, nearest to the target centre first, then the absorbed
    /// ones, ties in index order. The same `3N + 1` values, the same frame and
    /// actions; the first row is the frame's origin swimmer. Not in the paper: a
    /// network then sees "the nearest free swimmer", "the next", ... in fixed
    /// inputs instead of wherever their indices put them (issue 13).
    EgoSorted,
    /// [`Encoding::Ego`], then [`RAYS`] wall distances (um): rays cast from the
    /// ego frame's origin swimmer (the free swimmer nearest to the target centre;
    /// the mean position when all are absorbed) along `b + 2 pi k / RAYS`,
    /// `k = 0..RAYS` (ray 0 points at the target), each the distance to the
    /// first obstacle or side of the map's bounds, capped at [`RAY_RANGE`]:
    /// `3N + 1 + RAYS` values. Without a map every ray reads [`RAY_RANGE`]
    /// (open space). The map reaches the encoder through [`encode_in`]. Actions
    /// are read in the ego frame, as for `ego`. Not in the paper: the policy must
    /// see the walls (issue 12). Cost over `ego`: `RAYS` `sincosf` and `RAYS (K + 4)`
    /// bounding-box tests against `K` obstacles, the exact test for those within
    /// reach (a square root each).
    EgoRays,
    /// [`Encoding::EgoRays`] along the vessel: the frame follows the map
    /// planner's path ([`crate::nav`]) instead of the straight line to the
    /// target. Its origin is the free swimmer nearest to the target along the
    /// vessel, `k`; its bearing `b` points from `k` to the waypoint `w` the
    /// planner would steer `k` at (the target centre when `k` sees it). For each
    /// swimmer `u_i, w_i, absorbed_i` (the offset from `w`, turned by `-b`), then
    /// `e = L - r_t`, the path length `L` from `w` to the target centre (grid
    /// steps times the mean cell side; 0 when `w` is the centre) minus the
    /// target's radius, then [`RAYS`] wall distances cast from `k` along
    /// `b + 2 pi j / RAYS`: `3N + 1 + RAYS` values. Actions are read in this
    /// frame: `theta_m = wrap(a + b)` ([`field_angle_nav`]), so `a = rho_k pi/2` is
    /// the planner's own action. Without a map, or when no free swimmer has a
    /// path (outside the map's grid), it is the `ego-rays` frame (`k` the free
    /// swimmer nearest to the target centre, `w` that centre, `e = -r_t`). Not
    /// in the paper (issue 12): the policy learns the steering, the path comes
    /// from the grid. Cost over `ego-rays`: one [`crate::nav::Navigator::aim`]
    /// (a breadth-first search over the 64 x 64 grid unless the navigator kept
    /// the target's distances, then the sight-line tests), twice per control
    /// step (the observation and the field angle).
    EgoPath,
    /// [`Encoding::EgoPath`] with the waypoint of
    /// [`crate::nav::Navigator::aim_lifted`]: its sight lines start from `k`
    /// lifted [`crate::nav::LIFT`] um off the walls it is closer to than that,
    /// so that a swimmer touching a wall near the wall's end gets the waypoint it
    /// gets 1 um away (with `ego-path` the waypoint, and so the frame, flips from
    /// one side of the end to the other as the swimmer touches the wall and
    /// leaves it). The origin, the rays and the values are `ego-path`'s. Not in
    /// the paper (issue 12). Cost over `ego-path`: a distance to every obstacle,
    /// twice, per lifted aim.
    EgoPathLift,
    /// [`Encoding::EgoPath`] with the swimmers' rows in the order of
    /// [`path_order`]: the free swimmers first, nearest to the frame's origin
    /// swimmer `k` first (so row 0 is `k` itself, and the rows after it its
    /// neighbours, whose coupling bends `k`'s heading), then the absorbed ones, ties
    /// in index order. The same values as `ego-path` otherwise, the same frame and
    /// actions; the observation no longer depends on how the swimmers are
    /// numbered, as with [`Encoding::EgoSorted`] in open space. Not in the paper
    /// (issue 12). Cost over `ego-path`: `N` squared distances and an insertion
    /// sort of `N` entries.
    EgoPathSorted,
}

/// Number of wall rays of [`Encoding::EgoRays`].
pub const RAYS: usize = 8;

/// Longest wall distance a ray of [`Encoding::EgoRays`] reports (um).
pub const RAY_RANGE: f32 = 50.0;

impl Encoding {
    /// Every encoding, in the order of SPEC section 2.
    pub const ALL: [Encoding; 12] = [
        Encoding::Full,
        Encoding::Positions,
        Encoding::Mean,
        Encoding::MeanFree,
        Encoding::FullBearing,
        Encoding::Relative,
        Encoding::Ego,
        Encoding::EgoRays,
        Encoding::EgoSorted,
        Encoding::EgoPath,
        Encoding::EgoPathLift,
        Encoding::EgoPathSorted,
    ];

    /// Length of the observation vector for `n` swimmers.
    ///
    /// ```
    /// use sim::obs::Encoding;
    /// assert_eq!(Encoding::Full.len(16), 51);
    /// assert_eq!(Encoding::MeanFree.len(16), 6);
    /// ```
    pub const fn len(self, n: usize) -> usize {
        match self {
            Encoding::Full => 3 * n + 3,
            Encoding::Positions => 2 * n + 3,
            Encoding::Mean | Encoding::MeanFree => 6,
            Encoding::FullBearing => 3 * n + 4,
            Encoding::Relative | Encoding::Ego | Encoding::EgoSorted => 3 * n + 1,
            Encoding::EgoRays
            | Encoding::EgoPath
            | Encoding::EgoPathLift
            | Encoding::EgoPathSorted => 3 * n + 1 + RAYS,
        }
    }

    /// The longest of all encodings for `n` swimmers (a buffer that fits any).
    ///
    /// ```
    /// assert_eq!(sim::obs::Encoding::max_len(16), 57);
    /// ```
    pub const fn max_len(n: usize) -> usize {
        let mut max = 0;
        let mut k = 0;
        while k < Encoding::ALL.len() {
            let len = Encoding::ALL[k].len(n);
            if len > max {
                max = len;
            }
            k += 1;
        }
        max
    }

    /// The encoding's name as the CLI and exported files spell it.
    pub const fn name(self) -> &'static str {
        match self {
            Encoding::Full => "full",
            Encoding::Positions => "positions",
            Encoding::Mean => "mean",
            Encoding::MeanFree => "mean-free",
            Encoding::FullBearing => "full-bearing",
            Encoding::Relative => "relative",
            Encoding::Ego => "ego",
            Encoding::EgoRays => "ego-rays",
            Encoding::EgoSorted => "ego-sorted",
            Encoding::EgoPath => "ego-path",
            Encoding::EgoPathLift => "ego-path-lift",
            Encoding::EgoPathSorted => "ego-path-sorted",
        }
    }

    /// Parses a name produced by [`Encoding::name`].
    ///
    /// ```
    /// use sim::obs::Encoding;
    /// assert_eq!(Encoding::from_name("full-bearing"), Some(Encoding::FullBearing));
    /// assert_eq!(Encoding::from_name("nope"), None);
    /// ```
    pub fn from_name(s: &str) -> Option<Self> {
        Encoding::ALL.into_iter().find(|e| e.name() == s)
    }
}

/// A borrowed view of a swarm: one entry per swimmer in each slice.
#[derive(Debug, Clone, Copy)]
pub struct SwarmView<'a> {
    /// Positions x (um).
    pub x: &'a [f32],
    /// Positions y (um).
    pub y: &'a [f32],
    /// Orientations (rad).
    pub phi: &'a [f32],
    /// Whether each swimmer has been absorbed by the target.
    pub absorbed: &'a [bool],
    /// The target.
    pub target: Target,
}

impl SwarmView<'_> {
    /// Number of swimmers, if all four slices agree and it is at least 1.
    pub fn len(&self) -> Result<usize, ObsError> {
        let n = self.x.len();
        if self.y.len() != n || self.phi.len() != n || self.absorbed.len() != n {
            return Err(ObsError::LengthMismatch);
        }
        if n == 0 {
            return Err(ObsError::NoSwimmers);
        }
        Ok(n)
    }

    /// True when the view holds no swimmer.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// One observation vector in fixed storage: what [`crate::SwarmEnv::reset`] and
/// [`crate::SwarmEnv::step`] return.
///
/// Holds at most [`crate::MAX_OBS`] values (`f32`, 784 bytes inline, no
/// allocation); its length is the encoding's for the swarm it was built from.
/// Read it with [`Observation::as_slice`] (or through `Deref` to `[f32]`).
/// Callers that keep their own buffers (the trainer's hot loop) use
/// [`crate::SwarmEnv::observe`] instead and skip the copy.
///
/// ```
/// use sim::obs::{Encoding, Observation, SwarmView};
/// use sim::Target;
/// let view = SwarmView {
///     x: &[1.0], y: &[2.0], phi: &[0.5], absorbed: &[false],
///     target: Target { x: 10.0, y: 0.0, r: 2.0 },
/// };
/// let obs = Observation::encode(Encoding::Full, &view).unwrap();
/// assert_eq!(obs.as_slice(), &[1.0, 2.0, 0.5, 10.0, 0.0, 2.0]);
/// ```
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Observation(heapless::Vec<f32, { crate::MAX_OBS }>);

impl Observation {
    /// The observation `encoding` of `view` ([`encode`] into fixed storage).
    pub fn encode(encoding: Encoding, view: &SwarmView<'_>) -> Result<Observation, ObsError> {
        Observation::encode_in(encoding, view, None)
    }

    /// The observation `encoding` of `view` in `map` ([`encode_in`] into fixed
    /// storage).
    pub fn encode_in(
        encoding: Encoding,
        view: &SwarmView<'_>,
        map: Option<&crate::Map>,
    ) -> Result<Observation, ObsError> {
        Observation::filled(encoding.len(view.len()?), |out| {
            encode_in(encoding, view, map, out)
        })
    }

    /// The observation `encoding` of `view` among the walls of `nav`'s map
    /// ([`encode_nav`] into fixed storage).
    pub fn encode_nav(
        encoding: Encoding,
        view: &SwarmView<'_>,
        nav: Option<&Navigator>,
    ) -> Result<Observation, ObsError> {
        Observation::filled(encoding.len(view.len()?), |out| {
            encode_nav(encoding, view, nav, out)
        })
    }

    /// `needed` values written by `write` into fixed storage.
    fn filled(
        needed: usize,
        write: impl FnOnce(&mut [f32]) -> Result<usize, ObsError>,
    ) -> Result<Observation, ObsError> {
        let mut values = heapless::Vec::new();
        values
            .resize(needed, 0.0)
            .map_err(|_| ObsError::BufferTooSmall {
                needed,
                got: crate::MAX_OBS,
            })?;
        write(&mut values)?;
        Ok(Observation(values))
    }

    /// The values, in the order of the encoding.
    pub fn as_slice(&self) -> &[f32] {
        &self.0
    }

    /// Number of values.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// True for [`Observation::default`] only: every encoding of a swarm has at
    /// least one value.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

impl core::ops::Deref for Observation {
    type Target = [f32];

    fn deref(&self) -> &[f32] {
        &self.0
    }
}

impl AsRef<[f32]> for Observation {
    fn as_ref(&self) -> &[f32] {
        &self.0
    }
}

/// Why an observation could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ObsError {
    /// The view holds no swimmer.
    #[error("the swarm has no swimmer")]
    NoSwimmers,
    /// The slices of the view differ in length.
    #[error("x, y, phi and absorbed must have one entry per swimmer")]
    LengthMismatch,
    /// The output buffer is shorter than the encoding.
    #[error("output buffer holds {got} values, the encoding needs {needed}")]
    BufferTooSmall {
        /// Values the encoding writes.
        needed: usize,
        /// Length of the buffer given.
        got: usize,
    },
}

/// Mean position and circular mean orientation of the swimmers selected by `keep`.
/// Sums run in index order. Returns `None` when no swimmer is selected.
fn swarm_mean(view: &SwarmView<'_>, keep: impl Fn(bool) -> bool) -> Option<(f32, f32, f32)> {
    let (mut sx, mut sy, mut ss, mut sc, mut count) = (0.0f32, 0.0f32, 0.0f32, 0.0f32, 0u32);
    let rows = view.x.iter().zip(view.y).zip(view.phi).zip(view.absorbed);
    for (((&x, &y), &phi), &absorbed) in rows {
        if keep(absorbed) {
            sx += x;
            sy += y;
            ss += libm::sinf(phi);
            sc += libm::cosf(phi);
            count += 1;
        }
    }
    if count == 0 {
        return None;
    }
    let k = count as f32;
    // atan2 returns -pi for a negative x and a sign-negative zero or tiny y;
    // wrap maps it to pi, the range every angle of the model lives in.
    Some((sx / k, sy / k, crate::angle::wrap(libm::atan2f(ss, sc))))
}

/// Mean position of all swimmers, summed in index order.
pub fn mean_position(x: &[f32], y: &[f32]) -> (f32, f32) {
    let k = x.len() as f32;
    let sx: f32 = x.iter().fold(0.0, |a, &v| a + v);
    let sy: f32 = y.iter().fold(0.0, |a, &v| a + v);
    (sx / k, sy / k)
}

/// The angle `b` that [`Encoding::Ego`] turns its frame by: the bearing
/// `atan2(y_t - y_k, x_t - x_k)` from the free swimmer `k` nearest to the target
/// centre (the first in index order among equals) to that centre, in `(-pi, pi]`.
/// With every swimmer absorbed it is taken from the mean position instead; an
/// empty view gives 0.
///
/// ```
/// use sim::obs::{frame_bearing, SwarmView};
/// use sim::Target;
/// // Swimmer 1 is absorbed; swimmer 0 is the nearest free one, the target is above it.
/// let view = SwarmView {
///     x: &[5.0, 0.0, 30.0], y: &[0.0, 0.0, 0.0], phi: &[0.0; 3], absorbed: &[false, true, false],
///     target: Target { x: 5.0, y: 10.0, r: 2.0 },
/// };
/// assert_eq!(frame_bearing(&view), core::f32::consts::FRAC_PI_2);
/// ```
pub fn frame_bearing(view: &SwarmView<'_>) -> f32 {
    frame(view).0
}

/// [`frame_bearing`] and the point it is taken from.
fn frame(view: &SwarmView<'_>) -> (f32, (f32, f32)) {
    let (tx, ty) = (view.target.x, view.target.y);
    let (mut best, mut from) = (f32::INFINITY, None);
    let rows = view.x.iter().zip(view.y).zip(view.absorbed);
    for ((&x, &y), &absorbed) in rows {
        let d2 = (x - tx) * (x - tx) + (y - ty) * (y - ty);
        // `from.is_none()`: a swimmer at a non-finite distance is still a swimmer.
        if !absorbed && (from.is_none() || d2 < best) {
            (best, from) = (d2, Some((x, y)));
        }
    }
    let (fx, fy) = match from {
        Some(p) => p,
        None if view.is_empty() => return (0.0, (tx, ty)),
        None => mean_position(view.x, view.y),
    };
    // Wrapped like the other bearings: atan2 can return -pi.
    (crate::angle::wrap(libm::atan2f(ty - fy, tx - fx)), (fx, fy))
}

/// The row order of [`Encoding::EgoSorted`] for `view` into `order` (one entry
/// per swimmer, `order.len() == view.len()`): free swimmers first by squared
/// distance to the target centre (the distance [`frame_bearing`] takes its
/// origin by, so `order[0]` is that swimmer when any is free), then absorbed
/// ones, each group in index order on ties. A stable insertion sort (at most
/// 64 swimmers), on `f32::total_cmp`, so every platform gives the same order,
/// NaN distances included (last among their group).
///
/// ```
/// use sim::obs::{canonical_order, SwarmView};
/// use sim::Target;
/// let view = SwarmView {
///     x: &[30.0, 10.0, 0.0, 10.0], y: &[0.0; 4], phi: &[0.0; 4],
///     absorbed: &[false, false, true, false],
///     target: Target { x: 0.0, y: 0.0, r: 2.0 },
/// };
/// let mut order = [0u8; 4];
/// canonical_order(&view, &mut order);
/// assert_eq!(order, [1, 3, 0, 2]);
/// ```
pub fn canonical_order(view: &SwarmView<'_>, order: &mut [u8]) {
    order_from(view, (view.target.x, view.target.y), order);
}

/// The row order of [`Encoding::EgoPathSorted`] for `view` in its path frame
/// `frame` ([`path_frame`]) into `order` (`order.len() == view.len()`): free
/// swimmers first by squared distance to the frame's origin (the free swimmer
/// nearest to the target along the vessel, so `order[0]` is that swimmer when
/// any is free), then the absorbed ones, each group in index order on ties;
/// [`canonical_order`]'s sort about another point.
///
/// ```
/// use sim::obs::{path_order, PathFrame, SwarmView};
/// use sim::Target;
/// let view = SwarmView {
///     x: &[30.0, 10.0, 0.0, 12.0], y: &[0.0; 4], phi: &[0.0; 4],
///     absorbed: &[false, false, true, false],
///     target: Target { x: 0.0, y: 0.0, r: 2.0 },
/// };
/// let frame = PathFrame { bearing: 0.0, origin: (12.0, 0.0), waypoint: (0.0, 0.0), edge: -2.0 };
/// let mut order = [0u8; 4];
/// path_order(&view, &frame, &mut order);
/// assert_eq!(order, [3, 1, 0, 2]);
/// ```
pub fn path_order(view: &SwarmView<'_>, frame: &PathFrame, order: &mut [u8]) {
    order_from(view, frame.origin, order);
}

/// The free swimmers by squared distance to `(cx, cy)`, then the absorbed ones by
/// the same, ties in index order: a stable insertion sort on `f32::total_cmp`.
fn order_from(view: &SwarmView<'_>, (cx, cy): (f32, f32), order: &mut [u8]) {
    let key = |i: u8| {
        let i = usize::from(i);
        match (view.x.get(i), view.y.get(i), view.absorbed.get(i)) {
            (Some(&x), Some(&y), Some(&a)) => (a, (x - cx) * (x - cx) + (y - cy) * (y - cy)),
            _ => (true, f32::INFINITY),
        }
    };
    // (absorbed, distance) lexicographically: false before true.
    let before = |a: (bool, f32), b: (bool, f32)| {
        a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)) == core::cmp::Ordering::Less
    };
    for (k, slot) in order.iter_mut().enumerate() {
        // Fewer than 256 swimmers (MAX_SWIMMERS = 64), so k fits.
        *slot = k as u8;
    }
    for k in 1..order.len() {
        let mut j = k;
        while j > 0 {
            // A pattern, not `swap`: no bounds check, so no panic path.
            let Some([prev, cur]) = order.get_mut(j - 1..=j) else {
                break;
            };
            if !before(key(*cur), key(*prev)) {
                break;
            }
            core::mem::swap(prev, cur);
            j -= 1;
        }
    }
}

/// The field angle `theta_m` for the policy's action `a` (already clipped to
/// `[-pi, pi]`) under `encoding`: `a` itself for every encoding but
/// [`Encoding::Ego`], whose actions are relative to its frame, `wrap(a + b)` with
/// `b` = [`frame_bearing`]. Training and deployment both call this, so the angle
/// that reaches the coils is the one the policy was trained with.
///
/// ```
/// use sim::obs::{field_angle, Encoding, SwarmView};
/// use sim::Target;
/// let view = SwarmView {
///     x: &[0.0], y: &[0.0], phi: &[0.0], absorbed: &[false],
///     target: Target { x: 0.0, y: 10.0, r: 2.0 },
/// };
/// assert_eq!(field_angle(Encoding::Full, &view, 0.25), 0.25);
/// let up = core::f32::consts::FRAC_PI_2;
/// assert_eq!(field_angle(Encoding::Ego, &view, 0.25), 0.25 + up);
/// ```
pub fn field_angle(encoding: Encoding, view: &SwarmView<'_>, a: f32) -> f32 {
    field_angle_nav(encoding, view, None, a)
}

/// [`field_angle`] for a swarm in `map` (`None`: open space). Only
/// [`Encoding::EgoPath`] reads the map; it builds the map's grid here, so a
/// caller that acts every step keeps a [`Navigator`] and calls
/// [`field_angle_nav`].
pub fn field_angle_in(
    encoding: Encoding,
    view: &SwarmView<'_>,
    map: Option<&crate::Map>,
    a: f32,
) -> f32 {
    match (encoding, map) {
        (Encoding::EgoPath | Encoding::EgoPathLift | Encoding::EgoPathSorted, Some(map)) => {
            field_angle_built(encoding, view, map, a)
        }
        _ => field_angle_nav(encoding, view, None, a),
    }
}

/// [`field_angle_in`] with `map`'s grid built for this call, in its own frame
/// (as [`encode_built`]).
#[inline(never)]
fn field_angle_built(encoding: Encoding, view: &SwarmView<'_>, map: &crate::Map, a: f32) -> f32 {
    field_angle_nav(encoding, view, Some(&Navigator::new(map)), a)
}

/// [`field_angle`] for a swarm among the walls of `nav`'s map (`None`: open
/// space).
pub fn field_angle_nav(
    encoding: Encoding,
    view: &SwarmView<'_>,
    nav: Option<&Navigator>,
    a: f32,
) -> f32 {
    match encoding {
        Encoding::Ego | Encoding::EgoRays | Encoding::EgoSorted => {
            crate::angle::wrap(a + frame_bearing(view))
        }
        Encoding::EgoPath | Encoding::EgoPathLift | Encoding::EgoPathSorted => {
            crate::angle::wrap(a + path_frame_of(encoding, view, nav).bearing)
        }
        Encoding::Full
        | Encoding::Positions
        | Encoding::Mean
        | Encoding::MeanFree
        | Encoding::FullBearing
        | Encoding::Relative => a,
    }
}

/// The [`RAYS`] wall distances of [`Encoding::EgoRays`] for `view` in `map`
/// (all [`RAY_RANGE`] without a map).
///
/// ```
/// use sim::obs::{wall_rays, SwarmView, RAYS, RAY_RANGE};
/// use sim::{Map, Target};
/// // The bend's start: the channel's floor is 25 um below, its roof 25 um above.
/// let view = SwarmView {
///     x: &[-10.0], y: &[0.0], phi: &[0.0], absorbed: &[false],
///     target: Target { x: 40.0, y: 0.0, r: 5.0 },
/// };
/// let rays = wall_rays(&view, Some(&Map::BEND));
/// assert!((rays[2] - 25.0).abs() < 0.01 && (rays[6] - 25.0).abs() < 0.01);
/// assert_eq!(rays[0], RAY_RANGE);
/// assert_eq!(wall_rays(&view, None), [RAY_RANGE; RAYS]);
/// ```
pub fn wall_rays(view: &SwarmView<'_>, map: Option<&crate::Map>) -> [f32; RAYS] {
    let Some(map) = map else {
        return [RAY_RANGE; RAYS];
    };
    let (b, (fx, fy)) = frame(view);
    rays_from(map, b, fx, fy)
}

/// The frame of [`Encoding::EgoPath`] (see there).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathFrame {
    /// `b`: the bearing from the origin swimmer to the waypoint, in `(-pi, pi]`.
    pub bearing: f32,
    /// The origin swimmer's position (the mean position when every swimmer is
    /// absorbed).
    pub origin: (f32, f32),
    /// The waypoint `w` (um).
    pub waypoint: (f32, f32),
    /// `e`: path length from the waypoint to the target centre minus the
    /// target's radius (um).
    pub edge: f32,
}

/// The [`Encoding::EgoPath`] frame of `view` among the walls of `nav`'s map
/// (`None`: open space, the `ego` frame with `w` the target centre).
///
/// ```
/// use sim::maps::Map;
/// use sim::nav::Navigator;
/// use sim::obs::{frame_bearing, path_frame, SwarmView};
/// use sim::Target;
/// let view = SwarmView {
///     x: &[-10.0], y: &[0.0], phi: &[0.0], absorbed: &[false],
///     target: Target { x: 105.0, y: 150.0, r: 5.0 },
/// };
/// let open = path_frame(&view, None);
/// assert_eq!((open.bearing, open.edge), (frame_bearing(&view), -5.0));
/// let bend = path_frame(&view, Some(&Navigator::new(&Map::BEND)));
/// assert!(bend.bearing.abs() < 0.3); // on along the channel's first arm
/// assert!(bend.edge > 100.0);
/// ```
pub fn path_frame(view: &SwarmView<'_>, nav: Option<&Navigator>) -> PathFrame {
    path_frame_lifted(view, nav, 0.0)
}

/// The frame of `encoding`, [`Encoding::EgoPath`] or [`Encoding::EgoPathLift`]
/// (any other: `ego-path`'s): the one place that says which lift a path frame
/// takes.
pub fn path_frame_of(
    encoding: Encoding,
    view: &SwarmView<'_>,
    nav: Option<&Navigator>,
) -> PathFrame {
    let lift = match encoding {
        Encoding::EgoPathLift => crate::nav::LIFT,
        _ => 0.0,
    };
    path_frame_lifted(view, nav, lift)
}

/// [`path_frame`] with the waypoint of [`Navigator::aim_lifted`] (`lift` um;
/// 0: [`path_frame`], bit for bit): the [`Encoding::EgoPathLift`] frame when
/// `lift` is [`crate::nav::LIFT`].
pub fn path_frame_lifted(view: &SwarmView<'_>, nav: Option<&Navigator>, lift: f32) -> PathFrame {
    let t = view.target;
    if let Some(nav) = nav {
        let aim = nav.aim_lifted(view, crate::nav::CLEARANCE, crate::nav::LOOK_AHEAD, lift);
        let at = aim.and_then(|a| Some((a, *view.x.get(a.swimmer)?, *view.y.get(a.swimmer)?)));
        if let Some((aim, x, y)) = at {
            let path = nav.steps_to_um(aim.steps_left);
            return PathFrame {
                // Wrapped like the other bearings: atan2 can return -pi.
                bearing: crate::angle::wrap(libm::atan2f(aim.y - y, aim.x - x)),
                origin: (x, y),
                waypoint: (aim.x, aim.y),
                edge: path - t.r,
            };
        }
    }
    let (bearing, origin) = frame(view);
    PathFrame {
        bearing,
        origin,
        waypoint: (t.x, t.y),
        edge: -t.r,
    }
}

/// [`RAYS`] wall distances in `map` from `(fx, fy)` along `b + 2 pi k / RAYS`.
fn rays_from(map: &crate::Map, b: f32, fx: f32, fy: f32) -> [f32; RAYS] {
    let mut rays = [RAY_RANGE; RAYS];
    let step = 2.0 * core::f32::consts::PI / RAYS as f32;
    for (k, ray) in rays.iter_mut().enumerate() {
        let (s, c) = libm::sincosf(b + step * k as f32);
        *ray = crate::obstacles::ray(
            map.obstacles.as_slice(),
            Some(&map.bounds),
            fx,
            fy,
            c,
            s,
            RAY_RANGE,
        );
    }
    rays
}

/// Writes the observation `encoding` of `view` into `out[..encoding.len(n)]` and
/// returns that length. Values past it are left as they were.
///
/// Orientations are written wrapped into `(-pi, pi]` ([`crate::angle::wrap`]):
/// a `sim::State` holds them wrapped already (unchanged bits), but a raw view
/// from the firmware may use another range, e.g. `[0, 2 pi)`, and the policy
/// must see what training saw.
///
/// ```
/// use sim::obs::{encode, Encoding, SwarmView};
/// use sim::Target;
/// let view = SwarmView {
///     x: &[1.0, 3.0], y: &[0.0, 2.0], phi: &[0.0, 0.0], absorbed: &[false, true],
///     target: Target { x: 10.0, y: 0.0, r: 2.0 },
/// };
/// let mut out = [0.0f32; 6];
/// assert_eq!(encode(Encoding::MeanFree, &view, &mut out), Ok(6));
/// assert_eq!(out, [1.0, 0.0, 0.0, 10.0, 0.0, 2.0]);
/// ```
pub fn encode(
    encoding: Encoding,
    view: &SwarmView<'_>,
    out: &mut [f32],
) -> Result<usize, ObsError> {
    encode_in(encoding, view, None, out)
}

/// [`encode`] for a swarm in `map` (`None`: open space, exactly [`encode`]).
/// Only [`Encoding::EgoRays`] looks at the map.
///
/// ```
/// use sim::obs::{encode_in, Encoding, SwarmView, RAYS};
/// use sim::{Map, Target};
/// let view = SwarmView {
///     x: &[-10.0], y: &[0.0], phi: &[0.0], absorbed: &[false],
///     target: Target { x: 40.0, y: 0.0, r: 5.0 },
/// };
/// let mut out = [0.0f32; 4 + RAYS];
/// assert_eq!(encode_in(Encoding::EgoRays, &view, Some(&Map::BEND), &mut out), Ok(4 + RAYS));
/// assert_eq!(out[..4], [-50.0, 0.0, 0.0, 5.0]);
/// ```
pub fn encode_in(
    encoding: Encoding,
    view: &SwarmView<'_>,
    map: Option<&crate::Map>,
    out: &mut [f32],
) -> Result<usize, ObsError> {
    match (encoding, map) {
        (Encoding::EgoPath | Encoding::EgoPathLift | Encoding::EgoPathSorted, Some(m)) => {
            encode_built(encoding, view, m, out)
        }
        _ => encode_with(encoding, view, map, None, out),
    }
}

/// [`encode_in`] with `map`'s grid built for this call. Its own frame, so that
/// the navigator (a map and its grid) is not on the stack of every encoding.
#[inline(never)]
fn encode_built(
    encoding: Encoding,
    view: &SwarmView<'_>,
    map: &crate::Map,
    out: &mut [f32],
) -> Result<usize, ObsError> {
    encode_with(encoding, view, Some(map), Some(&Navigator::new(map)), out)
}

/// [`encode_in`] for a swarm among the walls of `nav`'s map (`None`: open
/// space), the map's grid built once by the caller: what an environment or a
/// controller that acts every step calls for [`Encoding::EgoPath`].
pub fn encode_nav(
    encoding: Encoding,
    view: &SwarmView<'_>,
    nav: Option<&Navigator>,
    out: &mut [f32],
) -> Result<usize, ObsError> {
    encode_with(encoding, view, nav.map(Navigator::map), nav, out)
}

/// The `ego-path` part of [`encode_with`] into `out` (exactly its length), in
/// its own frame: the path search's buffers are not on the stack of the other
/// encodings.
/// The rows in index order, or in [`path_order`]'s when `sorted`.
#[inline(never)]
fn encode_path(
    f: PathFrame,
    map: Option<&crate::Map>,
    view: &SwarmView<'_>,
    sorted: bool,
    out: &mut [f32],
) {
    let (wx, wy) = f.waypoint;
    let (s, c) = libm::sincosf(f.bearing);
    let mut order = [0u8; crate::MAX_SWIMMERS];
    let order = order.get_mut(..view.x.len()).unwrap_or(&mut []);
    if sorted {
        path_order(view, &f, order);
    } else {
        for (k, slot) in order.iter_mut().enumerate() {
            // Fewer than 256 swimmers (MAX_SWIMMERS = 64), so k fits.
            *slot = k as u8;
        }
    }
    let ego = order.iter().flat_map(|&i| {
        let i = usize::from(i);
        let (x, y, a) = match (view.x.get(i), view.y.get(i), view.absorbed.get(i)) {
            (Some(&x), Some(&y), Some(&a)) => (x, y, a),
            _ => (wx, wy, true),
        };
        let (dx, dy) = (x - wx, y - wy);
        [c * dx + s * dy, c * dy - s * dx, if a { 1.0 } else { 0.0 }]
    });
    let rays = match map {
        Some(m) => rays_from(m, f.bearing, f.origin.0, f.origin.1),
        None => [RAY_RANGE; RAYS],
    };
    for (slot, v) in out.iter_mut().zip(ego.chain([f.edge]).chain(rays)) {
        *slot = v;
    }
}

/// The encoder: `nav`, when given, is `map`'s (only `ego-path` reads it).
fn encode_with(
    encoding: Encoding,
    view: &SwarmView<'_>,
    map: Option<&crate::Map>,
    nav: Option<&Navigator>,
    out: &mut [f32],
) -> Result<usize, ObsError> {
    let n = view.len()?;
    let needed = encoding.len(n);
    let got = out.len();
    let out = out
        .get_mut(..needed)
        .ok_or(ObsError::BufferTooSmall { needed, got })?;
    let target = [view.target.x, view.target.y, view.target.r];

    // Every branch writes exactly `needed` values: the chained iterators below
    // have that many items, and zip stops at the shorter side.
    let mut put = |values: &mut dyn Iterator<Item = f32>| {
        for (slot, v) in out.iter_mut().zip(values) {
            *slot = v;
        }
    };
    let xy = view.x.iter().zip(view.y).flat_map(|(&x, &y)| [x, y]);
    let phi = view.phi.iter().map(|&p| crate::angle::wrap(p));
    match encoding {
        Encoding::Full => put(&mut xy.chain(phi).chain(target)),
        Encoding::Positions => put(&mut xy.chain(target)),
        Encoding::FullBearing => {
            let (mx, my) = mean_position(view.x, view.y);
            // Wrapped like the circular mean: atan2 can return -pi.
            let bearing = crate::angle::wrap(libm::atan2f(view.target.y - my, view.target.x - mx));
            put(&mut xy.chain(phi).chain(target).chain([bearing]))
        }
        Encoding::Relative => {
            let (tx, ty) = (view.target.x, view.target.y);
            let rows = view.x.iter().zip(view.y).zip(view.absorbed);
            let rel = rows.flat_map(|((&x, &y), &a)| [x - tx, y - ty, if a { 1.0 } else { 0.0 }]);
            put(&mut rel.chain([view.target.r]))
        }
        Encoding::Ego | Encoding::EgoRays => {
            let (tx, ty) = (view.target.x, view.target.y);
            let (s, c) = libm::sincosf(frame_bearing(view));
            let rows = view.x.iter().zip(view.y).zip(view.absorbed);
            let ego = rows.flat_map(|((&x, &y), &a)| {
                let (dx, dy) = (x - tx, y - ty);
                [c * dx + s * dy, c * dy - s * dx, if a { 1.0 } else { 0.0 }]
            });
            // `ego` stops at `needed` values, before the rays.
            let rays = if encoding == Encoding::EgoRays {
                wall_rays(view, map)
            } else {
                [0.0; RAYS]
            };
            put(&mut ego.chain([view.target.r]).chain(rays))
        }
        Encoding::EgoPath | Encoding::EgoPathLift | Encoding::EgoPathSorted => {
            let sorted = encoding == Encoding::EgoPathSorted;
            encode_path(path_frame_of(encoding, view, nav), map, view, sorted, out)
        }
        Encoding::EgoSorted => {
            let (tx, ty) = (view.target.x, view.target.y);
            let (s, c) = libm::sincosf(frame_bearing(view));
            let mut order = [0u8; crate::MAX_SWIMMERS];
            let order = order.get_mut(..n).unwrap_or(&mut []);
            canonical_order(view, order);
            let ego = order.iter().flat_map(|&i| {
                let i = usize::from(i);
                let (x, y, a) = match (view.x.get(i), view.y.get(i), view.absorbed.get(i)) {
                    (Some(&x), Some(&y), Some(&a)) => (x, y, a),
                    _ => (tx, ty, true),
                };
                let (dx, dy) = (x - tx, y - ty);
                [c * dx + s * dy, c * dy - s * dx, if a { 1.0 } else { 0.0 }]
            });
            put(&mut ego.chain([view.target.r]))
        }
        Encoding::Mean | Encoding::MeanFree => {
            let all = |_: bool| true;
            let m = if encoding == Encoding::MeanFree {
                swarm_mean(view, |absorbed| !absorbed).or_else(|| swarm_mean(view, all))
            } else {
                swarm_mean(view, all)
            };
            // n >= 1, so the all-swimmer mean always exists.
            let (mx, my, mphi) = m.unwrap_or((0.0, 0.0, 0.0));
            put(&mut [mx, my, mphi].into_iter().chain(target))
        }
    }
    Ok(needed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::{FRAC_PI_2, PI};

    fn view<'a>(x: &'a [f32], y: &'a [f32], phi: &'a [f32], absorbed: &'a [bool]) -> SwarmView<'a> {
        SwarmView {
            x,
            y,
            phi,
            absorbed,
            target: Target {
                x: 10.0,
                y: 20.0,
                r: 5.0,
            },
        }
    }

    #[test]
    fn ego_turns_the_scene_so_the_nearest_free_swimmer_sees_the_target_along_x() {
        // Target (10, 20). Swimmer 0 at (10, 10) is the nearest free one: the target
        // is straight above it, b = pi/2, and the frame turns by -pi/2, which maps
        // (dx, dy) to (dy, -dx). Swimmer 1 is absorbed (nearer, but not free).
        // Swimmer 2 at (40, 20) is 30 um to the right of the centre.
        let v = view(
            &[10.0, 10.0, 40.0],
            &[10.0, 18.0, 20.0],
            &[1.0; 3],
            &[false, true, false],
        );
        assert_eq!(frame_bearing(&v), FRAC_PI_2);
        let mut out = [0.0f32; 10];
        assert_eq!(encode(Encoding::Ego, &v, &mut out), Ok(10));
        let want = [-10.0, 0.0, 0.0, -2.0, 0.0, 1.0, 0.0, -30.0, 0.0, 5.0];
        for (k, (&got, &w)) in out.iter().zip(&want).enumerate() {
            assert!((got - w).abs() < 1e-5, "value {k}: {got} vs {w}");
        }
        // The action is an angle from that bearing.
        assert_eq!(field_angle(Encoding::Ego, &v, 0.0), FRAC_PI_2);
        assert_eq!(
            field_angle(Encoding::Ego, &v, 3.0),
            crate::angle::wrap(3.0 + FRAC_PI_2)
        );
        // Every other encoding passes the action through, bit for bit.
        let ego_frame = [
            Encoding::Ego,
            Encoding::EgoRays,
            Encoding::EgoSorted,
            Encoding::EgoPath,
            Encoding::EgoPathLift,
            Encoding::EgoPathSorted,
        ];
        for e in Encoding::ALL.into_iter().filter(|e| !ego_frame.contains(e)) {
            assert_eq!(field_angle(e, &v, -PI).to_bits(), (-PI).to_bits());
        }
    }

    #[test]
    fn ego_frame_without_a_free_swimmer_uses_the_mean_position() {
        // Both absorbed, mean at (0, 0); the target is at (10, 20).
        let v = view(&[-1.0, 1.0], &[0.0, 0.0], &[0.0; 2], &[true, true]);
        assert_eq!(
            frame_bearing(&v),
            crate::angle::wrap(libm::atan2f(20.0, 10.0))
        );
        // Ties go to the first swimmer: both free ones are 10 um from the centre.
        let v = view(&[10.0, 0.0], &[10.0, 20.0], &[0.0; 2], &[false, false]);
        assert_eq!(frame_bearing(&v), FRAC_PI_2);
    }

    #[test]
    fn sizes_match_the_paper() {
        let expect = [(4, 15, 11), (9, 30, 21), (16, 51, 35)];
        for (n, full, pos) in expect {
            assert_eq!(Encoding::Full.len(n), full);
            assert_eq!(Encoding::Positions.len(n), pos);
            assert_eq!(Encoding::Mean.len(n), 6);
            assert_eq!(Encoding::MeanFree.len(n), 6);
            assert_eq!(Encoding::FullBearing.len(n), 3 * n + 4);
        }
    }

    #[test]
    fn computed_angles_are_never_minus_pi() {
        // Found by fuzzing: atan2(-0.0, negative) is -pi, outside (-pi, pi].
        let target = Target {
            x: 0.0,
            y: -0.0,
            r: 0.5,
        };
        let v = SwarmView {
            x: &[1.0],
            y: &[0.0],
            phi: &[core::f32::consts::PI],
            absorbed: &[false],
            target,
        };
        assert_eq!(libm::atan2f(-0.0, -1.0), -core::f32::consts::PI);
        let mut out = [0.0f32; 7];
        assert_eq!(encode(Encoding::FullBearing, &v, &mut out), Ok(7));
        assert_eq!(out[6], core::f32::consts::PI);
        // sin(pi) is a tiny negative number in f32: the circular mean lands on -pi.
        let v = SwarmView {
            phi: &[-core::f32::consts::PI * 0.999_999_9],
            ..v
        };
        for enc in [Encoding::Mean, Encoding::MeanFree] {
            assert_eq!(encode(enc, &v, &mut out), Ok(6));
            assert!(out[2] > -core::f32::consts::PI && out[2] <= core::f32::consts::PI);
        }
    }

    #[test]
    fn orientations_are_written_wrapped() {
        let two_pi = 2.0 * core::f32::consts::PI;
        let (x, y, absorbed) = ([0.0, 6.0], [0.0, 0.0], [false, false]);
        let raw = [0.5 + two_pi, -3.0];
        let v = view(&x, &y, &raw, &absorbed);
        let mut out = [0.0f32; 10];
        for enc in [Encoding::Full, Encoding::FullBearing] {
            encode(enc, &v, &mut out).unwrap();
            assert_eq!(
                out[4..6],
                [crate::angle::wrap(0.5 + two_pi), -3.0],
                "{enc:?}"
            );
            assert!((out[4] - 0.5).abs() < 1e-6);
        }
    }

    #[test]
    fn names_round_trip() {
        for e in Encoding::ALL {
            assert_eq!(Encoding::from_name(e.name()), Some(e));
        }
    }

    #[test]
    fn contents_on_a_hand_built_state() {
        let (x, y, phi) = ([1.0, 3.0, 5.0], [2.0, 4.0, 6.0], [0.0, FRAC_PI_2, 0.5]);
        let absorbed = [false, false, true];
        let v = view(&x, &y, &phi, &absorbed);
        let mut out = [f32::NAN; 16];

        assert_eq!(encode(Encoding::Full, &v, &mut out), Ok(12));
        assert_eq!(
            out[..12],
            [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.0, FRAC_PI_2, 0.5, 10.0, 20.0, 5.0]
        );

        assert_eq!(encode(Encoding::Positions, &v, &mut out), Ok(9));
        assert_eq!(out[..9], [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 10.0, 20.0, 5.0]);

        assert_eq!(encode(Encoding::FullBearing, &v, &mut out), Ok(13));
        // mean (3, 4): bearing of (7, 16)
        assert_eq!(out[12], libm::atan2f(16.0, 7.0));
        assert_eq!(
            out[..12],
            [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.0, FRAC_PI_2, 0.5, 10.0, 20.0, 5.0]
        );

        assert_eq!(encode(Encoding::Mean, &v, &mut out), Ok(6));
        assert_eq!(out[..2], [3.0, 4.0]);
        let s = libm::sinf(0.0) + libm::sinf(FRAC_PI_2) + libm::sinf(0.5);
        let c = libm::cosf(0.0) + libm::cosf(FRAC_PI_2) + libm::cosf(0.5);
        assert_eq!(out[2], libm::atan2f(s, c));
        assert_eq!(out[3..6], [10.0, 20.0, 5.0]);

        // mean-free: swimmers 0 and 1 only: (2, 3), circular mean of 0 and pi/2 is pi/4.
        assert_eq!(encode(Encoding::MeanFree, &v, &mut out), Ok(6));
        assert_eq!(out[..2], [2.0, 3.0]);
        assert!((out[2] - core::f32::consts::FRAC_PI_4).abs() < 1e-6);
    }

    #[test]
    fn relative_on_a_hand_built_state() {
        let (x, y, phi) = ([11.0, 3.0], [20.5, 4.0], [0.0, 1.0]);
        let v = view(&x, &y, &phi, &[true, false]);
        let mut out = [f32::NAN; 8];
        assert_eq!(encode(Encoding::Relative, &v, &mut out), Ok(7));
        assert_eq!(out[..7], [1.0, 0.5, 1.0, -7.0, -16.0, 0.0, 5.0]);
        assert_eq!(Encoding::Relative.len(16), 49);
    }

    #[test]
    fn mean_free_falls_back_to_all_when_everyone_is_absorbed() {
        let (x, y, phi) = ([1.0, 3.0], [2.0, 4.0], [0.0, 0.0]);
        let v = view(&x, &y, &phi, &[true, true]);
        let mut a = [0.0; 6];
        let mut b = [0.0; 6];
        encode(Encoding::MeanFree, &v, &mut a).unwrap();
        encode(Encoding::Mean, &v, &mut b).unwrap();
        assert_eq!(a, b);
        assert_eq!(a[..3], [2.0, 3.0, 0.0]);
    }

    #[test]
    fn ego_sorted_is_ego_with_the_rows_in_canonical_order() {
        // Target (10, 20), as in the `ego` case: swimmer 0 at 10 um (free), 1 at 2 um
        // (absorbed), 2 at 30 um (free), 3 at 10 um (free, a tie with 0).
        let v = view(
            &[10.0, 10.0, 40.0, 20.0],
            &[10.0, 18.0, 20.0, 20.0],
            &[1.0; 4],
            &[false, true, false, false],
        );
        let mut ego = [0.0f32; 13];
        let mut sorted = [0.0f32; 13];
        assert_eq!(encode(Encoding::Ego, &v, &mut ego), Ok(13));
        assert_eq!(encode(Encoding::EgoSorted, &v, &mut sorted), Ok(13));
        // Free by distance (0 and 3 tie at 10 um: index order), then absorbed.
        let order = [0usize, 3, 2, 1];
        for (row, &i) in order.iter().enumerate() {
            assert_eq!(
                sorted[3 * row..3 * row + 3],
                ego[3 * i..3 * i + 3],
                "row {row}"
            );
        }
        assert_eq!(sorted[12], 5.0);
        // The same frame and actions as `ego`; its origin swimmer is row 0, on +x
        // (up to the rounding of the turn: sin(pi/2) times 0 and cos times 10).
        assert!(sorted[1].abs() < 1e-5 && (sorted[0] + 10.0).abs() < 1e-5);
        assert_eq!(
            field_angle(Encoding::EgoSorted, &v, 0.3),
            field_angle(Encoding::Ego, &v, 0.3)
        );
    }

    #[test]
    fn ego_sorted_does_not_depend_on_the_numbering() {
        // Distinct distances: any numbering of the same swarm gives the same bits.
        let x = [3.0, -7.0, 12.5, 0.25, 30.0, -2.0];
        let y = [1.0, 4.0, -9.0, 22.0, 5.0, -0.5];
        let a = [false, true, false, false, true, false];
        let perms: [[usize; 6]; 3] = [[0, 1, 2, 3, 4, 5], [5, 4, 3, 2, 1, 0], [2, 0, 5, 1, 3, 4]];
        let mut first = None;
        for p in perms {
            let px: [f32; 6] = core::array::from_fn(|k| x[p[k]]);
            let py: [f32; 6] = core::array::from_fn(|k| y[p[k]]);
            let pa: [bool; 6] = core::array::from_fn(|k| a[p[k]]);
            let v = view(&px, &py, &[0.0; 6], &pa);
            let mut out = [0.0f32; 19];
            encode(Encoding::EgoSorted, &v, &mut out).unwrap();
            let bits = out.map(f32::to_bits);
            assert_eq!(*first.get_or_insert(bits), bits);
        }
    }

    #[test]
    fn ego_path_sorted_is_ego_path_with_the_rows_nearest_the_origin_first() {
        // The bend: the target up the vertical arm, the swarm in the horizontal one.
        // Swimmer 2 is nearest along the vessel (the frame's origin); 0 is 4 um from
        // it, 3 is 9 um, 1 is absorbed (it lies far out; absorbed rows come last).
        let nav = Navigator::new(&crate::Map::BEND);
        let (x, y) = ([-14.0, 60.0, -10.0, -19.0], [0.0, 0.0, 0.0, 0.0]);
        let v = SwarmView {
            x: &x,
            y: &y,
            phi: &[0.0; 4],
            absorbed: &[false, true, false, false],
            target: Target {
                x: 105.0,
                y: 150.0,
                r: 5.0,
            },
        };
        let len = Encoding::EgoPathSorted.len(4);
        let (mut plain, mut sorted) = ([0.0f32; 21], [0.0f32; 21]);
        assert_eq!(
            encode_nav(Encoding::EgoPath, &v, Some(&nav), &mut plain),
            Ok(len)
        );
        assert_eq!(
            encode_nav(Encoding::EgoPathSorted, &v, Some(&nav), &mut sorted),
            Ok(len)
        );
        let frame = path_frame(&v, Some(&nav));
        assert_eq!(frame.origin, (-10.0, 0.0));
        let order = [2usize, 0, 3, 1];
        let mut got = [0u8; 4];
        path_order(&v, &frame, &mut got);
        assert_eq!(got.map(usize::from), order);
        for (row, &i) in order.iter().enumerate() {
            assert_eq!(
                sorted[3 * row..3 * row + 3],
                plain[3 * i..3 * i + 3],
                "row {row}"
            );
        }
        // The edge and the rays are `ego-path`'s, and so are the frame and actions.
        assert_eq!(sorted[12..len], plain[12..len]);
        assert_eq!(
            field_angle_nav(Encoding::EgoPathSorted, &v, Some(&nav), 0.3),
            field_angle_nav(Encoding::EgoPath, &v, Some(&nav), 0.3)
        );
        // Renumbering the swimmers changes nothing.
        let p = [3usize, 1, 0, 2];
        let px: [f32; 4] = core::array::from_fn(|k| x[p[k]]);
        let pa: [bool; 4] = core::array::from_fn(|k| v.absorbed[p[k]]);
        let w = SwarmView {
            x: &px,
            absorbed: &pa,
            ..v
        };
        let mut again = [0.0f32; 21];
        encode_nav(Encoding::EgoPathSorted, &w, Some(&nav), &mut again).unwrap();
        assert_eq!(again.map(f32::to_bits), sorted.map(f32::to_bits));
    }

    #[test]
    fn errors_are_reported() {
        let mut out = [0.0; 4];
        let v = view(&[1.0], &[2.0], &[0.0], &[false]);
        assert_eq!(
            encode(Encoding::Full, &v, &mut out),
            Err(ObsError::BufferTooSmall { needed: 6, got: 4 })
        );
        let bad = view(&[1.0, 2.0], &[2.0], &[0.0], &[false]);
        assert_eq!(
            encode(Encoding::Mean, &bad, &mut out),
            Err(ObsError::LengthMismatch)
        );
        let empty = view(&[], &[], &[], &[]);
        assert_eq!(
            encode(Encoding::Mean, &empty, &mut out),
            Err(ObsError::NoSwimmers)
        );
    }
}
