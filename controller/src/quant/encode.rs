//! Integer observation encoders: the encodings of [`sim::obs`] computed on a
//! fixed-point swarm state, without float.
//!
//! These mirror `sim::obs::encode` value for value, in the same order (SPEC
//! section 2), with positions in Q8 um and angles in Q16 rad
//! ([`super::fixed`]). They are the deployment encoders of the integer
//! controller only: training and the float controller keep using `sim::obs`,
//! and `tests/quant.rs` checks these against it (within the fixed-point
//! quantum). Where the float encoder computes a mean and then a bearing from
//! it, the integer one uses `atan2(N y_t - sum y, N x_t - sum x)`, the same
//! angle without the division.
//!
//! Supported: `full`, `positions`, `full-bearing`, `relative`, `ego`. `mean`
//! and `mean-free` (circular means of `phi`) are not: [`encode`] returns
//! `None` for them and the quantiser refuses such policies.
//!
//! Cost for `N` swimmers: `full-bearing` one pass (two sums) and one CORDIC
//! `atan2` (30 iterations); `ego` one pass for the nearest free swimmer (two
//! 64-bit squares each), one CORDIC `atan2`, one CORDIC `sincos` and four
//! 32x32->64 multiplies per swimmer.

use sim::obs::Encoding;

use super::fixed::{atan2_q16, sincos_q30, wrap_q16, POS_LIMIT};

/// The target in fixed point: centre and radius in Q8 um.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FixedTarget {
    /// Centre x, Q8 um.
    pub x: i32,
    /// Centre y, Q8 um.
    pub y: i32,
    /// Radius, Q8 um (must be positive).
    pub r: i32,
}

/// A swarm state in fixed point, one entry per swimmer in each slice: what a
/// camera pipeline on an FPU-less MCU hands the integer controller.
#[derive(Debug, Clone, Copy)]
pub struct FixedView<'a> {
    /// Positions x, Q8 um (`round(x_um * 256)`).
    pub x: &'a [i32],
    /// Positions y, Q8 um.
    pub y: &'a [i32],
    /// Orientations, Q16 rad, any range (wrapped here).
    pub phi: &'a [i32],
    /// Absorbed flags.
    pub absorbed: &'a [bool],
    /// The target.
    pub target: FixedTarget,
}

/// Saturates a position to `[-POS_LIMIT, POS_LIMIT]`.
#[inline]
fn pos(v: i32) -> i32 {
    v.max(-POS_LIMIT).min(POS_LIMIT)
}

/// `(N t - sum v)` for x and y: the direction from the swarm's mean position
/// to the target centre, times `N` (no division; `|.| <= 2^30`).
fn to_target_times_n(view: &FixedView<'_>, t: FixedTarget) -> (i32, i32) {
    let (mut sx, mut sy, mut n) = (0i32, 0i32, 0i32);
    for (&x, &y) in view.x.iter().zip(view.y) {
        sx = sx.wrapping_add(pos(x));
        sy = sy.wrapping_add(pos(y));
        n += 1;
    }
    (
        n.wrapping_mul(t.x).wrapping_sub(sx),
        n.wrapping_mul(t.y).wrapping_sub(sy),
    )
}

/// Writes the encoding of `view` into `out[..encoding.len(n)]` and returns
/// `(length, turn)`: `turn` is the Q16 frame bearing `b` of `ego` (the angle
/// the action is read from, [`sim::obs::frame_bearing`]) and 0 for the other
/// encodings. `None` for an unsupported encoding, mismatched slices, no swimmer,
/// or an `out` too short. Positions are saturated to `POS_LIMIT`; the caller
/// checks the radius.
pub fn encode(encoding: Encoding, view: &FixedView<'_>, out: &mut [i32]) -> Option<(usize, i32)> {
    let n = view.x.len();
    if n == 0 || view.y.len() != n || view.phi.len() != n || view.absorbed.len() != n {
        return None;
    }
    let needed = encoding.len(n);
    let out = out.get_mut(..needed)?;
    let t = FixedTarget {
        x: pos(view.target.x),
        y: pos(view.target.y),
        r: pos(view.target.r),
    };
    let mut put = |values: &mut dyn Iterator<Item = i32>| {
        for (slot, v) in out.iter_mut().zip(values) {
            *slot = v;
        }
    };
    let xy = view
        .x
        .iter()
        .zip(view.y)
        .flat_map(|(&x, &y)| [pos(x), pos(y)]);
    let phi = view.phi.iter().map(|&p| wrap_q16(p));
    let target = [t.x, t.y, t.r];
    let mut turn = 0;
    match encoding {
        Encoding::Full => put(&mut xy.chain(phi).chain(target)),
        Encoding::Positions => put(&mut xy.chain(target)),
        Encoding::FullBearing => {
            let (dx, dy) = to_target_times_n(view, t);
            let bearing = atan2_q16(dy, dx).q16;
            put(&mut xy.chain(phi).chain(target).chain([bearing]));
        }
        Encoding::Relative => {
            let rows = view.x.iter().zip(view.y).zip(view.absorbed);
            let rel = rows.flat_map(|((&x, &y), &a)| [pos(x) - t.x, pos(y) - t.y, i32::from(a)]);
            put(&mut rel.chain([t.r]));
        }
        Encoding::Ego => {
            let b = frame_bearing(view, t);
            turn = b.q16;
            let (c, s) = sincos_q30(b);
            let (c, s) = (i64::from(c), i64::from(s));
            let rows = view.x.iter().zip(view.y).zip(view.absorbed);
            let ego = rows.flat_map(|((&x, &y), &a)| {
                let (dx, dy) = (i64::from(pos(x) - t.x), i64::from(pos(y) - t.y));
                // Q30 * Q8 -> Q8, rounded; |.| <= 2^24.5.
                let u = (c * dx + s * dy + (1 << 29)) >> 30;
                let w = (c * dy - s * dx + (1 << 29)) >> 30;
                [u as i32, w as i32, i32::from(a)]
            });
            put(&mut ego.chain([t.r]));
        }
        // No integer ray caster, sort or path search (yet): `ego-rays`,
        // `ego-sorted` and the `ego-path` frames run on the float controller.
        Encoding::Mean
        | Encoding::MeanFree
        | Encoding::EgoRays
        | Encoding::EgoSorted
        | Encoding::EgoPath
        | Encoding::EgoPathLift
        | Encoding::EgoPathSorted => return None,
    }
    Some((needed, turn))
}

/// The `ego` frame bearing: from the free swimmer nearest to the target centre
/// (first in index order among equals) to the centre; with every swimmer
/// absorbed, from the mean position. As [`sim::obs::frame_bearing`].
fn frame_bearing(view: &FixedView<'_>, t: FixedTarget) -> super::fixed::Bearing {
    let mut best: Option<(i64, i32, i32)> = None;
    let rows = view.x.iter().zip(view.y).zip(view.absorbed);
    for ((&x, &y), &absorbed) in rows {
        if absorbed {
            continue;
        }
        let (dx, dy) = (i64::from(t.x - pos(x)), i64::from(t.y - pos(y)));
        let d2 = dx * dx + dy * dy;
        if best.is_none_or(|(b, _, _)| d2 < b) {
            best = Some((d2, dx as i32, dy as i32));
        }
    }
    let (ex, ey) = match best {
        Some((_, ex, ey)) => (ex, ey),
        None => to_target_times_n(view, t),
    };
    atan2_q16(ey, ex)
}
