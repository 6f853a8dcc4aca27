//! Pairing the frames of two sensors by their driver timestamps.

use std::collections::VecDeque;

/// Frames each side holds while it waits for its partner.
const WAITING: usize = 4;

/// Pairs frames of two cameras whose timestamps are at most `max_skew_us` apart. A frame that
/// has no partner within the skew is dropped and counted, never paired wrongly: when the two
/// oldest frames are too far apart, the older one can have no partner any more (the other
/// camera has moved past it) and goes.
///
/// ```
/// use weldstereo_host::camera::pair::Pairer;
/// let mut p = Pairer::new(1_000);
/// assert!(p.push_left(10_000, "L0").is_none());
/// assert!(p.push_right(40_000, "R1").is_none()); // L0 has no partner: dropped
/// assert_eq!(p.push_left(40_400, "L1"), Some(("L1", "R1")));
/// assert_eq!(p.unmatched, 1);
/// ```
pub struct Pairer<T> {
    max_skew_us: u64,
    left: VecDeque<(u64, T)>,
    right: VecDeque<(u64, T)>,
    /// Frames dropped without a partner.
    pub unmatched: usize,
    /// Pairs made.
    pub pairs: usize,
}

impl<T> Pairer<T> {
    /// A pairer with a maximum skew, µs.
    pub fn new(max_skew_us: u64) -> Self {
        Self {
            max_skew_us,
            left: VecDeque::new(),
            right: VecDeque::new(),
            unmatched: 0,
            pairs: 0,
        }
    }

    /// A left frame captured at `t_us`; returns a pair when one is complete.
    pub fn push_left(&mut self, t_us: u64, frame: T) -> Option<(T, T)> {
        push(&mut self.left, t_us, frame, &mut self.unmatched);
        self.pair()
    }

    /// A right frame captured at `t_us`; returns a pair when one is complete.
    pub fn push_right(&mut self, t_us: u64, frame: T) -> Option<(T, T)> {
        push(&mut self.right, t_us, frame, &mut self.unmatched);
        self.pair()
    }

    fn pair(&mut self) -> Option<(T, T)> {
        loop {
            let (&(tl, _), &(tr, _)) = (self.left.front()?, self.right.front()?);
            if tl.abs_diff(tr) <= self.max_skew_us {
                let (_, l) = self.left.pop_front()?;
                let (_, r) = self.right.pop_front()?;
                self.pairs += 1;
                return Some((l, r));
            }
            if tl < tr {
                self.left.pop_front();
            } else {
                self.right.pop_front();
            }
            self.unmatched += 1;
        }
    }
}

fn push<T>(side: &mut VecDeque<(u64, T)>, t: u64, frame: T, unmatched: &mut usize) {
    if side.back().is_some_and(|(last, _)| t <= *last) {
        // A timestamp going backwards (a restarted stream): what waited can never pair.
        *unmatched += side.len();
        side.clear();
    }
    if side.len() >= WAITING {
        side.pop_front();
        *unmatched += 1;
    }
    side.push_back((t, frame));
}
