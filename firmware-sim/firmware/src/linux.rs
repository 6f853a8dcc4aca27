//! The program as a Linux process, for QEMU user mode (`qemu-aarch64`, `qemu-riscv32`): the
//! entry point, the few system calls it needs (openat, read, write, close, exit_group; the
//! generic numbers AArch64 and RISC-V share), and the instruction marker.
//!
//! Every `unsafe` block of the Linux side is in this module.

use crate::weld::{Board, HostFile};
use core::fmt::{self, Write};

const OPENAT: usize = 56;
const CLOSE: usize = 57;
const READ: usize = 63;
const WRITE: usize = 64;
const EXIT_GROUP: usize = 94;
const AT_FDCWD: isize = -100;
const O_RDONLY: usize = 0;
const O_WRONLY_CREAT_TRUNC: usize = 0o1 | 0o100 | 0o1000;
const STDOUT: usize = 1;

// The entry: hand the initial stack pointer (argc, argv...) to `weld_main`.
#[cfg(target_arch = "aarch64")]
core::arch::global_asm!(
    ".globl _start",
    "_start:",
    "mov x0, sp",
    "bl weld_main",
    "brk #0"
);
#[cfg(target_arch = "riscv32")]
core::arch::global_asm!(
    ".globl _start",
    "_start:",
    "mv a0, sp",
    "call weld_main",
    "unimp"
);

/// A system call with four arguments; gives the kernel's return value (negative: -errno).
fn syscall(nr: usize, a: usize, b: usize, c: usize, d: usize) -> isize {
    let ret: isize;
    // SAFETY: the calls made here (openat, read, write, close, exit_group) read or write only
    // the buffers their callers pass with their lengths, borrowed for the call.
    #[cfg(target_arch = "aarch64")]
    unsafe {
        core::arch::asm!("svc #0", in("x8") nr, inlateout("x0") a as isize => ret,
            in("x1") b, in("x2") c, in("x3") d, options(nostack));
    }
    // SAFETY: as above.
    #[cfg(target_arch = "riscv32")]
    unsafe {
        core::arch::asm!("ecall", in("a7") nr, inlateout("a0") a as isize => ret,
            in("a1") b, in("a2") c, in("a3") d, options(nostack));
    }
    ret
}

fn syscall3(nr: usize, a: usize, b: usize, c: usize) -> isize {
    syscall(nr, a, b, c, 0)
}

/// End the process.
pub fn exit(code: usize) -> ! {
    syscall3(EXIT_GROUP, code, 0, 0);
    loop {
        core::hint::spin_loop();
    }
}

/// The process's arguments.
pub struct Args {
    argv: *const *const u8,
    argc: usize,
    at: usize,
}

impl Args {
    /// The arguments from the initial stack.
    ///
    /// # Safety
    /// `stack` must be the stack pointer the process started with.
    pub unsafe fn from_stack(stack: *const usize) -> Self {
        // SAFETY: the caller's: the initial stack holds argc, then argc pointers.
        unsafe {
            Self {
                argc: *stack,
                argv: stack.add(1).cast(),
                at: 0,
            }
        }
    }
}

impl Iterator for Args {
    type Item = &'static str;
    fn next(&mut self) -> Option<&'static str> {
        if self.at >= self.argc {
            return None;
        }
        // SAFETY: argv[at] (at < argc) is a NUL-terminated string that lives as long as the
        // process.
        let s = unsafe {
            let p = *self.argv.add(self.at);
            let mut n = 0;
            while *p.add(n) != 0 {
                n += 1;
            }
            core::slice::from_raw_parts(p, n)
        };
        self.at += 1;
        core::str::from_utf8(s).ok()
    }
}

/// An open file descriptor.
pub struct Fd(usize);

impl Fd {
    fn open(path: &str, flags: usize) -> Option<Self> {
        let mut name = [0u8; 256];
        name.get_mut(..path.len())?.copy_from_slice(path.as_bytes());
        let fd = syscall(
            OPENAT,
            AT_FDCWD as usize,
            name.as_ptr() as usize,
            flags,
            0o644,
        );
        usize::try_from(fd).ok().map(Fd)
    }
}

impl HostFile for Fd {
    fn read(&mut self, buf: &mut [u8]) -> Option<usize> {
        usize::try_from(syscall3(READ, self.0, buf.as_mut_ptr() as usize, buf.len())).ok()
    }
    fn write_all(&mut self, mut bytes: &[u8]) -> bool {
        while !bytes.is_empty() {
            match usize::try_from(syscall3(
                WRITE,
                self.0,
                bytes.as_ptr() as usize,
                bytes.len(),
            )) {
                Ok(n) if n > 0 => bytes = bytes.get(n..).unwrap_or_default(),
                _ => return false,
            }
        }
        true
    }
}

impl Drop for Fd {
    fn drop(&mut self) {
        syscall3(CLOSE, self.0, 0, 0);
    }
}

/// The process as the program's board.
pub struct Process;

struct Stdout;

impl Write for Stdout {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        if Fd(STDOUT).write_all_keep(s.as_bytes()) {
            Ok(())
        } else {
            Err(fmt::Error)
        }
    }
}

impl Fd {
    /// Write without closing on drop (standard output).
    fn write_all_keep(self, bytes: &[u8]) -> bool {
        let mut me = core::mem::ManuallyDrop::new(self);
        me.write_all(bytes)
    }
}

impl Board for Process {
    type File = Fd;
    fn open(&mut self, path: &str) -> Option<Fd> {
        Fd::open(path, O_RDONLY)
    }
    fn create(&mut self, path: &str) -> Option<Fd> {
        Fd::open(path, O_WRONLY_CREAT_TRUNC)
    }
    fn line(&mut self, text: fmt::Arguments<'_>) {
        let _ = writeln!(Stdout, "{text}");
    }
    fn now(&mut self) -> u64 {
        crate::weld_mark();
        0
    }
}
