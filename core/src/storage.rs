//! Carving the caller's storage into the typed buffers of the stages.
//!
//! The caller hands the matcher one `&mut [u64]` (a `static` array on firmware, a `Vec` on a
//! host); `u64` words make every sub-buffer suitably aligned. The stages take their buffers from a
//! [`Carver`] in construction order. Sizing runs the same constructors on a counting carver, so the
//! reported working memory and the memory actually used cannot drift apart.

use crate::error::ConfigError;

/// Hands out typed, zeroed sub-slices of one word buffer, or only counts them.
pub struct Carver<'a> {
    rest: &'a mut [u64],
    counting: bool,
    used: usize,
    given: usize,
}

impl<'a> Carver<'a> {
    /// A carver over real storage.
    pub fn new(storage: &'a mut [u64]) -> Self {
        let given = storage.len();
        Self {
            rest: storage,
            counting: false,
            used: 0,
            given,
        }
    }

    /// A carver over `storage`, refused when it is shorter than the `needed` words a
    /// configuration's sizing reported.
    ///
    /// ```
    /// use weldstereo_core::storage::Carver;
    /// let mut words = [0u64; 4];
    /// assert!(Carver::with_at_least(&mut words, 4).is_ok());
    /// assert!(Carver::with_at_least(&mut words, 5).is_err());
    /// ```
    pub fn with_at_least(storage: &'a mut [u64], needed: usize) -> Result<Self, ConfigError> {
        if storage.len() < needed {
            return Err(ConfigError::StorageTooSmall {
                needed,
                given: storage.len(),
            });
        }
        Ok(Self::new(storage))
    }

    /// A carver that hands out empty slices and only counts words.
    pub fn counting() -> Self {
        Self {
            rest: &mut [],
            counting: true,
            used: 0,
            given: 0,
        }
    }

    /// Words handed out so far.
    pub fn used(&self) -> usize {
        self.used
    }

    fn words(&mut self, words: usize) -> Result<&'a mut [u64], ConfigError> {
        self.used += words;
        if self.counting {
            return Ok(&mut []);
        }
        if words > self.rest.len() {
            return Err(ConfigError::StorageTooSmall {
                needed: self.used,
                given: self.given,
            });
        }
        let rest = core::mem::take(&mut self.rest);
        let (head, tail) = rest.split_at_mut(words);
        self.rest = tail;
        head.fill(0);
        Ok(head)
    }

    /// `n` zeroed elements of a plain integer type whose size divides 8 (u8, u16, u32, u64).
    pub fn take<T: bytemuck::Pod>(&mut self, n: usize) -> Result<&'a mut [T], ConfigError> {
        let size = core::mem::size_of::<T>().max(1);
        let head = self.words((n * size).div_ceil(8))?;
        let all: &'a mut [T] = bytemuck::try_cast_slice_mut(head).unwrap_or_default();
        Ok(all.get_mut(..n).unwrap_or_default())
    }
}

/// `v` from `start` (empty past its end).
pub(crate) fn tail<T>(v: &[T], start: usize) -> &[T] {
    v.get(start.min(v.len())..).unwrap_or_default()
}
