//! Maps: obstacles, the free region, where swimmers start and where targets
//! lie (issue 12), the built-in vessels of the `env-4-*` presets, their
//! validation, and the coarse occupancy grid that checks reachability (and that
//! `controller::Planner` plans on).
//!
//! # A map
//!
//! - `bounds` `[x0, y0, x1, y1]` (um): the free region's bounding box. Its sides
//!   are walls too ([`crate::obstacles`]): no swimmer leaves the box.
//! - `obstacles`: up to [`MAX_OBSTACLES`] circles and segments.
//! - `start`: the box the centre of the reset grid (SPEC section 1's grid,
//!   otherwise unchanged) is drawn from, uniformly; `[x, y]` is a point.
//! - `targets`: the box the target centre is drawn from and the radius range
//!   `r` `[lo, hi]`.
//! - `flow` (optional, default none): Poiseuille flow along a straight vessel
//!   ([`Flow`]), which carries the swimmers.
//!
//! # JSON (feature `serde`)
//!
//! ```json
//! {
//!   "bounds": [-30, -30, 170, 170],
//!   "obstacles": [{"circle": [50, 0, 8]}, {"segment": [0, 25, 80, 25]}],
//!   "start": [-10, 0],
//!   "targets": {"box": [90, 140, 120, 160], "r": [5, 12]}
//! }
//! ```
//!
//! `start` takes 2 numbers (a point) or 4 (a box); `obstacles` may be left out
//! (none), and so may `flow` (none; else
//! `{"axis": [x0, y0, x1, y1], "half_width": w, "u_max": u}`). Unknown fields are an error. A parsed map is only data: call
//! [`Map::validate`] (or build a [`crate::SwarmEnv`], which does) before use.
//!
//! # Validation ([`Map::validate`], [`MapError`])
//!
//! Every number finite; `x0 < x1`, `y0 < y1`; circles with `r > 0`, segments
//! of non-zero length; start and target boxes ordered and inside the bounds; the
//! radius range `0 < lo <= hi`; the start centre clear of every obstacle; and
//! some of the target box reachable from it: a flood fill over the [`Grid`] of
//! [`GRID`]` x `[`GRID`] cells of the bounds, where a cell is blocked when any
//! obstacle comes within half a cell diagonal of its centre (so a free path of
//! cells never passes a wall), 4-connected. [`crate::EnvConfig::validate`] also
//! checks that the reset grid of its swarm fits at the start box's centre.
//!
//! # Cost
//!
//! [`Grid::new`]: one distance test per cell and obstacle (`64^2 (K + 4)`, about
//! 0.2 ms for 20 obstacles on the development host), once per environment.
//! [`Grid::distances`]: a breadth-first search over at most 4096 cells, 16 KiB of
//! stack (distances and queue, `u16` each). No allocation, no panic.

// `!(a >= b)` on purpose: NaN must take the safe branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::obstacles::{
    closest_on_segment, Broad, Circle, Obstacle, Obstacles, Segment, CONTACT_MARGIN, MAX_OBSTACLES,
};
use crate::rng::{self, EpisodeRng};
use crate::{Params, SimError, State, StepResult, Target, MAX_SWIMMERS};

/// Cells per side of the occupancy [`Grid`].
pub const GRID: usize = 64;

/// Cells of the [`Grid`].
pub const CELLS: usize = GRID * GRID;

/// A drawn swimmer or target centre must be at least this far from every
/// obstacle and the bounds (um).
pub const CLEARANCE: f32 = 1.0;

/// What is wrong with a map. Each names the part and the rule broken.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum MapError {
    /// A number of the map is NaN or infinite.
    #[error("map {part} {index} holds a non-finite number")]
    NonFinite {
        /// `"bounds"`, `"obstacle"`, `"start"`, `"targets"` or `"flow"`.
        part: &'static str,
        /// Index of the obstacle (0 for the other parts).
        index: usize,
    },
    /// The bounds are empty or reversed.
    #[error("map bounds [{x0}, {y0}, {x1}, {y1}] must have x0 < x1 and y0 < y1")]
    BadBounds {
        /// Left.
        x0: f32,
        /// Bottom.
        y0: f32,
        /// Right.
        x1: f32,
        /// Top.
        y1: f32,
    },
    /// A circle's radius is not positive or a segment has zero length.
    #[error("map obstacle {index} is invalid: {why}")]
    BadObstacle {
        /// Index in `obstacles`.
        index: usize,
        /// The rule broken.
        why: &'static str,
    },
    /// More obstacles than the fixed capacity.
    #[error("a map holds at most {max} obstacles, got {got}", max = MAX_OBSTACLES)]
    TooManyObstacles {
        /// How many were given.
        got: usize,
    },
    /// The start or target box is reversed or outside the bounds, or the flow
    /// is malformed.
    #[error("map {part} is invalid: {why}")]
    BadRegion {
        /// `"start"`, `"targets"` or `"flow"`.
        part: &'static str,
        /// The rule broken.
        why: &'static str,
    },
    /// The target radius range is not `0 < lo <= hi`.
    #[error("map target radius range [{lo}, {hi}] must have 0 < lo <= hi")]
    BadTargetRadius {
        /// Smallest radius.
        lo: f32,
        /// Largest radius.
        hi: f32,
    },
    /// The start centre lies inside or against an obstacle.
    #[error("the map's start centre is within {clearance} um of obstacle {obstacle}", clearance = CLEARANCE)]
    StartBlocked {
        /// Index of the obstacle.
        obstacle: usize,
    },
    /// The reset grid of the swarm, at the start centre, overlaps an obstacle, a
    /// wall separates a swimmer from the centre, or a swimmer is outside the bounds.
    #[error("swimmer {swimmer} of the reset grid at the start centre overlaps obstacle {obstacle} (or the bounds, as obstacle = count): move the start or use fewer swimmers")]
    StartOverlapsObstacle {
        /// Index of the swimmer.
        swimmer: usize,
        /// Index of the obstacle; the number of obstacles for the bounds.
        obstacle: usize,
    },
    /// No part of the target box can be reached from the start.
    #[error("no point of the map's target box is reachable from the start (flood fill on a {g}x{g} grid)", g = GRID)]
    Unreachable,
    /// No free start for the swarm was found in the start box.
    #[error("no free start for the swarm found in {0} draws: widen the start box")]
    StartUnplaceable(u32),
    /// No free, reachable target was found in the target box.
    #[error("no free, reachable target found in {0} draws: widen the target box")]
    TargetUnplaceable(u32),
}

/// The target region: centres from the box, radii from `r`. In JSON
/// `{"box": [x0, y0, x1, y1], "r": [lo, hi]}`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct TargetRegion {
    /// `[x0, y0, x1, y1]` (um).
    #[cfg_attr(feature = "serde", serde(rename = "box"))]
    pub area: [f32; 4],
    /// `[lo, hi]` (um).
    pub r: [f32; 2],
}

