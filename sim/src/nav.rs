//! Where to aim among walls: the path rule of the map planner (issue 12), kept
//! here so that the planner (`controller::Planner`) and the `ego-path`
//! observation ([`crate::obs::Encoding::EgoPath`]) take their waypoint from one
//! function, bit for bit.
//!
//! # The rule
//!
//! 1. Breadth-first distances from the target's cell over the map's occupancy
//!    grid ([`Grid`]), 4-connected: `D(c)` cell steps to the target, the same
//!    navigation function for every swimmer.
//! 2. Each free swimmer's path distance is `D` of its cell; a swimmer against a
//!    wall sits in a blocked cell, and takes the best free cell within 2 cells
//!    that it sees without crossing a wall. The swimmer `k` with the smallest
//!    distance (then the smallest straight distance to the target centre, then
//!    the lowest index) is the one to steer: "the nearest free swimmer",
//!    measured along the vessel.
//! 3. The waypoint: the target centre if `k` sees it; otherwise walk `k`'s path
//!    down `D` (neighbours in the order left, right, down, up) for at most
//!    `look_ahead` cells and take the last cell centre `k` still sees with
//!    `clearance` to spare from every wall (the first [`MIN_AHEAD`] cells in
//!    plain sight are always taken).
//!
//! [`Navigator::aim_lifted`] draws step 3's sight lines from `k` lifted a little
//! off the walls it touches ([`LIFT`]); the planner and `ego-path` use
//! [`Navigator::aim`], where they start at `k` itself.
//!
//! # Cost
//!
//! [`Navigator::new`] builds the grid once (one distance test per cell and
//! obstacle). Every [`Navigator::aim`] runs one breadth-first search over at
//! most 4096 cells (none when [`Navigator::set_target`] kept the distances to
//! the view's target), `N` cell look-ups and up to `look_ahead` sight-line
//! tests against every obstacle. Stack about 17 KiB (the distances and the
//! search queue, `u16` per cell). No allocation, no panic.

use crate::maps::{Grid, Map, CELLS, GRID};
use crate::obs::SwarmView;
use crate::obstacles::{Obstacle, Segment, CONTACT_MARGIN};

/// Path cells always aimed past, if in plain sight, before the clearance rule
/// applies (about 10 um on the built-in maps).
pub const MIN_AHEAD: usize = 4;

/// The planner's default room a waypoint's sight line keeps from every wall (um):
/// the grid spacing of the swarm.
pub const CLEARANCE: f32 = 6.0;

/// The planner's default number of path cells searched for the farthest waypoint
/// in sight.
pub const LOOK_AHEAD: usize = 64;

/// How far off the walls (um) [`crate::obs::Encoding::EgoPathLift`] starts its
/// waypoint's sight lines ([`Navigator::aim_lifted`]): two steps of a swimmer at
/// the default speed (1 um per step).
pub const LIFT: f32 = 2.0;

/// A map and its occupancy grid, built once, and perhaps the distances to one
/// target ([`Navigator::set_target`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Navigator {
    map: Map,
    grid: Grid,
    field: Option<Field>,
}

/// The breadth-first distances to one goal cell (8 KiB).
#[derive(Debug, Clone, PartialEq)]
struct Field {
    goal: (usize, usize),
    dist: [u16; CELLS],
}

/// What [`Navigator::aim`] found: the swimmer to steer and where to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aim {
    /// Index of the free swimmer nearest to the target along the vessel.
    pub swimmer: usize,
    /// The waypoint (um): the target centre when the swimmer sees it.
    pub x: f32,
    /// See [`Aim::x`].
    pub y: f32,
    /// Grid steps from the waypoint's cell to the target's (0 when the waypoint
    /// is the target centre).
    pub steps_left: u16,
}

impl Navigator {
    /// The navigator of `map` (whose geometry must be valid).
    pub fn new(map: &Map) -> Navigator {
        Navigator {
            map: *map,
            grid: Grid::new(map),
            field: None,
        }
    }

    /// Keeps the distances to `target`'s cell, so that every [`Navigator::aim`]
    /// at that target skips its breadth-first search (an environment calls this
    /// once per episode). The same aims, bit for bit: a view whose target lies
    /// in another cell is searched as before.
    pub fn set_target(&mut self, target: &crate::Target) {
        self.field = self.goal(target).map(|goal| {
            let mut dist = [u16::MAX; CELLS];
            self.grid.distances(goal, &mut dist);
            Field { goal, dist }
        });
    }

