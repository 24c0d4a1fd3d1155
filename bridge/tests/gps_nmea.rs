//! NMEA GGA / RMC / GST sentences written here with independently computed
//! checksums.

use bridge::nmea::{parse_sentence, GpsSentence, NmeaError, NmeaFixBuilder};
use bridge::{DropReason, FixQuality};
use proptest::prelude::*;

/// `$body*HH` with HH the XOR of the body bytes, computed here.
fn sentence(body: &str) -> String {
    let x = body.bytes().fold(0u8, |a, b| a ^ b);
    format!("${body}*{x:02X}\r\n")
}

const GGA: &str = "GPGGA,123519.50,4807.038,N,01131.000,E,4,08,0.9,545.4,M,46.9,M,,";
const RMC: &str = "GPRMC,123519.00,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W";
const GST: &str = "GPGST,123519.00,0.006,0.023,0.020,273.6,0.023,0.020,0.031";

#[test]
fn gga_position_and_ellipsoid_height() {
    let GpsSentence::Gga(f) = parse_sentence(sentence(GGA).as_bytes()).unwrap() else {
        panic!("not GGA")
    };
    assert!((f.lat_deg - (48.0 + 7.038 / 60.0)).abs() < 1e-12);
    assert!((f.lon_deg - (11.0 + 31.0 / 60.0)).abs() < 1e-12);
    assert_eq!(f.fix, FixQuality::RtkFixed);
    assert_eq!(f.satellites, Some(8));
    assert!((f.hdop.unwrap() - 0.9).abs() < 1e-6);
    assert!((f.altitude_msl_m.unwrap() - 545.4).abs() < 1e-4);
    assert!((f.geoid_separation_m.unwrap() - 46.9).abs() < 1e-5);
    // h = H + N.
    assert!((f.height_ellipsoid_m.unwrap() - (545.4 + 46.9)).abs() < 1e-4);
    let t = f.time.unwrap();
    assert_eq!(
        t.nanos_of_day,
        ((12 * 60 + 35) * 60 + 19) * 1_000_000_000 + 500_000_000
    );
}

#[test]
fn builder_dates_gga_from_rmc_and_attaches_gst() {
    let mut b = NmeaFixBuilder::new();
    assert_eq!(b.push(sentence(RMC).as_bytes()).unwrap(), None);
    assert_eq!(b.push(sentence(GST).as_bytes()).unwrap(), None);
    let f = b.push(sentence(GGA).as_bytes()).unwrap().unwrap();
    assert_eq!(f.time.unwrap().date, Some((1994, 3, 23)));
    let s = f.sigma.unwrap();
    assert!((s.lat_m - 0.023).abs() < 1e-6 && (s.lon_m - 0.020).abs() < 1e-6);
    assert!((s.alt_m.unwrap() - 0.031).abs() < 1e-6);
}

#[test]
fn stale_gst_is_not_attached() {
    let mut b = NmeaFixBuilder::new();
    b.push(sentence("GPGST,123510.00,0.006,0.023,0.020,273.6,0.023,0.020,0.031").as_bytes())
        .unwrap();
    let f = b.push(sentence(GGA).as_bytes()).unwrap().unwrap();
    assert_eq!(f.sigma, None);
    assert_eq!(f.time.unwrap().date, None, "no RMC, no date");
}

#[test]
fn bad_checksum_is_refused() {
    for s in [GGA, RMC, GST] {
        let good = sentence(s);
        let x = s.bytes().fold(0u8, |a, b| a ^ b);
        let bad = format!("${s}*{:02X}", x ^ 0x01);
        let e = parse_sentence(bad.as_bytes()).unwrap_err();
        assert_eq!(
            e,
            NmeaError::BadChecksum {
                computed: x,
                found: x ^ 0x01
            }
        );
        assert_eq!(e.reason(), DropReason::BadChecksum);
        // A flipped body byte with the old checksum.
        let corrupted = good.replacen("4807", "4808", 1);
        if corrupted != good {
            assert_eq!(
                parse_sentence(corrupted.as_bytes()).unwrap_err().reason(),
                DropReason::BadChecksum
            );
        }
    }
}

#[test]
fn no_fix_and_garbage_are_refused() {
    let nofix = sentence("GPGGA,123519,4807.038,N,01131.000,E,0,00,,,M,,M,,");
    assert_eq!(
        parse_sentence(nofix.as_bytes()).unwrap_err(),
        NmeaError::NoFix
    );
    let empty = sentence("GPGGA,,,,,,0,00,99.99,,,,,,");
    assert_eq!(
        parse_sentence(empty.as_bytes()).unwrap_err().reason(),
        DropReason::NoFix
    );
    assert_eq!(parse_sentence(b"hello").unwrap_err(), NmeaError::Malformed);
    assert_eq!(
        parse_sentence(&[0xFF, 0xFE]).unwrap_err(),
        NmeaError::Malformed
    );
    let long = format!("$GPGGA,{}*00", "1".repeat(200));
    assert_eq!(
        parse_sentence(long.as_bytes()).unwrap_err().reason(),
        DropReason::Oversized
    );
}

#[test]
fn other_sentences_are_accepted_and_ignored() {
    let gsa = sentence("GPGSA,A,3,04,05,,09,12,,,24,,,,,2.5,1.3,2.1");
    assert_eq!(parse_sentence(gsa.as_bytes()).unwrap(), GpsSentence::Other);
}

proptest! {
    #[test]
    fn checksum_agrees_with_independent_xor(lat in 0.0f64..89.99, lon in 0.0f64..179.99, msl in -100.0f64..5000.0, sep in -100.0f64..100.0, q in 1u8..6) {
        let body = format!("GNGGA,010203.00,{:02}{:08.5},N,{:03}{:08.5},W,{q},12,0.8,{msl:.3},M,{sep:.3},M,,",
            lat.trunc() as u32, lat.fract() * 60.0, lon.trunc() as u32, lon.fract() * 60.0);
        let GpsSentence::Gga(f) = parse_sentence(sentence(&body).as_bytes()).unwrap() else { panic!() };
        prop_assert!((f.lat_deg - lat).abs() < 1e-6);
        prop_assert!((f.lon_deg + lon).abs() < 1e-6);
        // Against what the sentence says (3 decimals), within the `nmea` crate's f32
        // altitudes: half an f32 step at 4-8 km is 0.24 mm, 4 um at 100 m.
        let said = |v: f64| format!("{v:.3}").parse::<f64>().unwrap();
        prop_assert!((f.height_ellipsoid_m.unwrap() - (said(msl) + said(sep))).abs() < 3e-4);
    }

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        let _ = parse_sentence(&bytes);
        let _ = NmeaFixBuilder::new().push(&bytes);
    }

    #[test]
    fn mutated_sentences_never_panic(which in 0usize..3, flips in prop::collection::vec((any::<usize>(), 0x20u8..0x7f), 1..6), fix_sum in any::<bool>()) {
        let body = [GGA, RMC, GST][which];
        let mut b: Vec<u8> = body.bytes().collect();
        for (i, v) in flips {
            let n = b.len();
            b[i % n] = v;
        }
        let body = String::from_utf8(b).unwrap();
        let line = if fix_sum { sentence(&body) } else { format!("${body}*00") };
        let mut builder = NmeaFixBuilder::new();
        if let Ok(Some(f)) = builder.push(line.as_bytes()) {
            prop_assert!(f.lat_deg.is_finite() && f.lon_deg.is_finite());
        }
    }
}
