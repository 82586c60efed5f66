//! The C ABI (feature `ffi`): the only module of this crate with `unsafe` code.
//!
//! Declared in `controller/include/swarmnav.h`. Every function takes raw pointers
//! and lengths, returns a status code ([`Status`] as `uint8_t`) and writes
//! `theta_m` through an out-pointer: the answer when the status is 0, otherwise
//! [`crate::SAFE_THETA_M`]. Nothing here panics: null pointers, zero or too many
//! swimmers and inconsistent sizes are statuses.
//!
//! What the caller must guarantee (what C cannot check): every non-null pointer
//! points to as many readable, `float`-aligned values as the header says
//! (`n` per swarm array; for a `swarmnav_policy` the lengths implied by its
//! `encoding`, `swimmers` and `hidden`), valid for the duration of the call.

use sim::obs::{Encoding, SwarmView};
use sim::{Target, MAX_SWIMMERS};

use crate::{policies, Action, Baseline, PolicyParts, PolicyRef, Status, MAX_HIDDEN};

/// A swarm state as C passes it (`swarmnav_state` in the header).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct SwarmnavState {
    /// `n` positions x (um).
    pub x: *const f32,
    /// `n` positions y (um).
    pub y: *const f32,
    /// `n` orientations (rad).
    pub phi: *const f32,
    /// `n` flags, nonzero = absorbed.
    pub absorbed: *const u8,
    /// Number of swimmers.
    pub n: usize,
    /// Target centre x (um).
    pub target_x: f32,
    /// Target centre y (um).
    pub target_y: f32,
    /// Target radius (um).
    pub target_r: f32,
}

/// A policy's arrays as C passes them (`swarmnav_policy` in the header), in the
/// layout of [`crate::policy`].
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct SwarmnavPolicy {
    /// Index into `sim::obs::Encoding::ALL`: 0 full, 1 positions, 2 mean,
    /// 3 mean-free, 4 full-bearing, 5 relative, 6 ego, 7 ego-rays, 8 ego-sorted,
    /// 9 ego-path, 10 ego-path-lift, 11 ego-path-sorted (the three without a map
    /// here: the `ego-rays` frame in open space).
    pub encoding: u32,
    /// Swarm size trained for.
    pub swimmers: u32,
    /// Hidden width `H`.
    pub hidden: u32,
    /// `[OBS][H]`: `w1[j * H + i]` from input `j` to hidden unit `i`.
    pub w1: *const f32,
    /// `[H]`.
    pub b1: *const f32,
    /// `[H][H]`.
    pub w2: *const f32,
    /// `[H]`.
    pub b2: *const f32,
    /// `[H]`.
    pub w3: *const f32,
    /// Output bias.
    pub b3: f32,
    /// `[OBS]`.
    pub obs_mean: *const f32,
    /// `[OBS]`.
    pub obs_var: *const f32,
}

/// Borrows `len` values at `ptr`; `None` for null or misaligned pointers.
///
/// # Safety
/// A non-null, aligned `ptr` must point to `len` readable values.
unsafe fn slice<'a, T>(ptr: *const T, len: usize) -> Option<&'a [T]> {
    if ptr.is_null() || !ptr.is_aligned() {
        return None;
    }
    // SAFETY: non-null and aligned checked above; length and validity are the
    // caller's contract (module docs).
    Some(unsafe { core::slice::from_raw_parts(ptr, len) })
}

/// Runs `f` on the swarm in `state` and stores the answer in `theta_m`.
///
/// # Safety
/// See the module docs.
unsafe fn with_state(
    state: *const SwarmnavState,
    theta_m: *mut f32,
    f: impl FnOnce(&SwarmView<'_>) -> Action,
) -> u8 {
    if theta_m.is_null() || !theta_m.is_aligned() {
        return Status::NullPointer as u8;
    }
    // SAFETY: non-null and aligned; the caller owns a writable float there.
    let out = unsafe { &mut *theta_m };
    let action = 'act: {
        if state.is_null() || !state.is_aligned() {
            break 'act Action::failed(Status::NullPointer);
        }
        // SAFETY: non-null and aligned; the caller's contract covers the rest.
        let s = unsafe { *state };
        if s.n == 0 {
            break 'act Action::failed(Status::NoSwimmers);
        }
        if s.n > MAX_SWIMMERS {
            break 'act Action::failed(Status::TooManySwimmers);
        }
        // SAFETY: the caller guarantees `n` values behind each pointer.
        let arrays = unsafe {
            (
                slice(s.x, s.n),
                slice(s.y, s.n),
                slice(s.phi, s.n),
                slice(s.absorbed, s.n),
            )
        };
        let (Some(x), Some(y), Some(phi), Some(flags)) = arrays else {
            break 'act Action::failed(Status::NullPointer);
        };
        let mut absorbed = [false; MAX_SWIMMERS];
        for (a, &flag) in absorbed.iter_mut().zip(flags) {
            *a = flag != 0;
        }
        let Some(absorbed) = absorbed.get(..s.n) else {
            break 'act Action::failed(Status::TooManySwimmers);
        };
        let target = Target {
            x: s.target_x,
            y: s.target_y,
            r: s.target_r,
        };
        f(&SwarmView {
            x,
            y,
            phi,
            absorbed,
            target,
        })
    };
    *out = action.theta_m;
    action.status as u8
}

