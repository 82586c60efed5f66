//! Static obstacles (issue 12): circular posts and wall segments, and the
//! contact rule that keeps swimmers out of them.
//!
//! # The contact rule
//!
//! Swimmers are points. A step moves swimmer `i` from `p` to `p + d` (the
//! paper's `v dt` along `theta_i`, plus drift and noise in the realistic
//! world). With obstacles, that move is cut at the first wall it would cross,
//! and the swimmer keeps the tangential part of the rest, so it slides along
//! the wall: with `t` the fraction of `d` done at contact and `n` the wall's
//! outward normal there, the rest `(1 - t) d` becomes `(1 - t) (d - (d.n) n)`,
//! and the search starts again from the contact point. After
//! [`MAX_SLIDES`] slides (a corner of several walls) a move still blocked stops
//! at its last contact point. Last, the step as a whole must not cross a wall
//! either: a slide round the end of a wall can clip it within one step, and then
//! the swimmer stops at the latest contact point in straight sight of its start
//! (the first contact always is). So no step's displacement ever crosses a wall
//! or enters a post (checked as a property over random maps in
//! `sim/tests/obstacles.rs`).
//!
//! Every obstacle is inflated by [`CONTACT_MARGIN`] (`1e-3` um) for the
//! search: a circle `(x, y, r)` acts as the disc of radius `r + margin`, a
//! segment as the capsule of all points within `margin` of it, and the map's
//! bounds as walls `margin` inside the box. Contact points therefore sit about
//! `margin` off the true wall, and float rounding (an f32 ulp is `8e-6` um at
//! 100 um) never puts a point on the wrong side. A swimmer already in the margin
//! band may move along or away from the wall; a move into it (normal component
//! below `-1e-6` um) is cut at once.
//!
//! Limits, on purpose: no friction (the tangential part is kept in full), no
//! hydrodynamic wall effect (a wall does not change `rho_i` or the heading), no
//! swimmer size, and swimmers do not collide with each other. The hydrodynamic
//! coupling between swimmers is unchanged. Orientations are not changed by a
//! contact: `phi_i` is the field-locked heading `theta_i`, whatever the wall did.
//!
//! Without obstacles (no map, the default) the step is the paper's: the
//! simulator calls exactly the code it calls today and gives the same bits. A
//! move that touches nothing returns its end point bit for bit, so a map whose
//! walls are never reached gives the paper's bits too.
//!
//! # Cost
//!
//! A step first builds its broad phase ([`Broad`]): every obstacle's bounding
//! box, widened by the longest move of the step. Per moving swimmer that is
//! one comparison of its position against every box (four comparisons each, no
//! branch), which leaves the obstacles its move can touch: usually none or one
//! (`v dt = 1` um against posts and channels tens of um wide). Only those run
//! the exact test (a quadratic for a circle, two lines and two end discs for a
//! segment, one `sqrtf` each). A contact adds up to [`MAX_SLIDES`] more
//! searches for that swimmer, among the same few obstacles. No allocation, no
//! panic.

// `!(a >= b)` on purpose: NaN must take the safe branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::maps::MapError;

/// Most obstacles a map holds (fixed capacity, no allocation).
pub const MAX_OBSTACLES: usize = 32;

/// Obstacles are inflated by this much for the contact search (um), so that
/// rounding never puts a swimmer on the wrong side of a wall.
pub const CONTACT_MARGIN: f32 = 1e-3;

/// Slides along walls after the first contact of a move, before a move still
/// blocked stops at its contact point.
pub const MAX_SLIDES: usize = 3;

/// A move into a wall whose normal component is smaller than this (um) is let
/// through from the margin band: the residue of rounding after a slide.
const NORMAL_TOLERANCE: f32 = 1e-6;

/// A circular post of centre `(x, y)` and radius `r` (um). In JSON:
/// `{"circle": [x, y, r]}`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(from = "[f32; 3]", into = "[f32; 3]"))]
pub struct Circle {
    /// Centre x (um).
    pub x: f32,
    /// Centre y (um).
    pub y: f32,
    /// Radius (um), positive.
    pub r: f32,
}

impl From<[f32; 3]> for Circle {
    fn from([x, y, r]: [f32; 3]) -> Self {
        Circle { x, y, r }
    }
}

