use super::*;
use crate::mavlink::LinkId;

const GCS: Peer = Peer {
    link: LinkId(0),
    system: 255,
    component: 230,
};

fn defaults(i: usize) -> f32 {
    PARAMS[i].tunable.default as f32
}

/// One request, the replies.
fn ask(
    s: &mut FtpServer,
    t: f64,
    seq: u16,
    session: u8,
    opcode: u8,
    offset: u32,
    body: &[u8],
) -> Vec<Packet> {
    s.handle(
        t,
        GCS,
        &Packet::request(seq, session, opcode, offset, body),
        &defaults,
    )
}

/// A whole file by burst reads, as MAVProxy fetches it: open, bursts until the EOF, terminate.
fn fetch(s: &mut FtpServer, path: &str) -> Vec<u8> {
    let open = ask(s, 0.0, 0, 7, op::OPEN_FILE_RO, 0, path.as_bytes());
    assert_eq!(open[0].opcode, op::ACK, "{path}: {:?}", open[0].body());
    let mut file = Vec::new();
    let mut seq = 1;
    loop {
        let replies = ask(s, 0.0, seq, 7, op::BURST_READ_FILE, file.len() as u32, &[]);
        seq = replies.last().unwrap().seq.wrapping_add(1);
        let mut eof = false;
        for r in &replies {
            if r.opcode == op::NAK {
                assert_eq!(r.body(), [err::EOF]);
                eof = true;
            } else {
                assert_eq!(r.offset as usize, file.len(), "packets in order, no gap");
                file.extend_from_slice(r.body());
            }
        }
        if eof {
            break;
        }
        assert!(replies.last().unwrap().burst_complete);
    }
    assert_eq!(
        ask(s, 0.0, seq, 7, op::TERMINATE_SESSION, 0, &[])[0].opcode,
        op::ACK
    );
    file
}

#[test]
fn param_pck_holds_every_parameter_as_mavproxy_decodes_it() {
    let b = param_pck(ParamQuery::default(), &defaults).unwrap();
    assert_eq!(u16::from_le_bytes([b[0], b[1]]), PCK_MAGIC);
    let got = decode_param_pck(&b).unwrap();
    assert_eq!(got.len(), PARAMS.len());
    for (d, (name, value, default)) in PARAMS.iter().zip(&got) {
        assert_eq!(name, d.name);
        let want = match d.kind {
            ParamKind::Real32 => d.tunable.default as f32,
            _ => (d.tunable.default as f32).round(),
        };
        assert_eq!(*value, want, "{name}");
        assert_eq!(*default, None);
    }
    // The prefix compression works: far fewer bytes than the names.
    let names: usize = PARAMS.iter().map(|d| d.name.len()).sum();
    assert!(b.len() < 6 + names + PARAMS.len() * 6, "{} bytes", b.len());
}

#[test]
fn with_defaults_only_changed_values_carry_their_default() {
    let changed = PARAMS.iter().position(|d| d.name == "WP_SPEED").unwrap();
    let values = |i: usize| if i == changed { 0.5 } else { defaults(i) };
    let q = ParamQuery {
        with_defaults: true,
        ..ParamQuery::default()
    };
    let b = param_pck(q, &values).unwrap();
    assert_eq!(u16::from_le_bytes([b[0], b[1]]), PCK_MAGIC_DEFAULTS);
    let got = decode_param_pck(&b).unwrap();
    let with: Vec<_> = got.iter().filter(|e| e.2.is_some()).collect();
    assert_eq!(with.len(), 1);
    assert_eq!(with[0].0, "WP_SPEED");
    assert_eq!(with[0].1, 0.5);
    assert_eq!(with[0].2, Some(PARAMS[changed].tunable.default as f32));
}