    /// The path length (um) from `(x, y)` to `target`'s cell along the grid: the
    /// grid steps `D` of the cell a swimmer at `(x, y)` plans from (module docs,
    /// step 2) times the mean cell side. `None` when the distances kept by
    /// [`Navigator::set_target`] are not `target`'s (no search is run here), or
    /// no free cell near `(x, y)` has a path.
    ///
    /// ```
    /// use sim::maps::Map;
    /// use sim::nav::Navigator;
    /// use sim::Target;
    /// let t = Target { x: 25.0, y: 175.0, r: 5.0 };
    /// let mut nav = Navigator::new(&Map::MAZE);
    /// assert_eq!(nav.path_length(25.0, 25.0, &t), None); // no distances kept yet
    /// nav.set_target(&t);
    /// // From the maze's start: four lanes, far longer than the straight 150 um.
    /// let start = nav.path_length(25.0, 25.0, &t).unwrap();
    /// assert!(start > 600.0 && start < 900.0);
    /// // Half-way along the first lane is nearer along the vessel.
    /// assert!(nav.path_length(100.0, 25.0, &t).unwrap() < start);
    /// assert!(nav.path_length(25.0, 175.0, &t).unwrap() < 5.0);
    /// ```
    pub fn path_length(&self, x: f32, y: f32, target: &crate::Target) -> Option<f32> {
        self.path_lengths(target)?(x, y)
    }