impl From<Circle> for [f32; 3] {
    fn from(c: Circle) -> Self {
        [c.x, c.y, c.r]
    }
}

/// A wall from `(x0, y0)` to `(x1, y1)` (um), blocking from both sides. In
/// JSON: `{"segment": [x0, y0, x1, y1]}`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(from = "[f32; 4]", into = "[f32; 4]"))]
pub struct Segment {
    /// First end x (um).
    pub x0: f32,
    /// First end y (um).
    pub y0: f32,
    /// Second end x (um).
    pub x1: f32,
    /// Second end y (um).
    pub y1: f32,
}

impl From<[f32; 4]> for Segment {
    fn from([x0, y0, x1, y1]: [f32; 4]) -> Self {
        Segment { x0, y0, x1, y1 }
    }
}

impl From<Segment> for [f32; 4] {
    fn from(s: Segment) -> Self {
        [s.x0, s.y0, s.x1, s.y1]
    }
}

/// One static obstacle.
///
/// ```
/// use sim::obstacles::{Circle, Obstacle, Segment};
/// let post = Obstacle::Circle(Circle { x: 0.0, y: 0.0, r: 5.0 });
/// let wall = Obstacle::Segment(Segment { x0: -10.0, y0: 8.0, x1: 10.0, y1: 8.0 });
/// assert!(post.distance(0.0, 7.0) == 2.0 && wall.distance(0.0, 7.0) == 1.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum Obstacle {
    /// A circular post.
    Circle(Circle),
    /// A wall segment.
    Segment(Segment),
}

impl Obstacle {
    /// Distance (um) from `(px, py)` to the obstacle: to the disc's edge (negative
    /// inside it) or to the segment.
    pub fn distance(&self, px: f32, py: f32) -> f32 {
        match *self {
            Obstacle::Circle(c) => libm::hypotf(px - c.x, py - c.y) - c.r,
            Obstacle::Segment(s) => {
                let (qx, qy) = closest_on_segment(&s, px, py);
                libm::hypotf(px - qx, py - qy)
            }
        }
    }

    /// The point of the obstacle's boundary nearest to `(px, py)` (for a disc's
    /// centre, the point of its edge on the +x side).
    pub fn closest(&self, px: f32, py: f32) -> (f32, f32) {
        match *self {
            Obstacle::Circle(c) => {
                let d = libm::hypotf(px - c.x, py - c.y);
                if d > 0.0 {
                    (c.x + (px - c.x) * (c.r / d), c.y + (py - c.y) * (c.r / d))
                } else {
                    (c.x + c.r, c.y)
                }
            }
            Obstacle::Segment(s) => closest_on_segment(&s, px, py),
        }
    }

    /// Every number of the obstacle, for validation.
    pub(crate) fn values(&self) -> [f32; 4] {
        match *self {
            Obstacle::Circle(c) => [c.x, c.y, c.r, 0.0],
            Obstacle::Segment(s) => [s.x0, s.y0, s.x1, s.y1],
        }
    }

    /// The obstacle's bounding box `[x0, y0, x1, y1]` (the true obstacle, not
    /// inflated).
    pub fn bounding_box(&self) -> [f32; 4] {
        match *self {
            Obstacle::Circle(c) => [c.x - c.r, c.y - c.r, c.x + c.r, c.y + c.r],
            Obstacle::Segment(s) => [
                s.x0.min(s.x1),
                s.y0.min(s.y1),
                s.x0.max(s.x1),
                s.y0.max(s.y1),
            ],
        }
    }

    /// True when the straight move from `(ax, ay)` to `(bx, by)` crosses or ends
    /// inside the obstacle (the true one, not inflated): a segment is crossed when
    /// the two segments intersect, a disc when the move comes closer than `r`.
    pub fn blocks(&self, ax: f32, ay: f32, bx: f32, by: f32) -> bool {
        // Bounding boxes apart: nothing to test (NaN compares false: tested).
        let [o0, p0, o1, p1] = self.bounding_box();
        if ax.min(bx) > o1 || ax.max(bx) < o0 || ay.min(by) > p1 || ay.max(by) < p0 {
            return false;
        }
        match *self {
            Obstacle::Circle(c) => {
                let m = Segment {
                    x0: ax,
                    y0: ay,
                    x1: bx,
                    y1: by,
                };
                let (qx, qy) = closest_on_segment(&m, c.x, c.y);
                let (dx, dy) = (qx - c.x, qy - c.y);
                dx * dx + dy * dy < c.r * c.r
            }
            Obstacle::Segment(s) => segments_cross(&s, ax, ay, bx, by),
        }
    }
}

