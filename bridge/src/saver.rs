//! The persistence thread of `tramline run`: the state files' writes (parameters, mission,
//! vehicle state) happen here, off the control task, so that no 10 Hz step waits for a disk.
//!
//! The vehicle hands each write over as a [`Save`] with the messages that promise it is
//! durable (a PARAM_SET's PARAM_VALUE, an upload's MISSION_ACK): the thread writes (atomic,
//! fsynced: [`crate::persist::save`]) and only then returns those messages to the run loop,
//! which sends them ("acknowledged means durable"); after a failed write it returns the
//! `failed` messages instead. Writes queued for the same file while the disk was busy are
//! written once, with the last body: every acknowledgement of the batch is durable by then.
//!
//! A thread, not a task: the run loop's runtime has one thread, and an fsync on it would stop
//! every task for as long as the disk takes.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::mpsc;
use std::thread::JoinHandle;

use tokio::sync::mpsc as tokio_mpsc;

use crate::mavlink::Out;
use crate::mavlink::vehicle::Save;

/// The persistence thread and its two channels.
#[derive(Debug)]
pub struct Saver {
    to_thread: Option<mpsc::Sender<Save>>,
    done: tokio_mpsc::UnboundedReceiver<Vec<Out>>,
    thread: Option<JoinHandle<()>>,
}

impl Saver {
    /// Starts the thread.
    ///
    /// # Errors
    ///
    /// The thread could not be spawned.
    pub fn start() -> std::io::Result<Self> {
        let (to_thread, from_loop) = mpsc::channel::<Save>();
        let (to_loop, done) = tokio_mpsc::unbounded_channel();
        let thread = std::thread::Builder::new()
            .name("tramline-saver".into())
            .spawn(move || work(&from_loop, &to_loop))?;
        Ok(Self {
            to_thread: Some(to_thread),
            done,
            thread: Some(thread),
        })
    }

    /// Queues `save`; what to send comes back through [`Saver::recv`].
    pub fn submit(&self, save: Save) {
        let path = save.path.clone();
        if let Some(tx) = &self.to_thread
            && tx.send(save).is_err()
        {
            tracing::error!(
                "the persistence thread has ended: {} not saved",
                path.display()
            );
        }
    }

    /// The messages of the next finished write (waits; `None` once the thread has ended).
    pub async fn recv(&mut self) -> Option<Vec<Out>> {
        self.done.recv().await
    }

    /// Lets the queued writes finish, ends the thread and returns every message still to send.
    pub fn finish(mut self) -> Vec<Out> {
        drop(self.to_thread.take());
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            tracing::error!("the persistence thread panicked");
        }
        let mut out = Vec::new();
        while let Ok(m) = self.done.try_recv() {
            out.extend(m);
        }
        out
    }
}

fn work(from_loop: &mpsc::Receiver<Save>, to_loop: &tokio_mpsc::UnboundedSender<Vec<Out>>) {
    while let Ok(first) = from_loop.recv() {
        let mut batch = vec![first];
        while let Ok(s) = from_loop.try_recv() {
            batch.push(s);
        }
        // One write per file, with the body the batch ends with.
        let mut last: HashMap<PathBuf, usize> = HashMap::new();
        for (k, s) in batch.iter().enumerate() {
            last.insert(s.path.clone(), k);
        }
        let mut order: Vec<usize> = last.values().copied().collect();
        order.sort_unstable();
        let mut ok: HashMap<PathBuf, bool> = HashMap::new();
        for k in order {
            let s = &batch[k];
            let r = s.write();
            if let Err(e) = &r {
                tracing::error!("saving the {} to {}: {e}", s.what, s.path.display());
            }
            ok.insert(s.path.clone(), r.is_ok());
        }
        for s in batch {
            let msgs = if ok.get(&s.path).copied().unwrap_or(false) {
                s.then
            } else {
                s.failed
            };
            if to_loop.send(msgs).is_err() {
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::mavlink::dialect::{MavMessage, MavSeverity, STATUSTEXT_DATA};
    use crate::mavlink::{Dest, chars};
    use crate::persist::Format;

    fn text(s: &str) -> Out {
        Out {
            to: Dest::All,
            msg: MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity: MavSeverity::MAV_SEVERITY_INFO,
                text: chars(s),
                id: 0,
                chunk_seq: 0,
            }),
        }
    }

    fn save(path: PathBuf, body: &str, then: &str) -> Save {
        Save {
            path,
            format: Format::Lines,
            body: Some(body.into()),
            then: vec![text(then)],
            failed: vec![text("failed")],
            what: "test",
        }
    }

    fn said(msgs: &[Out]) -> Vec<String> {
        msgs.iter()
            .filter_map(|o| match &o.msg {
                MavMessage::STATUSTEXT(t) => Some(crate::mavlink::text(&t.text)),
                _ => None,
            })
            .collect()
    }

    #[tokio::test]
    async fn acknowledgements_come_back_after_the_write_in_order_and_failures_say_so() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = Saver::start().unwrap();
        let p = dir.path().join("params.parm");
        for k in 0..50 {
            s.submit(save(
                p.clone(),
                &format!("WP_SPEED {k}\n"),
                &format!("ack {k}"),
            ));
        }
        // A file that cannot be written: its "directory" is a plain file.
        let blocker = dir.path().join("blocker");
        std::fs::write(&blocker, "").unwrap();
        s.submit(save(blocker.join("x"), "x\n", "never"));
        let mut got = Vec::new();
        while got.len() < 51 {
            got.extend(s.recv().await.unwrap());
        }
        let mut want: Vec<String> = (0..50).map(|k| format!("ack {k}")).collect();
        want.push("failed".into());
        assert_eq!(said(&got), want);
        // The last body is on disk, sealed with its check line.
        let on_disk = std::fs::read_to_string(&p).unwrap();
        assert!(on_disk.contains("WP_SPEED 49"), "{on_disk}");
        assert!(on_disk.starts_with("# tramline v1 crc32"), "{on_disk}");
        assert!(s.finish().is_empty());
    }

    #[tokio::test]
    async fn finish_waits_for_the_queued_writes() {
        let dir = tempfile::tempdir().unwrap();
        let s = Saver::start().unwrap();
        let p = dir.path().join("vehicle.state");
        s.submit(save(p.clone(), "MISSION_CURRENT 3\n", "saved"));
        let rest = s.finish();
        assert_eq!(said(&rest), ["saved"]);
        assert!(
            std::fs::read_to_string(&p)
                .unwrap()
                .contains("MISSION_CURRENT 3")
        );
    }
}