/// A map (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Map {
    /// `[x0, y0, x1, y1]` (um): the free region; its sides are walls.
    pub bounds: [f32; 4],
    /// The obstacles.
    #[cfg_attr(feature = "serde", serde(default))]
    pub obstacles: Obstacles,
    /// `[x0, y0, x1, y1]` (um) the reset grid's centre is drawn from.
    #[cfg_attr(feature = "serde", serde(with = "area"))]
    pub start: [f32; 4],
    /// Where targets lie.
    pub targets: TargetRegion,
    /// Blood-like flow along a straight vessel ([`Flow`]); default none.
    #[cfg_attr(feature = "serde", serde(default))]
    pub flow: Option<Flow>,
}

/// Poiseuille flow along a straight channel: at a point whose offset from the
/// `axis` (`[x0, y0, x1, y1]`, um) is `d` across and lies between its ends, the
/// fluid moves along the axis (from the first end to the second) at
/// `u(d) = u_max (1 - (d / half_width)^2)` um/s; outside the channel (`|d| >=
/// half_width` or beyond the ends) it is still. Laminar flow in a long
/// straight vessel, in the plane: the parabola of a 2D channel, fastest on the
/// axis, zero at the walls.
///
/// It carries free swimmers: each step adds `u dt` (taken at the swimmer's
/// position at the start of the step) to its displacement, before the contact
/// rule. Absorbed swimmers stay put. Off unless a map sets it; in JSON
/// `"flow": {"axis": [x0, y0, x1, y1], "half_width": w, "u_max": u}`. A
/// velocity of `u_max = 2` um/s (a fifth of `v`) is a slow capillary; arterioles
/// run at mm/s, far beyond what these swimmers can fight.
///
/// ```
/// use sim::maps::Flow;
/// let f = Flow { axis: [0.0, 0.0, 100.0, 0.0], half_width: 10.0, u_max: 2.0 };
/// assert_eq!(f.at(50.0, 0.0), (2.0, 0.0));
/// assert_eq!(f.at(50.0, 5.0), (1.5, 0.0));
/// assert_eq!(f.at(50.0, 12.0), (0.0, 0.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Flow {
    /// The channel's centre line `[x0, y0, x1, y1]` (um); the flow runs from
    /// the first end to the second.
    pub axis: [f32; 4],
    /// Half the channel's width (um), positive.
    pub half_width: f32,
    /// Speed on the axis (um/s), non-negative.
    pub u_max: f32,
}

impl Flow {
    /// The flow velocity (um/s) at `(x, y)`.
    pub fn at(&self, x: f32, y: f32) -> (f32, f32) {
        let [x0, y0, x1, y1] = self.axis;
        let (ux, uy) = (x1 - x0, y1 - y0);
        let l2 = ux * ux + uy * uy;
        if !(l2 > 0.0) {
            return (0.0, 0.0);
        }
        let (wx, wy) = (x - x0, y - y0);
        let along = wx * ux + wy * uy;
        if !(along >= 0.0 && along <= l2) {
            return (0.0, 0.0);
        }
        let l = libm::sqrtf(l2);
        let d = (ux * wy - uy * wx) / l;
        let q = d / self.half_width;
        if !(q * q < 1.0) {
            return (0.0, 0.0);
        }
        let u = self.u_max * (1.0 - q * q);
        (u * ux / l, u * uy / l)
    }

    fn validate(&self) -> Result<(), MapError> {
        let v = [
            self.axis[0],
            self.axis[1],
            self.axis[2],
            self.axis[3],
            self.half_width,
            self.u_max,
        ];
        if !v.iter().all(|x| x.is_finite()) {
            return Err(MapError::NonFinite {
                part: "flow",
                index: 0,
            });
        }
        let [x0, y0, x1, y1] = self.axis;
        if !(self.half_width > 0.0 && self.u_max >= 0.0) || (x0 == x1 && y0 == y1) {
            return Err(MapError::BadRegion {
                part: "flow",
                why: "needs half_width > 0, u_max >= 0 and an axis of two distinct ends",
            });
        }
        Ok(())
    }
}

/// `start` as 2 numbers (a point) or 4 (a box).
#[cfg(feature = "serde")]
mod area {
    use serde::de::{Error, SeqAccess, Visitor};
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(a: &[f32; 4], s: S) -> Result<S::Ok, S::Error> {
        if a[0] == a[2] && a[1] == a[3] {
            s.collect_seq(&a[..2])
        } else {
            s.collect_seq(a)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[f32; 4], D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = [f32; 4];
            fn expecting(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str("[x, y] or [x0, y0, x1, y1]")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[f32; 4], A::Error> {
                let mut v = [0.0f32; 4];
                let mut n = 0;
                while let Some(x) = seq.next_element::<f32>()? {
                    match v.get_mut(n) {
                        Some(slot) => *slot = x,
                        None => return Err(A::Error::invalid_length(n + 1, &self)),
                    }
                    n += 1;
                }
                match n {
                    2 => Ok([v[0], v[1], v[0], v[1]]),
                    4 => Ok(v),
                    _ => Err(A::Error::invalid_length(n, &self)),
                }
            }
        }
        d.deserialize_seq(V)
    }
}

const fn circle(x: f32, y: f32, r: f32) -> Obstacle {
    Obstacle::Circle(Circle { x, y, r })
}

const fn wall(x0: f32, y0: f32, x1: f32, y1: f32) -> Obstacle {
    Obstacle::Segment(Segment { x0, y0, x1, y1 })
}

/// Compile-time obstacle lists (fail the build if over capacity).
const fn obstacles(list: &[Obstacle]) -> Obstacles {
    match Obstacles::from_slice(list) {
        Ok(o) => o,
        Err(_) => panic!("built-in map: too many obstacles"),
    }
}

/// A 4-connected staggered lattice of 20 posts of radius 8 um.
const POSTS: [Obstacle; 20] = {
    let mut p = [circle(0.0, 0.0, 1.0); 20];
    let mut k = 0;
    while k < 20 {
        let (col, row) = (k / 5, k % 5);
        let x = 40.0 + 30.0 * col as f32;
        let offset = if col % 2 == 1 { 15.0 } else { 0.0 };
        let y = -60.0 + 30.0 * row as f32 + offset;
        p[k] = circle(x, y, 8.0);
        k += 1;
    }
    p
};

impl Map {
    /// `env-4-bend`: an L-shaped channel 50 um wide; the swarm starts at the
    /// left end of the horizontal leg, the target lies at the top of the
    /// vertical leg. The straight line from start to target crosses the inner
    /// corner's walls. Shortest path about 265 um.
    pub const BEND: Map = Map {
        bounds: [-30.0, -25.0, 130.0, 170.0],
        obstacles: obstacles(&[wall(-30.0, 25.0, 80.0, 25.0), wall(80.0, 25.0, 80.0, 170.0)]),
        start: [-15.0, -5.0, -5.0, 5.0],
        targets: TargetRegion {
            area: [90.0, 140.0, 120.0, 160.0],
            r: [5.0, 12.0],
        },
        flow: None,
    };

