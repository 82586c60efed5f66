//! How the two weight matrices are stored: `f32` (exact, the default) or
//! [`Bf16`] (half the flash, for the largest policies).
//!
//! A `bfloat16` is the top 16 bits of an `f32`, so widening it back is exact
//! and costs one shift. A policy stored as `Bf16` is therefore a *different*
//! policy from the trained one (its weights rounded to 8 significant bits), but
//! one that host and firmware evaluate with identical bits: the trainer rounds
//! with [`Bf16::round`], records the reference rollout and the evaluation with
//! that rounded policy, and exports it. Only `w1` and `w2` (over 95 % of the
//! parameters) are stored this way; biases, the output layer and the
//! normalisation stay `f32`.

/// Element type of the weight matrices `w1` and `w2`: `f32` or [`Bf16`].
/// Sealed: the forward pass is written and tested for these two only.
pub trait Weight: Copy + core::fmt::Debug + sealed::Sealed + 'static {
    /// The Rust type as an exported file spells it.
    const RUST_TYPE: &'static str;
    /// The registry macro of `policies/mod.rs` for policies of this storage.
    const REGISTRY_MACRO: &'static str;
    /// The value as `f32` (exact).
    fn to_f32(self) -> f32;
    /// Writes the value as a Rust expression of type `Self` that has its bits.
    fn write_literal(self, out: &mut dyn core::fmt::Write) -> core::fmt::Result;
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for super::Bf16 {}
}

impl Weight for f32 {
    const RUST_TYPE: &'static str = "f32";
    const REGISTRY_MACRO: &'static str = "exported";

    #[inline]
    fn to_f32(self) -> f32 {
        self
    }

    fn write_literal(self, out: &mut dyn core::fmt::Write) -> core::fmt::Result {
        // Debug is the shortest form that parses back to the same bits.
        write!(out, "{self:?}")
    }
}

/// A `bfloat16`: the upper 16 bits of an `f32` (sign, 8-bit exponent, 7-bit
/// mantissa). See the [module docs](self).
///
/// ```
/// use controller::Bf16;
/// assert_eq!(Bf16::round(1.0).to_f32(), 1.0);
/// assert_eq!(Bf16::round(1.0 + 1.0 / 256.0).to_f32(), 1.0); // ties to even
/// assert_eq!(Bf16::round(1.0 + 3.0 / 512.0).to_f32(), 1.0 + 1.0 / 128.0);
/// assert!(Bf16::is_exact(0.5) && !Bf16::is_exact(0.1));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(transparent)]
pub struct Bf16(pub u16);

impl Bf16 {
    /// The value as `f32` (exact).
    #[inline]
    pub const fn to_f32(self) -> f32 {
        f32::from_bits((self.0 as u32) << 16)
    }

    /// The nearest `Bf16` to `x`, ties to even; NaN stays NaN, and a finite
    /// value beyond the largest `Bf16` rounds to infinity (which
    /// [`crate::PolicyRef::new`] then rejects).
    pub const fn round(x: f32) -> Bf16 {
        let bits = x.to_bits();
        if x.is_nan() {
            return Bf16(((bits >> 16) as u16) | 0x0040);
        }
        let lsb = (bits >> 16) & 1;
        let rounded = bits.wrapping_add(0x7fff + lsb);
        Bf16((rounded >> 16) as u16)
    }

    /// Whether `x` is a `Bf16` value exactly (its low 16 bits are zero).
    pub const fn is_exact(x: f32) -> bool {
        x.to_bits() & 0xffff == 0
    }
}

impl Weight for Bf16 {
    const RUST_TYPE: &'static str = "controller::Bf16";
    const REGISTRY_MACRO: &'static str = "exported_bf16";

    #[inline]
    fn to_f32(self) -> f32 {
        Bf16::to_f32(self)
    }

    fn write_literal(self, out: &mut dyn core::fmt::Write) -> core::fmt::Result {
        write!(out, "controller::Bf16(0x{:04x})", self.0)
    }
}
