//! A bounded queue between pipeline threads. Live (a camera, or a recording paced at its
//! camera's rate), a full queue drops its oldest item and counts it: the camera is never
//! blocked and memory never grows. Offline, a full queue makes the sender wait, so a recording
//! processed as fast as the host can loses nothing.

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex};
use std::time::Duration;

/// What a full queue does with a new item.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WhenFull {
    /// Drop the oldest item (live sources).
    DropOldest,
    /// Wait for room (offline sources).
    Wait,
}

struct State<T> {
    items: VecDeque<T>,
    closed: bool,
    dropped: usize,
    high_water: usize,
}

/// A bounded multi-producer, multi-consumer queue.
///
/// ```
/// use weldstereo_host::queue::{Queue, WhenFull};
/// let q = Queue::new(2, WhenFull::DropOldest);
/// for i in 0..3 {
///     q.push(i);
/// }
/// q.close();
/// assert_eq!(q.dropped(), 1);
/// assert_eq!((q.pop(), q.pop(), q.pop()), (Some(1), Some(2), None));
/// ```
pub struct Queue<T> {
    state: Mutex<State<T>>,
    ready: Condvar,
    room: Condvar,
    capacity: usize,
    when_full: WhenFull,
}

impl<T> Queue<T> {
    /// A queue of `capacity` items (at least 1).
    pub fn new(capacity: usize, when_full: WhenFull) -> Self {
        Self {
            state: Mutex::new(State {
                items: VecDeque::with_capacity(capacity.max(1)),
                closed: false,
                dropped: 0,
                high_water: 0,
            }),
            ready: Condvar::new(),
            room: Condvar::new(),
            capacity: capacity.max(1),
            when_full,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State<T>> {
        // A panicking thread poisons the lock; the queue's state is still whole.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Add an item; returns `false` (and drops it) when the queue is closed.
    pub fn push(&self, item: T) -> bool {
        let mut s = self.lock();
        while s.items.len() >= self.capacity && !s.closed {
            match self.when_full {
                WhenFull::DropOldest => {
                    s.items.pop_front();
                    s.dropped += 1;
                }
                WhenFull::Wait => {
                    s = self.room.wait(s).unwrap_or_else(|e| e.into_inner());
                }
            }
        }
        if s.closed {
            return false;
        }
        s.items.push_back(item);
        s.high_water = s.high_water.max(s.items.len());
        self.ready.notify_one();
        true
    }

    /// The oldest item, waiting for one; `None` once the queue is closed and empty.
    pub fn pop(&self) -> Option<T> {
        let mut s = self.lock();
        loop {
            if let Some(item) = s.items.pop_front() {
                self.room.notify_one();
                return Some(item);
            }
            if s.closed {
                return None;
            }
            s = self
                .ready
                .wait_timeout(s, Duration::from_millis(100))
                .map(|(g, _)| g)
                .unwrap_or_else(|e| e.into_inner().0);
        }
    }

    /// No more items will come: receivers get what is left, then `None`; senders stop.
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
        self.room.notify_all();
    }

    /// Items dropped because the queue was full.
    pub fn dropped(&self) -> usize {
        self.lock().dropped
    }

    /// Most items the queue held at once.
    pub fn high_water(&self) -> usize {
        self.lock().high_water
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waiting_loses_nothing_and_keeps_order() {
        let q = Queue::new(3, WhenFull::Wait);
        let got = std::thread::scope(|s| {
            s.spawn(|| {
                for i in 0..10_000 {
                    assert!(q.push(i));
                }
                q.close();
            });
            let mut got = Vec::new();
            while let Some(i) = q.pop() {
                got.push(i);
            }
            got
        });
        assert_eq!(got, (0..10_000).collect::<Vec<_>>());
        assert_eq!(q.dropped(), 0);
        assert!(q.high_water() <= 3);
    }

    #[test]
    fn dropping_keeps_the_newest_and_counts_the_rest() {
        let q = Queue::new(4, WhenFull::DropOldest);
        for i in 0..100 {
            q.push(i);
        }
        assert_eq!(q.dropped(), 96);
        q.close();
        assert!(!q.push(7), "a closed queue takes nothing");
        let rest: Vec<i32> = std::iter::from_fn(|| q.pop()).collect();
        assert_eq!(rest, [96, 97, 98, 99]);
    }
}
