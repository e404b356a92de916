//! The delay between sensing and actuation: a fixed-size ring buffer of wheel commands, each
//! stamped with the time it takes effect.
//!
//! The controller's command is held (zero-order hold) until the next one takes effect. The
//! buffer never allocates; when more than [`QUEUE_LEN`] distinct commands are pending at once
//! (only with a latency much longer than the controller period), the newest pending slot is
//! overwritten, so the command before the newest one is lost.

use crate::kinematics::WheelSpeeds;

/// Capacity of the command queue: 64 pending commands, 6.4 s of a 10 Hz controller.
pub const QUEUE_LEN: usize = 64;

/// Commands are due when their time is at most this far ahead of the step's start, seconds
/// (absorbs rounding in sums of steps).
const DUE_SLACK_S: f64 = 1e-9;

/// Pending wheel commands in order of their effect time.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CommandQueue {
    slots: [(f64, WheelSpeeds); QUEUE_LEN],
    head: usize,
    len: usize,
    active: WheelSpeeds,
}

impl CommandQueue {
    /// An empty queue whose active command is `active`.
    pub(crate) fn new(active: WheelSpeeds) -> Self {
        Self {
            slots: [(0.0, WheelSpeeds::STOP); QUEUE_LEN],
            head: 0,
            len: 0,
            active,
        }
    }

    /// The command in effect.
    pub(crate) fn active(&self) -> WheelSpeeds {
        self.active
    }

    /// Queues `command` to take effect at `effect_s` (not before any queued one). A command
    /// equal to the last one queued (or to the active one, when none is queued) changes nothing
    /// and is dropped.
    pub(crate) fn push(&mut self, effect_s: f64, command: WheelSpeeds) {
        let last = if self.len == 0 {
            self.active
        } else {
            self.slots[(self.head + self.len - 1) % QUEUE_LEN].1
        };
        if last == command {
            return;
        }
        if self.len == QUEUE_LEN {
            self.slots[(self.head + QUEUE_LEN - 1) % QUEUE_LEN] = (effect_s, command);
        } else {
            self.slots[(self.head + self.len) % QUEUE_LEN] = (effect_s, command);
            self.len += 1;
        }
    }

    /// Makes every command due at `now_s` the active one; returns the active command.
    pub(crate) fn update(&mut self, now_s: f64) -> WheelSpeeds {
        while self.len > 0 {
            let (t, c) = self.slots[self.head];
            if t > now_s + DUE_SLACK_S {
                break;
            }
            self.active = c;
            self.head = (self.head + 1) % QUEUE_LEN;
            self.len -= 1;
        }
        self.active
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_take_effect_in_order_at_their_time() {
        let mut q = CommandQueue::new(WheelSpeeds::STOP);
        q.push(0.05, WheelSpeeds::new(1.0, 1.0));
        q.push(0.15, WheelSpeeds::new(0.9, 1.0));
        assert_eq!(q.update(0.04), WheelSpeeds::STOP);
        assert_eq!(q.update(0.05), WheelSpeeds::new(1.0, 1.0));
        assert_eq!(q.update(0.149_999_999_999), WheelSpeeds::new(0.9, 1.0));
        assert_eq!(q.update(10.0), WheelSpeeds::new(0.9, 1.0));
    }

    #[test]
    fn repeats_are_dropped_and_overflow_keeps_the_newest() {
        let mut q = CommandQueue::new(WheelSpeeds::STOP);
        q.push(1.0, WheelSpeeds::STOP);
        assert_eq!(q.len, 0);
        for i in 0..(QUEUE_LEN + 10) {
            q.push(i as f64, WheelSpeeds::new(i as f64, 0.0));
        }
        assert_eq!(q.len, QUEUE_LEN);
        let newest = (QUEUE_LEN + 9) as f64;
        assert_eq!(q.update(1e9), WheelSpeeds::new(newest, 0.0));
    }
}
