//! The host's files through Arm semihosting (QEMU's `-semihosting-config enable=on`): open,
//! read, write, close, and the program's arguments (`-semihosting-config arg=...`).

use cortex_m_semihosting::{nr, syscall};

/// A semihosting call failed (the file named could not be opened, read or written).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HostError;

/// An open file on the host.
pub struct File(usize);

/// Longest path [`File::open`] takes, bytes.
pub const PATH_MAX: usize = 255;

impl File {
    /// Open `path` for reading (binary).
    pub fn open(path: &str) -> Result<Self, HostError> {
        Self::open_mode(path, nr::open::R_BINARY)
    }

    /// Create or truncate `path` for writing (binary).
    pub fn create(path: &str) -> Result<Self, HostError> {
        Self::open_mode(path, nr::open::W_TRUNC_BINARY)
    }

    fn open_mode(path: &str, mode: usize) -> Result<Self, HostError> {
        let mut name = [0u8; PATH_MAX + 1];
        let bytes = path.as_bytes();
        name.get_mut(..bytes.len())
            .ok_or(HostError)?
            .copy_from_slice(bytes);
        // SAFETY: SYS_OPEN reads `len` bytes of the NUL-terminated name, which lives on this
        // frame until the call returns.
        let fd = unsafe { syscall!(OPEN, name.as_ptr(), mode, bytes.len()) };
        if fd == usize::MAX {
            Err(HostError)
        } else {
            Ok(Self(fd))
        }
    }

    /// Read up to `buf.len()` bytes; gives how many were read (0 at the end of the file).
    pub fn read(&mut self, buf: &mut [u8]) -> Result<usize, HostError> {
        // SAFETY: SYS_READ writes at most `buf.len()` bytes into `buf`, borrowed mutably for
        // the call; it returns the count *not* read.
        let left = unsafe { syscall!(READ, self.0, buf.as_mut_ptr(), buf.len()) };
        buf.len().checked_sub(left).ok_or(HostError)
    }

    /// Write all of `bytes`.
    pub fn write_all(&mut self, bytes: &[u8]) -> Result<(), HostError> {
        // SAFETY: SYS_WRITE reads `bytes.len()` bytes from `bytes`, borrowed for the call; it
        // returns the count *not* written.
        let left = unsafe { syscall!(WRITE, self.0, bytes.as_ptr(), bytes.len()) };
        if left == 0 {
            Ok(())
        } else {
            Err(HostError)
        }
    }
}

impl Drop for File {
    fn drop(&mut self) {
        // SAFETY: SYS_CLOSE takes the handle only.
        unsafe {
            syscall!(CLOSE, self.0);
        }
    }
}

/// The program's command line (`-semihosting-config arg=A,arg=B`: "A B") into `buf`.
pub fn command_line(buf: &mut [u8]) -> Result<&str, HostError> {
    use core::sync::atomic::{AtomicUsize, Ordering};
    // The call's parameter block: the buffer and its length; the host writes the length used
    // back into it (atomics: memory written behind a shared reference).
    let block = [
        AtomicUsize::new(buf.as_mut_ptr() as usize),
        AtomicUsize::new(buf.len()),
    ];
    // SAFETY: SYS_GET_CMDLINE takes the block's address, writes at most `buf.len()` bytes
    // (with a NUL) into `buf`, borrowed mutably here, and the length into `block[1]`.
    let failed = unsafe { cortex_m_semihosting::syscall(nr::GET_CMDLINE, &block) };
    if failed != 0 {
        return Err(HostError);
    }
    let n = block[1].load(Ordering::Relaxed).min(buf.len());
    core::str::from_utf8(buf.get(..n).ok_or(HostError)?).map_err(|_| HostError)
}