    /// [`Navigator::path_length`] to `target` as a function of the position, with
    /// the check that the kept distances are `target`'s made once (`None` when
    /// they are not): what a caller measuring many swimmers uses.
    pub fn path_lengths(
        &self,
        target: &crate::Target,
    ) -> Option<impl Fn(f32, f32) -> Option<f32> + '_> {
        let f = self.field.as_ref()?;
        if self.goal(target)? != f.goal {
            return None;
        }
        Some(move |x: f32, y: f32| {
            let at = |c: (usize, usize)| f.dist.get(c.1 * GRID + c.0).copied().unwrap_or(u16::MAX);
            let d = at(cell_for(&self.grid, &self.map, x, y, &at)?);
            (d != u16::MAX).then(|| self.steps_to_um(d))
        })
    }

    /// `steps` grid steps in um: times the mean cell side (the path lengths of
    /// [`Navigator::path_length`] and of the `ego-path` frame's edge).
    pub fn steps_to_um(&self, steps: u16) -> f32 {
        let (w, h) = self.grid.cell_size();
        f32::from(steps) * (0.5 * (w + h))
    }

    /// The free cell the search starts from for `target`.
    fn goal(&self, t: &crate::Target) -> Option<(usize, usize)> {
        let grid = &self.grid;
        grid.cell_of(t.x, t.y)
            .and_then(|(x, y)| grid.nearest_free(x, y, 2))
    }

    /// The map.
    pub fn map(&self) -> &Map {
        &self.map
    }

    /// The occupancy grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The swimmer to steer and its waypoint for the swarm in `view` (module
    /// docs), or `None` when no free swimmer has a path to the target (the swarm
    /// or the target outside the map's grid, or every swimmer absorbed).
    ///
    /// ```
    /// use sim::maps::Map;
    /// use sim::nav::{Navigator, CLEARANCE, LOOK_AHEAD};
    /// use sim::obs::SwarmView;
    /// use sim::Target;
    /// // The bend: a swimmer in the horizontal arm, the target up the vertical one.
    /// let view = SwarmView {
    ///     x: &[-10.0], y: &[0.0], phi: &[0.0], absorbed: &[false],
    ///     target: Target { x: 105.0, y: 150.0, r: 5.0 },
    /// };
    /// let aim = Navigator::new(&Map::BEND).aim(&view, CLEARANCE, LOOK_AHEAD).unwrap();
    /// assert_eq!(aim.swimmer, 0);
    /// assert!(aim.steps_left > 0 && aim.x > -10.0); // on along the channel first
    /// ```
    #[inline]
    pub fn aim(&self, view: &SwarmView<'_>, clearance: f32, look_ahead: usize) -> Option<Aim> {
        self.aim_lifted(view, clearance, look_ahead, 0.0)
    }

    /// [`Navigator::aim`] with the sight lines of step 3 drawn from the steered
    /// swimmer lifted `lift` um off the walls it is closer to than that
    /// ([`lifted`]), not from the swimmer itself; `lift = 0` is
    /// [`Navigator::aim`], bit for bit. What it changes: a swimmer touching a
    /// wall near the wall's end sees around the end as it does 1 um away, so
    /// the waypoint does not jump from one side of the end to the other as the
    /// swimmer touches the wall and leaves it ([`crate::obs::Encoding::EgoPathLift`]).
    ///
    /// ```
    /// use sim::maps::Map;
    /// use sim::nav::{Navigator, CLEARANCE, LIFT, LOOK_AHEAD};
    /// use sim::obs::SwarmView;
    /// use sim::Target;
    /// // The maze's middle wall runs from (50, 100) to (200, 100); the route goes
    /// // left under it, round its end and up. One swimmer touching the wall's
    /// // underside, one 1 um below it.
    /// let at = |y: f32| {
    ///     let view = SwarmView {
    ///         x: &[50.8], y: &[y], phi: &[0.0], absorbed: &[false],
    ///         target: Target { x: 25.0, y: 175.0, r: 5.0 },
    ///     };
    ///     let nav = Navigator::new(&Map::MAZE);
    ///     let plain = nav.aim(&view, CLEARANCE, LOOK_AHEAD).unwrap();
    ///     let lifted = nav.aim_lifted(&view, CLEARANCE, LOOK_AHEAD, LIFT).unwrap();
    ///     ((plain.x, plain.y), (lifted.x, lifted.y))
    /// };
    /// let (touching, touching_lifted) = at(99.999);
    /// let (below, below_lifted) = at(99.0);
    /// assert!(touching.1 < 100.0 && below.1 > 100.0); // the plain waypoint jumps
    /// assert_eq!(touching_lifted, below_lifted); // the lifted one does not
    /// assert!(below_lifted.1 > 100.0);
    /// ```
    // Not inlined: its 16 KiB of search buffers stay off the stack of callers
    // that have no map.
    #[inline(never)]
    pub fn aim_lifted(
        &self,
        view: &SwarmView<'_>,
        clearance: f32,
        look_ahead: usize,
        lift: f32,
    ) -> Option<Aim> {
        let t = view.target;
        let goal = self.goal(&t)?;
        match &self.field {
            Some(f) if f.goal == goal => self.aim_with(view, &f.dist, clearance, look_ahead, lift),
            _ => {
                let mut dist = [u16::MAX; CELLS];
                self.grid.distances(goal, &mut dist);
                self.aim_with(view, &dist, clearance, look_ahead, lift)
            }
        }
    }

    /// [`Navigator::aim`] with the distances `dist` to the target's cell.
    fn aim_with(
        &self,
        view: &SwarmView<'_>,
        dist: &[u16; CELLS],
        clearance: f32,
        look_ahead: usize,
        lift: f32,
    ) -> Option<Aim> {
        let (map, grid) = (&self.map, &self.grid);
        let t = view.target;
        let at = |c: (usize, usize)| dist.get(c.1 * GRID + c.0).copied().unwrap_or(u16::MAX);
        // Step 2: the free swimmer nearest along the vessel.
        let mut best: Option<(u16, f32, usize, (usize, usize))> = None;
        let rows = view.x.iter().zip(view.y).zip(view.absorbed).enumerate();
        for (i, ((&x, &y), &absorbed)) in rows {
            if absorbed {
                continue;
            }
            let Some(cell) = cell_for(grid, map, x, y, &at) else {
                continue;
            };
            let d = at(cell);
            let e2 = (x - t.x) * (x - t.x) + (y - t.y) * (y - t.y);
            if best.is_none_or(|(bd, be, _, _)| d < bd || (d == bd && e2 < be)) {
                best = Some((d, e2, i, cell));
            }
        }
        let (_, _, k, mut cell) = best?;
        let (xk, yk) = (*view.x.get(k)?, *view.y.get(k)?);
        // Where the sight lines start: `k` itself unless lifted off the walls.
        let (xk, yk) = if lift > 0.0 {
            lifted(map, xk, yk, lift)
        } else {
            (xk, yk)
        };
        // Step 3: the target itself, or the farthest path cell in sight.
        if map.line_of_sight(xk, yk, t.x, t.y) {
            return Some(Aim {
                swimmer: k,
                x: t.x,
                y: t.y,
                steps_left: 0,
            });
        }
        let mut aim = grid.centre(cell.0, cell.1);
        let mut steps_left = at(cell);
        for walked in 0..look_ahead {
            let here = at(cell);
            if here == 0 {
                break;
            }
            let (cx, cy) = cell;
            let next = [
                (cx.wrapping_sub(1), cy),
                (cx + 1, cy),
                (cx, cy.wrapping_sub(1)),
                (cx, cy + 1),
            ];
            let Some(&step) = next
                .iter()
                .find(|&&c| c.0 < GRID && c.1 < GRID && at(c) < here)
            else {
                break;
            };
            cell = step;
            let (px, py) = grid.centre(cell.0, cell.1);
            // The first few cells are always taken (in plain sight): a swimmer
            // already close to a wall must still move on along the path.
            let near = walked < MIN_AHEAD && map.line_of_sight(xk, yk, px, py);
            if !(near || clear(map, clearance, xk, yk, px, py)) {
                break;
            }
            aim = (px, py);
            steps_left = at(cell);
        }
        Some(Aim {
            swimmer: k,
            x: aim.0,
            y: aim.1,
            steps_left,
        })
    }
}

