//! `libswarmnav.a`: the `controller` crate's C ABI (`controller/include/swarmnav.h`)
//! as a static library for firmware written in C.
//!
//! The panic handler below is required of every `no_std` final artifact. If the
//! controller has no panic path, LTO removes it along with everything it would
//! pull in; `controller/scripts/check-no-panic.sh` checks exactly that.
#![no_std]
#![deny(missing_docs)]

pub use controller::ffi::*;

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    loop {}
}

/// A deliberate panic path (feature `canary`), to prove that
/// `check-no-panic.sh` detects one: indexing out of a 2-element array.
#[cfg(feature = "canary")]
#[no_mangle]
pub extern "C" fn swarmnav_canary(i: usize) -> f32 {
    [1.0f32, 2.0][i]
}