    /// `env-4-fork`: a trunk 40 um wide opens into a junction and splits at a
    /// wedge-shaped divider into two branches 40 um wide; the target lies in the
    /// upper branch. Shortest path about 200 um.
    pub const FORK: Map = Map {
        bounds: [-30.0, -75.0, 190.0, 75.0],
        obstacles: obstacles(&[
            wall(-30.0, 20.0, 60.0, 20.0),
            wall(-30.0, -20.0, 60.0, -20.0),
            wall(60.0, 20.0, 100.0, 75.0),
            wall(60.0, -20.0, 100.0, -75.0),
            wall(100.0, 35.0, 80.0, 0.0),
            wall(80.0, 0.0, 100.0, -35.0),
            wall(100.0, 35.0, 190.0, 35.0),
            wall(100.0, -35.0, 190.0, -35.0),
        ]),
        start: [-15.0, -5.0, -5.0, 5.0],
        targets: TargetRegion {
            area: [150.0, 45.0, 180.0, 65.0],
            r: [5.0, 10.0],
        },
        flow: None,
    };

    /// `env-4-posts`: a field of 20 circular posts (radius 8 um, a staggered
    /// lattice of pitch 30 um: gaps of 14-18 um, narrower than a 16-swimmer grid)
    /// between the start on the left and the target band on the right. Straight
    /// line about 190 um.
    pub const POSTS: Map = Map {
        bounds: [-40.0, -80.0, 200.0, 80.0],
        obstacles: obstacles(&POSTS),
        start: [-25.0, -10.0, -15.0, 10.0],
        targets: TargetRegion {
            area: [165.0, -60.0, 190.0, 60.0],
            r: [5.0, 12.0],
        },
        flow: None,
    };

    /// `env-4-maze`: a serpentine vessel of four lanes 50 um wide, joined at
    /// alternate ends, from the bottom-left to the top-left corner. Shortest
    /// path about 740 um.
    pub const MAZE: Map = Map {
        bounds: [0.0, 0.0, 200.0, 200.0],
        obstacles: obstacles(&[
            wall(0.0, 50.0, 150.0, 50.0),
            wall(50.0, 100.0, 200.0, 100.0),
            wall(0.0, 150.0, 150.0, 150.0),
        ]),
        start: [15.0, 20.0, 30.0, 30.0],
        targets: TargetRegion {
            area: [10.0, 160.0, 40.0, 190.0],
            r: [5.0, 12.0],
        },
        flow: None,
    };

