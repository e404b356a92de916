//! `tramline mission field | export`: the paper's field pattern as a QGroundControl `.plan`,
//! and a running vehicle's mission downloaded into a file.

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use tramline_core::geo::LatLon;
use tramline_core::mission::{FieldPattern, Side};

use crate::cli::{ExportArgs, FieldArgs, MissionCommand};
use tramline_bridge::error::InputError;
use tramline_bridge::input::parse_numbers;
use tramline_bridge::mavlink::codec::{self, DecodeStats, Decoded};
use tramline_bridge::mavlink::dialect::{
    MISSION_ACK_DATA, MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA, MavMessage,
    MavMissionResult, MavMissionType,
};
use tramline_bridge::mavlink::mission::Item;
use tramline_bridge::mavlink::plan;
use tramline_bridge::tracks::write_atomic;

/// Runs `tramline mission …`.
///
/// # Errors
///
/// Bad arguments ([`InputError`]), a vehicle that does not answer, a file that cannot be
/// written.
pub fn main(c: &MissionCommand) -> anyhow::Result<()> {
    match c {
        MissionCommand::Field(a) => field(a),
        MissionCommand::Export(a) => export(a),
    }
}

fn field(a: &FieldArgs) -> anyhow::Result<()> {
    let [lat, lon] = parse_numbers::<2>("--home", &a.home)?;
    let start = LatLon::new(lat, lon).map_err(|e| InputError::Arg(format!("--home: {e}")))?;
    let pattern = FieldPattern {
        start,
        bearing_deg: a.bearing,
        lines: a.lines,
        length_m: a.length,
        spacing_m: a.spacing,
        side: Side::default(),
    };
    let mission = pattern
        .mission()
        .map_err(|e| InputError::Arg(format!("field pattern: {e}")))?;
    let pts: Vec<(f64, f64)> = mission
        .waypoints()
        .iter()
        .map(|p| (p.lat_deg, p.lon_deg))
        .collect();
    let items = tramline_core::mission::item::waypoint_items((start.lat_deg, start.lon_deg), &pts);
    write_atomic(&a.out, plan::to_plan(&items).as_bytes())?;
    println!(
        "{}: {} lines of {} m, {} m apart, bearing {}°: {} waypoints (item 0 home)",
        a.out.display(),
        a.lines,
        a.length,
        a.spacing,
        a.bearing,
        pts.len()
    );
    Ok(())
}

/// A ground station's end of a UDP link.
struct Gcs {
    sock: UdpSocket,
    peer: Option<SocketAddr>,
    seq: u8,
    stats: DecodeStats,
}

impl Gcs {
    fn send(&mut self, msg: &MavMessage) -> anyhow::Result<()> {
        let Some(p) = self.peer else { return Ok(()) };
        // Sent as a ground station (system 255, component 190).
        let mut buf = Vec::new();
        let header = ::mavlink::MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let _ = ::mavlink::write_v2_msg(&mut buf, header, msg);
        self.sock.send_to(&buf, p)?;
        Ok(())
    }

    /// Messages from system 1 that arrive within `wait`.
    fn recv(&mut self, wait: Duration) -> anyhow::Result<Vec<MavMessage>> {
        self.sock
            .set_read_timeout(Some(wait.max(Duration::from_millis(1))))?;
        let mut buf = [0u8; 2048];
        match self.sock.recv_from(&mut buf) {
            Ok((n, from)) => {
                let mut v = Vec::new();
                for d in codec::decode_datagram(&buf[..n], &mut self.stats) {
                    if let Decoded::Msg(h, m) = d
                        && h.system_id == 1
                    {
                        self.peer.get_or_insert(from);
                        v.push(m);
                    }
                }
                Ok(v)
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::ConnectionRefused
                ) =>
            {
                Ok(Vec::new())
            }
            Err(e) => Err(e.into()),
        }
    }
}

