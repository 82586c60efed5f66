//! The classical controller for maps with walls: plan a path on the map's
//! grid, then steer by the baseline's rule toward the farthest waypoint in
//! sight (issue 12).
//!
//! # Why
//!
//! In open space [`Baseline`] (steer the free swimmer nearest the target
//! straight at it) is as good as a learned policy. Among walls, "straight at
//! the target" drives that swimmer, and the swarm behind it, into the wall
//! between: swimmers slide along it ([`sim::obstacles`]) and pile up in the
//! inner corner. The planner keeps the baseline's rule and changes only where
//! it aims.
//!
//! # The rule, every call
//!
//! 1. Breadth-first distances from the target's cell over the map's occupancy
//!    grid ([`sim::maps::Grid`]: 64 x 64 cells, a cell blocked when an obstacle
//!    comes within half its diagonal), 4-connected: `D(c)` cell steps to the
//!    target, the same navigation function for every swimmer.
//! 2. Each free swimmer's path distance is `D` of its cell; a swimmer against a
//!    wall sits in a blocked cell, and takes the best free cell within 2 cells
//!    that it sees without crossing a wall. The swimmer `k` with the smallest
//!    distance (then the smallest straight distance to the target centre, then
//!    the lowest index) is steered: the baseline's "nearest free swimmer",
//!    measured along the vessel.
//! 3. The waypoint: the target centre if `k` sees it; otherwise walk `k`'s path
//!    down `D` (neighbours in the order left, right, down, up) for at most
//!    [`Planner::look_ahead`] cells and aim at the last cell centre `k` still
//!    sees with [`Planner::clearance`] to spare from every wall (the
//!    line-of-sight shortcut: no zig-zag along the grid's staircase, no corner
//!    cut so close that the swarm behind grazes it).
//! 4. `theta_m = atan2(w_y - y_k, w_x - x_k) + rho_k pi/2`, so that swimmer `k`
//!    heads straight at the waypoint `w` ([`Baseline`]'s formula).
//!
//! Without a map (or when no free swimmer has a path: the swarm is outside the
//! planned map) this is [`Baseline`] exactly.
//!
//! # Cost
//!
//! Per call: one breadth-first search over at most 4096 cells (four neighbour
//! tests each), `N` cell look-ups (up to 25 line-of-sight tests for a swimmer
//! against a wall), and up to `look_ahead` line-of-sight tests of `K + 0`
//! obstacles each; the baseline's `5N` multiply-adds and one `atan2f`. Stack
//! about 17 KiB (the distances and the search queue, `u16` per cell); the
//! [`Planner`] itself holds its map and grid (about 1.2 KiB). On the
//! development host a call takes 30-80 us (more on `env-4-posts` and
//! `env-4-maze`: more obstacles per sight line, longer paths), against about
//! 0.1 us for [`Baseline`]. No allocation, no panic.
//!
//! # Against the plain baseline
//!
//! `cargo run --release -p controller --example maps_baseline 100`, 16
//! swimmers, 100 episodes per map (seeds 10 000 to 10 099); all in = every
//! swimmer delivered before the limit; mean steps over all episodes:
//!
//! | map | limit | baseline all in | baseline mean absorbed, steps | planner all in | planner mean absorbed, steps |
//! | --- | --- | --- | --- | --- | --- |
//! | `env-4-bend` | 1200 | 100/100 | 16.00, 514.8 | 100/100 | 16.00, 436.9 |
//! | `env-4-fork` | 1000 | 12/100 | 9.07, 927.4 | 93/100 | 15.62, 766.2 |
//! | `env-4-posts` | 1000 | 97/100 | 15.80, 543.8 | 100/100 | 16.00, 530.5 |
//! | `env-4-maze` | 3000 | 0/100 | 0.00, 3000 | 99/100 | 15.99, 1928.9 |
//!
//! With frictionless sliding, walls that merely stand in the way (the bend's
//! inner corner, the posts) cost the baseline time, not swimmers: the swarm
//! slides round them. Where the straight line leads into a dead end (the
//! fork's divider and wrong branch, the maze's baffles) the baseline fails and
//! the planner does not.

use core::f32::consts::FRAC_PI_2;

use sim::maps::{Grid, Map, CELLS, GRID};
use sim::obs::SwarmView;
use sim::obstacles::{Obstacle, Segment};
use sim::Params;

use crate::input::{check_swarm, half_open};
use crate::{Action, Baseline, Controller, Status};

/// Path cells always aimed past, if in plain sight, before the clearance rule
/// applies (about 10 um on the built-in maps).
const MIN_AHEAD: usize = 4;