    /// The built-in maps, in the order of the `env-4-*` presets.
    pub const BUILT_IN: [(&'static str, Map); 4] = [
        ("bend", Map::BEND),
        ("fork", Map::FORK),
        ("posts", Map::POSTS),
        ("maze", Map::MAZE),
    ];

    /// The contact rule ([`crate::obstacles::slide`]) with this map's obstacles
    /// and bounds.
    #[inline]
    pub fn slide(&self, x0: f32, y0: f32, x1: f32, y1: f32) -> (f32, f32) {
        crate::obstacles::slide(
            self.obstacles.as_slice(),
            Some(&self.bounds),
            x0,
            y0,
            x1,
            y1,
        )
    }

    /// The broad phase of a step on this map ([`crate::obstacles::Broad`]) for
    /// moves of length at most `reach` (um): built once per step, then each
    /// swimmer's move is tested only against the obstacles within its reach.
    pub fn broad(&self, reach: f32) -> Broad {
        Broad::new(self.obstacles.as_slice(), reach)
    }

    /// The longest ideal move of a step (um): `v dt`, plus `u_max dt` with a flow.
    pub fn reach(&self, params: &Params) -> f32 {
        let flow = self.flow.map_or(0.0, |f| f.u_max);
        (params.speed + flow) * params.dt
    }

    /// One swimmer's move of a step from `(x0, y0)` towards `(x1, y1)`: the
    /// flow's `u dt` at the start added (with a flow), then the contact rule
    /// against the obstacles `broad` finds within reach of `(x0, y0)`
    /// ([`Map::broad`] of this map). Without a flow and with every obstacle
    /// in reach, [`Map::slide`] itself.
    #[inline]
    pub fn carry(&self, broad: &Broad, dt: f32, x0: f32, y0: f32, x1: f32, y1: f32) -> (f32, f32) {
        let (x1, y1) = match &self.flow {
            None => (x1, y1),
            Some(f) => {
                let (ux, uy) = f.at(x0, y0);
                (x1 + ux * dt, y1 + uy * dt)
            }
        };
        crate::obstacles::slide_among(
            self.obstacles.as_slice(),
            broad.candidates(x0, y0),
            Some(&self.bounds),
            x0,
            y0,
            x1,
            y1,
        )
    }

    /// Centre of the start box.
    pub fn start_centre(&self) -> (f32, f32) {
        let [x0, y0, x1, y1] = self.start;
        (0.5 * (x0 + x1), 0.5 * (y0 + y1))
    }

    /// Length of the bounds' diagonal (um): no two points of the map are farther
    /// apart.
    pub fn diagonal(&self) -> f32 {
        let [x0, y0, x1, y1] = self.bounds;
        libm::hypotf(x1 - x0, y1 - y0)
    }

    /// Index of the first obstacle (or `obstacles.len()` for the bounds) closer
    /// than `clearance` to `(x, y)`, or `None` when the point is free.
    pub fn blocked_by(&self, x: f32, y: f32, clearance: f32) -> Option<usize> {
        let obs = self.obstacles.as_slice();
        if let Some(k) = obs.iter().position(|o| !(o.distance(x, y) >= clearance)) {
            return Some(k);
        }
        let [x0, y0, x1, y1] = self.bounds;
        let inside = x >= x0 + clearance
            && x <= x1 - clearance
            && y >= y0 + clearance
            && y <= y1 - clearance;
        (!inside).then_some(obs.len())
    }

    /// True when the straight move between the two points meets no obstacle.
    pub fn line_of_sight(&self, ax: f32, ay: f32, bx: f32, by: f32) -> bool {
        !self
            .obstacles
            .as_slice()
            .iter()
            .any(|o| o.blocks(ax, ay, bx, by))
    }

    /// Checks the map (module docs); the first problem found is the error.
    ///
    /// ```
    /// use sim::maps::{Map, MapError};
    /// for (_, m) in Map::BUILT_IN {
    ///     assert_eq!(m.validate(), Ok(()));
    /// }
    /// let mut m = Map::BEND;
    /// m.bounds[2] = f32::NAN;
    /// assert_eq!(m.validate(), Err(MapError::NonFinite { part: "bounds", index: 0 }));
    /// ```
    pub fn validate(&self) -> Result<(), MapError> {
        self.validate_geometry()?;
        let reach = Reach::new(self)?;
        if !reach.any_in(&self.targets.area) {
            return Err(MapError::Unreachable);
        }
        Ok(())
    }

    /// Every check but reachability.
    fn validate_geometry(&self) -> Result<(), MapError> {
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        if !finite(&self.bounds) {
            return Err(MapError::NonFinite {
                part: "bounds",
                index: 0,
            });
        }
        let [x0, y0, x1, y1] = self.bounds;
        // Widths must be finite too: the grid divides by them.
        if !(x0 < x1 && y0 < y1 && (x1 - x0).is_finite() && (y1 - y0).is_finite()) {
            return Err(MapError::BadBounds { x0, y0, x1, y1 });
        }
        for (index, o) in self.obstacles.as_slice().iter().enumerate() {
            if !finite(&o.values()) {
                return Err(MapError::NonFinite {
                    part: "obstacle",
                    index,
                });
            }
            let bad = |why| Err(MapError::BadObstacle { index, why });
            match *o {
                Obstacle::Circle(c) if !(c.r > 0.0) => {
                    return bad("a circle's radius must be positive")
                }
                Obstacle::Segment(s) if s.x0 == s.x1 && s.y0 == s.y1 => {
                    return bad("a segment must have two distinct ends")
                }
                Obstacle::Circle(_) | Obstacle::Segment(_) => {}
            }
        }
        for (part, area) in [("start", &self.start), ("targets", &self.targets.area)] {
            if !finite(area) {
                return Err(MapError::NonFinite { part, index: 0 });
            }
            let [a0, b0, a1, b1] = *area;
            if !(a0 <= a1 && b0 <= b1) {
                return Err(MapError::BadRegion {
                    part,
                    why: "needs x0 <= x1 and y0 <= y1",
                });
            }
            if !(a0 >= x0 && a1 <= x1 && b0 >= y0 && b1 <= y1) {
                return Err(MapError::BadRegion {
                    part,
                    why: "must lie inside the bounds",
                });
            }
        }
        let [lo, hi] = self.targets.r;
        if !finite(&self.targets.r) {
            return Err(MapError::NonFinite {
                part: "targets",
                index: 0,
            });
        }
        if !(lo > 0.0 && lo <= hi) {
            return Err(MapError::BadTargetRadius { lo, hi });
        }
        if let Some(flow) = &self.flow {
            flow.validate()?;
        }
        let (cx, cy) = self.start_centre();
        if let Some(obstacle) = self.blocked_by(cx, cy, CLEARANCE) {
            return Err(MapError::StartBlocked { obstacle });
        }
        Ok(())
    }

    /// Checks that the swimmers at `(x[i] + dx, y[i] + dy)` are each free
    /// ([`CLEARANCE`]) and in sight of `(cx, cy)` (no wall between a swimmer
    /// and the grid's centre).
    pub(crate) fn check_grid(
        &self,
        x: &[f32],
        y: &[f32],
        cx: f32,
        cy: f32,
    ) -> Result<(), MapError> {
        for (swimmer, (&sx, &sy)) in x.iter().zip(y).enumerate() {
            if let Some(obstacle) = self.blocked_by(sx, sy, CLEARANCE) {
                return Err(MapError::StartOverlapsObstacle { swimmer, obstacle });
            }
            let obs = self.obstacles.as_slice();
            if let Some(obstacle) = obs.iter().position(|o| o.blocks(cx, cy, sx, sy)) {
                return Err(MapError::StartOverlapsObstacle { swimmer, obstacle });
            }
        }
        Ok(())
    }
}

impl crate::EnvConfig {
    /// Puts `map` in the place of this configuration's map (none in open space):
    /// how an `env-4-*` preset gets its built-in map, and how a user's own map
    /// file replaces it. The target rule takes the map's radius range (a random
    /// rule; a fixed target stays), and the far rule moves beyond the map's
    /// diagonal: the bounds are walls, so the swarm's mean and the target both
    /// stay in the box, and an episode on a map ends by delivery or at its limit
    /// (`params.max_steps`, left as it is). Call [`crate::EnvConfig::validate`]
    /// after.
    ///
    /// ```
    /// use sim::{EnvConfig, Map, Preset};
    /// let mut cfg = EnvConfig::preset(Preset::Env4Bend, 9);
    /// cfg.set_map(Map::MAZE);
    /// assert_eq!(cfg.map, Some(Map::MAZE));
    /// assert!(cfg.params.max_distance > Map::MAZE.diagonal());
    /// cfg.validate().unwrap();
    /// ```
    pub fn set_map(&mut self, map: Map) {
        self.params.max_distance = map.diagonal() + 1.0;
        if let crate::TargetRule::Random { r_min, r_max, .. } = &mut self.target {
            [*r_min, *r_max] = map.targets.r;
        }
        self.map = Some(map);
    }
}

impl State {
    /// [`State::step`] among the walls of `map`: every move follows the contact
    /// rule of [`crate::obstacles`] ([`Map::slide`]). A map whose walls no move
    /// reaches gives `step`'s bits.
    ///
    /// ```
    /// use sim::{Map, Params, State, Target};
    /// let t = Target { x: 100.0, y: 140.0, r: 5.0 };
    /// // Against the bend's floor, heading straight down: the swimmer stays in.
    /// let mut s = State::new(&[0.0], &[-24.5], &[0.0], t).unwrap();
    /// s.step_in(&Params::default(), &Map::BEND, -1.5).unwrap();
    /// assert!(s.y()[0] > -25.0);
    /// ```
    pub fn step_in(
        &mut self,
        params: &Params,
        map: &Map,
        theta_m: f32,
    ) -> Result<StepResult, SimError> {
        let broad = map.broad(map.reach(params));
        self.step_with(params, theta_m, |x0, y0, x1, y1| {
            map.carry(&broad, params.dt, x0, y0, x1, y1)
        })
    }
}

/// Draws of a start centre before [`MapError::StartUnplaceable`].
pub const MAX_START_DRAWS: u32 = 1000;

/// Draws of a target before [`MapError::TargetUnplaceable`].
pub const MAX_TARGET_DRAWS: u32 = 10_000;

/// Moves every swimmer of `state` by `(dx, dy)`.
pub(crate) fn shift(state: &mut State, dx: f32, dy: f32) {
    let (x, y, _, _) = state.columns_mut();
    x.iter_mut().for_each(|v| *v += dx);
    y.iter_mut().for_each(|v| *v += dy);
}

/// Moves the reset grid of `state` (centred on the origin) to a centre drawn
/// uniformly from the map's start box (two uniforms per draw, x then y, from
/// the episode RNG), drawn again until the centre is reachable and every
/// swimmer is free and in sight of it ([`Map::check_grid`]).
pub(crate) fn place_start(
    map: &Map,
    reach: &Reach,
    rng: &mut EpisodeRng,
    state: &mut State,
) -> Result<(), MapError> {
    let [x0, y0, x1, y1] = map.start;
    place_start_with(map, reach, rng, state, |rng| {
        let cx = rng::uniform(rng, x0, x1);
        (cx, rng::uniform(rng, y0, y1))
    })
}

/// The reverse curriculum's start ([`crate::TargetSampling::Reverse`]): the
/// reset grid's centre at most `limit` um before the target region along the
/// vessel, i.e. in a reachable cell whose path length from the start
/// ([`PathLengths`]) lies in `[near - limit, near)`, `near` the path to the
/// nearest part of the target box ([`PathLengths::near`]); the map's own start
/// ([`place_start`], the same bits) once `limit` reaches `near`. Each draw takes
/// one uniform for the cell (row-major order, each equally likely) and two for a
/// point in it (x, then y), and is drawn again as [`place_start`]'s.
pub(crate) fn place_start_along(
    map: &Map,
    reach: &Reach,
    limit: f32,
    rng: &mut EpisodeRng,
    state: &mut State,
) -> Result<(), MapError> {
    let paths = PathLengths::new(map)?;
    let near = paths.near();
    if !(limit < near) {
        return place_start(map, reach, rng, state);
    }
    let lo = near - limit;
    let cells = || {
        paths.cells_within(near).filter(|&(cx, cy)| {
            paths
                .of(cy * GRID + cx)
                .is_some_and(|d| d >= lo && d < near)
        })
    };
    let count = cells().count();
    if count == 0 {
        return Err(MapError::StartUnplaceable(0));
    }
    let (w, h) = paths.grid.cell_size();
    place_start_with(map, reach, rng, state, |rng| {
        let pick = (rng::uniform(rng, 0.0, count as f32) as usize).min(count - 1);
        let (cx, cy) = cells().nth(pick).unwrap_or((0, 0));
        let (mx, my) = paths.grid.centre(cx, cy);
        let x = rng::uniform(rng, mx - 0.5 * w, mx + 0.5 * w);
        (x, rng::uniform(rng, my - 0.5 * h, my + 0.5 * h))
    })
}

/// [`place_start`] with the centre drawn by `centre`.
fn place_start_with(
    map: &Map,
    reach: &Reach,
    rng: &mut EpisodeRng,
    state: &mut State,
    mut centre: impl FnMut(&mut EpisodeRng) -> (f32, f32),
) -> Result<(), MapError> {
    let n = state.len();
    let mut x = [0.0f32; MAX_SWIMMERS];
    let mut y = [0.0f32; MAX_SWIMMERS];
    let (x, y) = (
        x.get_mut(..n).unwrap_or(&mut []),
        y.get_mut(..n).unwrap_or(&mut []),
    );
    for _ in 0..MAX_START_DRAWS {
        let (cx, cy) = centre(rng);
        if !reach.contains(cx, cy) {
            continue;
        }
        for ((a, b), (&sx, &sy)) in x
            .iter_mut()
            .zip(y.iter_mut())
            .zip(state.x().iter().zip(state.y()))
        {
            (*a, *b) = (sx + cx, sy + cy);
        }
        if map.check_grid(x, y, cx, cy).is_ok() {
            let (sx, sy, _, _) = state.columns_mut();
            sx.iter_mut().zip(x.iter()).for_each(|(d, &v)| *d = v);
            sy.iter_mut().zip(y.iter()).for_each(|(d, &v)| *d = v);
            return Ok(());
        }
    }
    Err(MapError::StartUnplaceable(MAX_START_DRAWS))
}

/// A target from the map's region: `x_t`, `y_t` uniform in the box, then `r_t`
/// uniform in the radius range (three uniforms per draw, from the episode RNG),
/// drawn again while the centre is within [`CLEARANCE`] of an obstacle or the
/// bounds, not reachable from the start, or the disc contains a swimmer.
pub(crate) fn draw_target(
    map: &Map,
    reach: &Reach,
    rng: &mut EpisodeRng,
    state: &State,
) -> Result<Target, MapError> {
    let [a0, b0, a1, b1] = map.targets.area;
    let [lo, hi] = map.targets.r;
    for _ in 0..MAX_TARGET_DRAWS {
        let x = rng::uniform(rng, a0, a1);
        let y = rng::uniform(rng, b0, b1);
        let r = rng::uniform(rng, lo, hi);
        let t = Target { x, y, r };
        if target_fits(map, reach, &t, state) {
            return Ok(t);
        }
    }
    Err(MapError::TargetUnplaceable(MAX_TARGET_DRAWS))
}

/// True when the centre of `t` is clear of every obstacle by [`CLEARANCE`],
/// reachable from the start, and the disc holds no swimmer of `state`.
fn target_fits(map: &Map, reach: &Reach, t: &Target, state: &State) -> bool {
    let holds_swimmer = state
        .x()
        .iter()
        .zip(state.y())
        .any(|(&sx, &sy)| t.contains(sx, sy));
    map.blocked_by(t.x, t.y, CLEARANCE).is_none() && reach.contains(t.x, t.y) && !holds_swimmer
}

/// The map curriculum's target ([`crate::TargetSampling::Path`]): a centre at
/// most `limit` um from the start along the vessel ([`PathLengths`]), or the
/// map's own draw ([`draw_target`], the same bits) once `limit` reaches the
/// farthest reachable cell of the target box ([`PathLengths::full`]).
///
/// Below that, each draw takes one uniform to pick a cell among those within
/// `limit` (row-major order, every cell equally likely: a uniform draw over
/// their area), two for a point in it (x, then y) and one for the radius from
/// the map's range, and is drawn again until [`target_fits`] holds and the
/// point's own cell is within `limit`.
pub(crate) fn draw_target_along(
    map: &Map,
    reach: &Reach,
    limit: f32,
    rng: &mut EpisodeRng,
    state: &State,
) -> Result<Target, MapError> {
    let paths = PathLengths::new(map)?;
    if !(limit < paths.full()) {
        return draw_target(map, reach, rng, state);
    }
    let count = paths.cells_within(limit).count();
    if count == 0 {
        return Err(MapError::TargetUnplaceable(0));
    }
    let (w, h) = paths.grid.cell_size();
    let [lo, hi] = map.targets.r;
    for _ in 0..MAX_TARGET_DRAWS {
        let pick = (rng::uniform(rng, 0.0, count as f32) as usize).min(count - 1);
        let Some((cx, cy)) = paths.cells_within(limit).nth(pick) else {
            break;
        };
        let (mx, my) = paths.grid.centre(cx, cy);
        let x = rng::uniform(rng, mx - 0.5 * w, mx + 0.5 * w);
        let y = rng::uniform(rng, my - 0.5 * h, my + 0.5 * h);
        let r = rng::uniform(rng, lo, hi);
        let t = Target { x, y, r };
        let within = paths.at(x, y).is_some_and(|d| d <= limit);
        if within && target_fits(map, reach, &t, state) {
            return Ok(t);
        }
    }
    Err(MapError::TargetUnplaceable(MAX_TARGET_DRAWS))
}

/// The occupancy grid of a map: [`GRID`]` x `[`GRID`] cells over its bounds;
/// a cell is blocked when an obstacle (or the bounds, inflated by the contact
/// margin) comes within half the cell's diagonal of its centre. 512 bytes.
///
/// ```
/// use sim::maps::{Grid, Map, GRID};
/// let g = Grid::new(&Map::BEND);
/// let (cx, cy) = g.cell_of(-10.0, 0.0).unwrap();
/// assert!(g.is_free(cx, cy));
/// let mut dist = [0u16; GRID * GRID];
/// g.distances((cx, cy), &mut dist);
/// let (tx, ty) = g.cell_of(105.0, 150.0).unwrap();
/// assert!(dist[ty * GRID + tx] < u16::MAX); // reachable
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    bounds: [f32; 4],
    /// Bit `cx` of row `cy` set: blocked.
    blocked: [u64; GRID],
}

impl Grid {
    /// The grid of `map` (whose geometry must be valid).
    pub fn new(map: &Map) -> Grid {
        let mut g = Grid {
            bounds: map.bounds,
            blocked: [0; GRID],
        };
        let (w, h) = g.cell_size();
        let half_diag = 0.5 * libm::hypotf(w, h) + CONTACT_MARGIN;
        let [x0, y0, _, _] = map.bounds;
        for (cy, row) in g.blocked.iter_mut().enumerate() {
            let y = y0 + (cy as f32 + 0.5) * h;
            for cx in 0..GRID {
                let x = x0 + (cx as f32 + 0.5) * w;
                let near = map.obstacles.as_slice().iter().any(|o| match o {
                    Obstacle::Circle(c) => libm::hypotf(x - c.x, y - c.y) < c.r + half_diag,
                    Obstacle::Segment(s) => {
                        let (qx, qy) = closest_on_segment(s, x, y);
                        libm::hypotf(x - qx, y - qy) < half_diag
                    }
                });
                if near {
                    *row |= 1 << cx;
                }
            }
        }
        g
    }