/// The point of `s` closest to `(px, py)`.
pub(crate) fn closest_on_segment(s: &Segment, px: f32, py: f32) -> (f32, f32) {
    let (ux, uy) = (s.x1 - s.x0, s.y1 - s.y0);
    let l2 = ux * ux + uy * uy;
    let mut k = if l2 > 0.0 {
        ((px - s.x0) * ux + (py - s.y0) * uy) / l2
    } else {
        0.0
    };
    k = if k > 1.0 {
        1.0
    } else if k < 0.0 || k.is_nan() {
        0.0
    } else {
        k
    };
    (s.x0 + k * ux, s.y0 + k * uy)
}

/// True when segment `s` and the segment `a`-`b` have a point in common.
fn segments_cross(s: &Segment, ax: f32, ay: f32, bx: f32, by: f32) -> bool {
    let orient = |px: f32, py: f32, qx: f32, qy: f32, rx: f32, ry: f32| {
        let v = (qx - px) * (ry - py) - (qy - py) * (rx - px);
        if v > 0.0 {
            1
        } else if v < 0.0 {
            -1
        } else {
            0
        }
    };
    let d1 = orient(s.x0, s.y0, s.x1, s.y1, ax, ay);
    let d2 = orient(s.x0, s.y0, s.x1, s.y1, bx, by);
    let d3 = orient(ax, ay, bx, by, s.x0, s.y0);
    let d4 = orient(ax, ay, bx, by, s.x1, s.y1);
    d1 * d2 < 0 && d3 * d4 < 0
}

/// Up to [`MAX_OBSTACLES`] obstacles in fixed storage (`Copy`, about 0.6 KiB).
/// In JSON: a list of obstacles, `[{"circle": [x, y, r]}, {"segment": [x0, y0, x1, y1]}]`;
/// a longer list is [`MapError::TooManyObstacles`].
///
/// ```
/// use sim::obstacles::{Circle, Obstacle, Obstacles};
/// let o = Obstacles::from_slice(&[Obstacle::Circle(Circle { x: 0.0, y: 0.0, r: 1.0 })]).unwrap();
/// assert_eq!(o.len(), 1);
/// assert!(Obstacles::from_slice(&[o.as_slice()[0]; 33]).is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacles {
    items: [Obstacle; MAX_OBSTACLES],
    len: usize,
}

impl Default for Obstacles {
    fn default() -> Self {
        Obstacles::EMPTY
    }
}

impl Obstacles {
    /// No obstacle.
    pub const EMPTY: Obstacles = Obstacles {
        items: [Obstacle::Circle(Circle {
            x: 0.0,
            y: 0.0,
            r: 0.0,
        }); MAX_OBSTACLES],
        len: 0,
    };

    /// A copy of `list`; more than [`MAX_OBSTACLES`] is an error. `const`, so
    /// built-in maps are data.
    pub const fn from_slice(list: &[Obstacle]) -> Result<Obstacles, MapError> {
        if list.len() > MAX_OBSTACLES {
            return Err(MapError::TooManyObstacles { got: list.len() });
        }
        let mut o = Obstacles::EMPTY;
        let mut k = 0;
        while k < list.len() {
            o.items[k] = list[k];
            k += 1;
        }
        o.len = list.len();
        Ok(o)
    }

    /// Appends one obstacle; an error when full.
    pub fn push(&mut self, ob: Obstacle) -> Result<(), MapError> {
        match self.items.get_mut(self.len) {
            Some(slot) => {
                *slot = ob;
                self.len += 1;
                Ok(())
            }
            None => Err(MapError::TooManyObstacles {
                got: self.len.saturating_add(1),
            }),
        }
    }

    /// The obstacles.
    pub fn as_slice(&self) -> &[Obstacle] {
        self.items.get(..self.len).unwrap_or(&[])
    }

    /// Number of obstacles.
    pub fn len(&self) -> usize {
        self.as_slice().len()
    }

