use proptest::prelude::*;

use super::*;
use crate::devices::testutil::for_every_split;

const GGA_FIXED: &str =
    "$GPGGA,123519.00,3852.1234567,N,03512.7654321,E,4,14,0.7,1075.123,M,36.5,M,1.0,0001*72\r\n";
const GGA_FLOAT: &str =
    "$GPGGA,123519.00,3852.1234567,N,03512.7654321,E,5,12,0.9,1075.123,M,36.5,M,1.0,0001*7B\r\n";
const RMC: &str =
    "$GPRMC,123519.00,A,3852.1234567,N,03512.7654321,E,2.10,45.3,150620,5.6,E,R*20\r\n";
const VTG: &str = "$GPVTG,45.3,T,39.7,M,2.10,N,3.89,K,R*3E\r\n";
const GST: &str = "$GPGST,172814.0,0.006,0.023,0.020,273.6,0.023,0.020,0.031*6A\r\n";

fn lat() -> f64 {
    38.0 + 52.1234567 / 60.0
}
fn lon() -> f64 {
    35.0 + 12.7654321 / 60.0
}

fn decode_all(bytes: &[u8]) -> Vec<Result<GpsMessage, NmeaError>> {
    NmeaDecoder::new().feed(bytes)
}

fn expected_gga(quality: FixQuality, sats: u32, hdop: f64) -> Gga {
    Gga {
        utc_s: Some(12.0 * 3600.0 + 35.0 * 60.0 + 19.0),
        position: Some(LatLon {
            lat_deg: lat(),
            lon_deg: lon(),
        }),
        quality,
        satellites: Some(sats),
        hdop: Some(hdop),
        altitude_m: Some(1075.123),
        geoid_separation_m: Some(36.5),
        age_of_corrections_s: Some(1.0),
        station_id: Some(1),
    }
}

/// The golden log: the PROTOCOLS.md sentences and their expected parses.
fn golden() -> (String, Vec<GpsMessage>) {
    let log = [GGA_FIXED, GGA_FLOAT, RMC, VTG, GST].concat();
    let expected = vec![
        GpsMessage::Gga(expected_gga(FixQuality::RtkFixed, 14, 0.7)),
        GpsMessage::Gga(expected_gga(FixQuality::RtkFloat, 12, 0.9)),
        GpsMessage::Rmc(Rmc {
            utc_s: Some(45319.0),
            valid: true,
            position: Some(LatLon {
                lat_deg: lat(),
                lon_deg: lon(),
            }),
            speed_knots: Some(2.1),
            course_deg: Some(45.3),
            mode: Some(FixQuality::RtkFixed),
        }),
        GpsMessage::Vtg(Vtg {
            course_deg: Some(45.3),
            speed_knots: Some(2.1),
        }),
        GpsMessage::Gst(Gst {
            utc_s: Some(17.0 * 3600.0 + 28.0 * 60.0 + 14.0),
            rms: Some(0.006),
            lat_sigma_m: Some(0.023),
            lon_sigma_m: Some(0.020),
            alt_sigma_m: Some(0.031),
        }),
    ];
    (log, expected)
}

fn close(a: &GpsMessage, b: &GpsMessage) -> bool {
    // Positions go through minutes / 60: compare to 1e-12 deg, the rest exactly.
    match (a, b) {
        (GpsMessage::Gga(x), GpsMessage::Gga(y)) => {
            let (p, q) = (x.position.unwrap(), y.position.unwrap());
            (p.lat_deg - q.lat_deg).abs() < 1e-12
                && (p.lon_deg - q.lon_deg).abs() < 1e-12
                && Gga {
                    position: None,
                    ..*x
                } == Gga {
                    position: None,
                    ..*y
                }
        }
        (GpsMessage::Rmc(x), GpsMessage::Rmc(y)) => {
            let (p, q) = (x.position.unwrap(), y.position.unwrap());
            (p.lat_deg - q.lat_deg).abs() < 1e-12
                && (p.lon_deg - q.lon_deg).abs() < 1e-12
                && Rmc {
                    position: None,
                    ..*x
                } == Rmc {
                    position: None,
                    ..*y
                }
        }
        _ => a == b,
    }
}

#[test]
fn golden_log_parses_as_expected() {
    let (log, expected) = golden();
    let got: Vec<GpsMessage> = decode_all(log.as_bytes())
        .into_iter()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(got.len(), expected.len());
    for (g, e) in got.iter().zip(&expected) {
        assert!(close(g, e), "{g:?} != {e:?}");
    }
}

