//! The hot loops in a target's SIMD lanes: every `unsafe` block of the core is in this module.
//!
//! Each form here computes exactly what its scalar reference computes (the same operations in
//! each lane, in integers), so outputs are the same bits on every target. The scalar forms stay
//! the reference: [`crate::selftest::lanes_agree`] runs both on random rows and compares them,
//! on the target itself (the firmware runs it under QEMU; CI checks its line).
//!
//! - AArch64 (the A53 boards): NEON, 16 path costs per register, for the SGM path update of
//!   8-bit paths ([`neon::step_blocks`]).
#![allow(unsafe_code)]

/// The target's lane form of the SGM path update for 8-bit paths (`aggregate::step_blocks`'s
/// contract), where it has one: NEON on AArch64, DSP words on ARMv7E-M; `None` elsewhere, or
/// when the lengths do not suit the form (the caller then takes the scalar form).
#[inline(always)]
pub(crate) fn step_u8(
    costs: &[u8],
    prev: [&[u8]; 4],
    prev_min: [u8; 4],
    penalties: (u8, [u8; 4]),
    out: &mut [&mut [u8]; 4],
    sum: &mut [u16],
) -> Option<[u8; 4]> {
    #[cfg(target_arch = "aarch64")]
    return neon::step_blocks(costs, prev, prev_min, penalties, out, sum);
    #[cfg(all(target_arch = "arm", target_abi = "eabihf", target_os = "none"))]
    return words::step(costs, prev, prev_min, penalties, out, sum);
    #[cfg(not(any(
        target_arch = "aarch64",
        all(target_arch = "arm", target_abi = "eabihf", target_os = "none")
    )))]
    {
        let _ = (costs, prev, prev_min, penalties, out, sum);
        None
    }
}

/// Whether one pixel's slices have the lengths a lane form of `lanes` disparities needs:
/// `costs` and `sum` `n` (a multiple of `lanes`), each `prev` `n + 2`, each `out` `n + 1`.
#[inline(always)]
fn fits(costs: &[u8], lanes: usize, prev: &[&[u8]; 4], out: &[&mut [u8]; 4], sum: &[u16]) -> bool {
    let n = costs.len();
    n.is_multiple_of(lanes)
        && sum.len() >= n
        && prev.iter().all(|p| p.len() >= n + 2)
        && out.iter().all(|o| o.len() > n)
}

/// AArch64 NEON (always present on AArch64: `core::arch::aarch64`).
#[cfg(target_arch = "aarch64")]
pub(crate) mod neon {
    use core::arch::aarch64::*;

    /// Disparities per NEON register of 8-bit path costs.
    const LANES: usize = 16;

    /// `aggregate::step_blocks` for 8-bit path costs: all four paths of one pixel, 16
    /// disparities a register. `costs` and `sum` are `n` long (a multiple of 16), each `prev`
    /// `n + 2` (sentinels at both ends), each `out` at least `n + 1` (written from index 1).
    /// Gives each path's new minimum, or `None` (nothing written) when a length is not so.
    pub(crate) fn step_blocks(
        costs: &[u8],
        prev: [&[u8]; 4],
        prev_min: [u8; 4],
        (p1, p2): (u8, [u8; 4]),
        out: &mut [&mut [u8]; 4],
        sum: &mut [u16],
    ) -> Option<[u8; 4]> {
        let n = costs.len();
        if !super::fits(costs, LANES, &prev, out, sum) {
            return None;
        }
        let jump = [0, 1, 2, 3].map(|k| prev_min[k].saturating_add(p2[k]));
        // SAFETY: NEON is part of every AArch64 target. Each load reads 16 bytes at `16 j`,
        // `16 j + 1` or `16 j + 2` of a `prev` (at most `n + 2` bytes, checked above) or at
        // `16 j` of `costs` (`n`); each store writes 16 bytes at `16 j + 1` of an `out`
        // (at most `n + 1`) and 16 `u16` at `16 j` of `sum` (`n`); `j < n / 16`. The slices
        // are borrowed for the whole call (`out` and `sum` mutably), so nothing aliases.
        unsafe {
            let p1v = vdupq_n_u8(p1);
            let base = prev_min.map(|b| vdupq_n_u8(b));
            let jumps = jump.map(|b| vdupq_n_u8(b));
            let mut m = [vdupq_n_u8(u8::MAX); 4];
            for j in 0..n / LANES {
                let at = j * LANES;
                let c = vld1q_u8(costs.as_ptr().add(at));
                let mut v = [vdupq_n_u8(0); 4];
                for k in 0..4 {
                    let p = prev[k].as_ptr().add(at);
                    let below = vqaddq_u8(vld1q_u8(p), p1v);
                    let same = vld1q_u8(p.add(1));
                    let above = vqaddq_u8(vld1q_u8(p.add(2)), p1v);
                    let best = vminq_u8(vminq_u8(same, jumps[k]), vminq_u8(below, above));
                    v[k] = vqaddq_u8(c, vsubq_u8(best, base[k]));
                    vst1q_u8(out[k].as_mut_ptr().add(at + 1), v[k]);
                    m[k] = vminq_u8(m[k], v[k]);
                }
                let lo = vaddw_u8(
                    vaddw_u8(
                        vaddl_u8(vget_low_u8(v[0]), vget_low_u8(v[1])),
                        vget_low_u8(v[2]),
                    ),
                    vget_low_u8(v[3]),
                );
                let hi = vaddw_high_u8(vaddw_high_u8(vaddl_high_u8(v[0], v[1]), v[2]), v[3]);
                vst1q_u16(sum.as_mut_ptr().add(at), lo);
                vst1q_u16(sum.as_mut_ptr().add(at + 8), hi);
            }
            Some(m.map(|m| vminvq_u8(m)))
        }
    }
}