    /// True when there is none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(feature = "serde")]
impl serde::Serialize for Obstacles {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.as_slice())
    }
}

#[cfg(feature = "serde")]
impl<'de> serde::Deserialize<'de> for Obstacles {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = Obstacles;
            fn expecting(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                write!(f, "a list of at most {MAX_OBSTACLES} obstacles")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Obstacles, A::Error> {
                let mut o = Obstacles::EMPTY;
                let mut got = 0usize;
                while let Some(ob) = seq.next_element::<Obstacle>()? {
                    got += 1;
                    // Counted on past the capacity, so that the error names the length.
                    let _ = o.push(ob);
                }
                if got > MAX_OBSTACLES {
                    return Err(serde::de::Error::custom(MapError::TooManyObstacles { got }));
                }
                Ok(o)
            }
        }
        d.deserialize_seq(Visit)
    }
}

/// A contact found by the search: the fraction `t` of the move done, and the
/// wall's outward unit normal `(nx, ny)` there.
#[derive(Clone, Copy)]
struct Hit {
    t: f32,
    nx: f32,
    ny: f32,
}

fn earlier(a: Option<Hit>, b: Option<Hit>) -> Option<Hit> {
    match (a, b) {
        (Some(a), Some(b)) => Some(if b.t < a.t { b } else { a }),
        (a, None) => a,
        (None, b) => b,
    }
}

/// The move `p -> p + d` against the disc of centre `c` and radius `r + margin`.
fn hit_disc(px: f32, py: f32, dx: f32, dy: f32, cx: f32, cy: f32, r: f32) -> Option<Hit> {
    let big = r + CONTACT_MARGIN;
    let (ex, ey) = (px + dx, py + dy);
    // Plain comparisons, not min/max (which must handle NaN): this is the
    // test almost every obstacle of a step ends at.
    let (x_lo, x_hi, y_lo, y_hi) = (cx - big, cx + big, cy - big, cy + big);
    if (px > x_hi && ex > x_hi)
        || (px < x_lo && ex < x_lo)
        || (py > y_hi && ey > y_hi)
        || (py < y_lo && ey < y_lo)
    {
        return None;
    }
    let (ox, oy) = (px - cx, py - cy);
    let c = ox * ox + oy * oy - big * big;
    let b = ox * dx + oy * dy;
    if c <= 0.0 {
        // In the margin band already: only a move into the disc is cut.
        let l = libm::sqrtf(ox * ox + oy * oy);
        let (nx, ny) = if l > 0.0 {
            (ox / l, oy / l)
        } else {
            let dl = libm::sqrtf(dx * dx + dy * dy);
            if dl == 0.0 {
                return None;
            }
            (-dx / dl, -dy / dl)
        };
        return (nx * dx + ny * dy < -NORMAL_TOLERANCE).then_some(Hit { t: 0.0, nx, ny });
    }
    if b >= 0.0 {
        return None;
    }
    let a = dx * dx + dy * dy;
    let disc = b * b - a * c;
    if !(disc >= 0.0) {
        return None;
    }
    // The smaller root, in the form without cancellation (c > 0, b < 0).
    let t = c / (-b + libm::sqrtf(disc));
    if !(t <= 1.0) {
        return None;
    }
    let (hx, hy) = (ox + t * dx, oy + t * dy);
    let l = libm::sqrtf(hx * hx + hy * hy);
    if !(l > 0.0) {
        return None;
    }
    Some(Hit {
        t,
        nx: hx / l,
        ny: hy / l,
    })
}

