use proptest::prelude::*;

use super::*;
use crate::devices::testutil::for_every_split;

#[test]
fn commands_encode_as_the_manual_writes_them() {
    let cases = [
        (
            Command::Go {
                channel: 1,
                value: 500,
            },
            "!G 1 500\r",
        ),
        (
            Command::Go {
                channel: 2,
                value: -1000,
            },
            "!G 2 -1000\r",
        ),
        (
            Command::Motors {
                ch1: 300,
                ch2: -300,
            },
            "!M 300 -300\r",
        ),
        (Command::EmergencyStop, "!EX\r"),
        (Command::Release, "!MG\r"),
        (Command::Watchdog { ms: 500 }, "^RWD 500\r"),
        (Command::EchoOff(true), "^ECHOF 1\r"),
        (Command::Query(Query::FaultFlags), "?FF\r"),
        (Command::Query(Query::MotorAmps), "?A\r"),
        (Command::Query(Query::Volts), "?V\r"),
        (Command::Query(Query::Speed(None)), "?S\r"),
        (Command::Query(Query::Speed(Some(2))), "?S 2\r"),
    ];
    for (c, bytes) in cases {
        assert_eq!(c.encode().unwrap(), bytes);
        assert_eq!(Command::parse(bytes.trim_end()), Ok(c));
    }
}

#[test]
fn out_of_range_commands_are_errors() {
    assert_eq!(
        Command::Go {
            channel: 0,
            value: 1
        }
        .encode(),
        Err(RoboteqError::Channel(0))
    );
    assert!(matches!(
        Command::Motors { ch1: 1001, ch2: 0 }.encode(),
        Err(RoboteqError::Range { got: 1001, .. })
    ));
    assert!(Command::Watchdog { ms: 70_000 }.encode().is_err());
    for bad in ["!G 1", "!G 3 5", "!G 1 2000", "!X", "?Q", "", "!M a b"] {
        assert!(Command::parse(bad).is_err(), "{bad}");
    }
    assert_eq!(
        Command::parse("!g 1 5"),
        Ok(Command::Go {
            channel: 1,
            value: 5
        })
    );
}

/// A controller conversation with echo on, as the bytes come off the wire.
const CONVERSATION: &[u8] = b"^RWD 500\r+\r!G 1 250\r+\r!G 2 -250\r-\r?FF\rFF=0\r?V\rV=135:245:4980\r?A\rA=100:200\r\x06?S\rS=12:-12\r";

fn expected() -> Vec<Reply> {
    let v = |k: &str, vals: &[i64]| Reply::Value {
        key: k.into(),
        values: vals.to_vec(),
    };
    vec![
        Reply::Echo("^RWD 500".into()),
        Reply::Ack,
        Reply::Echo("!G 1 250".into()),
        Reply::Ack,
        Reply::Echo("!G 2 -250".into()),
        Reply::Nack,
        Reply::Echo("?FF".into()),
        v("FF", &[0]),
        Reply::Echo("?V".into()),
        v("V", &[135, 245, 4980]),
        Reply::Echo("?A".into()),
        v("A", &[100, 200]),
        Reply::Presence,
        Reply::Echo("?S".into()),
        v("S", &[12, -12]),
    ]
}

#[test]
fn every_chunk_split_gives_the_same_replies() {
    let want: Vec<_> = expected().into_iter().map(Ok).collect();
    for_every_split(CONVERSATION, |chunks| {
        let mut d = RoboteqDecoder::new();
        let got: Vec<_> = chunks.iter().flat_map(|c| d.feed(c)).collect();
        assert_eq!(got, want, "{chunks:?}");
    });
}

#[test]
fn bad_replies_are_counted_and_skipped() {
    let mut d = RoboteqDecoder::new();
    let mut bytes = b"FF=x\rhello\r=5\r".to_vec();
    bytes.extend_from_slice(&[b'A'; 100]);
    bytes.extend_from_slice(b"\rAB\x01CD\r+\r");
    let got = d.feed(&bytes);
    assert_eq!(
        got,
        vec![
            Err(RoboteqError::Unrecognised("FF=x".into())),
            Err(RoboteqError::Unrecognised("hello".into())),
            Err(RoboteqError::Unrecognised("=5".into())),
            Err(RoboteqError::Overlong),
            Err(RoboteqError::Binary(1)),
            Ok(Reply::Ack),
        ]
    );
    assert_eq!(d.stats().rejected, 5);
    assert_eq!(d.stats().messages, 1);
}

#[test]
fn fault_flags_name_their_bits() {
    assert_eq!(
        FaultFlags(1 | 16).names(),
        vec!["overheat", "emergency stop"]
    );
    assert!(FaultFlags(0).is_clear());
}

fn arb_command() -> impl Strategy<Value = Command> {
    prop_oneof![
        (1u8..=2, -1000i32..=1000).prop_map(|(channel, value)| Command::Go { channel, value }),
        (-1000i32..=1000, -1000i32..=1000).prop_map(|(ch1, ch2)| Command::Motors { ch1, ch2 }),
        Just(Command::EmergencyStop),
        Just(Command::Release),
        (0u32..=65_000).prop_map(|ms| Command::Watchdog { ms }),
        any::<bool>().prop_map(Command::EchoOff),
        Just(Command::Query(Query::FaultFlags)),
        Just(Command::Query(Query::MotorAmps)),
        Just(Command::Query(Query::Volts)),
        prop::option::of(1u8..=2).prop_map(|c| Command::Query(Query::Speed(c))),
    ]
}

proptest! {
    #[test]
    fn commands_round_trip(c in arb_command()) {
        let bytes = c.encode().unwrap();
        prop_assert!(bytes.ends_with('\r'));
        prop_assert_eq!(Command::parse(bytes.trim_end()), Ok(c));
    }

    #[test]
    fn replies_round_trip(key in "[A-Z]{1,3}", values in prop::collection::vec(-100_000i64..100_000, 1..4)) {
        let r = Reply::Value { key, values };
        prop_assert_eq!(RoboteqDecoder::new().feed(r.encode().as_bytes()), vec![Ok(r)]);
    }

    #[test]
    fn never_panics_on_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        let mut d = RoboteqDecoder::new();
        let got = d.feed(&bytes);
        prop_assert_eq!(d.stats().messages + d.stats().rejected, got.len() as u64);
        let text = String::from_utf8_lossy(&bytes);
        let _ = Command::parse(&text);
    }
}
