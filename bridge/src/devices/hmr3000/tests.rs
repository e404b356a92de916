use proptest::prelude::*;

use super::*;
use crate::devices::testutil::for_every_split;

const LOG: &str = "$HCHDG,85.8,0.0,E,0.0,E*77\r\n\
$HCHDT,86.2,T*15\r\n\
$PTNTHPR,85.9,N,-0.9,N,0.8,N*2C\r\n\
$PTNTHPR,,N,-1.5,N,,P*03\r\n\
$PTNTHPR,,P,0.3,N,0.1,N*06\r\n\
$PTNTHPR,72.9,N,-1.6,N,-29.6,O*33\r\n\
#!0000*21\r\n";

fn hpr(
    h: Option<f64>,
    hs: HprStatus,
    p: Option<f64>,
    ps: HprStatus,
    r: Option<f64>,
    rs: HprStatus,
) -> CompassMessage {
    CompassMessage::Hpr(Hpr {
        heading_deg: h,
        heading_status: hs,
        pitch_deg: p,
        pitch_status: ps,
        roll_deg: r,
        roll_status: rs,
    })
}

fn expected() -> Vec<CompassMessage> {
    use HprStatus::*;
    vec![
        CompassMessage::Hdg(Hdg {
            heading_deg: Some(85.8),
            deviation_deg: Some(0.0),
            variation_deg: Some(0.0),
        }),
        CompassMessage::Hdt(HeadingTrue {
            heading_deg: Some(86.2),
        }),
        hpr(Some(85.9), Normal, Some(-0.9), Normal, Some(0.8), Normal),
        hpr(None, Normal, Some(-1.5), Normal, None, HighAlarm),
        hpr(None, HighAlarm, Some(0.3), Normal, Some(0.1), Normal),
        hpr(
            Some(72.9),
            Normal,
            Some(-1.6),
            Normal,
            Some(-29.6),
            HighWarning,
        ),
        CompassMessage::Reply(ConfigReply::Ok),
    ]
}

#[test]
fn golden_log_parses_as_expected() {
    let got: Vec<_> = Hmr3000Decoder::new()
        .feed(LOG.as_bytes())
        .into_iter()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(got, expected());
}

#[test]
fn every_chunk_split_gives_the_same_messages() {
    let want: Vec<_> = expected().into_iter().map(Ok).collect();
    for_every_split(LOG.as_bytes(), |chunks| {
        let mut d = Hmr3000Decoder::new();
        let got: Vec<_> = chunks.iter().flat_map(|c| d.feed(c)).collect();
        assert_eq!(got, want, "{chunks:?}");
    });
}

#[test]
fn alarms_make_the_reading_invalid_and_warnings_keep_it() {
    let got: Vec<_> = Hmr3000Decoder::new().feed(LOG.as_bytes());
    let readings: Vec<_> = got
        .iter()
        .filter_map(|r| match r {
            Ok(CompassMessage::Hpr(h)) => Some((h.reading(), h.status())),
            _ => None,
        })
        .collect();
    assert_eq!(
        readings,
        vec![
            (CompassReading::new(85.9), CompassStatus::Normal),
            (CompassReading::alarm(), CompassStatus::Normal),
            (CompassReading::alarm(), CompassStatus::Alarm),
            (CompassReading::warned(72.9), CompassStatus::Normal),
        ]
    );
}

#[test]
fn bad_lines_are_refused_with_reasons() {
    let mut d = Hmr3000Decoder::new();
    let mut s = String::from("$PTNTHPR,85.9,N,-0.9,N,0.8,N*2D\r\n");
    s += &frame('$', "PTNTHPR,85.9,X,-0.9,N,0.8,N");
    s += &frame('$', "PTNTHPR,85.9,N,-0.9,N");
    s += &frame('$', "PTNTHPR,abc,N,-0.9,N,0.8,N");
    s += &frame('$', "HCHDG,85.8,0.0,Q,0.0,E");
    s += &frame('$', "XXABC,1");
    s += &frame('#', "!0103");
    s += &frame('$', &format!("PTNTHPR,{}", "9".repeat(MAX_LINE_LEN)));
    let got = d.feed(s.as_bytes());
    assert!(matches!(
        got[0],
        Err(HmrError::Frame(FrameError::ChecksumMismatch { .. }))
    ));
    assert!(matches!(&got[1], Err(HmrError::Field { field, .. }) if *field == "heading status"));
    assert!(matches!(
        got[2],
        Err(HmrError::FieldCount {
            got: 5,
            expected: 7,
            ..
        })
    ));
    assert!(matches!(&got[3], Err(HmrError::Field { field, .. }) if *field == "heading"));
    assert!(matches!(&got[4], Err(HmrError::Field { field, .. }) if *field == "deviation"));
    assert!(matches!(&got[5], Err(HmrError::Unsupported(_))));
    assert_eq!(
        got[6],
        Ok(CompassMessage::Reply(ConfigReply::Error("0103".into())))
    );
    assert_eq!(
        got[7],
        Err(HmrError::Frame(FrameError::Overlong { max: MAX_LINE_LEN }))
    );
    assert_eq!(got.len(), 8);
    assert_eq!(d.stats().messages, 1);
    assert_eq!(d.stats().rejected, 7);
}