#[test]
fn no_value_straddles_a_read_of_239_bytes() {
    // Every parameter changed, so that every entry carries a default: the longest file.
    let values = |i: usize| defaults(i) + 1.0;
    for with_defaults in [false, true] {
        let q = ParamQuery {
            with_defaults,
            ..ParamQuery::default()
        };
        let b = param_pck(q, &values).unwrap();
        // Walk the entries as the decoder does, checking where each value's bytes lie.
        let mut at = 6;
        while at < b.len() {
            if b[at] == 0 {
                at += 1;
                continue;
            }
            let len = match b[at] & 0x0f {
                1 => 1,
                _ => 4,
            };
            let name_len = usize::from(b[at + 1] >> 4) + 1;
            let n = 1 + usize::from(with_defaults && b[at] >> 4 != 0);
            let last_value = at + 2 + name_len + (n - 1) * len;
            assert_eq!(
                last_value / DATA_LEN,
                (last_value + len - 1) / DATA_LEN,
                "a value at {last_value} crosses a read boundary"
            );
            at += 2 + name_len + n * len;
        }
        assert_eq!(decode_param_pck(&b).unwrap().len(), PARAMS.len());
    }
}

#[test]
fn start_and_count_cut_the_list_and_the_header_says_so() {
    let q = ParamQuery {
        start: 3,
        count: 4,
        ..ParamQuery::default()
    };
    let b = param_pck(q, &defaults).unwrap();
    assert_eq!(u16::from_le_bytes([b[2], b[3]]), 4);
    assert_eq!(usize::from(u16::from_le_bytes([b[4], b[5]])), PARAMS.len());
    let names: Vec<_> = decode_param_pck(&b)
        .unwrap()
        .into_iter()
        .map(|e| e.0)
        .collect();
    let want: Vec<_> = PARAMS[3..7].iter().map(|d| d.name.to_string()).collect();
    assert_eq!(names, want);
    let past = ParamQuery {
        start: PARAMS.len(),
        ..ParamQuery::default()
    };
    assert!(param_pck(past, &defaults).is_none());
}

#[test]
fn a_burst_read_gives_the_file_then_a_short_packet_and_eof() {
    let mut s = FtpServer::new(None);
    let file = fetch(&mut s, "@PARAM/param.pck?withdefaults=1");
    let q = ParamQuery {
        with_defaults: true,
        ..ParamQuery::default()
    };
    assert_eq!(file, param_pck(q, &defaults).unwrap());
    assert_eq!(s.open_sessions(), 0);

    // The open's ACK carries the size; each reply's seq is the request's + 1, in a burst +1 each.
    let mut s = FtpServer::new(None);
    let open = ask(&mut s, 0.0, 41, 3, op::OPEN_FILE_RO, 0, b"@PARAM/param.pck");
    assert_eq!(open[0].seq, 42);
    assert_eq!(open[0].session, 3);
    assert_eq!(open[0].req_opcode, op::OPEN_FILE_RO);
    let len = u32::from_le_bytes(open[0].body().try_into().unwrap()) as usize;
    assert_eq!(
        len,
        param_pck(ParamQuery::default(), &defaults).unwrap().len()
    );
    let burst = ask(&mut s, 0.0, 42, 3, op::BURST_READ_FILE, 0, &[]);
    let seqs: Vec<u16> = burst.iter().map(|r| r.seq).collect();
    let want: Vec<u16> = (43..43 + burst.len() as u16).collect();
    assert_eq!(seqs, want);
    let data = &burst[..burst.len() - 1];
    assert!(
        data[..data.len() - 1]
            .iter()
            .all(|r| r.size as usize == DATA_LEN && !r.burst_complete)
    );
    let last = data.last().unwrap();
    assert!(last.burst_complete && (last.size as usize) < DATA_LEN);
    let eof = burst.last().unwrap();
    assert_eq!(
        (eof.opcode, eof.body(), eof.offset as usize),
        (op::NAK, &[err::EOF][..], len)
    );
}