fn open(from: &str) -> anyhow::Result<Gcs> {
    let (kind, addr) = from
        .split_once(':')
        .ok_or_else(|| InputError::Arg(format!("--from '{from}': expected udpin: or udpout:")))?;
    let resolve = |a: &str| -> anyhow::Result<SocketAddr> {
        a.to_socket_addrs()
            .map_err(|e| InputError::Arg(format!("--from '{from}': {e}")))?
            .next()
            .ok_or_else(|| InputError::Arg(format!("--from '{from}': no address")).into())
    };
    match kind {
        "udpin" => Ok(Gcs {
            sock: UdpSocket::bind(resolve(addr)?).with_context(|| from.to_string())?,
            peer: None,
            seq: 0,
            stats: DecodeStats::default(),
        }),
        "udpout" => {
            let peer = resolve(addr)?;
            Ok(Gcs {
                sock: UdpSocket::bind(("0.0.0.0", 0))?,
                peer: Some(peer),
                seq: 0,
                stats: DecodeStats::default(),
            })
        }
        _ => Err(InputError::Arg(format!(
            "--from '{from}': only udpin: and udpout: are supported"
        ))
        .into()),
    }
}

fn download(g: &mut Gcs, deadline: Instant) -> anyhow::Result<Vec<Item>> {
    let mt = MavMissionType::MAV_MISSION_TYPE_MISSION;
    let list = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: mt,
    });
    // A heartbeat from us first, so a udpin vehicle link learns where we are.
    let hb = MavMessage::HEARTBEAT(tramline_bridge::mavlink::dialect::HEARTBEAT_DATA {
        mavtype: tramline_bridge::mavlink::dialect::MavType::MAV_TYPE_GCS,
        autopilot: tramline_bridge::mavlink::dialect::MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    });
    let mut count = None;
    while count.is_none() {
        if Instant::now() > deadline {
            bail!(
                "no MISSION_COUNT from the vehicle (is it running, and sending to this address?)"
            );
        }
        g.send(&hb)?;
        g.send(&list)?;
        for m in g.recv(Duration::from_millis(300))? {
            if let MavMessage::MISSION_COUNT(c) = m {
                count = Some(c.count);
            }
        }
    }
    let count = count.unwrap_or(0);
    let mut items = Vec::with_capacity(usize::from(count));
    while items.len() < usize::from(count) {
        if Instant::now() > deadline {
            bail!("item {} of {count} never came", items.len());
        }
        let seq = items.len() as u16;
        g.send(&MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: 1,
            target_component: 1,
            mission_type: mt,
        }))?;
        let t = Instant::now() + Duration::from_millis(300);
        while Instant::now() < t && items.len() == usize::from(seq) {
            for m in g.recv(Duration::from_millis(100))? {
                if let MavMessage::MISSION_ITEM_INT(d) = m
                    && d.seq == seq
                    && items.len() == usize::from(seq)
                {
                    items.push(tramline_bridge::mavlink::mission::item_from_int(&d));
                }
            }
        }
    }
    g.send(&MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: 1,
        target_component: 1,
        mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
        mission_type: mt,
        opaque_id: 0,
    }))?;
    Ok(items)
}

fn export(a: &ExportArgs) -> anyhow::Result<()> {
    if !(a.timeout.is_finite() && a.timeout > 0.0) {
        return Err(InputError::Arg("--timeout must be a positive number".into()).into());
    }
    let mut g = open(&a.from)?;
    let deadline = Instant::now() + Duration::from_secs_f64(a.timeout);
    let items = download(&mut g, deadline)?;
    let ext = a.file.extension().and_then(|e| e.to_str()).unwrap_or("");
    let text = if ext == "waypoints" || ext == "txt" {
        plan::to_waypoints(&items)
    } else {
        plan::to_plan(&items)
    };
    write_atomic(&a.file, text.as_bytes())?;
    println!("{}: {} items (item 0 home)", a.file.display(), items.len());
    Ok(())
}