    /// Width and height of a cell (um).
    pub fn cell_size(&self) -> (f32, f32) {
        let [x0, y0, x1, y1] = self.bounds;
        ((x1 - x0) / GRID as f32, (y1 - y0) / GRID as f32)
    }

    /// The cell holding `(x, y)`, or `None` outside the bounds (or NaN).
    pub fn cell_of(&self, x: f32, y: f32) -> Option<(usize, usize)> {
        let [x0, y0, _, _] = self.bounds;
        let (w, h) = self.cell_size();
        let (fx, fy) = ((x - x0) / w, (y - y0) / h);
        let g = GRID as f32;
        if !(fx >= 0.0 && fx < g && fy >= 0.0 && fy < g) {
            return None;
        }
        Some((fx as usize, fy as usize))
    }

    /// Centre of cell `(cx, cy)` (um).
    pub fn centre(&self, cx: usize, cy: usize) -> (f32, f32) {
        let [x0, y0, _, _] = self.bounds;
        let (w, h) = self.cell_size();
        (x0 + (cx as f32 + 0.5) * w, y0 + (cy as f32 + 0.5) * h)
    }

    /// True when cell `(cx, cy)` exists and is not blocked.
    pub fn is_free(&self, cx: usize, cy: usize) -> bool {
        cx < GRID && self.blocked.get(cy).is_some_and(|row| row & (1 << cx) == 0)
    }