/// The move against the capsule of points within `margin` of segment `s`.
///
/// Beside the wall (the foot of the perpendicular inside the segment) every
/// decision uses the offset along the wall's own unit normal; near an end, the
/// exact offset from that end. Not the offset from the rounded closest point:
/// its rounding (an ulp of the coordinates) tilts a `1e-3` um offset enough
/// for a slide to cross the wall, and two different distances could disagree
/// on whether a point is in the margin band.
fn hit_capsule(px: f32, py: f32, dx: f32, dy: f32, s: &Segment) -> Option<Hit> {
    let m = CONTACT_MARGIN;
    let (ex, ey) = (px + dx, py + dy);
    if px.min(ex) > s.x0.max(s.x1) + m
        || px.max(ex) < s.x0.min(s.x1) - m
        || py.min(ey) > s.y0.max(s.y1) + m
        || py.max(ey) < s.y0.min(s.y1) - m
    {
        return None;
    }
    let (ux, uy) = (s.x1 - s.x0, s.y1 - s.y0);
    let l2 = ux * ux + uy * uy;
    let (wx, wy) = (px - s.x0, py - s.y0);
    let along = wx * ux + wy * uy;
    let mut best = None;
    if l2 > 0.0 {
        let l = libm::sqrtf(l2);
        let (nx, ny) = (-uy / l, ux / l);
        let s0 = nx * wx + ny * wy;
        let sd = nx * dx + ny * dy;
        // The swimmer's side (the move's own when exactly on the line).
        let sign = if s0 > 0.0 || (s0 == 0.0 && sd < 0.0) {
            1.0
        } else {
            -1.0
        };
        let side = sign * s0;
        let approach = -sign * sd;
        if side <= m && along > 0.0 && along < l2 {
            // In the margin band beside the wall: only a move into it is cut.
            return (approach > NORMAL_TOLERANCE).then_some(Hit {
                t: 0.0,
                nx: sign * nx,
                ny: sign * ny,
            });
        }
        // Reaching the band's side, from beside the wall or from beyond an end
        // (an oblique move can pass an end's perpendicular outside the band).
        if side > m && approach > 0.0 {
            let t = (side - m) / approach;
            if t <= 1.0 {
                let at = (wx + t * dx) * ux + (wy + t * dy) * uy;
                if (0.0..=l2).contains(&at) {
                    best = Some(Hit {
                        t,
                        nx: sign * nx,
                        ny: sign * ny,
                    });
                }
            }
        }
    }
    // The end discs of radius `margin` (also the whole test of a point-like
    // segment, and of a swimmer beyond the ends).
    let ends = earlier(
        hit_disc(px, py, dx, dy, s.x0, s.y0, 0.0),
        hit_disc(px, py, dx, dy, s.x1, s.y1, 0.0),
    );
    earlier(best, ends)
}

/// The move against the box `[x0, x1] x [y0, y1]` shrunk by `margin`: its four
/// sides are walls that keep the swimmer inside.
fn hit_bounds(px: f32, py: f32, dx: f32, dy: f32, b: &[f32; 4]) -> Option<Hit> {
    let m = CONTACT_MARGIN;
    let [x0, y0, x1, y1] = *b;
    let mut best = None;
    // (position, step, limit, direction of the wall's normal along the axis)
    let sides = [
        (px, dx, x1 - m, -1.0, true),
        (px, dx, x0 + m, 1.0, true),
        (py, dy, y1 - m, -1.0, false),
        (py, dy, y0 + m, 1.0, false),
    ];
    for (p, d, lim, n, is_x) in sides {
        // Moving towards the wall (against its normal) and ending past it.
        if d * n < 0.0 && (p + d - lim) * n < 0.0 {
            let t = if (p - lim) * n <= 0.0 {
                0.0
            } else {
                (lim - p) / d
            };
            let (nx, ny) = if is_x { (n, 0.0) } else { (0.0, n) };
            best = earlier(best, Some(Hit { t, nx, ny }));
        }
    }
    best
}

/// Every obstacle of a slice, however long, as the candidates of
/// [`slide_among`] (otherwise bit `k` stands for obstacle `k`).
pub const ALL: u32 = u32::MAX;

/// The earliest contact of the move with the walls: the bounds, then the
/// obstacles of `candidates` (bit `k` for `obstacles[k]`) in their order, so
/// that of two contacts at the same `t` the first obstacle's is taken.
fn earliest(
    obstacles: &[Obstacle],
    candidates: u32,
    bounds: Option<&[f32; 4]>,
    px: f32,
    py: f32,
    dx: f32,
    dy: f32,
) -> Option<Hit> {
    let mut best = bounds.and_then(|b| hit_bounds(px, py, dx, dy, b));
    for ob in chosen(obstacles, candidates) {
        let hit = match ob {
            Obstacle::Circle(c) => hit_disc(px, py, dx, dy, c.x, c.y, c.r),
            Obstacle::Segment(s) => hit_capsule(px, py, dx, dy, s),
        };
        best = earlier(best, hit);
    }
    best
}

