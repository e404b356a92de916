//! The delay between sensing and actuation: a fixed-size ring buffer of wheel commands, each
//! stamped with the time it takes effect.
//!
//! The controller's command is held (zero-order hold) until the next one takes effect. The
//! buffer never allocates; when more than [`QUEUE_LEN`] distinct commands are pending at once
//! (only with a latency much longer than the controller period), the newest pending slot is
//! overwritten, so the command before the newest one is lost.
//!
//! A queue serialises as its pending commands in order and the active one (not as the ring:
//! its free slots hold stale commands, and its start is arbitrary); loading it rebuilds the
//! fixed ring.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::kinematics::WheelSpeeds;

/// Capacity of the command queue: 64 pending commands, 6.4 s of a 10 Hz controller.
pub const QUEUE_LEN: usize = 64;

/// Commands are due when their time is at most this far ahead of the step's start, seconds
/// (absorbs rounding in sums of steps).
const DUE_SLACK_S: f64 = 1e-9;

/// Pending wheel commands in order of their effect time. Two queues are equal when their
/// pending and active commands are (wherever they sit in the ring).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(into = "QueueState", try_from = "QueueState")]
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

    /// The pending commands, the first due first.
    fn pending(&self) -> impl Iterator<Item = (f64, WheelSpeeds)> + '_ {
        (0..self.len).map(|i| self.slots[(self.head + i) % QUEUE_LEN])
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

impl PartialEq for CommandQueue {
    fn eq(&self, other: &Self) -> bool {
        self.active == other.active && self.len == other.len && self.pending().eq(other.pending())
    }
}

/// The serialised form of a [`CommandQueue`].
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct QueueState {
    /// (effect time, command) of each pending command, the first due first.
    pending: Vec<(f64, WheelSpeeds)>,
    /// The command in effect.
    active: WheelSpeeds,
}

impl From<CommandQueue> for QueueState {
    fn from(q: CommandQueue) -> Self {
        Self {
            pending: q.pending().collect(),
            active: q.active,
        }
    }
}

/// Why a serialised [`CommandQueue`] was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub(crate) enum QueueError {
    /// More pending commands than the ring holds.
    #[error("at most {QUEUE_LEN} pending commands, got {0}")]
    TooMany(usize),
    /// The pending commands are not in order of their effect time.
    #[error("pending commands out of order of their effect time")]
    OutOfOrder,
}

impl TryFrom<QueueState> for CommandQueue {
    type Error = QueueError;

    fn try_from(s: QueueState) -> Result<Self, QueueError> {
        let n = s.pending.len();
        if n > QUEUE_LEN {
            return Err(QueueError::TooMany(n));
        }
        if s.pending.windows(2).any(|w| w[1].0 < w[0].0) {
            return Err(QueueError::OutOfOrder);
        }
        let mut q = Self::new(s.active);
        q.slots[..n].copy_from_slice(&s.pending);
        q.len = n;
        Ok(q)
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

    #[test]
    fn serialises_as_its_pending_commands() {
        let mut q = CommandQueue::new(WheelSpeeds::STOP);
        // Wrap the ring: its start is no longer slot 0.
        for i in 0..(QUEUE_LEN + 5) {
            q.push(i as f64, WheelSpeeds::new(i as f64, 1.0));
            q.update(i as f64 - 3.0);
        }
        assert!(q.head > 0 && q.len == 3, "{} {}", q.head, q.len);
        let json = serde_json::to_string(&q).unwrap();
        assert_eq!(
            json,
            r#"{"pending":[[66.0,{"left_mps":66.0,"right_mps":1.0}],[67.0,{"left_mps":67.0,"right_mps":1.0}],[68.0,{"left_mps":68.0,"right_mps":1.0}]],"active":{"left_mps":65.0,"right_mps":1.0}}"#
        );
        let mut back: CommandQueue = serde_json::from_str(&json).unwrap();
        assert_eq!(back, q);
        assert_eq!(back.update(67.0), q.update(67.0));
        assert_eq!(back, q);

        // More than the ring holds, or out of order, is refused.
        let many = format!(
            r#"{{"pending":[{}],"active":{{"left_mps":0.0,"right_mps":0.0}}}}"#,
            vec![r#"[0.0,{"left_mps":1.0,"right_mps":1.0}]"#; QUEUE_LEN + 1].join(",")
        );
        let e = serde_json::from_str::<CommandQueue>(&many).unwrap_err();
        assert!(
            e.to_string()
                .contains("at most 64 pending commands, got 65"),
            "{e}"
        );
        let backwards = r#"{"pending":[[2.0,{"left_mps":1.0,"right_mps":1.0}],[1.0,{"left_mps":0.0,"right_mps":1.0}]],"active":{"left_mps":0.0,"right_mps":0.0}}"#;
        assert!(serde_json::from_str::<CommandQueue>(backwards).is_err());
    }
}