/// The planning baseline (see the [module docs](self)).
///
/// ```
/// use controller::{rollout, Planner};
/// use controller::sim::{EnvConfig, Preset, SwarmEnv};
/// let cfg = EnvConfig::preset(Preset::Env4Bend, 9);
/// let planner = Planner::new(cfg.map.as_ref().unwrap(), &cfg.params);
/// let mut env = SwarmEnv::new(cfg).unwrap();
/// let r = rollout(&planner, &mut env, 1, &mut []).unwrap();
/// assert!(r.absorbed > 0);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Planner {
    /// The steering rule and its hydrodynamic constants.
    pub baseline: Baseline,
    /// Room a waypoint's sight line keeps from every wall (um). Default 6, the
    /// grid spacing of the swarm.
    pub clearance: f32,
    /// Path cells searched for the farthest waypoint in sight. Default 64.
    pub look_ahead: usize,
    map: Map,
    grid: Grid,
}

impl Planner {
    /// A planner for `map` (the grid is built once, here) with the sim's
    /// hydrodynamic constants.
    pub fn new(map: &Map, params: &Params) -> Planner {
        Planner {
            baseline: Baseline::from_params(params),
            clearance: 6.0,
            look_ahead: 64,
            map: *map,
            grid: Grid::new(map),
        }
    }

    /// The map this planner was built for.
    pub fn map(&self) -> &Map {
        &self.map
    }

    /// `theta_m` for the swarm in `view` among the walls of `map` (`None`:
    /// [`Baseline`]). A map other than the planner's own is planned on a grid
    /// built for this call (slower, same rule).
    pub fn act_view_in(&self, view: &SwarmView<'_>, map: Option<&Map>) -> Action {
        let Some(map) = map else {
            return self.baseline.act_view(view);
        };
        if let Err(status) = check_swarm(view) {
            return Action::failed(status);
        }
        let built;
        let grid = if *map == self.map {
            &self.grid
        } else {
            built = Grid::new(map);
            &built
        };
        match self.aim(view, map, grid) {
            Some((k, wx, wy)) => self.steer(view, k, wx, wy),
            None => self.baseline.act_view(view),
        }
    }

    /// The swimmer to steer and its waypoint, or `None` for the baseline.
    fn aim(&self, view: &SwarmView<'_>, map: &Map, grid: &Grid) -> Option<(usize, f32, f32)> {
        let t = view.target;
        let mut dist = [u16::MAX; CELLS];
        let goal = grid
            .cell_of(t.x, t.y)
            .and_then(|(x, y)| grid.nearest_free(x, y, 2))?;
        grid.distances(goal, &mut dist);
        let at = |c: (usize, usize)| dist.get(c.1 * GRID + c.0).copied().unwrap_or(u16::MAX);
        // Step 2: the free swimmer nearest along the vessel.
        let mut best: Option<(u16, f32, usize, (usize, usize))> = None;
        let rows = view.x.iter().zip(view.y).zip(view.absorbed).enumerate();
        for (i, ((&x, &y), &absorbed)) in rows {
            if absorbed {
                continue;
            }
            let Some(cell) = self.cell_for(grid, map, x, y, &at) else {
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
        // Step 3: the target itself, or the farthest path cell in sight.
        if map.line_of_sight(xk, yk, t.x, t.y) {
            return Some((k, t.x, t.y));
        }
        let mut aim = grid.centre(cell.0, cell.1);
        for walked in 0..self.look_ahead {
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
            if !(near || self.clear(map, xk, yk, px, py)) {
                break;
            }
            aim = (px, py);
        }
        Some((k, aim.0, aim.1))
    }

    /// The grid cell a swimmer at `(x, y)` plans from: its own if free, else the
    /// free cell within 2 with the smallest distance that it sees.
    fn cell_for(
        &self,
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

    /// True when the segment `a`-`b` keeps [`Planner::clearance`] from every
    /// obstacle.
    fn clear(&self, map: &Map, ax: f32, ay: f32, bx: f32, by: f32) -> bool {
        let line = Segment {
            x0: ax,
            y0: ay,
            x1: bx,
            y1: by,
        };
        let c = self.clearance;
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

    /// Step 4: the field angle that heads swimmer `k` straight at `(wx, wy)`.
    fn steer(&self, view: &SwarmView<'_>, k: usize, wx: f32, wy: f32) -> Action {
        let (Some(&xk), Some(&yk)) = (view.x.get(k), view.y.get(k)) else {
            return Action::failed(Status::LengthMismatch);
        };
        let b = &self.baseline;
        let rho = sim::rho_i(view.x, view.y, k, b.hyd_coeff, b.rho_cap);
        let theta_m = sim::angle::wrap(libm::atan2f(wy - yk, wx - xk) + rho * FRAC_PI_2);
        if !theta_m.is_finite() {
            return Action::failed(Status::NonFiniteObservation);
        }
        Action::ok(half_open(theta_m))
    }
}

impl Controller for Planner {
    /// On the planner's own map.
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        Planner::act_view_in(self, view, Some(&self.map))
    }

    fn act_view_in(&self, view: &SwarmView<'_>, map: Option<&Map>) -> Action {
        Planner::act_view_in(self, view, map)
    }
}