    /// The free cell nearest to `(cx, cy)` within `radius` cells (the cell itself
    /// first, then growing square rings, rows in order), if any.
    pub fn nearest_free(&self, cx: usize, cy: usize, radius: usize) -> Option<(usize, usize)> {
        for r in 0..=radius {
            let (lo_x, lo_y) = (cx.saturating_sub(r), cy.saturating_sub(r));
            for y in lo_y..=cy.saturating_add(r).min(GRID - 1) {
                for x in lo_x..=cx.saturating_add(r).min(GRID - 1) {
                    let on_ring = x.abs_diff(cx) == r || y.abs_diff(cy) == r;
                    if on_ring && self.is_free(x, y) {
                        return Some((x, y));
                    }
                }
            }
        }
        None
    }

    /// Breadth-first distances (in cell steps, 4-connected, through free cells)
    /// from `from` to every cell into `dist` (index `cy * GRID + cx`);
    /// `u16::MAX` for unreachable or blocked cells. A blocked `from` reaches
    /// nothing.
    pub fn distances(&self, from: (usize, usize), dist: &mut [u16; CELLS]) {
        dist.fill(u16::MAX);
        if !self.is_free(from.0, from.1) {
            return;
        }
        let mut queue = [0u16; CELLS];
        let (mut head, mut tail) = (0usize, 0usize);
        let start = from.1 * GRID + from.0;
        if let (Some(d), Some(q)) = (dist.get_mut(start), queue.get_mut(0)) {
            *d = 0;
            *q = start as u16;
            tail = 1;
        }
        while head < tail {
            let Some(&cell) = queue.get(head) else { break };
            head += 1;
            let cell = cell as usize;
            let (cx, cy) = (cell % GRID, cell / GRID);
            let here = dist.get(cell).copied().unwrap_or(u16::MAX);
            let next = [
                (cx.wrapping_sub(1), cy),
                (cx + 1, cy),
                (cx, cy.wrapping_sub(1)),
                (cx, cy + 1),
            ];
            for (nx, ny) in next {
                if !self.is_free(nx, ny) {
                    continue;
                }
                let k = ny * GRID + nx;
                if let Some(d) = dist.get_mut(k) {
                    if *d == u16::MAX {
                        *d = here.saturating_add(1);
                        if let Some(q) = queue.get_mut(tail) {
                            *q = k as u16;
                            tail += 1;
                        }
                    }
                }
            }
        }
    }
}

/// Path lengths along the vessel: the breadth-first [`Grid::distances`] from
/// the cell of the map's start centre (or the nearest free cell within 2, as
/// [`Reach`]), each cell step counted as the mean side of a cell, so a length
/// is in um (4-connected: a diagonal run counts both legs). What the map
/// curricula ([`crate::TargetSampling::Path`], [`crate::TargetSampling::Reverse`])
/// bound. 8.5 KiB. Built at each reset that uses a map curriculum (one
/// [`Grid::new`] and one [`Grid::distances`]: about 0.3 ms per reset, draws
/// included, on the loaded development host); without one, never.
///
/// ```
/// use sim::maps::{Map, PathLengths};
/// let p = PathLengths::new(&Map::MAZE).unwrap();
/// // Along four lanes of a 200 um box: far longer than the 160 um straight line.
/// assert!(p.full() > 600.0 && p.full() < 900.0);
/// let (x, y) = Map::MAZE.start_centre();
/// assert_eq!(p.at(x, y), Some(0.0));
/// assert_eq!(p.at(100.0, 50.0), None); // on the first wall
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PathLengths {
    grid: Grid,
    dist: [u16; CELLS],
    /// The map's target box.
    target_area: [f32; 4],
}

impl PathLengths {
    /// The path lengths of `map` (whose geometry must be valid); an error when
    /// no free cell lies near the start centre.
    pub fn new(map: &Map) -> Result<PathLengths, MapError> {
        let grid = Grid::new(map);
        let (cx, cy) = map.start_centre();
        let from = grid
            .cell_of(cx, cy)
            .and_then(|(x, y)| grid.nearest_free(x, y, 2))
            .ok_or(MapError::StartBlocked {
                obstacle: map.obstacles.len(),
            })?;
        let mut dist = [0u16; CELLS];
        grid.distances(from, &mut dist);
        Ok(PathLengths {
            grid,
            dist,
            target_area: map.targets.area,
        })
    }