/// The obstacles of `candidates` in their order: bit `k` for `obstacles[k]`,
/// and [`ALL`] for the whole slice, however long.
fn chosen(obstacles: &[Obstacle], candidates: u32) -> impl Iterator<Item = &Obstacle> {
    let (mut left, whole) = if candidates == ALL {
        (0, obstacles)
    } else {
        (candidates, &[][..])
    };
    core::iter::from_fn(move || {
        if left == 0 {
            return None;
        }
        let k = left.trailing_zeros() as usize;
        left &= left - 1;
        obstacles.get(k)
    })
    .chain(whole)
}

/// The broad phase of a step: the bounding box of every obstacle, so that a
/// move of length at most `reach` from a point is tested only against the
/// obstacles it can touch ([`Broad::candidates`], then [`slide_among`]).
///
/// Conservative: `reach` is widened by 0.1 percent and
/// two contact margins against rounding, and an obstacle with a NaN is always a
/// candidate. An obstacle left out is one whose exact test would have found
/// nothing, so [`slide_among`] with the candidates gives the bits of [`slide`]
/// with every obstacle (tested over the built-in maps in `sim/tests/obstacles.rs`).
///
/// ```
/// use sim::obstacles::{slide, slide_among, Broad, Circle, Obstacle};
/// let posts = [
///     Obstacle::Circle(Circle { x: 0.0, y: 0.0, r: 5.0 }),
///     Obstacle::Circle(Circle { x: 40.0, y: 0.0, r: 5.0 }),
/// ];
/// let broad = Broad::new(&posts, 1.0);
/// assert_eq!(broad.candidates(-5.5, 0.0), 0b01); // only the first is in reach
/// let near = broad.candidates(-5.5, 0.0);
/// assert_eq!(
///     slide_among(&posts, near, None, -5.5, 0.0, -4.5, 0.0),
///     slide(&posts, None, -5.5, 0.0, -4.5, 0.0),
/// );
/// ```
#[derive(Debug, Clone, Copy)]
pub struct Broad {
    lo_x: [f32; MAX_OBSTACLES],
    lo_y: [f32; MAX_OBSTACLES],
    hi_x: [f32; MAX_OBSTACLES],
    hi_y: [f32; MAX_OBSTACLES],
    /// The widened reach; NaN or infinite: every obstacle is a candidate.
    pad: f32,
    /// The candidates' mask of the slice's length.
    present: u32,
}

impl Broad {
    /// The broad phase of `obstacles` for moves of length at most `reach` (um).
    /// A slice longer than [`MAX_OBSTACLES`] (possible for [`slide`]'s callers,
    /// never for a map) has no broad phase: every obstacle is a candidate.
    pub fn new(obstacles: &[Obstacle], reach: f32) -> Broad {
        // An empty slot's box can never be near (lo = +inf, hi = -inf).
        let mut b = Broad {
            lo_x: [f32::INFINITY; MAX_OBSTACLES],
            lo_y: [f32::INFINITY; MAX_OBSTACLES],
            hi_x: [f32::NEG_INFINITY; MAX_OBSTACLES],
            hi_y: [f32::NEG_INFINITY; MAX_OBSTACLES],
            pad: reach * 1.001 + 2.0 * CONTACT_MARGIN,
            present: 0,
        };
        let slots = b
            .lo_x
            .iter_mut()
            .zip(b.lo_y.iter_mut())
            .zip(b.hi_x.iter_mut().zip(b.hi_y.iter_mut()));
        for (k, (o, ((lx, ly), (hx, hy)))) in obstacles.iter().zip(slots).enumerate() {
            [*lx, *ly, *hx, *hy] = o.bounding_box();
            b.present |= 1 << k;
        }
        if obstacles.len() > MAX_OBSTACLES {
            (b.pad, b.present) = (f32::NAN, ALL);
        }
        b
    }