/// Four 8-bit lanes in a `u32` (SWAR): the SGM path update four disparities a word. On
/// ARMv7E-M (Cortex-M4F/M7, the `eabihf` bare-metal targets) the lane operations are the DSP
/// extension's single instructions (`UQADD8`, `USUB8` with `SEL`); elsewhere the same
/// operations in plain integer arithmetic ([`words::portable`]), which the host tests check
/// against the scalar form.
pub(crate) mod words {
    /// The high bit of each lane.
    #[cfg(any(
        test,
        not(all(target_arch = "arm", target_abi = "eabihf", target_os = "none"))
    ))]
    const HIGH: u32 = 0x8080_8080;
    /// One byte in every lane.
    #[inline(always)]
    pub(crate) const fn splat(b: u8) -> u32 {
        u32::from_ne_bytes([b; 4])
    }

    /// The lane operations in plain integer arithmetic: every lane on its own, no carry or
    /// borrow crossing into the next.
    #[cfg(any(
        test,
        not(all(target_arch = "arm", target_abi = "eabihf", target_os = "none"))
    ))]
    pub(crate) mod portable {
        use super::HIGH;

        /// Lane-wise saturating add.
        #[inline(always)]
        pub(crate) fn qadd8(a: u32, b: u32) -> u32 {
            let low = (a & !HIGH) + (b & !HIGH);
            let sum = low ^ ((a ^ b) & HIGH);
            let carry = ((a & b) | ((a | b) & !sum)) & HIGH;
            sum | ((carry >> 7) * 0xff)
        }

        /// Lane-wise `a - b`, for lanes where `a >= b`.
        #[inline(always)]
        pub(crate) fn sub8(a: u32, b: u32) -> u32 {
            ((a | HIGH) - (b & !HIGH)) ^ ((a ^ !b) & HIGH)
        }

        /// Lane-wise unsigned minimum.
        #[inline(always)]
        pub(crate) fn min8(a: u32, b: u32) -> u32 {
            // Lanes whose low 7 bits of `a` are at least `b`'s keep their high bit here.
            let low_ge = (a | HIGH) - (b & !HIGH);
            let lt = ((!a & b) | (!(a ^ b) & !low_ge)) & HIGH;
            let pick_a = (lt >> 7) * 0xff;
            (a & pick_a) | (b & !pick_a)
        }
    }

    /// The lane operations as single DSP instructions.
    #[cfg(all(target_arch = "arm", target_abi = "eabihf", target_os = "none"))]
    pub(crate) mod dsp {
        /// Lane-wise saturating add: `UQADD8`.
        #[inline(always)]
        pub(crate) fn qadd8(a: u32, b: u32) -> u32 {
            let r: u32;
            // SAFETY: one register-only instruction of the ARMv7E-M DSP extension, which the
            // eabihf bare-metal Arm targets (Cortex-M4F, M7) have; no memory, no flags read.
            unsafe {
                core::arch::asm!("uqadd8 {r}, {a}, {b}", r = lateout(reg) r, a = in(reg) a,
                    b = in(reg) b, options(pure, nomem, nostack, preserves_flags));
            }
            r
        }

        /// Lane-wise `a - b` for lanes where `a >= b`: `USUB8` (its flags unused).
        #[inline(always)]
        pub(crate) fn sub8(a: u32, b: u32) -> u32 {
            let r: u32;
            // SAFETY: as `qadd8`; USUB8 writes the GE flags, which nothing here reads after.
            unsafe {
                core::arch::asm!("usub8 {r}, {a}, {b}", r = lateout(reg) r, a = in(reg) a,
                    b = in(reg) b, options(pure, nomem, nostack));
            }
            r
        }

        /// Lane-wise unsigned minimum: `USUB8` sets each lane's GE flag where `a >= b`, `SEL`
        /// then takes `b` there and `a` elsewhere.
        #[inline(always)]
        pub(crate) fn min8(a: u32, b: u32) -> u32 {
            let r: u32;
            // SAFETY: two register-only DSP instructions in one block, so nothing comes between
            // the flags USUB8 sets and the SEL that reads them; no memory touched.
            unsafe {
                core::arch::asm!("usub8 {r}, {a}, {b}", "sel {r}, {b}, {a}", r = out(reg) r,
                    a = in(reg) a, b = in(reg) b, options(pure, nomem, nostack));
            }
            r
        }
    }

    #[cfg(all(target_arch = "arm", target_abi = "eabihf", target_os = "none"))]
    use dsp::{min8, qadd8, sub8};
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf", target_os = "none")))]
    use portable::{min8, qadd8, sub8};

    /// Four bytes of `v` at `i`, little-endian (0 past its end, which the callers' length
    /// checks rule out).
    #[inline(always)]
    fn word(v: &[u8], i: usize) -> u32 {
        v.get(i..i + 4)
            .and_then(|w| w.try_into().ok())
            .map_or(0, u32::from_le_bytes)
    }

    #[inline(always)]
    fn put(v: &mut [u8], i: usize, w: u32) {
        if let Some(dst) = v.get_mut(i..i + 4) {
            dst.copy_from_slice(&w.to_le_bytes());
        }
    }

    /// `aggregate::step_blocks` for 8-bit path costs, four disparities a word: `costs` and
    /// `sum` `n` long (a multiple of 4), each `prev` `n + 2`, each `out` at least `n + 1`.
    /// Gives each path's new minimum, or `None` (nothing written) when a length is not so.
    pub(crate) fn step(
        costs: &[u8],
        prev: [&[u8]; 4],
        prev_min: [u8; 4],
        (p1, p2): (u8, [u8; 4]),
        out: &mut [&mut [u8]; 4],
        sum: &mut [u16],
    ) -> Option<[u8; 4]> {
        let n = costs.len();
        if !super::fits(costs, 4, &prev, out, sum) {
            return None;
        }
        let p1 = splat(p1);
        let base = prev_min.map(splat);
        let jump = [0, 1, 2, 3].map(|k| splat(prev_min[k].saturating_add(p2[k])));
        let mut m = [u32::MAX; 4];
        for (i, s) in (0..n).step_by(4).zip(sum.chunks_exact_mut(4)) {
            let c = word(costs, i);
            let (mut even, mut odd) = (0u32, 0u32);
            for k in 0..4 {
                let p = prev[k];
                let below = qadd8(word(p, i), p1);
                let above = qadd8(word(p, i + 2), p1);
                let best = min8(min8(word(p, i + 1), jump[k]), min8(below, above));
                let v = qadd8(c, sub8(best, base[k]));
                put(out[k], i + 1, v);
                m[k] = min8(m[k], v);
                // Lanes 0 and 2, and 1 and 3, summed in 16-bit halves (at most 4 x 255).
                even += v & 0x00ff_00ff;
                odd += (v >> 8) & 0x00ff_00ff;
            }
            s.copy_from_slice(&[
                even as u16,
                odd as u16,
                (even >> 16) as u16,
                (odd >> 16) as u16,
            ]);
        }
        Some(m.map(|w| w.to_le_bytes().into_iter().fold(u8::MAX, u8::min)))
    }
}