/// The grid cell a swimmer at `(x, y)` plans from: its own if free, else the
/// free cell within 2 with the smallest distance that it sees.
fn cell_for(
    grid: &Grid,
    map: &Map,
    x: f32,
    y: f32,
    at: &impl Fn((usize, usize)) -> u16,
) -> Option<(usize, usize)> {
    let (cx, cy) = grid.cell_of(x, y)?;
    if grid.is_free(cx, cy) && at((cx, cy)) != u16::MAX {
        return Some((cx, cy));
    }
    let mut best: Option<(u16, (usize, usize))> = None;
    for ny in cy.saturating_sub(2)..=(cy + 2).min(GRID - 1) {
        for nx in cx.saturating_sub(2)..=(cx + 2).min(GRID - 1) {
            let d = at((nx, ny));
            if d == u16::MAX || best.is_some_and(|(b, _)| d >= b) {
                continue;
            }
            let (px, py) = grid.centre(nx, ny);
            if map.line_of_sight(x, y, px, py) {
                best = Some((d, (nx, ny)));
            }
        }
    }
    best.map(|(_, c)| c)
}

/// `(x, y)` moved straight away from the nearest wall (an obstacle or a side of
/// the map's bounds) to `lift` um from it when it is closer, then once more from
/// the nearest wall of the moved point (a corner has two); `(x, y)` itself when
/// the moved point is not clear of every wall or not in sight of `(x, y)`: where
/// [`Navigator::aim_lifted`] starts its sight lines from the steered swimmer.
pub fn lifted(map: &Map, x: f32, y: f32, lift: f32) -> (f32, f32) {
    let mut p = (x, y);
    for _ in 0..2 {
        let Some((d, (qx, qy))) = nearest_wall(map, p.0, p.1) else {
            break;
        };
        // Also false for NaN: a point on a wall (d = 0) has no way off it.
        if !(d < lift && d > 0.0) {
            break;
        }
        let k = lift / d;
        p = (qx + (p.0 - qx) * k, qy + (p.1 - qy) * k);
    }
    let free = map.blocked_by(p.0, p.1, CONTACT_MARGIN).is_none();
    if free && map.line_of_sight(x, y, p.0, p.1) {
        p
    } else {
        (x, y)
    }
}

/// The distance from `(x, y)` to the nearest obstacle or side of the map's
/// bounds, and the point of it nearest to `(x, y)`.
fn nearest_wall(map: &Map, x: f32, y: f32) -> Option<(f32, (f32, f32))> {
    let [x0, y0, x1, y1] = map.bounds;
    let sides = [
        (x - x0, (x0, y)),
        (x1 - x, (x1, y)),
        (y - y0, (x, y0)),
        (y1 - y, (x, y1)),
    ];
    let walls = map
        .obstacles
        .as_slice()
        .iter()
        .map(|o| (o.distance(x, y), o.closest(x, y)));
    walls
        .chain(sides)
        .fold(None, |best: Option<(f32, (f32, f32))>, w| match best {
            // Keep the nearest so far unless `w` is nearer (a NaN distance never is).
            Some(b) if w.0 >= b.0 || w.0.is_nan() => Some(b),
            _ => Some(w),
        })
}

/// True when the segment `a`-`b` keeps `c` um from every obstacle.
fn clear(map: &Map, c: f32, ax: f32, ay: f32, bx: f32, by: f32) -> bool {
    let line = Segment {
        x0: ax,
        y0: ay,
        x1: bx,
        y1: by,
    };
    map.line_of_sight(ax, ay, bx, by)
        && map.obstacles.as_slice().iter().all(|o| match *o {
            Obstacle::Circle(p) => Obstacle::Segment(line).distance(p.x, p.y) >= p.r + c,
            Obstacle::Segment(s) => {
                let wall = Obstacle::Segment(s);
                let me = Obstacle::Segment(line);
                wall.distance(ax, ay) >= c
                    && wall.distance(bx, by) >= c
                    && me.distance(s.x0, s.y0) >= c
                    && me.distance(s.x1, s.y1) >= c
            }
        })
}