#[test]
fn a_long_file_comes_in_bursts_of_bounded_length() {
    let dir = tempfile::tempdir().unwrap();
    // Not a multiple of 239, longer than two bursts.
    let body: Vec<u8> = (0..40_000u32).map(|i| (i * 7 % 251) as u8).collect();
    std::fs::write(dir.path().join("run-1.mcap"), &body).unwrap();
    let mut s = FtpServer::new(Some(dir.path().to_path_buf()));
    assert_eq!(fetch(&mut s, "logs/run-1.mcap"), body);
    let mut s = FtpServer::new(Some(dir.path().to_path_buf()));
    ask(&mut s, 0.0, 0, 1, op::OPEN_FILE_RO, 0, b"/logs/run-1.mcap");
    let burst = ask(&mut s, 0.0, 1, 1, op::BURST_READ_FILE, 0, &[]);
    assert_eq!(burst.len(), BURST_PACKETS);
    assert!(burst.last().unwrap().burst_complete);
    // A file of exactly 239 × k bytes ends with a full packet and the EOF.
    std::fs::write(dir.path().join("even"), vec![5; DATA_LEN * 3]).unwrap();
    let mut s = FtpServer::new(Some(dir.path().to_path_buf()));
    assert_eq!(fetch(&mut s, "logs/even"), vec![5; DATA_LEN * 3]);
    // And an empty file.
    std::fs::write(dir.path().join("empty"), b"").unwrap();
    assert!(fetch(&mut s, "logs/empty").is_empty());
}

/// A server with a 40 kB log open (session 1) and its first burst (request 1) answered.
fn first_burst_of_a_40_kb_log() -> (tempfile::TempDir, FtpServer) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("run-1.mcap"), vec![3; 40_000]).unwrap();
    let mut s = FtpServer::new(Some(dir.path().to_path_buf()));
    ask(&mut s, 0.0, 0, 1, op::OPEN_FILE_RO, 0, b"/logs/run-1.mcap");
    let first = ask(&mut s, 0.0, 1, 1, op::BURST_READ_FILE, 0, &[]);
    assert_eq!(first.len(), BURST_PACKETS);
    (dir, s)
}

/// A client that times out on a slow link asks for the same burst again (same sequence
/// number): while the link still holds that burst's packets it gets nothing more, once the
/// link is clear and 2 s have passed without progress the burst again (it was lost), and a new
/// request its own burst.
#[test]
fn a_repeated_burst_is_not_sent_twice_while_the_first_is_on_its_way() {
    let (_dir, mut s) = first_burst_of_a_40_kb_log();
    s.set_waiting(20);
    assert!(ask(&mut s, 0.5, 1, 1, op::BURST_READ_FILE, 0, &[]).is_empty());
    // pymavlink resumes at what it has: the same request number, a later offset.
    assert!(ask(&mut s, 1.0, 1, 1, op::BURST_READ_FILE, 2390, &[]).is_empty());
    s.set_waiting(0);
    // Sent again once it has been stuck there for 2 s (see the next test).
    let again = ask(&mut s, 3.5, 1, 1, op::BURST_READ_FILE, 2390, &[]);
    assert_eq!((again.len(), again[0].offset), (BURST_PACKETS, 2390));
    // Frames wait for the link: the same request again, long after its last progress, is not
    // answered either.
    s.set_waiting(20);
    assert!(ask(&mut s, 10.0, 1, 1, op::BURST_READ_FILE, 2390, &[]).is_empty());
    // The next burst while frames wait: a new request (the continuation), answered.
    let seq = 1 + BURST_PACKETS as u16 + 1;
    let offset = 2390 + (BURST_PACKETS * DATA_LEN) as u32;
    let next = ask(&mut s, 10.5, seq, 1, op::BURST_READ_FILE, offset, &[]);
    assert_eq!((next[0].seq, next[0].offset), (seq + 1, offset));
}