#[test]
fn configuration_commands_have_nmea_checksums() {
    let bytes: Vec<String> = hpr_10hz_commands().iter().map(|c| c.encode()).collect();
    assert_eq!(bytes, ["#BAA=0*4F\r\n", "#BAB=0*4C\r\n", "#BAD=600*4C\r\n"]);
    assert_eq!(Command::Query(Sentence::Hdg).encode(), "$TNHCQ,HDG*27\r\n");
    assert_eq!(Command::Query(Sentence::Hdt).encode(), "$TNHCQ,HDT*34\r\n");
}

#[test]
fn commands_decode_on_the_simulators_side() {
    let mut f = LineFramer::new(b"$#", MAX_LINE_LEN);
    let all = [
        hpr_10hz_commands().to_vec(),
        vec![
            Command::Query(Sentence::Hpr),
            Command::Query(Sentence::Hdg),
            Command::Query(Sentence::Hdt),
        ],
    ]
    .concat();
    for c in all {
        let lines: Vec<_> = c.encode().bytes().filter_map(|b| f.push(b)).collect();
        assert_eq!(lines.len(), 1);
        assert_eq!(Command::decode(&lines[0].clone().unwrap()), Ok(c));
    }
}

fn arb_status() -> impl Strategy<Value = HprStatus> {
    prop::sample::select(vec![
        HprStatus::LowAlarm,
        HprStatus::LowWarning,
        HprStatus::Normal,
        HprStatus::HighWarning,
        HprStatus::HighAlarm,
        HprStatus::Tuning,
    ])
}

fn tenth(x: Option<f64>) -> Option<f64> {
    x.map(|v| (v * 10.0).round() / 10.0)
}

proptest! {
    #[test]
    fn hpr_round_trips(
        h in prop::option::of(0.0..359.9f64), hs in arb_status(),
        p in prop::option::of(-90.0..90.0f64), ps in arb_status(),
        r in prop::option::of(-90.0..90.0f64), rs in arb_status(),
    ) {
        let m = Hpr {
            heading_deg: tenth(h), heading_status: hs,
            pitch_deg: tenth(p), pitch_status: ps,
            roll_deg: tenth(r), roll_status: rs,
        };
        let got = Hmr3000Decoder::new().feed(encode_hpr(&m).as_bytes());
        prop_assert_eq!(got, vec![Ok(CompassMessage::Hpr(m))]);
    }

    #[test]
    fn hdg_round_trips(h in 0.0..359.9f64, dev in -20.0..20.0f64, var in -20.0..20.0f64) {
        let m = Hdg { heading_deg: tenth(Some(h)), deviation_deg: tenth(Some(dev)), variation_deg: tenth(Some(var)) };
        let got = Hmr3000Decoder::new().feed(encode_hdg(&m).as_bytes());
        // -0.0 prints as 0.0,E: compare as numbers.
        let Ok(CompassMessage::Hdg(d)) = got[0].clone() else { panic!("{got:?}") };
        prop_assert_eq!(d.heading_deg, m.heading_deg);
        prop_assert!((d.deviation_deg.unwrap() - m.deviation_deg.unwrap()).abs() < 1e-9);
        prop_assert!((d.variation_deg.unwrap() - m.variation_deg.unwrap()).abs() < 1e-9);
    }

    #[test]
    fn core_readings_round_trip(h in 0.0..359.94f64, valid: bool, s in 0u8..3) {
        let status = [CompassStatus::Normal, CompassStatus::Warning, CompassStatus::Alarm][s as usize];
        let reading = CompassReading { heading_deg: h, valid, warning: status == CompassStatus::Warning };
        let got = Hmr3000Decoder::new().feed(encode_hpr(&Hpr::from_reading(reading, status)).as_bytes());
        let Ok(CompassMessage::Hpr(d)) = got[0].clone() else { panic!("{got:?}") };
        prop_assert_eq!(d.status(), status);
        let back = d.reading();
        prop_assert_eq!(back.valid, valid && status != CompassStatus::Alarm);
        prop_assert_eq!(back.warning, back.valid && status == CompassStatus::Warning);
        if back.valid {
            prop_assert!((back.heading_deg - h).abs() <= 0.05 + 1e-9);
        }
    }

    #[test]
    fn never_panics_on_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        let mut d = Hmr3000Decoder::new();
        let got = d.feed(&bytes);
        prop_assert_eq!(d.stats().messages + d.stats().rejected, got.len() as u64);
    }

    #[test]
    fn never_panics_on_near_miss_text(s in "[$#]PTNTHPR,[0-9.,NLMOPC-]{0,40}\\*[0-9A-F]{2}\r\n") {
        let _ = Hmr3000Decoder::new().feed(s.as_bytes());
    }
}