    /// The length (um) of one cell step.
    fn step(&self) -> f32 {
        let (w, h) = self.grid.cell_size();
        0.5 * (w + h)
    }

    /// The path length (um) to the cell of `(x, y)`; `None` outside the bounds
    /// or for a blocked or unreachable cell.
    pub fn at(&self, x: f32, y: f32) -> Option<f32> {
        let (cx, cy) = self.grid.cell_of(x, y)?;
        self.of(cy * GRID + cx)
    }

    fn of(&self, k: usize) -> Option<f32> {
        match self.dist.get(k) {
            Some(&d) if d != u16::MAX => Some(f32::from(d) * self.step()),
            _ => None,
        }
    }

    /// The reachable cells `(cx, cy)` at most `limit` um along the vessel, in
    /// row-major order.
    pub fn cells_within(&self, limit: f32) -> impl Iterator<Item = (usize, usize)> + '_ {
        (0..CELLS)
            .filter(move |&k| self.of(k).is_some_and(|d| d <= limit))
            .map(|k| (k % GRID, k / GRID))
    }

    /// The longest path (um) to a reachable cell whose centre lies in the map's
    /// target box: where the curriculum's limit covers the whole target region.
    /// 0 when no such cell exists (a map that validates has one).
    pub fn full(&self) -> f32 {
        self.in_target_box().fold(0.0, f32::max)
    }

    /// The shortest path (um) to a reachable cell whose centre lies in the map's
    /// target box: where the reverse curriculum's limit reaches the map's start.
    /// Infinite when no such cell exists (a map that validates has one).
    pub fn near(&self) -> f32 {
        self.in_target_box().fold(f32::INFINITY, f32::min)
    }

    fn in_target_box(&self) -> impl Iterator<Item = f32> + '_ {
        let [a0, b0, a1, b1] = self.target_area;
        (0..CELLS).filter_map(move |k| {
            let (x, y) = self.grid.centre(k % GRID, k / GRID);
            let inside = x >= a0 && x <= a1 && y >= b0 && y <= b1;
            self.of(k).filter(|_| inside)
        })
    }
}

/// The cells reachable from a map's start centre: what a reset may draw from.
/// 528 bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Reach {
    bounds: [f32; 4],
    /// Row `cy`: `rows[cy / 32][cy % 32]`, bit `cx` set when reachable.
    rows: [[u64; 32]; 2],
}

impl Reach {
    /// Flood fill of `map`'s grid from the start centre's cell (or the nearest
    /// free cell within 2).
    pub fn new(map: &Map) -> Result<Reach, MapError> {
        let PathLengths { dist, .. } = PathLengths::new(map)?;
        let mut reach = Reach {
            bounds: map.bounds,
            rows: [[0; 32]; 2],
        };
        for (k, &d) in dist.iter().enumerate() {
            if d != u16::MAX {
                let (x, y) = (k % GRID, k / GRID);
                if let Some(row) = reach.rows.get_mut(y / 32).and_then(|r| r.get_mut(y % 32)) {
                    *row |= 1 << x;
                }
            }
        }
        Ok(reach)
    }

    fn grid(&self) -> Grid {
        Grid {
            bounds: self.bounds,
            blocked: [0; GRID],
        }
    }

    /// True when the cell of `(x, y)` is reachable from the start.
    pub fn contains(&self, x: f32, y: f32) -> bool {
        match self.grid().cell_of(x, y) {
            Some((cx, cy)) => self.cell(cx, cy),
            None => false,
        }
    }

    fn cell(&self, cx: usize, cy: usize) -> bool {
        self.rows
            .get(cy / 32)
            .and_then(|r| r.get(cy % 32))
            .is_some_and(|row| cx < GRID && row & (1 << cx) != 0)
    }