/// On a link slower than the client's patience the client asks for the same burst again
/// every 0.5 s from what it has (pymavlink's retry), while the burst's packets are still
/// arriving: as long as what it has grows inside the burst, or for 2 s after it last grew,
/// the rest is on its way and nothing is sent again; asked again from the same place after
/// that, the rest was lost and is sent again. (Measured against pymavlink's own client through
/// a 5760 B/s radio: answering each such retry put a second copy behind the first, with
/// sequence numbers the client had moved past, and it gave up: tests/python/test_ftp_radio.py.)
#[test]
fn a_burst_still_arriving_is_not_sent_again_but_a_lost_tail_is() {
    let (_dir, mut s) = first_burst_of_a_40_kb_log();
    // Every frame has left the link's queue (the kernel and the radio hold the rest).
    s.set_waiting(0);
    // A slow radio's latency: nothing yet, twice.
    for (t, offset) in [(0.5, 0), (1.0, 0), (1.5, 478), (2.0, 1673), (2.5, 3107)] {
        assert!(
            ask(&mut s, t, 1, 1, op::BURST_READ_FILE, offset, &[]).is_empty(),
            "asked again from {offset} at {t} s while the burst is arriving"
        );
    }
    // Stuck at the same offset: patience for 2 s after the last progress (2.5 s), then the
    // rest again.
    for t in [3.0, 3.5, 4.0] {
        assert!(ask(&mut s, t, 1, 1, op::BURST_READ_FILE, 3107, &[]).is_empty());
    }
    let again = ask(&mut s, 4.5, 1, 1, op::BURST_READ_FILE, 3107, &[]);
    assert_eq!(again[0].offset, 3107);
    assert_eq!(again[0].seq, 2);
    // Past the burst's end it is a request for more data, answered.
    let (_dir, mut s) = first_burst_of_a_40_kb_log();
    let end = (BURST_PACKETS * DATA_LEN) as u32;
    let more = ask(&mut s, 0.5, 1, 1, op::BURST_READ_FILE, end, &[]);
    assert_eq!(more[0].offset, end);
}

/// Bursts follow the link: the client's return for more says how fast the last one crossed
/// it, and the next is as long as 1.5 s of that (8 to 128 packets).
#[test]
fn bursts_are_as_long_as_the_link_carries_in_a_second_and_a_half() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("run-1.mcap"), vec![3; 200_000]).unwrap();
    // (seconds the client takes to come back, the next burst's length)
    for (back_s, want) in [
        (1.3, 18),
        (0.05, MAX_BURST_PACKETS),
        (10.0, MIN_BURST_PACKETS),
    ] {
        let mut s = FtpServer::new(Some(dir.path().to_path_buf()));
        ask(&mut s, 0.0, 0, 1, op::OPEN_FILE_RO, 0, b"/logs/run-1.mcap");
        let first = ask(&mut s, 0.0, 1, 1, op::BURST_READ_FILE, 0, &[]);
        assert_eq!(first.len(), BURST_PACKETS);
        let seq = 1 + BURST_PACKETS as u16 + 1;
        let offset = (BURST_PACKETS * DATA_LEN) as u32;
        let next = ask(&mut s, back_s, seq, 1, op::BURST_READ_FILE, offset, &[]);
        assert_eq!(next.len(), want, "back after {back_s} s");
        assert!(next.last().unwrap().burst_complete);
        // A request that is no continuation (a gap re-read) keeps the length.
        let gap = ask(&mut s, back_s + 5.0, 900, 1, op::BURST_READ_FILE, 0, &[]);
        assert_eq!(gap.len(), want);
    }
}

