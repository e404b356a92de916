//! A running `tramline run --config robot.toml` for the integration tests: its standard error
//! in a file, killed if the test ends early, stopped with SIGINT and waited for (bounded).
//! Each test crate that includes this file uses part of it.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// `tramline run --config CONFIG --mavlink MAVLINK --state-dir DIR/state`.
pub struct Run {
    child: Option<Child>,
    stderr: PathBuf,
}

impl Run {
    /// Starts it; its standard error goes to `dir/stderr.txt`.
    pub fn start(config: &Path, mavlink: &str, dir: &Path) -> Self {
        let stderr = dir.join("stderr.txt");
        let child = Command::new(env!("CARGO_BIN_EXE_tramline"))
            .args(["run", "--config"])
            .arg(config)
            .arg("--mavlink")
            .arg(mavlink)
            .arg("--state-dir")
            .arg(dir.join("state"))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&stderr).unwrap())
            .spawn()
            .unwrap();
        Self {
            child: Some(child),
            stderr,
        }
    }

    /// What it wrote to standard error so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// Sends SIGINT and waits up to `limit` for the exit; `None` (and the process killed)
    /// when it did not end in time.
    pub async fn interrupt(&mut self, limit: Duration) -> Option<ExitStatus> {
        let mut child = self.child.take()?;
        let killed = Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .unwrap();
        assert!(killed.success());
        let deadline = Instant::now() + limit;
        loop {
            if let Some(s) = child.try_wait().unwrap() {
                return Some(s);
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                let _ = child.wait();
                return None;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
}

/// A ground station's HEARTBEAT (system 255, component 190) as MAVLink 2 bytes, sequence `seq`.
pub fn gcs_heartbeat(seq: u8) -> Vec<u8> {
    use tramline_bridge::mavlink::dialect::{self, MavMessage};
    let hb = MavMessage::HEARTBEAT(dialect::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: dialect::MavType::MAV_TYPE_GCS,
        autopilot: dialect::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: dialect::MavModeFlag::empty(),
        system_status: dialect::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let header = mavlink::MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: seq,
    };
    let mut bytes = Vec::new();
    mavlink::write_v2_msg(&mut bytes, header, &hb).unwrap();
    bytes
}

impl Drop for Run {
    fn drop(&mut self) {
        if let Some(c) = self.child.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
