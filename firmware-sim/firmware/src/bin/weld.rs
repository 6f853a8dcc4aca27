//! The weld sensor as a board runs it (`weldstereo_firmware::weld`): boot from a sensor image,
//! replay a rows file, write the UART frames to a file. Arguments: `[weld] IMAGE ROWS OUT`
//! (docs/firmware.md).
//!
//! - Cortex-M (`qemu-system-arm -machine mps2-an500 -semihosting-config
//!   enable=on,target=native,arg=weld,arg=IMAGE,arg=ROWS,arg=OUT -icount shift=3`): semihosted,
//!   instructions counted with SysTick.
//! - AArch64 and RV32 (`qemu-aarch64` / `qemu-riscv32 [-plugin ...] weld IMAGE ROWS OUT`): Linux
//!   system calls under QEMU user mode, instructions counted by the TCG plugin at `weld_mark`.

#![no_std]
#![no_main]

use weldstereo_firmware::weld::{self, Paths};

#[cfg(target_arch = "arm")]
mod board {
    use cortex_m_rt::{entry, exception};
    use weldstereo_firmware::{clock, hostfs, Semihosted};

    #[exception]
    fn SysTick() {
        clock::wrapped();
    }

    #[entry]
    fn main() -> ! {
        let ok = match cortex_m::Peripherals::take() {
            Some(mut cp) => {
                clock::start(&mut cp.SYST);
                let mut line = [0u8; 3 * hostfs::PATH_MAX + 8];
                let args = hostfs::command_line(&mut line).unwrap_or("");
                let paths = super::Paths::from_words(args.split(' ').filter(|w| !w.is_empty()));
                super::weld::run(&mut Semihosted, paths)
            }
            None => false,
        };
        exit(ok)
    }

    pub use weldstereo_firmware::exit;
}

#[cfg(not(target_arch = "arm"))]
mod board {
    use weldstereo_firmware::linux;

    /// The process's entry, from `linux`'s `_start` with the initial stack.
    #[no_mangle]
    extern "C" fn weld_main(stack: *const usize) -> ! {
        // SAFETY: `stack` is the stack pointer Linux (QEMU user mode) started the process
        // with: argc, then argc argument pointers.
        let args = unsafe { linux::Args::from_stack(stack) };
        let paths = super::Paths::from_words(args.skip(1));
        let ok = super::weld::run(&mut linux::Process, paths);
        exit(ok)
    }

    pub fn exit(ok: bool) -> ! {
        linux::exit(if ok { 0 } else { 1 })
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    board::exit(false)
}