#[test]
fn every_chunk_split_gives_the_same_messages() {
    let (log, expected) = golden();
    let mut runs = 0;
    for_every_split(log.as_bytes(), |chunks| {
        let mut d = NmeaDecoder::new();
        let got: Vec<_> = chunks.iter().flat_map(|c| d.feed(c)).collect();
        assert_eq!(got.len(), expected.len(), "{chunks:?}");
        for (g, e) in got.iter().zip(&expected) {
            assert!(close(g.as_ref().unwrap(), e));
        }
        assert_eq!(d.stats().rejected, 0);
        runs += 1;
    });
    assert!(runs > 400);
}

#[test]
fn every_three_way_split_of_a_short_stream() {
    // The golden log is too long for every three-way split; two sentences are not.
    let log = [GST, GGA_FIXED].concat();
    assert!(log.len() <= 200);
    let mut runs = 0;
    for_every_split(log.as_bytes(), |chunks| {
        let mut d = NmeaDecoder::new();
        let got: Vec<_> = chunks.iter().flat_map(|c| d.feed(c)).collect();
        assert_eq!(got.len(), 2);
        assert!(matches!(got[0], Ok(GpsMessage::Gst(_))));
        assert!(matches!(got[1], Ok(GpsMessage::Gga(_))));
        runs += 1;
    });
    assert!(runs > 10_000, "{runs}");
}

#[test]
fn the_rtk_fix_converts_to_the_cores_gps_fix() {
    let got = decode_all(GGA_FIXED.as_bytes());
    let Ok(GpsMessage::Gga(g)) = got[0] else {
        panic!("{got:?}")
    };
    let fix = g.fix(Some(0.02)).unwrap();
    assert_eq!(fix.quality, FixQuality::RtkFixed);
    assert_eq!(fix.hdop, Some(0.7));
    assert_eq!(fix.sigma_m, Some(0.02));
    assert!((fix.position.lat_deg - 38.868724278).abs() < 1e-9);
}

#[test]
fn bad_input_is_counted_and_skipped_with_a_reason() {
    let mut d = NmeaDecoder::new();
    let mut bad_sum = GGA_FIXED.replace("*72", "*73");
    bad_sum.push_str("noise\x00\x7f\r\n");
    bad_sum.push_str(&format!("${}*00\r\n", "A".repeat(200)));
    bad_sum.push_str("$GPGGA,123519.00,3852.12");
    bad_sum.push_str(GGA_FIXED);
    bad_sum.push_str(&frame('$', "GPGSV,1,1,01,01,40,083,46"));
    bad_sum.push_str(&frame(
        '$',
        "GPGGA,123519.00,38x2.1,N,03512.7654321,E,4,14,0.7,1,M,1,M,,",
    ));
    let got = d.feed(bad_sum.as_bytes());
    let oks = got.iter().filter(|r| r.is_ok()).count();
    assert_eq!(oks, 1, "{got:#?}");
    assert!(matches!(
        got[0],
        Err(NmeaError::Frame(FrameError::ChecksumMismatch { .. }))
    ));
    assert!(got.contains(&Err(NmeaError::Frame(FrameError::Overlong {
        max: MAX_SENTENCE_LEN
    }))));
    assert!(got.contains(&Err(NmeaError::Frame(FrameError::Truncated))));
    assert!(got.contains(&Err(NmeaError::Unsupported("GSV".into()))));
    assert!(
        matches!(got.last(), Some(Err(NmeaError::Fields { sentence, .. })) if sentence == "GGA")
    );
    assert_eq!(d.stats().messages, 1);
    assert_eq!(d.stats().rejected as usize, got.len() - 1);
}

#[test]
fn no_fix_has_no_position() {
    let s = frame('$', "GPGGA,123519.00,,,,,0,00,,,M,,M,,");
    let got = decode_all(s.as_bytes());
    let Ok(GpsMessage::Gga(g)) = got[0] else {
        panic!("{got:?}")
    };
    assert_eq!(g.quality, FixQuality::Invalid);
    assert_eq!(g.fix(None), None);
}

#[test]
fn time_and_angles_format_as_nmea() {
    assert_eq!(format_time(45319.0), "123519.00");
    assert_eq!(format_time(86_399.999), "000000.00");
    assert_eq!(format_angle(lat(), false), "3852.1234567,N");
    assert_eq!(format_angle(-lon(), true), "03512.7654321,W");
    // Rounding that carries into the degrees.
    assert_eq!(format_angle(10.999_999_999_9, false), "1100.0000000,N");
}

