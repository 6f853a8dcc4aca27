//! The weldstereo core as firmware: the core's built-in self-test frame
//! ([`weldstereo_core::selftest`]) through the stereo matcher, and its bead section through the
//! profile measures, on a Cortex-M under QEMU. It prints the checksums, which must equal the
//! host build's bit for bit, and the instructions each part took (SysTick under `-icount`).

#![no_std]
#![no_main]

use cortex_m_rt::{entry, exception};
use cortex_m_semihosting::{hprint, hprintln};
use weldstereo_core::selftest;
use weldstereo_firmware::{clock, exit};

/// The weld spec compiled in by the build script (`WELDSTEREO_SPEC`).
mod spec {
    include!(concat!(env!("OUT_DIR"), "/spec.rs"));
}

#[exception]
fn SysTick() {
    clock::wrapped();
}

#[entry]
fn main() -> ! {
    let mut cp = match cortex_m::Peripherals::take() {
        Some(p) => p,
        None => exit(false),
    };
    clock::start(&mut cp.SYST);

    let mut storage = [0u64; selftest::STORAGE_WORDS * 4];
    let sums = selftest::run(&mut storage);
    // Each variant is the default matcher with one stage changed: the differences are the
    // stages' instructions.
    let mut counts = [0u64; 8];
    let mut ok = true;
    for (count, (_, cfg)) in counts.iter_mut().zip(selftest::stage_variants()) {
        let t = clock::instructions();
        ok &= selftest::match_with(cfg, &mut storage).is_ok();
        *count = clock::instructions() - t;
    }
    let t = clock::instructions();
    let profile = selftest::profile_checksum();
    let profile_count = clock::instructions() - t;
    let mut rect_storage = [0u64; selftest::RECTIFY_WORDS];
    let t = clock::instructions();
    let rectified = selftest::rectify(&mut rect_storage);
    let rectify_count = clock::instructions() - t;
    let t = clock::instructions();
    let section = selftest::section_checksum();
    let section_count = clock::instructions() - t;
    // A known count: 1 M iterations of a 2-instruction loop (subs, bne).
    let n: u32 = 1_000_000;
    let t = clock::instructions();
    // SAFETY: a register-only loop; no memory is touched.
    unsafe {
        core::arch::asm!("1:", "subs {0}, {0}, #1", "bne 1b", inout(reg) n => _);
    }
    let loop_count = clock::instructions() - t;
    match sums {
        Ok(c)
            if ok
                && c.profile == profile
                && rectified == Ok(c.rectified)
                && c.section == section =>
        {
            hprintln!(
                "selftest rows={} valid={} disparity={:08x} profile={:08x} rectified={:08x} section={:08x}",
                c.rows,
                c.valid,
                c.disparity,
                c.profile,
                c.rectified,
                c.section
            );
            // Under -icount shift=3 an instruction takes 8 ns and SysTick counts at 25 MHz:
            // 5 instructions per tick. The loop checks it.
            hprint!("instructions");
            for (count, (name, _)) in counts.iter().zip(selftest::stage_variants()) {
                hprint!(" {}={}", name, count);
            }
            hprintln!(
                " profile={} rectify={} section={} loop_2000000={}",
                profile_count,
                rectify_count,
                section_count,
                loop_count
            );
            verdict()
        }
        _ => {
            hprintln!("selftest: configuration error");
            exit(false)
        }
    }
}

/// The built-in section judged against the compiled-in spec; exits.
fn verdict() -> ! {
    match selftest::judge(&spec::SPEC) {
        Ok((j, judged)) => {
            hprint!(
                "verdict spec={} verdict={} judged={:08x} findings=",
                spec::STANDARD,
                j.verdict.name(),
                judged
            );
            for (i, f) in j.findings.iter().enumerate() {
                hprint!("{}{}", if i > 0 { "," } else { "" }, f);
            }
            hprintln!("");
            exit(true)
        }
        Err(_) => {
            hprintln!("verdict: spec error");
            exit(false)
        }
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    exit(false)
}
