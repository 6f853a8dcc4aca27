//! The weldstereo core as firmware. Two programs:
//!
//! - `weldstereo-firmware` (`src/main.rs`, Cortex-M only): the core's built-in self-test
//!   frame, its checksums and the instructions each stage took.
//! - `weld` (`src/bin/weld.rs`): the weld sensor booted from a sensor image, fed a session's
//!   raw rows from a rows file, writing the wire frames it would send on the UART to a file
//!   ([`weld`]). On Cortex-M it runs semihosted under `qemu-system-arm` and counts its own
//!   instructions with SysTick ([`clock`]); on AArch64 and RV32 it runs under QEMU user mode
//!   on Linux system calls ([`linux`]) and the project's TCG plugin counts them at its markers.

#![no_std]

#[cfg(target_arch = "arm")]
pub mod clock;
#[cfg(target_arch = "arm")]
pub mod hostfs;
#[cfg(not(target_arch = "arm"))]
pub mod linux;
pub mod weld;

/// The instruction marker, on every target: the plugin (`firmware-sim/icount`, `mark=` this function's
/// address) logs the instructions executed so far each time it runs (on Cortex-M as well, for a
/// per-function profile of chosen frames; SysTick counts there without it).
#[no_mangle]
#[inline(never)]
pub extern "C" fn weld_mark() {
    // Not empty, so the linker cannot fold it with another function.
    core::sync::atomic::compiler_fence(core::sync::atomic::Ordering::SeqCst);
    MARKS.fetch_add(1, core::sync::atomic::Ordering::Relaxed);
}

static MARKS: core::sync::atomic::AtomicUsize = core::sync::atomic::AtomicUsize::new(0);

/// The Cortex-M board: semihosted files and text, SysTick's instruction count.
#[cfg(target_arch = "arm")]
pub struct Semihosted;

#[cfg(target_arch = "arm")]
impl weld::HostFile for hostfs::File {
    fn read(&mut self, buf: &mut [u8]) -> Option<usize> {
        hostfs::File::read(self, buf).ok()
    }
    fn write_all(&mut self, bytes: &[u8]) -> bool {
        hostfs::File::write_all(self, bytes).is_ok()
    }
}

#[cfg(target_arch = "arm")]
impl weld::Board for Semihosted {
    type File = hostfs::File;
    fn open(&mut self, path: &str) -> Option<hostfs::File> {
        hostfs::File::open(path).ok()
    }
    fn create(&mut self, path: &str) -> Option<hostfs::File> {
        hostfs::File::create(path).ok()
    }
    fn line(&mut self, text: core::fmt::Arguments<'_>) {
        cortex_m_semihosting::hprintln!("{}", text);
    }
    fn now(&mut self) -> u64 {
        weld_mark();
        clock::instructions()
    }
}

/// End the program under QEMU (semihosting's exit, success or failure).
#[cfg(target_arch = "arm")]
pub fn exit(ok: bool) -> ! {
    use cortex_m_semihosting::debug;
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::wfi();
    }
}