/// The policy described by `p`, sizes checked (values are not scanned).
///
/// # Safety
/// See the module docs.
unsafe fn policy_ref<'a>(p: *const SwarmnavPolicy) -> Result<PolicyRef<'a>, Status> {
    if p.is_null() || !p.is_aligned() {
        return Err(Status::NullPointer);
    }
    // SAFETY: non-null and aligned.
    let p = unsafe { *p };
    let encoding = *Encoding::ALL
        .get(p.encoding as usize)
        .ok_or(Status::InvalidPolicy)?;
    let (n, h) = (p.swimmers as usize, p.hidden as usize);
    if n == 0 || n > MAX_SWIMMERS || h == 0 || h > MAX_HIDDEN {
        return Err(Status::InvalidPolicy);
    }
    let obs = encoding.len(n);
    // SAFETY: the caller guarantees the lengths implied by encoding, swimmers
    // and hidden (all bounded above, so the products cannot overflow).
    let arrays = unsafe {
        (
            slice(p.w1, h * obs),
            slice(p.b1, h),
            slice(p.w2, h * h),
            slice(p.b2, h),
            slice(p.w3, h),
            slice(p.obs_mean, obs),
            slice(p.obs_var, obs),
        )
    };
    let (Some(w1), Some(b1), Some(w2), Some(b2), Some(w3), Some(obs_mean), Some(obs_var)) = arrays
    else {
        return Err(Status::NullPointer);
    };
    let parts = PolicyParts {
        encoding,
        swimmers: n,
        hidden: h,
        w1,
        b1,
        w2,
        b2,
        w3,
        b3: p.b3,
        obs_mean,
        obs_var,
    };
    PolicyRef::new_sizes_only(parts).map_err(|_| Status::InvalidPolicy)
}

/// `swarmnav_baseline`: the classical controller ([`Baseline::default`]).
///
/// # Safety
/// See the module docs.
#[no_mangle]
pub unsafe extern "C" fn swarmnav_baseline(state: *const SwarmnavState, theta_m: *mut f32) -> u8 {
    // SAFETY: forwarded contract.
    unsafe { with_state(state, theta_m, |v| Baseline::default().act_view(v)) }
}

/// `swarmnav_policy_check`: the full one-off check of [`PolicyRef::new`]
/// (finite weights, non-negative variances). 0 when usable.
///
/// # Safety
/// See the module docs.
#[no_mangle]
pub unsafe extern "C" fn swarmnav_policy_check(policy: *const SwarmnavPolicy) -> u8 {
    // SAFETY: forwarded contract.
    match unsafe { policy_ref(policy) } {
        Ok(p) => match PolicyRef::new(*p.parts()) {
            Ok(_) => Status::Ok as u8,
            Err(_) => Status::InvalidPolicy as u8,
        },
        Err(s) => s as u8,
    }
}

/// `swarmnav_policy_act`: the learned policy `policy` on `state`.
///
/// # Safety
/// See the module docs.
#[no_mangle]
pub unsafe extern "C" fn swarmnav_policy_act(
    policy: *const SwarmnavPolicy,
    state: *const SwarmnavState,
    theta_m: *mut f32,
) -> u8 {
    // SAFETY: forwarded contract.
    let p = unsafe { policy_ref(policy) };
    // SAFETY: forwarded contract.
    unsafe {
        with_state(state, theta_m, |v| match p {
            Ok(p) => p.act_view(v),
            Err(s) => Action::failed(s),
        })
    }
}

/// `swarmnav_exported_count`: how many policies are compiled in.
#[no_mangle]
pub extern "C" fn swarmnav_exported_count() -> usize {
    policies::ALL.len()
}

/// `swarmnav_exported_act`: compiled-in policy number `index` (see
/// [`crate::policies::ALL`]) on `state`; an index out of range is
/// [`Status::InvalidPolicy`].
///
/// # Safety
/// See the module docs.
#[no_mangle]
pub unsafe extern "C" fn swarmnav_exported_act(
    index: usize,
    state: *const SwarmnavState,
    theta_m: *mut f32,
) -> u8 {
    // SAFETY: forwarded contract.
    unsafe {
        with_state(state, theta_m, |v| match policies::ALL.get(index) {
            Some(p) => p.policy.act_view(v),
            None => Action::failed(Status::InvalidPolicy),
        })
    }
}