    /// The obstacles a move of length at most the reach from `(x, y)` can
    /// touch: bit `k` for obstacle `k`. Every obstacle when the position or
    /// the reach is not finite.
    #[inline]
    pub fn candidates(&self, x: f32, y: f32) -> u32 {
        let p = self.pad;
        let (x0, x1, y0, y1) = (x - p, x + p, y - p, y + p);
        if !(x0.is_finite() && x1.is_finite() && y0.is_finite() && y1.is_finite()) {
            return self.present;
        }
        let mut near = 0u32;
        let boxes = self
            .lo_x
            .iter()
            .zip(&self.lo_y)
            .zip(self.hi_x.iter().zip(&self.hi_y));
        for (k, ((&lx, &ly), (&hx, &hy))) in boxes.enumerate() {
            // NaN compares false: a malformed obstacle stays a candidate.
            let apart = (lx > x1) | (hx < x0) | (ly > y1) | (hy < y0);
            near |= u32::from(!apart) << k;
        }
        near & self.present
    }
}

/// The contact rule (module docs): where a swimmer moving from `(x0, y0)`
/// towards `(x1, y1)` ends among `obstacles` and inside `bounds`
/// (`[x0, y0, x1, y1]`, or `None` for no box). A move that touches nothing
/// returns `(x1, y1)` bit for bit.
///
/// ```
/// use sim::obstacles::{slide, Obstacle, Segment};
/// // A wall along y = 1; a move up and to the right slides along it.
/// let wall = [Obstacle::Segment(Segment { x0: -10.0, y0: 1.0, x1: 10.0, y1: 1.0 })];
/// let (x, y) = slide(&wall, None, 0.0, 0.0, 2.0, 2.0);
/// assert!((x - 2.0).abs() < 1e-5 && y < 1.0 && y > 0.998);
/// assert_eq!(slide(&wall, None, 0.0, 0.0, 0.5, 0.5), (0.5, 0.5));
/// ```
pub fn slide(
    obstacles: &[Obstacle],
    bounds: Option<&[f32; 4]>,
    x0: f32,
    y0: f32,
    x1: f32,
    y1: f32,
) -> (f32, f32) {
    slide_among(obstacles, ALL, bounds, x0, y0, x1, y1)
}

/// [`slide`] against the obstacles of `candidates` only (bit `k` for
/// `obstacles[k]`, as [`Broad::candidates`] gives them): the same bits as
/// [`slide`] when every obstacle left out is beyond the move's reach.
pub fn slide_among(
    obstacles: &[Obstacle],
    candidates: u32,
    bounds: Option<&[f32; 4]>,
    x0: f32,
    y0: f32,
    x1: f32,
    y1: f32,
) -> (f32, f32) {
    let (mut px, mut py) = (x0, y0);
    let (mut dx, mut dy) = (x1 - x0, y1 - y0);
    // The contact points so far: every straight piece between them is clear.
    let mut contacts = [(x0, y0); MAX_SLIDES + 1];
    let mut end = None;
    for k in 0..=MAX_SLIDES {
        let Some(h) = earliest(obstacles, candidates, bounds, px, py, dx, dy) else {
            if k == 0 {
                return (x1, y1);
            }
            end = Some((px + dx, py + dy));
            break;
        };
        let (cx, cy) = (px + h.t * dx, py + h.t * dy);
        let rest = 1.0 - h.t;
        let (rx, ry) = (rest * dx, rest * dy);
        let rn = rx * h.nx + ry * h.ny;
        (dx, dy) = (rx - rn * h.nx, ry - rn * h.ny);
        (px, py) = (cx, cy);
        if let Some(slot) = contacts.get_mut(k) {
            *slot = (cx, cy);
        }
        // Nothing left to slide (head-on, or wedged in a corner): done.
        if !(dx * dx + dy * dy > 1e-12) {
            break;
        }
    }
    // Still blocked after every slide: the last contact point. Then the step as
    // a whole must not cross a wall either (a slide round the end of a wall can
    // clip it): else the latest contact point whose straight line from the
    // start is clear (the first always is).
    let last = (px, py);
    let stops = end
        .into_iter()
        .chain([last])
        .chain(contacts.into_iter().rev());
    for (ex, ey) in stops {
        if !chosen(obstacles, candidates).any(|o| o.blocks(x0, y0, ex, ey)) {
            return (ex, ey);
        }
    }
    (x0, y0)
}

