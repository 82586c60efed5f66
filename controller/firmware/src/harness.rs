//! What both firmware images need to report and measure under qemu: output through
//! semihosting with a tiny integer printer (no core::fmt, so no formatting machinery and
//! no panic path in the image), the exit call, and stack painting. The M4F image
//! (`controller/firmware`) and the integer images (`controller/firmware-int`, which
//! includes this file by path) share it. The parent module defines `PAINT_BYTES`, the
//! bytes painted below the stack pointer, to fit its board's RAM.

use cortex_m_semihosting::hio;

use super::PAINT_BYTES;

/// The word painted over unused stack.
const PAINT: u32 = 0x5AA5_C33C;
/// Gap left under the caller's frame before painting starts.
const GAP: usize = 64;

pub fn print(s: &str) {
    if let Ok(mut out) = hio::hstdout() {
        let _ = out.write_all(s.as_bytes());
    }
}

/// Decimal output of a `u32` (32-bit division only: the M0 has no 64-bit divide).
pub fn print_u32(mut v: u32) {
    let mut buf = [0u8; 10];
    let mut len = 0;
    for slot in buf.iter_mut().rev() {
        *slot = b'0' + (v % 10) as u8;
        v /= 10;
        len += 1;
        if v == 0 {
            break;
        }
    }
    let digits = buf.get(buf.len().saturating_sub(len)..).unwrap_or(&[]);
    if let Ok(s) = core::str::from_utf8(digits) {
        print(s);
    }
}

pub fn print_i32(v: i32) {
    if v < 0 {
        print("-");
    }
    print_u32(v.unsigned_abs());
}

/// `0x` and 16 hex digits.
pub fn print_hex(v: u64) {
    let mut buf = [0u8; 16];
    for (k, b) in buf.iter_mut().enumerate() {
        let nib = (v >> ((15 - k as u32) * 4)) as u8 & 0xf;
        *b = if nib < 10 {
            b'0' + nib
        } else {
            b'a' + nib - 10
        };
    }
    print("0x");
    if let Ok(s) = core::str::from_utf8(&buf) {
        print(s);
    }
}

/// Ends qemu with `code` (semihosting SYS_EXIT_EXTENDED).
pub fn exit(code: u32) -> ! {
    let block = [0x20026usize, code as usize];
    // SAFETY: semihosting call 0x20 with its two-word parameter block.
    unsafe {
        cortex_m_semihosting::syscall(0x20, &block);
    }
    loop {
        cortex_m::asm::nop();
    }
}

/// Fills the `PAINT_BYTES` below `sp - GAP` with `PAINT`; returns the lowest address.
#[inline(always)]
pub fn paint(sp: usize) -> usize {
    let bottom = sp - GAP - PAINT_BYTES;
    let mut p = bottom;
    while p < sp - GAP {
        // SAFETY: RAM below the live stack, unused until the measured call.
        unsafe { core::ptr::write_volatile(p as *mut u32, PAINT) };
        p += 4;
    }
    bottom
}

/// Bytes of stack below `sp` touched since `paint` returned `bottom`.
#[inline(always)]
pub fn used(sp: usize, bottom: usize) -> usize {
    let mut p = bottom;
    // SAFETY: reads the painted region.
    while p < sp - GAP && unsafe { core::ptr::read_volatile(p as *const u32) } == PAINT {
        p += 4;
    }
    sp - p
}
