//! Instructions executed, from SysTick. Under QEMU's `-icount shift=3` an instruction takes
//! 8 ns of virtual time and the MPS2 boards' SysTick counts at 25 MHz: 5 instructions a tick,
//! deterministically. The self-test checks the ratio on a loop of known length.

use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m::peripheral::syst::SystClkSource;

/// Instructions per SysTick tick under `-icount shift=3`.
pub const INSTRUCTIONS_PER_TICK: u64 = 5;
/// SysTick's reload value (its counter is 24 bits).
const RELOAD: u32 = 0x00FF_FFFF;
/// SysTick wraps since [`start`].
static WRAPS: AtomicU32 = AtomicU32::new(0);

/// Start SysTick from the core clock, wrapping with an interrupt; the program's `SysTick`
/// exception handler must call [`wrapped`].
pub fn start(syst: &mut cortex_m::peripheral::SYST) {
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(RELOAD);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();
}

/// Count one wrap (from the `SysTick` handler).
pub fn wrapped() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

/// SysTick ticks since [`start`].
pub fn ticks() -> u64 {
    loop {
        let w = WRAPS.load(Ordering::Relaxed);
        let v = cortex_m::peripheral::SYST::get_current();
        if WRAPS.load(Ordering::Relaxed) == w {
            return u64::from(w) * (u64::from(RELOAD) + 1) + u64::from(RELOAD - v);
        }
    }
}

/// Instructions since [`start`], to [`INSTRUCTIONS_PER_TICK`].
pub fn instructions() -> u64 {
    ticks() * INSTRUCTIONS_PER_TICK
}