#[test]
fn listings_show_the_tree_and_the_logs_with_sizes() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("b.mcap"), vec![1; 1234]).unwrap();
    std::fs::write(dir.path().join("a.mcap"), vec![1; 10]).unwrap();
    std::fs::create_dir(dir.path().join("old")).unwrap();
    let mut s = FtpServer::new(Some(dir.path().to_path_buf()));
    let root = ask(&mut s, 0.0, 0, 0, op::LIST_DIRECTORY, 0, b"/");
    assert_eq!(root[0].body(), b"D@PARAM\0Dlogs\0");
    // The log folder's own regular files (no sub-folders).
    let logs = ask(&mut s, 0.0, 1, 0, op::LIST_DIRECTORY, 0, b"logs");
    assert_eq!(logs[0].body(), b"Fa.mcap\t10\0Fb.mcap\t1234\0");
    // The offset counts entries; past the last, EOF.
    let tail = ask(&mut s, 0.0, 2, 0, op::LIST_DIRECTORY, 1, b"logs");
    assert_eq!(tail[0].body(), b"Fb.mcap\t1234\0");
    let end = ask(&mut s, 0.0, 3, 0, op::LIST_DIRECTORY, 2, b"logs");
    assert_eq!((end[0].opcode, end[0].body()), (op::NAK, &[err::EOF][..]));
    // With times: a third field, the modification time in Unix seconds.
    let timed = ask(&mut s, 0.0, 4, 0, op::LIST_DIRECTORY_WITH_TIME, 0, b"logs");
    let text = String::from_utf8(timed[0].body().to_vec()).unwrap();
    let first: Vec<&str> = text.split('\0').next().unwrap().split('\t').collect();
    assert_eq!(first[..2], ["Fa.mcap", "10"]);
    assert!(first[2].parse::<u64>().unwrap() > 1_600_000_000);
    // Without a log directory there is no `logs`.
    let mut bare = FtpServer::new(None);
    assert_eq!(
        ask(&mut bare, 0.0, 0, 0, op::LIST_DIRECTORY, 0, b"")[0].body(),
        b"D@PARAM\0"
    );
    let p = ask(&mut bare, 0.0, 1, 0, op::LIST_DIRECTORY, 0, b"@PARAM");
    assert!(p[0].body().starts_with(b"Fparam.pck\t"));
}

#[test]
fn a_long_listing_comes_in_pages_of_whole_entries() {
    let dir = tempfile::tempdir().unwrap();
    for i in 0..40 {
        std::fs::write(dir.path().join(format!("flight-{i:03}.mcap")), b"x").unwrap();
    }
    let mut s = FtpServer::new(Some(dir.path().to_path_buf()));
    let mut names = Vec::new();
    for seq in 0.. {
        let r = ask(
            &mut s,
            0.0,
            seq,
            0,
            op::LIST_DIRECTORY,
            names.len() as u32,
            b"logs",
        );
        if r[0].opcode == op::NAK {
            assert_eq!(r[0].body(), [err::EOF]);
            break;
        }
        assert!(r[0].size as usize <= DATA_LEN);
        let text = String::from_utf8(r[0].body().to_vec()).unwrap();
        names.extend(
            text.split('\0')
                .filter(|e| !e.is_empty())
                .map(str::to_string),
        );
    }
    assert_eq!(names.len(), 40);
    assert_eq!(names[39], "Fflight-039.mcap\t1");
}

#[test]
fn paths_cannot_leave_the_log_directory() {
    let outside = tempfile::tempdir().unwrap();
    std::fs::write(outside.path().join("secret"), b"key").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let logs = dir.path().join("logs");
    std::fs::create_dir(&logs).unwrap();
    std::os::unix::fs::symlink(outside.path().join("secret"), logs.join("link")).unwrap();
    let mut s = FtpServer::new(Some(logs));
    for (k, path) in [
        "logs/../logs/link",
        "logs/..",
        "logs/./x",
        "logs/link",
        "/etc/passwd",
        "../secret",
        "logs//x",
    ]
    .iter()
    .enumerate()
    {
        let r = ask(
            &mut s,
            0.0,
            k as u16 * 2,
            9,
            op::OPEN_FILE_RO,
            0,
            path.as_bytes(),
        );
        assert_eq!(
            (r[0].opcode, r[0].body()),
            (op::NAK, &[err::FILE_NOT_FOUND][..]),
            "{path}"
        );
    }
    // A NUL inside the path is refused as a bad size.
    let r = ask(&mut s, 0.0, 100, 9, op::OPEN_FILE_RO, 0, b"logs/a\0b");
    assert_eq!(r[0].body(), [err::INVALID_DATA_SIZE]);
    // Nothing is written: every write opcode answers "protected".
    for (k, o) in [
        op::CREATE_FILE,
        op::REMOVE_FILE,
        op::RENAME,
        op::OPEN_FILE_WO,
        op::TRUNCATE_FILE,
    ]
    .into_iter()
    .enumerate()
    {
        let r = ask(&mut s, 0.0, 200 + k as u16, 9, o, 0, b"logs/link");
        assert_eq!(r[0].body(), [err::FILE_PROTECTED]);
    }
    assert_eq!(
        std::fs::read(outside.path().join("secret")).unwrap(),
        b"key"
    );
    // An opcode nobody knows.
    assert_eq!(
        ask(&mut s, 0.0, 300, 9, 77, 0, b"")[0].body(),
        [err::UNKNOWN_COMMAND]
    );
}