/// Distance (um) from `(x, y)` along the unit direction `(c, s)` to the first
/// obstacle or side of `bounds`, at most `range`: one contact search for the
/// move of length `range`.
pub fn ray(
    obstacles: &[Obstacle],
    bounds: Option<&[f32; 4]>,
    x: f32,
    y: f32,
    c: f32,
    s: f32,
    range: f32,
) -> f32 {
    match earliest(obstacles, ALL, bounds, x, y, range * c, range * s) {
        Some(h) => h.t * range,
        None => range,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seg(x0: f32, y0: f32, x1: f32, y1: f32) -> Obstacle {
        Obstacle::Segment(Segment { x0, y0, x1, y1 })
    }

    #[test]
    fn head_on_into_a_segment_stops_at_the_margin() {
        let w = [seg(1.0, -5.0, 1.0, 5.0)];
        let (x, y) = slide(&w, None, 0.0, 0.0, 2.0, 0.0);
        assert!(x < 1.0 && x > 1.0 - 2.0 * CONTACT_MARGIN, "{x}");
        assert_eq!(y, 0.0);
        // Pushing on from contact goes nowhere.
        let (x2, y2) = slide(&w, None, x, y, x + 1.0, 0.0);
        assert!((x2 - x).abs() < 1e-6 && y2 == 0.0);
        // And backing off is free.
        assert_eq!(slide(&w, None, x, y, x - 1.0, 0.0), (x - 1.0, 0.0));
    }

    #[test]
    fn grazing_keeps_the_tangential_motion() {
        let w = [seg(-10.0, 1.0, 10.0, 1.0)];
        let (x, y) = slide(&w, None, 0.0, 0.0, 1.0, 2.0);
        assert!((x - 1.0).abs() < 1e-5, "{x}");
        assert!(y < 1.0 && y > 1.0 - 2.0 * CONTACT_MARGIN);
        // Parallel to the wall, in the margin band: moves on unchanged.
        let (x3, y3) = slide(&w, None, x, y, x + 1.0, y);
        assert_eq!((x3, y3), (x + 1.0, y));
    }

    #[test]
    fn a_corner_of_two_segments_stops_the_swimmer() {
        let w = [seg(-10.0, 1.0, 1.0, 1.0), seg(1.0, 1.0, 1.0, -10.0)];
        let (x, y) = slide(&w, None, 0.0, 0.0, 3.0, 3.0);
        assert!(x < 1.0 && y < 1.0 && x > 0.99 && y > 0.99, "{x} {y}");
    }

    #[test]
    fn a_circle_post_deflects() {
        let p = [Obstacle::Circle(Circle {
            x: 2.0,
            y: 0.1,
            r: 1.0,
        })];
        let (x, y) = slide(&p, None, 0.0, 0.0, 2.0, 0.0);
        assert!(libm::hypotf(x - 2.0, y - 0.1) >= 1.0);
        assert!(y < 0.0 && x > 1.0, "{x} {y}");
    }

    /// Found on `env-4-fork`: a swimmer in the margin band of a wall, moving
    /// steeply into it, slid along a normal tilted by the rounding of the closest
    /// point, and crossed.
    #[test]
    fn a_slide_from_the_margin_band_never_crosses() {
        let w = [seg(-30.0, -20.0, 60.0, -20.0)];
        let (x, y) = (17.425_331f32, -19.999f32);
        for k in 0..2000 {
            let (s, c) = libm::sincosf(-3.1 + k as f32 * 0.0031);
            let (bx, by) = slide(&w, None, x, y, x + c, y + s);
            assert!(!w[0].blocks(x, y, bx, by), "angle step {k}: ({bx}, {by})");
        }
    }

    /// Found on `env-4-fork`: from beyond a wall's end, an oblique move passed
    /// the end's perpendicular outside the margin band and crossed the wall.
    #[test]
    fn an_oblique_move_from_beyond_an_end_is_cut() {
        let w = [seg(60.0, -20.0, 100.0, -75.0)];
        let (x, y) = (100.397_26f32, -74.874_504f32);
        let (bx, by) = slide(&w, None, x, y, 99.402_06, -74.776_68);
        assert!(!w[0].blocks(x, y, bx, by), "({bx}, {by})");
        assert!(w[0].distance(bx, by) > 0.5 * CONTACT_MARGIN);
    }

    #[test]
    fn bounds_are_walls() {
        let b = [-5.0, -5.0, 5.0, 5.0];
        let (x, y) = slide(&[], Some(&b), 4.5, 0.0, 5.5, 0.5);
        assert!(x < 5.0 && x > 4.99 && (y - 0.5).abs() < 1e-6);
    }
}
