//! Physical constants and the target.

use crate::SimError;

/// The circular absorbing target, in micrometres.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Target {
    /// Centre x (um).
    pub x: f32,
    /// Centre y (um).
    pub y: f32,
    /// Radius (um), positive.
    pub r: f32,
}

impl Target {
    /// Checks that the centre is finite and the radius positive and finite.
    ///
    /// ```
    /// use sim::{SimError, Target};
    /// assert!(Target { x: 0.0, y: 0.0, r: 5.0 }.validate().is_ok());
    /// assert_eq!(Target { x: 0.0, y: 0.0, r: -1.0 }.validate(), Err(SimError::BadRadius(-1.0)));
    /// ```
    pub fn validate(&self) -> Result<(), SimError> {
        if !(self.x.is_finite() && self.y.is_finite()) {
            return Err(SimError::NonFiniteTarget {
                x: self.x,
                y: self.y,
            });
        }
        if !(self.r.is_finite() && self.r > 0.0) {
            return Err(SimError::BadRadius(self.r));
        }
        Ok(())
    }

    /// True when `(x, y)` lies in the closed disc: `(x-x_t)^2 + (y-y_t)^2 <= r_t^2`.
    #[inline]
    pub fn contains(&self, x: f32, y: f32) -> bool {
        let dx = x - self.x;
        let dy = y - self.y;
        dx * dx + dy * dy <= self.r * self.r
    }
}

/// Physical constants of the swimmer model; [`Default`] gives the paper's values.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default))]
pub struct Params {
    /// Grid spacing of the swimmers at reset (um). Default 6.
    pub spacing: f32,
    /// Swimming speed `v` (um/s). Default 10.
    pub speed: f32,
    /// Time step `dt` (s). Default 0.1.
    pub dt: f32,
    /// Hydrodynamic coefficient `c` in `rho_i = min(cap, sum c / r_ij^2)` (um^2). Default 2.
    pub hyd_coeff: f32,
    /// Cap of the hydrodynamic weight `rho_i`. Default 1.
    pub rho_cap: f32,
    /// The episode terminates when the swarm's mean is farther than this from the
    /// target centre (um). Default 200.
    pub max_distance: f32,
    /// The episode is truncated after this many steps. Default 500.
    pub max_steps: u32,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            spacing: 6.0,
            speed: 10.0,
            dt: 0.1,
            hyd_coeff: 2.0,
            rho_cap: 1.0,
            max_distance: 200.0,
            max_steps: 500,
        }
    }
}

impl Params {
    /// Checks every constant: all finite, `spacing`, `dt`, `max_distance` positive,
    /// `speed` and `hyd_coeff` non-negative, `rho_cap` in `[0, 1]`, `max_steps >= 1`,
    /// and the step length `speed * dt` finite.
    ///
    /// ```
    /// let mut p = sim::Params::default();
    /// assert!(p.validate().is_ok());
    /// p.dt = f32::NAN;
    /// assert!(p.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |name, value, why| Err(SimError::BadParameter { name, value, why });
        let checks: [(&'static str, f32, bool, &'static str); 6] = [
            (
                "spacing",
                self.spacing,
                self.spacing > 0.0,
                "must be positive",
            ),
            (
                "speed",
                self.speed,
                self.speed >= 0.0,
                "must be non-negative",
            ),
            ("dt", self.dt, self.dt > 0.0, "must be positive"),
            (
                "hyd_coeff",
                self.hyd_coeff,
                self.hyd_coeff >= 0.0,
                "must be non-negative",
            ),
            (
                "rho_cap",
                self.rho_cap,
                (0.0..=1.0).contains(&self.rho_cap),
                "must lie in [0, 1]",
            ),
            (
                "max_distance",
                self.max_distance,
                self.max_distance > 0.0,
                "must be positive",
            ),
        ];
        for (name, value, ok, why) in checks {
            if !value.is_finite() {
                return bad(name, value, "must be finite");
            }
            if !ok {
                return bad(name, value, why);
            }
        }
        // Each is finite, but the step length they make can still overflow.
        if !(self.speed * self.dt).is_finite() {
            return bad("dt", self.dt, "speed * dt must be finite");
        }
        if self.max_steps == 0 {
            return bad("max_steps", 0.0, "must be at least 1");
        }
        Ok(())
    }
}