#[test]
fn only_the_log_folders_regular_files_are_served_and_big_ones_are_not_hashed() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("old")).unwrap();
    std::fs::write(dir.path().join("old/inner.mcap"), b"x").unwrap();
    nix::unistd::mkfifo(&dir.path().join("pipe"), nix::sys::stat::Mode::S_IRWXU).unwrap();
    std::fs::write(
        dir.path().join("big.mcap"),
        vec![0u8; CRC_MAX_BYTES as usize + 1],
    )
    .unwrap();
    let mut s = FtpServer::new(Some(dir.path().to_path_buf()));
    // A sub-folder's file is not reachable; a FIFO is refused at once (opening it would block).
    let r = ask(
        &mut s,
        0.0,
        0,
        1,
        op::OPEN_FILE_RO,
        0,
        b"logs/old/inner.mcap",
    );
    assert_eq!(r[0].body(), [err::FILE_NOT_FOUND]);
    let r = ask(&mut s, 0.0, 2, 1, op::OPEN_FILE_RO, 0, b"logs/pipe");
    assert_eq!(r[0].body(), [err::FAIL]);
    let r = ask(&mut s, 0.0, 4, 1, op::CALC_FILE_CRC32, 0, b"logs/pipe");
    assert_eq!(r[0].body(), [err::FAIL]);
    // A log too big to hash within a control step is refused; it still downloads.
    let r = ask(&mut s, 0.0, 6, 1, op::CALC_FILE_CRC32, 0, b"logs/big.mcap");
    assert_eq!(r[0].body(), [err::FAIL]);
    let r = ask(&mut s, 0.0, 8, 1, op::OPEN_FILE_RO, 0, b"logs/big.mcap");
    assert_eq!(r[0].opcode, op::ACK);
    // The listing has the regular file only.
    let l = ask(&mut s, 0.0, 10, 2, op::LIST_DIRECTORY, 0, b"logs");
    assert_eq!(
        l[0].body(),
        format!("Fbig.mcap\t{}\0", CRC_MAX_BYTES + 1).as_bytes()
    );
}

#[test]
fn the_last_reply_cache_is_bounded_whoever_asks() {
    let mut s = FtpServer::new(None);
    for sys in 0..=255u8 {
        let who = Peer {
            link: LinkId(0),
            system: sys,
            component: 1,
        };
        s.handle(
            0.0,
            who,
            &Packet::request(0, 0, op::NONE, 0, &[]),
            &defaults,
        );
    }
    assert!(s.last.len() <= LAST_REPLIES, "{}", s.last.len());
}

