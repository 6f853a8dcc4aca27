//! The weldstereo core as firmware: the core's built-in self-test frame
//! ([`weldstereo_core::selftest`]) through the stereo matcher, and its bead section through the
//! profile measures, on a Cortex-M under QEMU. It prints the checksums, which must equal the
//! host build's bit for bit, and the instructions each part took (SysTick under `-icount`).

#![no_std]
#![no_main]

use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::{entry, exception};
use cortex_m_semihosting::{debug, hprint, hprintln};
use weldstereo_core::selftest;

/// The weld spec compiled in by the build script (`WELDSTEREO_SPEC`).
mod spec {
    include!(concat!(env!("OUT_DIR"), "/spec.rs"));
}

/// SysTick wraps (24-bit counter).
static WRAPS: AtomicU32 = AtomicU32::new(0);
const RELOAD: u32 = 0x00FF_FFFF;

#[exception]
fn SysTick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

/// SysTick ticks since start.
fn ticks() -> u64 {
    loop {
        let w = WRAPS.load(Ordering::Relaxed);
        let v = cortex_m::peripheral::SYST::get_current();
        if WRAPS.load(Ordering::Relaxed) == w {
            return w as u64 * (RELOAD as u64 + 1) + (RELOAD - v) as u64;
        }
    }
}

#[entry]
fn main() -> ! {
    let mut cp = match cortex_m::Peripherals::take() {
        Some(p) => p,
        None => exit(false),
    };
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(RELOAD);
    cp.SYST.clear_current();
    cp.SYST.enable_interrupt();
    cp.SYST.enable_counter();

    let mut storage = [0u64; selftest::STORAGE_WORDS * 4];
    let sums = selftest::run(&mut storage);
    // Each variant is the default matcher with one stage changed: the differences are the
    // stages' instructions.
    let mut counts = [0u64; 8];
    let mut ok = true;
    for (count, (_, cfg)) in counts.iter_mut().zip(selftest::stage_variants()) {
        let t = ticks();
        ok &= selftest::match_with(cfg, &mut storage).is_ok();
        *count = (ticks() - t) * 5;
    }
    let t = ticks();
    let profile = selftest::profile_checksum();
    let profile_count = (ticks() - t) * 5;
    let mut rect_storage = [0u64; selftest::RECTIFY_WORDS];
    let t = ticks();
    let rectified = selftest::rectify(&mut rect_storage);
    let rectify_count = (ticks() - t) * 5;
    let t = ticks();
    let section = selftest::section_checksum();
    let section_count = (ticks() - t) * 5;
    // A known count: 1 M iterations of a 2-instruction loop (subs, bne).
    let n: u32 = 1_000_000;
    let t = ticks();
    // SAFETY: a register-only loop; no memory is touched.
    unsafe {
        core::arch::asm!("1:", "subs {0}, {0}, #1", "bne 1b", inout(reg) n => _);
    }
    let loop_count = (ticks() - t) * 5;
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

fn exit(ok: bool) -> ! {
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    exit(false)
}