    /// True when some reachable cell's centre lies in `area`.
    pub fn any_in(&self, area: &[f32; 4]) -> bool {
        let g = self.grid();
        let [a0, b0, a1, b1] = *area;
        (0..CELLS).any(|k| {
            let (cx, cy) = (k % GRID, k / GRID);
            let (x, y) = g.centre(cx, cy);
            self.cell(cx, cy) && x >= a0 && x <= a1 && y >= b0 && y <= b1
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_in_maps_are_valid_and_reachable() {
        for (name, m) in Map::BUILT_IN {
            assert_eq!(m.validate(), Ok(()), "{name}");
            let reach = Reach::new(&m).unwrap();
            let [a0, b0, a1, b1] = m.targets.area;
            assert!(reach.contains(0.5 * (a0 + a1), 0.5 * (b0 + b1)), "{name}");
        }
        assert_eq!(Map::POSTS.obstacles.len(), 20);
    }

    /// A maze environment drawing its targets along the vessel within `limit` um.
    fn maze_along(limit: f32, swimmers: usize) -> crate::SwarmEnv {
        let mut cfg = crate::EnvConfig::preset(crate::Preset::Env4Maze, swimmers);
        cfg.target_sampling = crate::TargetSampling::Path;
        let mut env = crate::SwarmEnv::new(cfg).unwrap();
        env.set_target_half_width(limit).unwrap();
        env
    }

    #[test]
    fn maze_path_lengths_follow_the_lanes() {
        let p = PathLengths::new(&Map::MAZE).unwrap();
        let step = 200.0 / GRID as f32;
        let near = |a: f32, b: f32| (a - b).abs() <= 2.0 * step;
        // Hand figures, 4-connected, from the start cell (centre 23.4, 26.6):
        // along the first lane to its open end, x in (150, 200).
        assert!(near(p.at(101.6, 26.6).unwrap(), 101.6 - 23.4));
        // Up through the gap at the right end into the second lane, then back
        // along it: a point just above the first wall at x = 23.4 is about
        // (175 - 23.4) + (75 - 26.6) + (175 - 23.4) um away (through the
        // centre of the gap, the 4-connected shortest path hugs the wall ends,
        // so it is shorter: bounded, not equal).
        let back = p.at(23.4, 60.9).unwrap();
        assert!(
            back > 2.0 * (150.0 - 23.4) && back < 2.0 * (200.0 - 23.4) + 60.0,
            "{back}"
        );
        // Straight across the first wall is far, not 34 um.
        assert!(back > 8.0 * (60.9 - 26.6));
        // The target box lies past all four lanes: over 4 lane lengths of 125 um.
        assert!(p.full() > 4.0 * 125.0, "{}", p.full());
        assert!(p.at(100.0, 50.0).is_none() && p.at(-1.0, 10.0).is_none());
        // Every cell within a limit is reachable and within it.
        let reach = Reach::new(&Map::MAZE).unwrap();
        for (cx, cy) in p.cells_within(120.0) {
            let (x, y) = p.grid.centre(cx, cy);
            assert!(reach.contains(x, y) && p.at(x, y).unwrap() <= 120.0);
            assert!(y < 50.0, "within 120 um of the start means the first lane");
        }
    }

    #[test]
    fn path_targets_respect_the_limit_and_are_reachable() {
        let reach = Reach::new(&Map::MAZE).unwrap();
        let p = PathLengths::new(&Map::MAZE).unwrap();
        for (limit, swimmers) in [(40.0, 16), (60.0, 25), (150.0, 16), (400.0, 16), (600.0, 4)] {
            let mut env = maze_along(limit, swimmers);
            let (mut far, mut lane) = (0.0f32, [false; 4]);
            for seed in 0..200 {
                env.reset(Some(seed)).unwrap();
                let s = env.state();
                let t = s.target;
                let d = p.at(t.x, t.y).expect("a reachable cell");
                assert!(d <= limit, "limit {limit}, seed {seed}: {d}");
                assert!(reach.contains(t.x, t.y));
                assert!(Map::MAZE.blocked_by(t.x, t.y, CLEARANCE).is_none());
                assert!((5.0..=12.0).contains(&t.r));
                assert!(!s.x().iter().zip(s.y()).any(|(&x, &y)| t.contains(x, y)));
                far = far.max(d);
                lane[((t.y / 50.0) as usize).min(3)] = true;
            }
            // The draw spreads over the allowed path, not only near the start.
            assert!(far > 0.7 * limit, "limit {limit}: farthest {far}");
            if limit >= 400.0 {
                assert!(lane[0] && lane[1] && lane[2], "limit {limit}: {lane:?}");
            } else {
                assert_eq!(lane, [true, false, false, false], "limit {limit}");
            }
        }
    }

    #[test]
    fn a_path_limit_past_the_target_region_is_the_maps_own_draw() {
        let full = PathLengths::new(&Map::MAZE).unwrap().full();
        let mut plain =
            crate::SwarmEnv::new(crate::EnvConfig::preset(crate::Preset::Env4Maze, 16)).unwrap();
        for limit in [full, full + 1.0, 1e6] {
            let mut along = maze_along(limit, 16);
            for seed in 0..50 {
                assert_eq!(
                    along.reset(Some(seed)).unwrap(),
                    plain.reset(Some(seed)).unwrap()
                );
                assert_eq!(along.state(), plain.state(), "limit {limit}, seed {seed}");
            }
        }
        // Just short of it, the draws differ.
        let mut along = maze_along(full - 10.0, 16);
        let differ = (0..50).any(|seed| {
            along.reset(Some(seed)).unwrap();
            plain.reset(Some(seed)).unwrap();
            along.state().target != plain.state().target
        });
        assert!(differ);
    }

    #[test]
    fn reverse_starts_lie_before_the_target_region_and_end_at_the_maps_start() {
        let p = PathLengths::new(&Map::MAZE).unwrap();
        let near = p.near();
        // The target box (x 10-40, y 160-190) opens on the top lane's left end:
        // its nearest cell is a lane and a half past the start's lane.
        assert!(near > 500.0 && near < p.full(), "{near} {}", p.full());
        let reach = Reach::new(&Map::MAZE).unwrap();
        for (limit, swimmers) in [(50.0, 16), (50.0, 25), (200.0, 16), (450.0, 16)] {
            let mut cfg = crate::EnvConfig::preset(crate::Preset::Env4Maze, swimmers);
            cfg.target_sampling = crate::TargetSampling::Reverse;
            let mut env = crate::SwarmEnv::new(cfg).unwrap();
            env.set_target_half_width(limit).unwrap();
            let mut top = 0;
            for seed in 0..100 {
                env.reset(Some(seed)).unwrap();
                let s = env.state();
                let n = s.len() as f32;
                let (mx, my) = (s.x().iter().sum::<f32>() / n, s.y().iter().sum::<f32>() / n);
                assert!(reach.contains(mx, my));
                let d = p.at(mx, my).expect("a reachable start");
                // The grid's mean is its drawn centre up to a cell's rounding.
                let slack = 2.0 * 200.0 / GRID as f32;
                assert!(
                    d >= near - limit - slack && d < near + slack,
                    "{limit}: {d}"
                );
                for (&x, &y) in s.x().iter().zip(s.y()) {
                    assert!(Map::MAZE.blocked_by(x, y, CLEARANCE).is_none());
                    assert!(Map::MAZE.line_of_sight(mx, my, x, y));
                }
                let t = s.target;
                let [a0, b0, a1, b1] = Map::MAZE.targets.area;
                assert!(t.x >= a0 && t.x <= a1 && t.y >= b0 && t.y <= b1);
                top += usize::from(my > 150.0);
            }
            if limit <= 50.0 {
                assert_eq!(top, 100, "{limit}: within 50 um, the top lane");
            } else {
                assert!(top < 100, "{limit}: {top}");
            }
        }
        // Past `near`, the map's own start and target, bit for bit.
        let mut plain =
            crate::SwarmEnv::new(crate::EnvConfig::preset(crate::Preset::Env4Maze, 16)).unwrap();
        let mut cfg = crate::EnvConfig::preset(crate::Preset::Env4Maze, 16);
        cfg.target_sampling = crate::TargetSampling::Reverse;
        let mut env = crate::SwarmEnv::new(cfg).unwrap();
        env.set_target_half_width(near).unwrap();
        for seed in 0..50 {
            assert_eq!(
                env.reset(Some(seed)).unwrap(),
                plain.reset(Some(seed)).unwrap()
            );
            assert_eq!(env.state(), plain.state());
        }
    }

    #[test]
    fn path_sampling_is_off_by_default_and_needs_a_map() {
        for p in crate::Preset::ALL {
            let cfg = crate::EnvConfig::preset(p, 16);
            assert_eq!(cfg.target_sampling, crate::TargetSampling::Square, "{p:?}");
        }
        for sampling in [crate::TargetSampling::Path, crate::TargetSampling::Reverse] {
            let mut open = crate::EnvConfig::preset(crate::Preset::Env2, 16);
            open.target_sampling = sampling;
            assert!(matches!(
                open.validate(),
                Err(SimError::BadParameter {
                    name: "target_sampling",
                    ..
                })
            ));
            assert!(crate::SwarmEnv::new(open).is_err());
        }
        // Deterministic: the same seed draws the same target bits.
        let (mut a, mut b) = (maze_along(200.0, 16), maze_along(200.0, 16));
        for seed in 0..20 {
            a.reset(Some(seed)).unwrap();
            b.reset(Some(seed)).unwrap();
            let (ta, tb) = (a.state().target, b.state().target);
            assert_eq!(
                [ta.x, ta.y, ta.r].map(f32::to_bits),
                [tb.x, tb.y, tb.r].map(f32::to_bits)
            );
        }
    }

    #[test]
    fn a_sealed_target_is_unreachable() {
        let mut m = Map::BEND;
        m.obstacles.push(wall(80.0, 100.0, 130.0, 100.0)).unwrap();
        assert_eq!(m.validate(), Err(MapError::Unreachable));
    }
}