#[test]
fn a_repeated_request_gets_the_same_reply_not_a_second_open() {
    let mut s = FtpServer::new(None);
    let a = ask(
        &mut s,
        0.0,
        10,
        4,
        op::OPEN_FILE_RO,
        0,
        PARAM_FILE.as_bytes(),
    );
    let b = ask(
        &mut s,
        0.5,
        10,
        4,
        op::OPEN_FILE_RO,
        0,
        PARAM_FILE.as_bytes(),
    );
    assert_eq!(a, b);
    assert_eq!(a[0].opcode, op::ACK);
    // A new request in the same session that opens again is refused: one file per session.
    let c = ask(
        &mut s,
        1.0,
        11,
        4,
        op::OPEN_FILE_RO,
        0,
        PARAM_FILE.as_bytes(),
    );
    assert_eq!(c[0].body(), [err::FAIL]);
    // Reads in a session nobody opened.
    let d = ask(&mut s, 1.0, 12, 5, op::READ_FILE, 0, &[]);
    assert_eq!(d[0].body(), [err::INVALID_SESSION]);
    // ReadFile gives the asked bytes at the offset.
    let e = s.handle(
        1.0,
        GCS,
        &Packet {
            size: 20,
            ..Packet::request(13, 4, op::READ_FILE, 6, &[])
        },
        &defaults,
    );
    let file = param_pck(ParamQuery::default(), &defaults).unwrap();
    assert_eq!(e[0].body(), &file[6..26]);
    assert_eq!(e[0].offset, 6);
}

#[test]
fn sessions_are_bounded_taken_over_when_idle_and_closed_when_abandoned() {
    let mut s = FtpServer::new(None);
    for id in 0..5 {
        let r = ask(
            &mut s,
            0.0,
            u16::from(id),
            id,
            op::OPEN_FILE_RO,
            0,
            PARAM_FILE.as_bytes(),
        );
        assert_eq!(r[0].opcode, op::ACK);
    }
    let full = ask(
        &mut s,
        1.0,
        20,
        5,
        op::OPEN_FILE_RO,
        0,
        PARAM_FILE.as_bytes(),
    );
    assert_eq!(full[0].body(), [err::NO_SESSIONS_AVAILABLE]);
    // After 3 s idle the oldest is taken.
    let later = ask(
        &mut s,
        3.5,
        21,
        5,
        op::OPEN_FILE_RO,
        0,
        PARAM_FILE.as_bytes(),
    );
    assert_eq!(later[0].opcode, op::ACK);
    assert_eq!(s.open_sessions(), 5);
    // After 20 s, all are gone.
    ask(&mut s, 30.0, 22, 0, op::NONE, 0, &[]);
    assert_eq!(s.open_sessions(), 0);
    // ResetSessions closes the client's sessions.
    ask(
        &mut s,
        31.0,
        23,
        1,
        op::OPEN_FILE_RO,
        0,
        PARAM_FILE.as_bytes(),
    );
    assert_eq!(
        ask(&mut s, 31.0, 24, 0, op::RESET_SESSIONS, 0, &[])[0].opcode,
        op::ACK
    );
    assert_eq!(s.open_sessions(), 0);
}

#[test]
fn the_crc_is_ardupilots() {
    // zlib.crc32(b"123456789", 0xffffffff) ^ 0xffffffff, as MAVProxy computes it.
    assert_eq!(ardupilot_crc32(b"123456789"), 0x2dfd_2d88);
    let mut s = FtpServer::new(None);
    let r = ask(
        &mut s,
        0.0,
        0,
        0,
        op::CALC_FILE_CRC32,
        0,
        PARAM_FILE.as_bytes(),
    );
    let want = ardupilot_crc32(&param_pck(ParamQuery::default(), &defaults).unwrap());
    assert_eq!(r[0].body(), want.to_le_bytes());
}

#[test]
fn a_packet_survives_its_payload() {
    let mut p = Packet::request(0xBEEF, 7, op::BURST_READ_FILE, 0x0102_0304, b"abc");
    p.burst_complete = true;
    let bytes = p.encode();
    assert_eq!(bytes[..12], [0xEF, 0xBE, 7, 15, 3, 0, 1, 0, 4, 3, 2, 1]);
    assert_eq!(Packet::parse(&bytes), p);
}
