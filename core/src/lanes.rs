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
/// contract: without `sum`, a warm row's, only the paths from the row above), where it has one:
/// NEON on AArch64, DSP words on ARMv7E-M; `None` elsewhere, or when the lengths do not suit
/// the form (the caller then takes the scalar form).
#[inline(always)]
pub(crate) fn step_u8(
    costs: &[u8],
    prev: [&[u8]; 4],
    prev_min: [u8; 4],
    penalties: (u8, [u8; 4]),
    out: &mut [&mut [u8]; 4],
    sum: Option<&mut [u16]>,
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

/// Whether the target takes the word forms of the census transform and costs and of the
/// selection's passes over 16-bit sums (two disparities a word): the DSP words of ARMv7E-M. Elsewhere the callers
/// keep their block or scalar forms (which vectorise on x86-64 and AArch64).
pub(crate) const WORDS: bool = cfg!(all(
    target_arch = "arm",
    target_abi = "eabihf",
    target_os = "none",
    target_endian = "little"
));

/// `disparity::update_right`'s contract in the target's lanes: fold one left pixel's costs
/// `s` into the right view's best `(cost, disp)` (strictly lower replaces; the smallest
/// disparity wins ties) and give the least of `s`. `None` where the target has no such form or
/// the lengths differ or are odd.
#[inline(always)]
pub(crate) fn update_right(s: &[u16], cost: &mut [u16], disp: &mut [u16]) -> Option<u16> {
    if WORDS {
        words::update_right(s, cost, disp)
    } else {
        None
    }
}

/// `disparity::scan_blocks`'s contract in the target's lanes: in one pass over `s`, the first
/// index holding `cost`, and the first and last index of the costs at or below `limit`
/// (`u16::MAX` as the first, and 0 as the last, when there are none). `None` where the target
/// has no such form or `s`'s length is odd.
#[inline(always)]
pub(crate) fn scan(s: &[u16], cost: u16, limit: u16) -> Option<(usize, usize, usize)> {
    if WORDS {
        words::scan(s, cost, limit)
    } else {
        None
    }
}

/// `disparity::scan_pixel`'s pass (unmasked) in the target's lanes, four lanes in two words:
/// fold one left pixel's costs `s` into the right view's best `(cost, disp)` as
/// [`update_right`] does, and give each lane's least, the least of its other entries and the
/// first index of its least (lane `i` holds the indices `i, i + 4, ..`), for
/// `disparity::pick_lanes`. `None` where the target has no such form or the lengths differ or
/// are not a multiple of 4 (nothing is written then).
#[inline(always)]
pub(crate) fn select_pass(s: &[u16], cost: &mut [u16], disp: &mut [u16]) -> Option<[[u16; 4]; 3]> {
    if WORDS {
        words::select_pass(s, cost, disp)
    } else {
        None
    }
}

/// The census costs of one left pixel in the target's lanes, four disparities a word:
/// `out[j] = popcount(l ^ right[j]) + min(|lp - rp[j]| >> shift, cap)` for the first
/// `m = min(lengths) / 4 * 4` entries (the caller's costs fit a byte: at most 32 bits plus
/// `cap`, which `AbsDiff::max_cost` checks). Returns `m`, or 0 where the target has no such
/// form (its caller's scalar or block form does them all).
#[inline(always)]
pub(crate) fn census_costs(
    l: u32,
    right: &[u32],
    (lp, rp): (u8, &[u8]),
    (shift, cap): (u8, u8),
    out: &mut [u8],
) -> usize {
    if WORDS {
        words::census_costs(l, right, (lp, rp), (shift, cap), out)
    } else {
        0
    }
}

/// One comparison of the census transform in the target's lanes, four pixels a word:
/// `plane[x] |= mask` where `a[x] < b[x]`, for the first `min(lengths) / 4 * 4` pixels; returns
/// how many it did, 0 where the target has no such form.
#[inline(always)]
pub(crate) fn census_plane(plane: &mut [u8], a: &[u8], b: &[u8], mask: u8) -> usize {
    if WORDS {
        words::census_plane(plane, a, b, mask)
    } else {
        0
    }
}

/// Whether one pixel's slices have the lengths a lane form of `lanes` disparities needs:
/// `costs` and `sum` (where there is one) `n` (a multiple of `lanes`), each `prev` `n + 2`,
/// each `out` `n + 1`.
#[inline(always)]
fn fits(
    costs: &[u8],
    lanes: usize,
    prev: &[&[u8]; 4],
    out: &[&mut [u8]; 4],
    sum: Option<&[u16]>,
) -> bool {
    let n = costs.len();
    n.is_multiple_of(lanes)
        && sum.is_none_or(|s| s.len() >= n)
        && prev.iter().all(|p| p.len() >= n + 2)
        && out.iter().all(|o| o.len() > n)
}

/// AArch64 NEON (always present on AArch64: `core::arch::aarch64`).
#[cfg(target_arch = "aarch64")]
pub(crate) mod neon {
    use core::arch::aarch64::*;

    /// Disparities per NEON register of 8-bit path costs.
    const LANES: usize = 16;

    /// `aggregate::step_blocks` for 8-bit path costs: all four paths of one pixel (without
    /// `sum`, the three from the row above), 16 disparities a register. `costs` and `sum` are
    /// `n` long (a multiple of 16), each `prev` `n + 2` (sentinels at both ends), each `out`
    /// at least `n + 1` (written from index 1). Gives each path's new minimum (a path not run
    /// keeps its `prev_min`), or `None` (nothing written) when a length is not so.
    pub(crate) fn step_blocks(
        costs: &[u8],
        prev: [&[u8]; 4],
        prev_min: [u8; 4],
        penalties: (u8, [u8; 4]),
        out: &mut [&mut [u8]; 4],
        sum: Option<&mut [u16]>,
    ) -> Option<[u8; 4]> {
        if !super::fits(costs, LANES, &prev, out, sum.as_deref()) {
            return None;
        }
        Some(match sum {
            Some(sum) => blocks::<0>(costs, prev, prev_min, penalties, out, sum),
            None => blocks::<1>(costs, prev, prev_min, penalties, out, &mut []),
        })
    }

    /// [`step_blocks`] from path `FIRST` on, the sum only when all four run (`FIRST` 0): the
    /// lengths checked by its caller.
    #[inline(always)]
    fn blocks<const FIRST: usize>(
        costs: &[u8],
        prev: [&[u8]; 4],
        prev_min: [u8; 4],
        (p1, p2): (u8, [u8; 4]),
        out: &mut [&mut [u8]; 4],
        sum: &mut [u16],
    ) -> [u8; 4] {
        let n = costs.len();
        let jump = [0, 1, 2, 3].map(|k| prev_min[k].saturating_add(p2[k]));
        // SAFETY: NEON is part of every AArch64 target. Each load reads 16 bytes at `16 j`,
        // `16 j + 1` or `16 j + 2` of a `prev` (at most `n + 2` bytes, checked by the caller)
        // or at `16 j` of `costs` (`n`); each store writes 16 bytes at `16 j + 1` of an `out`
        // (at most `n + 1`) and, with `FIRST` 0 only, 16 `u16` at `16 j` of `sum` (then `n`
        // long); `j < n / 16`. The slices are borrowed for the whole call (`out` and `sum`
        // mutably), so nothing aliases.
        unsafe {
            let p1v = vdupq_n_u8(p1);
            let base = prev_min.map(|b| vdupq_n_u8(b));
            let jumps = jump.map(|b| vdupq_n_u8(b));
            let mut m = [vdupq_n_u8(u8::MAX); 4];
            for j in 0..n / LANES {
                let at = j * LANES;
                let c = vld1q_u8(costs.as_ptr().add(at));
                let mut v = [vdupq_n_u8(0); 4];
                for k in FIRST..4 {
                    let p = prev[k].as_ptr().add(at);
                    let below = vqaddq_u8(vld1q_u8(p), p1v);
                    let same = vld1q_u8(p.add(1));
                    let above = vqaddq_u8(vld1q_u8(p.add(2)), p1v);
                    let best = vminq_u8(vminq_u8(same, jumps[k]), vminq_u8(below, above));
                    v[k] = vqaddq_u8(c, vsubq_u8(best, base[k]));
                    vst1q_u8(out[k].as_mut_ptr().add(at + 1), v[k]);
                    m[k] = vminq_u8(m[k], v[k]);
                }
                if FIRST > 0 {
                    continue;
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
            core::array::from_fn(|k| {
                if k < FIRST {
                    prev_min[k]
                } else {
                    vminvq_u8(m[k])
                }
            })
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

        /// Lanes 0 and 2 of `v` added to the two 16-bit halves of `acc`.
        #[inline(always)]
        pub(crate) fn add_even8(acc: u32, v: u32) -> u32 {
            acc.wrapping_add(v & 0x00ff_00ff)
        }

        /// Lanes 1 and 3 of `v` added to the two 16-bit halves of `acc`.
        #[inline(always)]
        pub(crate) fn add_odd8(acc: u32, v: u32) -> u32 {
            acc.wrapping_add((v >> 8) & 0x00ff_00ff)
        }

        /// Four 8-bit lanes: `x` where `a >= b`, else `y`, lane by lane.
        #[inline(always)]
        pub(crate) fn ge_pick8(a: u32, b: u32, x: u32, y: u32) -> u32 {
            let (a, b) = (a.to_le_bytes(), b.to_le_bytes());
            let ge: [u8; 4] = core::array::from_fn(|i| u8::from(a[i] >= b[i]) * 0xff);
            let mask = u32::from_le_bytes(ge);
            (x & mask) | (y & !mask)
        }

        /// Lane-wise `|a - b|`.
        #[inline(always)]
        pub(crate) fn absdiff8(a: u32, b: u32) -> u32 {
            let m = min8(a, b);
            sub8(a ^ b ^ m, m)
        }

        /// The sum of a word's four byte lanes.
        #[inline(always)]
        pub(crate) fn sum8(x: u32) -> u32 {
            x.to_le_bytes().into_iter().map(u32::from).sum()
        }

        /// Two 16-bit lanes: `x` where `a >= b`, else `y`, lane by lane.
        #[inline(always)]
        pub(crate) fn ge_pick16(a: u32, b: u32, x: u32, y: u32) -> u32 {
            let ge = |shift: u32| (a >> shift) as u16 >= (b >> shift) as u16;
            let mask = (u32::from(ge(0)) * 0xffff) | (u32::from(ge(16)) * 0xffff_0000);
            (x & mask) | (y & !mask)
        }

        /// [`ge_pick16`] with two selections from the same comparison.
        #[inline(always)]
        pub(crate) fn ge_pick16x2(
            a: u32,
            b: u32,
            (x, y): (u32, u32),
            (z, w): (u32, u32),
        ) -> (u32, u32) {
            (ge_pick16(a, b, x, y), ge_pick16(a, b, z, w))
        }

        /// [`ge_pick16`] with three selections from the same comparison.
        #[inline(always)]
        pub(crate) fn ge_pick16x3(a: u32, b: u32, picks: [(u32, u32); 3]) -> [u32; 3] {
            picks.map(|(x, y)| ge_pick16(a, b, x, y))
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
        /// then takes `b` there and `a` elsewhere. Its own block, not `ge_pick8(a, b, b, a)`:
        /// each operand once, so no register copy (that cost 0.5 % of a window frame).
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

        /// Lanes 0 and 2 of `v` added to the two 16-bit halves of `acc`: `UXTAB16`.
        #[inline(always)]
        pub(crate) fn add_even8(acc: u32, v: u32) -> u32 {
            let r: u32;
            // SAFETY: one register-only DSP instruction; no flags.
            unsafe {
                core::arch::asm!("uxtab16 {r}, {acc}, {v}", r = lateout(reg) r, acc = in(reg) acc,
                    v = in(reg) v, options(pure, nomem, nostack, preserves_flags));
            }
            r
        }

        /// Lanes 1 and 3 of `v` added to the two 16-bit halves of `acc`: `UXTAB16` of `v`
        /// rotated by 8.
        #[inline(always)]
        pub(crate) fn add_odd8(acc: u32, v: u32) -> u32 {
            let r: u32;
            // SAFETY: one register-only DSP instruction; no flags.
            unsafe {
                core::arch::asm!("uxtab16 {r}, {acc}, {v}, ror #8", r = lateout(reg) r,
                    acc = in(reg) acc, v = in(reg) v, options(pure, nomem, nostack, preserves_flags));
            }
            r
        }

        /// Four 8-bit lanes: `x` where `a >= b`, else `y` (`USUB8`, then `SEL`).
        #[inline(always)]
        pub(crate) fn ge_pick8(a: u32, b: u32, x: u32, y: u32) -> u32 {
            let r: u32;
            // SAFETY: two register-only DSP instructions in one block (nothing between the
            // flags and the SEL that reads them); no memory touched.
            unsafe {
                core::arch::asm!("usub8 {r}, {a}, {b}", "sel {r}, {x}, {y}", r = out(reg) r,
                    a = in(reg) a, b = in(reg) b, x = in(reg) x, y = in(reg) y,
                    options(pure, nomem, nostack));
            }
            r
        }

        /// Lane-wise `|a - b|`: the two saturating differences (`UQSUB8`), one of them 0.
        #[inline(always)]
        pub(crate) fn absdiff8(a: u32, b: u32) -> u32 {
            let r: u32;
            // SAFETY: register-only DSP instructions (UQSUB8 and ORR do not touch the flags).
            unsafe {
                core::arch::asm!("uqsub8 {r}, {a}, {b}", "uqsub8 {t}, {b}, {a}", "orr {r}, {r}, {t}",
                    r = out(reg) r, t = out(reg) _, a = in(reg) a, b = in(reg) b,
                    options(pure, nomem, nostack, preserves_flags));
            }
            r
        }

        /// The sum of a word's four byte lanes: `USAD8` against 0.
        #[inline(always)]
        pub(crate) fn sum8(x: u32) -> u32 {
            let r: u32;
            // SAFETY: one register-only DSP instruction; no flags.
            unsafe {
                core::arch::asm!("usad8 {r}, {x}, {z}", r = lateout(reg) r, x = in(reg) x,
                    z = in(reg) 0u32, options(pure, nomem, nostack, preserves_flags));
            }
            r
        }

        /// Two 16-bit lanes: `x` where `a >= b`, else `y`, lane by lane (`USUB16` sets each lane's
        /// GE flags, `SEL` reads them).
        #[inline(always)]
        pub(crate) fn ge_pick16(a: u32, b: u32, x: u32, y: u32) -> u32 {
            let r: u32;
            // SAFETY: two register-only DSP instructions in one block (nothing between the flags
            // and the SEL that reads them); no memory touched.
            unsafe {
                core::arch::asm!("usub16 {r}, {a}, {b}", "sel {r}, {x}, {y}", r = out(reg) r,
                    a = in(reg) a, b = in(reg) b, x = in(reg) x, y = in(reg) y,
                    options(pure, nomem, nostack));
            }
            r
        }

        /// [`ge_pick16`] with two selections from the same comparison.
        #[inline(always)]
        pub(crate) fn ge_pick16x2(
            a: u32,
            b: u32,
            (x, y): (u32, u32),
            (z, w): (u32, u32),
        ) -> (u32, u32) {
            let (r, q): (u32, u32);
            // SAFETY: as `ge_pick16`: USUB16 then two SELs on its flags, registers only. `r` is
            // written by the first SEL before `z` and `w` are read, so it may not share their
            // registers (`lateout` is not used).
            unsafe {
                core::arch::asm!("usub16 {r}, {a}, {b}", "sel {r}, {x}, {y}", "sel {q}, {z}, {w}",
                    r = out(reg) r, q = out(reg) q, a = in(reg) a, b = in(reg) b, x = in(reg) x,
                    y = in(reg) y, z = in(reg) z, w = in(reg) w, options(pure, nomem, nostack));
            }
            (r, q)
        }

        /// [`ge_pick16`] with three selections from the same comparison.
        #[inline(always)]
        pub(crate) fn ge_pick16x3(a: u32, b: u32, picks: [(u32, u32); 3]) -> [u32; 3] {
            let [(x, y), (z, w), (u, v)] = picks;
            let (r, q, t): (u32, u32, u32);
            // SAFETY: as `ge_pick16x2`: USUB16 then three SELs on its flags, registers only;
            // each result is written before the later SELs read their inputs, so none is a
            // `lateout`.
            unsafe {
                core::arch::asm!("usub16 {r}, {a}, {b}", "sel {r}, {x}, {y}", "sel {q}, {z}, {w}",
                    "sel {t}, {u}, {v}", r = out(reg) r, q = out(reg) q, t = out(reg) t,
                    a = in(reg) a, b = in(reg) b, x = in(reg) x, y = in(reg) y, z = in(reg) z,
                    w = in(reg) w, u = in(reg) u, v = in(reg) v, options(pure, nomem, nostack));
            }
            [r, q, t]
        }
    }

    #[cfg(all(target_arch = "arm", target_abi = "eabihf", target_os = "none"))]
    use dsp::{
        absdiff8, add_even8, add_odd8, ge_pick16, ge_pick16x2, ge_pick16x3, ge_pick8, min8, qadd8,
        sub8, sum8,
    };
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf", target_os = "none")))]
    use portable::{
        absdiff8, add_even8, add_odd8, ge_pick16, ge_pick16x2, ge_pick16x3, ge_pick8, min8, qadd8,
        sub8, sum8,
    };

    /// The smallest of a word's four lanes.
    #[inline(always)]
    fn lane_min(w: u32) -> u8 {
        w.to_le_bytes().into_iter().fold(u8::MAX, u8::min)
    }

    /// `aggregate::step_blocks` for 8-bit path costs, four disparities a word (without `sum`,
    /// the three paths from the row above): `costs` and `sum` `n` long (a multiple of 4), each
    /// `prev` `n + 2`, each `out` at least `n + 1`. Gives each path's new minimum (a path not
    /// run keeps its `prev_min`), or `None` (nothing written) when a length is not so.
    ///
    /// One path at a time over the whole pixel, then the sum over the four paths' outputs: one
    /// path's working set fits in the Cortex-M's registers, the four paths' together did not.
    pub(crate) fn step(
        costs: &[u8],
        prev: [&[u8]; 4],
        prev_min: [u8; 4],
        (p1, p2): (u8, [u8; 4]),
        out: &mut [&mut [u8]; 4],
        sum: Option<&mut [u16]>,
    ) -> Option<[u8; 4]> {
        if !super::fits(costs, 4, &prev, out, sum.as_deref()) {
            return None;
        }
        let mins = match sum {
            Some(sum) => {
                let mins = paths::<0>(costs, prev, prev_min, (p1, p2), out);
                sum_paths(out, sum);
                mins
            }
            None => paths::<1>(costs, prev, prev_min, (p1, p2), out),
        };
        Some(mins)
    }

    /// [`step`]'s paths from `FIRST` on (a path not run keeps its `prev_min`), the lengths
    /// checked by its caller.
    #[inline(always)]
    fn paths<const FIRST: usize>(
        costs: &[u8],
        prev: [&[u8]; 4],
        prev_min: [u8; 4],
        (p1, p2): (u8, [u8; 4]),
        out: &mut [&mut [u8]; 4],
    ) -> [u8; 4] {
        let n = costs.len();
        let p1 = splat(p1);
        let mut mins = prev_min;
        for k in FIRST..4 {
            let base = splat(prev_min[k]);
            let jump = splat(prev_min[k].saturating_add(p2[k]));
            let (c, p, o) = (costs.as_ptr(), prev[k].as_ptr(), out[k].as_mut_ptr());
            let mut m = u32::MAX;
            for i in (0..n).step_by(4) {
                // SAFETY: `i + 4 <= n`; the loads read 4 bytes at `i` of `costs` (`n` long) and
                // at `i`, `i + 1`, `i + 2` of `prev[k]` (at least `n + 2`, `step`'s `fits`),
                // the store writes 4 at `i + 1` of `out[k]` (at least `n + 1`); unaligned reads
                // and writes of plain bytes, and `out` is borrowed mutably, so nothing aliases.
                let v = unsafe {
                    let load = |q: *const u8| q.cast::<u32>().read_unaligned();
                    // min(a + P1, b + P1) = min(a, b) + P1: the saturating add is monotone.
                    let near = qadd8(min8(load(p.add(i)), load(p.add(i + 2))), p1);
                    let best = min8(min8(load(p.add(i + 1)), jump), near);
                    let v = qadd8(load(c.add(i)), sub8(best, base));
                    o.add(i + 1).cast::<u32>().write_unaligned(v);
                    v
                };
                m = min8(m, v);
            }
            mins[k] = lane_min(m);
        }
        mins
    }

    /// `sum[d]` = the four paths' `out[k][d + 1]`, four disparities a word: lanes 0 and 2, and
    /// 1 and 3, summed in 16-bit halves (at most 4 x 255). The lengths are `step`'s.
    #[inline(always)]
    fn sum_paths(out: &[&mut [u8]; 4], sum: &mut [u16]) {
        let o = out.each_ref().map(|o| o.as_ptr());
        let n = sum.len() / 4 * 4;
        let s = sum.as_mut_ptr();
        for i in (0..n).step_by(4) {
            let (mut even, mut odd) = (0u32, 0u32);
            for q in o {
                // SAFETY: `i + 4 <= n <= sum.len()`, and each `out` is at least `n + 1` long
                // (`fits`): a 4-byte unaligned read at `i + 1` of each.
                let v = u32::from_le(unsafe { q.add(i + 1).cast::<u32>().read_unaligned() });
                (even, odd) = (add_even8(even, v), add_odd8(odd, v));
            }
            let (first, second) = (
                (even & 0xffff) | (odd << 16),
                (odd & 0xffff_0000) | (even >> 16),
            );
            // SAFETY: `i + 4 <= sum.len()`: 8 bytes written from `i` of `sum`, borrowed
            // mutably; on a little-endian target as two unaligned words (each word's halves
            // are the two `u16`s), elsewhere as four `u16`s.
            unsafe {
                if cfg!(target_endian = "little") {
                    s.add(i).cast::<u32>().write_unaligned(first);
                    s.add(i + 2).cast::<u32>().write_unaligned(second);
                } else {
                    s.add(i).write(first as u16);
                    s.add(i + 1).write((first >> 16) as u16);
                    s.add(i + 2).write(second as u16);
                    s.add(i + 3).write((second >> 16) as u16);
                }
            }
        }
    }

    /// Two `u16` lanes at `i` of `v`, lane 0 the lower address (little-endian targets only:
    /// the callers' gate).
    ///
    /// # Safety
    /// `i + 2 <= v.len()`.
    #[inline(always)]
    unsafe fn pair(v: *const u16, i: usize) -> u32 {
        // SAFETY: the caller's `i + 2 <= len`: a 4-byte unaligned read of plain integers.
        unsafe { v.add(i).cast::<u32>().read_unaligned() }
    }

    /// # Safety
    /// `i + 2 <= v.len()`, `v` borrowed mutably.
    #[inline(always)]
    unsafe fn put_pair(v: *mut u16, i: usize, w: u32) {
        // SAFETY: the caller's `i + 2 <= len`: a 4-byte unaligned write of plain integers.
        unsafe { v.add(i).cast::<u32>().write_unaligned(w) }
    }

    /// The smaller of a word's two `u16` lanes.
    #[inline(always)]
    fn half_min(w: u32) -> u16 {
        (w as u16).min((w >> 16) as u16)
    }

    /// Indices of lanes 0 and 1 of the first pair, and the step to the next pair.
    const INDEX: u32 = 0x0001_0000;
    const INDEX_STEP: u32 = 0x0002_0002;

    /// [`super::update_right`] two disparities a word.
    pub(crate) fn update_right(s: &[u16], cost: &mut [u16], disp: &mut [u16]) -> Option<u16> {
        let n = s.len();
        if !n.is_multiple_of(2) || cost.len() != n || disp.len() != n {
            return None;
        }
        let (sp, cp, dp) = (s.as_ptr(), cost.as_mut_ptr(), disp.as_mut_ptr());
        let (mut least, mut index) = (u32::MAX, INDEX);
        for i in (0..n).step_by(2) {
            // SAFETY: `i + 2 <= n`, the length of all three slices (checked above); `cost` and
            // `disp` are borrowed mutably, so nothing aliases.
            unsafe {
                let (v, c, d) = (pair(sp, i), pair(cp, i), pair(dp, i));
                // Where `v >= c` the right pixel keeps its best, elsewhere `v` and its index.
                let (c, d) = ge_pick16x2(v, c, (c, v), (d, index));
                put_pair(cp, i, c);
                put_pair(dp, i, d);
                least = ge_pick16(v, least, least, v);
            }
            index = index.wrapping_add(INDEX_STEP);
        }
        Some(half_min(least))
    }

    /// `lanes::select_pass`: the pass four lanes at a time, two words of two `u16` lanes
    /// each (words A and B hold indices `4j, 4j + 1` and `4j + 2, 4j + 3`).
    pub(crate) fn select_pass(
        s: &[u16],
        cost: &mut [u16],
        disp: &mut [u16],
    ) -> Option<[[u16; 4]; 3]> {
        let n = s.len();
        if !n.is_multiple_of(4) || cost.len() != n || disp.len() != n {
            return None;
        }
        let (sp, cp, dp) = (s.as_ptr(), cost.as_mut_ptr(), disp.as_mut_ptr());
        let (mut least, mut second, mut first) = ([u32::MAX; 2], [u32::MAX; 2], [u32::MAX; 2]);
        // Word A's lanes, then word B's, each in its own pass: the state of one word's lanes
        // stays in registers on Thumb-2 (both words' at once spilled a third of the loop).
        for h in 0..2 {
            let (mut l, mut sec, mut f) = (u32::MAX, u32::MAX, u32::MAX);
            let mut index = INDEX.wrapping_add(h as u32 * INDEX_STEP);
            for at in (2 * h..n).step_by(4) {
                // SAFETY: `at + 2 <= n` (`n` a multiple of 4, `at` at most `n - 2`), the length
                // of all three slices (checked above); `cost` and `disp` are borrowed mutably,
                // so nothing aliases.
                let v = unsafe {
                    let (v, c, d) = (pair(sp, at), pair(cp, at), pair(dp, at));
                    let (c, d) = ge_pick16x2(v, c, (c, v), (d, index));
                    put_pair(cp, at, c);
                    put_pair(dp, at, d);
                    v
                };
                // A new least pushes the old one into `sec`; otherwise `sec` takes the
                // smaller of itself and `v`.
                let kept = ge_pick16(v, sec, sec, v);
                [sec, f, l] = ge_pick16x3(v, l, [(kept, l), (f, index), (l, v)]);
                index = index.wrapping_add(2 * INDEX_STEP);
            }
            (least[h], second[h], first[h]) = (l, sec, f);
        }
        let lanes = |w: [u32; 2]| {
            [
                w[0] as u16,
                (w[0] >> 16) as u16,
                w[1] as u16,
                (w[1] >> 16) as u16,
            ]
        };
        Some([lanes(least), lanes(second), lanes(first)])
    }

    /// [`super::scan`] two disparities a word.
    pub(crate) fn scan(s: &[u16], cost: u16, limit: u16) -> Option<(usize, usize, usize)> {
        let n = s.len();
        if !n.is_multiple_of(2) {
            return None;
        }
        let (cost, limit) = (
            u32::from(cost) * 0x0001_0001,
            u32::from(limit) * 0x0001_0001,
        );
        let (mut first, mut low_first, mut low_last) = (u32::MAX, u32::MAX, 0u32);
        let mut index = INDEX;
        for i in (0..n).step_by(2) {
            // SAFETY: `i + 2 <= n = s.len()`.
            let v = unsafe { pair(s.as_ptr(), i) };
            // A lane equals `cost` where `v ^ cost` is 0, that is `0 >= v ^ cost`.
            let hit = ge_pick16(0, v ^ cost, index, u32::MAX);
            first = ge_pick16(hit, first, first, hit);
            let (low, last) = ge_pick16x2(limit, v, (index, u32::MAX), (index, low_last));
            low_last = last;
            low_first = ge_pick16(low, low_first, low_first, low);
            index = index.wrapping_add(INDEX_STEP);
        }
        let last = (low_last as u16).max((low_last >> 16) as u16);
        Some((
            usize::from(half_min(first)),
            usize::from(half_min(low_first)),
            usize::from(last),
        ))
    }

    /// The bits set in `x`: the classic halving steps to a count per byte, then the byte sum.
    #[inline(always)]
    fn popcount(x: u32) -> u32 {
        let x = x - ((x >> 1) & 0x5555_5555);
        let x = (x & 0x3333_3333) + ((x >> 2) & 0x3333_3333);
        sum8((x + (x >> 4)) & 0x0f0f_0f0f)
    }

    /// [`super::census_costs`] four disparities a word.
    pub(crate) fn census_costs(
        l: u32,
        right: &[u32],
        (lp, rp): (u8, &[u8]),
        (shift, cap): (u8, u8),
        out: &mut [u8],
    ) -> usize {
        let m = right.len().min(rp.len()).min(out.len()) / 4 * 4;
        let shift = u32::from(shift.min(7));
        let (lp, keep, cap) = (splat(lp), splat(0xff >> shift), splat(cap));
        let (r, p, o) = (right.as_ptr(), rp.as_ptr(), out.as_mut_ptr());
        for i in (0..m).step_by(4) {
            // SAFETY: `i + 4 <= m`, at most each slice's length: four `u32` read from `i` of
            // `right`, four bytes of `rp` and four written to `out` (borrowed mutably), all
            // unaligned reads and writes of plain integers.
            unsafe {
                let count = |j: usize| popcount(l ^ r.add(i + j).read_unaligned());
                let counts = count(0) | (count(1) << 8) | (count(2) << 16) | (count(3) << 24);
                let px = u32::from_le(p.add(i).cast::<u32>().read_unaligned());
                let term = min8((absdiff8(px, lp) >> shift) & keep, cap);
                // No lane carries: each is at most 32 + cap, which fits a byte.
                o.add(i)
                    .cast::<u32>()
                    .write_unaligned((counts + term).to_le());
            }
        }
        m
    }

    /// [`super::census_plane`] four pixels a word: `USUB8` sets the GE flags where
    /// `a >= b`, `SEL` takes 0 there and `mask` elsewhere.
    pub(crate) fn census_plane(plane: &mut [u8], a: &[u8], b: &[u8], mask: u8) -> usize {
        let m = plane.len().min(a.len()).min(b.len()) / 4 * 4;
        let (o, pa, pb) = (plane.as_mut_ptr(), a.as_ptr(), b.as_ptr());
        let mask = splat(mask);
        for i in (0..m).step_by(4) {
            // SAFETY: `i + 4 <= m`, at most each slice's length: four bytes read at `i` of
            // `a`, `b` and `plane`, four written to `plane` (borrowed mutably), unaligned.
            unsafe {
                let load = |q: *const u8| q.add(i).cast::<u32>().read_unaligned();
                let w = o.add(i).cast::<u32>();
                let set = ge_pick8(load(pa), load(pb), 0, mask);
                w.write_unaligned(w.read_unaligned() | set);
            }
        }
        m
    }
}