#[test]
fn encoding_the_golden_gga_gives_its_bytes() {
    let g = expected_gga(FixQuality::RtkFixed, 14, 0.7);
    assert_eq!(encode_gga(&g), GGA_FIXED);
}

fn arb_gga() -> impl Strategy<Value = Gga> {
    (
        0.0..86_399.99f64,
        -89.9..89.9f64,
        -179.9..179.9f64,
        0u8..=8,
        0u32..40,
        prop::option::of(0.1..20.0f64),
        prop::option::of(0.0..99.0f64),
        prop::option::of(0u16..1024),
    )
        .prop_map(|(t, la, lo, q, n, hdop, age, sid)| Gga {
            utc_s: Some((t * 100.0).round() / 100.0),
            position: Some(LatLon {
                lat_deg: la,
                lon_deg: lo,
            }),
            quality: FixQuality::from_gga(q).unwrap_or(FixQuality::Gps),
            satellites: Some(n),
            hdop: hdop.map(|h| (h * 10.0).round() / 10.0),
            altitude_m: Some(1075.123),
            geoid_separation_m: Some(36.5),
            age_of_corrections_s: age.map(|a| (a * 10.0).round() / 10.0),
            station_id: sid,
        })
}

proptest! {
    #[test]
    fn gga_round_trips(g in arb_gga()) {
        let got = decode_all(encode_gga(&g).as_bytes());
        prop_assert_eq!(got.len(), 1);
        let Ok(GpsMessage::Gga(d)) = got[0] else { panic!("{got:?}") };
        let (p, q) = (d.position.unwrap(), g.position.unwrap());
        // Printed to 1e-7 minute: 1.7e-9 degree.
        prop_assert!((p.lat_deg - q.lat_deg).abs() < 2e-9);
        prop_assert!((p.lon_deg - q.lon_deg).abs() < 2e-9);
        prop_assert_eq!(Gga { position: None, ..d }, Gga { position: None, ..g });
    }

    #[test]
    fn gst_round_trips(la in 0.0..9.0f64, lo in 0.0..9.0f64) {
        let s = Gst {
            utc_s: Some(100.5),
            rms: Some(0.006),
            lat_sigma_m: Some((la * 1000.0).round() / 1000.0),
            lon_sigma_m: Some((lo * 1000.0).round() / 1000.0),
            alt_sigma_m: None,
        };
        let got = decode_all(encode_gst(&s).as_bytes());
        prop_assert_eq!(got, vec![Ok(GpsMessage::Gst(s))]);
    }

    #[test]
    fn never_panics_on_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        let mut d = NmeaDecoder::new();
        let got = d.feed(&bytes);
        prop_assert_eq!(d.stats().messages + d.stats().rejected, got.len() as u64);
    }

    #[test]
    fn noise_around_a_sentence_leaves_it_intact(
        pre in prop::collection::vec(any::<u8>().prop_filter("no start", |b| *b != b'$'), 0..50),
    ) {
        let mut bytes = pre;
        bytes.extend_from_slice(b"\r\n");
        bytes.extend_from_slice(GGA_FIXED.as_bytes());
        let got = decode_all(&bytes);
        prop_assert!(matches!(got.last(), Some(Ok(GpsMessage::Gga(_)))));
        prop_assert_eq!(got.iter().filter(|r| r.is_ok()).count(), 1);
    }
}

#[test]
fn other_messages_round_trip() {
    let msgs = [
        GpsMessage::Rmc(Rmc {
            utc_s: Some(45319.0),
            valid: true,
            position: Some(LatLon {
                lat_deg: -33.5,
                lon_deg: -70.25,
            }),
            speed_knots: Some(2.1),
            course_deg: Some(45.3),
            mode: Some(FixQuality::RtkFloat),
        }),
        GpsMessage::Vtg(Vtg {
            course_deg: Some(45.3),
            speed_knots: Some(2.1),
        }),
        GpsMessage::Hdt(Hdt {
            heading_deg: Some(271.25),
        }),
    ];
    for m in msgs {
        let got = decode_all(encode(&m).as_bytes());
        assert_eq!(got, vec![Ok(m)]);
    }
}

#[test]
fn multi_constellation_talkers_decode_too() {
    let s = frame(
        '$',
        "GNGGA,123519.00,3852.1234567,N,03512.7654321,E,4,14,0.7,1075.123,M,36.5,M,2.0,0042",
    );
    let got = decode_all(s.as_bytes());
    let Ok(GpsMessage::Gga(g)) = got[0] else {
        panic!("{got:?}")
    };
    assert_eq!(g.age_of_corrections_s, Some(2.0));
    assert_eq!(g.station_id, Some(42));
}
