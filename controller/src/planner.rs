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
//! Steps 1 to 3 are [`sim::nav::Navigator::aim`], which the `ego-path`
//! observation's frame also takes its waypoint from.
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

use sim::maps::Map;
use sim::nav::{Navigator, CLEARANCE, LOOK_AHEAD};
use sim::obs::SwarmView;
use sim::Params;

use crate::input::{check_swarm, half_open};
use crate::{Action, Baseline, Controller, Status};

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
    /// Room a waypoint's sight line keeps from every wall (um). Default
    /// [`CLEARANCE`] (6, the grid spacing of the swarm).
    pub clearance: f32,
    /// Path cells searched for the farthest waypoint in sight. Default
    /// [`LOOK_AHEAD`] (64).
    pub look_ahead: usize,
    nav: Navigator,
}

impl Planner {
    /// A planner for `map` (the grid is built once, here) with the sim's
    /// hydrodynamic constants.
    pub fn new(map: &Map, params: &Params) -> Planner {
        Planner {
            baseline: Baseline::from_params(params),
            clearance: CLEARANCE,
            look_ahead: LOOK_AHEAD,
            nav: Navigator::new(map),
        }
    }

    /// The map this planner was built for.
    pub fn map(&self) -> &Map {
        self.nav.map()
    }

    /// The navigator this planner plans on (its map and grid, built once).
    pub fn navigator(&self) -> &Navigator {
        &self.nav
    }

    /// `theta_m` for the swarm in `view` among the walls of `map` (`None`:
    /// [`Baseline`]). A map other than the planner's own is planned on a grid
    /// built for this call (slower, same rule).
    pub fn act_view_in(&self, view: &SwarmView<'_>, map: Option<&Map>) -> Action {
        let Some(map) = map else {
            return self.baseline.act_view(view);
        };
        let built;
        let nav = if map == self.nav.map() {
            &self.nav
        } else {
            built = Navigator::new(map);
            &built
        };
        self.act_nav(view, nav)
    }

    /// `theta_m` for the swarm in `view` planned with `nav` (the map and its
    /// grid, built once by the caller).
    pub fn act_nav(&self, view: &SwarmView<'_>, nav: &Navigator) -> Action {
        if let Err(status) = check_swarm(view) {
            return Action::failed(status);
        }
        match nav.aim(view, self.clearance, self.look_ahead) {
            Some(aim) => self.steer(view, aim.swimmer, aim.x, aim.y),
            None => self.baseline.act_view(view),
        }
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
        Planner::act_nav(self, view, &self.nav)
    }

    fn act_view_in(&self, view: &SwarmView<'_>, map: Option<&Map>) -> Action {
        Planner::act_view_in(self, view, map)
    }

    fn act_view_nav(
        &self,
        view: &SwarmView<'_>,
        map: Option<&Map>,
        nav: Option<&Navigator>,
    ) -> Action {
        match (map, nav) {
            (Some(m), Some(nav)) if nav.map() == m => self.act_nav(view, nav),
            _ => Planner::act_view_in(self, view, map),
        }
    }
}
