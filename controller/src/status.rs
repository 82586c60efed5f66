//! What a controller call returns: the angle to apply and whether it is trustworthy.

/// The field angle returned with every status other than [`Status::Ok`] (rad).
///
/// It is a defined, finite angle so that a firmware that ignores the status still
/// drives the coils with a harmless constant field instead of NaN. A firmware that
/// checks the status should switch to its fallback (for instance
/// [`crate::Baseline`]) or switch the field off.
pub const SAFE_THETA_M: f32 = 0.0;

/// Outcome of one controller call. The numeric values are part of the C ABI
/// (`swarmnav.h`) and never change.
///
/// ```
/// use controller::Status;
/// assert!(Status::Ok.is_ok());
/// assert!(!Status::NonFiniteInput.is_ok());
/// assert_eq!(Status::NonFiniteInput as u8, 4);
/// assert_eq!(Status::from_code(4), Some(Status::NonFiniteInput));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Status {
    /// `theta_m` is the controller's answer.
    Ok = 0,
    /// `x`, `y`, `phi` and `absorbed` do not all have the same length.
    LengthMismatch = 1,
    /// The swarm has no swimmer.
    NoSwimmers = 2,
    /// The swarm's size is not the one the policy was trained for.
    SwarmSizeMismatch = 3,
    /// A position, an orientation or the target is NaN or infinite.
    NonFiniteInput = 4,
    /// The target radius is zero or negative.
    InvalidTarget = 5,
    /// The inputs were finite but their encoding overflowed (values near `f32::MAX`).
    NonFiniteObservation = 6,
    /// The network produced NaN or infinity (only possible with corrupt weights).
    NonFiniteOutput = 7,
    /// The policy's sizes are inconsistent (only from the C ABI or unchecked data).
    InvalidPolicy = 8,
    /// A required pointer was null (C ABI only).
    NullPointer = 9,
    /// More swimmers than [`sim::MAX_SWIMMERS`] (C ABI only: Rust callers pass slices).
    TooManySwimmers = 10,
}

impl Status {
    /// Every status, in code order.
    pub const ALL: [Status; 11] = [
        Status::Ok,
        Status::LengthMismatch,
        Status::NoSwimmers,
        Status::SwarmSizeMismatch,
        Status::NonFiniteInput,
        Status::InvalidTarget,
        Status::NonFiniteObservation,
        Status::NonFiniteOutput,
        Status::InvalidPolicy,
        Status::NullPointer,
        Status::TooManySwimmers,
    ];

    /// True for [`Status::Ok`].
    pub const fn is_ok(self) -> bool {
        matches!(self, Status::Ok)
    }

    /// The status with numeric code `code`, if there is one.
    pub const fn from_code(code: u8) -> Option<Status> {
        let mut i = 0;
        while i < Status::ALL.len() {
            if Status::ALL[i] as u8 == code {
                return Some(Status::ALL[i]);
            }
            i += 1;
        }
        None
    }

    /// A short description, for logs.
    ///
    /// ```
    /// assert_eq!(controller::Status::Ok.message(), "ok");
    /// ```
    pub const fn message(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::LengthMismatch => "x, y, phi and absorbed differ in length",
            Status::NoSwimmers => "the swarm has no swimmer",
            Status::SwarmSizeMismatch => "swarm size differs from the policy's",
            Status::NonFiniteInput => "an input is NaN or infinite",
            Status::InvalidTarget => "target radius is not positive",
            Status::NonFiniteObservation => "the observation overflowed",
            Status::NonFiniteOutput => "the network output is not finite",
            Status::InvalidPolicy => "the policy's sizes are inconsistent",
            Status::NullPointer => "a required pointer is null",
            Status::TooManySwimmers => "more swimmers than MAX_SWIMMERS",
        }
    }
}

impl core::fmt::Display for Status {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.message())
    }
}

/// The result of one controller call: the field angle and its status.
///
/// `theta_m` is always finite and in `(-pi, pi]`; when `status` is not
/// [`Status::Ok`] it is [`SAFE_THETA_M`].
///
/// ```
/// use controller::{Action, Status, SAFE_THETA_M};
/// let a = Action::failed(Status::NoSwimmers);
/// assert_eq!((a.theta_m, a.is_ok()), (SAFE_THETA_M, false));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[must_use]
pub struct Action {
    /// Field angle to apply (rad, in `(-pi, pi]`).
    pub theta_m: f32,
    /// Whether `theta_m` is the controller's answer or the safe default.
    pub status: Status,
}

impl Action {
    /// A successful answer.
    pub const fn ok(theta_m: f32) -> Action {
        Action {
            theta_m,
            status: Status::Ok,
        }
    }

    /// A failure: [`SAFE_THETA_M`] with `status`.
    pub const fn failed(status: Status) -> Action {
        Action {
            theta_m: SAFE_THETA_M,
            status,
        }
    }

    /// True when `status` is [`Status::Ok`].
    pub const fn is_ok(&self) -> bool {
        self.status.is_ok()
    }
}

impl From<Status> for Action {
    fn from(status: Status) -> Action {
        Action::failed(status)
    }
}
