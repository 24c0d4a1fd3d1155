//! gpsd JSON lines as gpsd 3.2x emits them (and an old gpsd's TPV), garbage
//! refused.

use bridge::gpsd::{parse_line, parse_time, GpsdError, GpsdFixBuilder, GpsdReport};
use bridge::{DropReason, FixQuality};
use proptest::prelude::*;

const TPV: &str = r#"{"class":"TPV","device":"/dev/ttyACM0","status":3,"mode":3,"time":"2024-03-05T10:20:30.250Z","leapseconds":18,"ept":0.005,"lat":42.361145123,"lon":-71.057083456,"altHAE":35.2,"altMSL":66.1,"alt":66.1,"epx":2.1,"epy":2.5,"epv":4.8,"track":0.0,"magtrack":0.0,"magvar":-14.2,"speed":0.012,"climb":0.0,"eps":0.5,"epc":9.6,"geoidSep":-30.9,"eph":3.9,"sep":5.8}"#;
const SKY: &str = r#"{"class":"SKY","device":"/dev/ttyACM0","time":"2024-03-05T10:20:30.000Z","xdop":0.6,"ydop":0.8,"vdop":1.2,"tdop":0.9,"hdop":1.1,"gdop":1.9,"pdop":1.5,"nSat":20,"uSat":12,"satellites":[{"PRN":1,"el":45.0,"az":120.0,"ss":38.0,"used":true,"gnssid":0,"svid":1}]}"#;
const GST: &str = r#"{"class":"GST","device":"/dev/ttyACM0","time":"2024-03-05T10:20:30.000Z","rms":1.2,"major":2.1,"minor":1.5,"orient":12.0,"lat":0.018,"lon":0.014,"alt":0.031}"#;
const OLD_TPV: &str = r#"{"class":"TPV","tag":"GGA","device":"/dev/ttyUSB0","mode":3,"time":"2013-09-02T11:00:00.000Z","ept":0.005,"lat":46.5,"lon":6.6,"alt":400.0,"epx":10.0,"epy":12.0,"epv":20.0}"#;

#[test]
fn tpv_sky_gst_make_a_fix() {
    let mut b = GpsdFixBuilder::new();
    assert_eq!(b.push(br#"{"class":"VERSION","release":"3.25","rev":"3.25","proto_major":3,"proto_minor":15}"#).unwrap(), None);
    assert_eq!(b.push(SKY.as_bytes()).unwrap(), None);
    assert_eq!(b.push(GST.as_bytes()).unwrap(), None);
    let f = b.push(TPV.as_bytes()).unwrap().unwrap();
    assert_eq!(f.lat_deg, 42.361145123);
    assert_eq!(f.lon_deg, -71.057083456);
    assert_eq!(f.height_ellipsoid_m, Some(35.2));
    assert_eq!(f.altitude_msl_m, Some(66.1));
    assert_eq!(f.geoid_separation_m, Some(-30.9));
    assert_eq!(f.fix, FixQuality::RtkFixed);
    assert_eq!(f.hdop, Some(1.1));
    assert_eq!(f.satellites, Some(12));
    let s = f.sigma.unwrap();
    assert_eq!(
        (s.lat_m, s.lon_m, s.alt_m),
        (0.018, 0.014, Some(0.031)),
        "GST preferred over ep*"
    );
    let t = f.time.unwrap();
    assert_eq!(t.date, Some((2024, 3, 5)));
    assert_eq!(
        t.nanos_of_day,
        ((10 * 60 + 20) * 60 + 30) * 1_000_000_000 + 250_000_000
    );
}

#[test]
fn old_gpsd_alt_is_msl_and_needs_geoid_sep() {
    let GpsdReport::Tpv(f) = parse_line(OLD_TPV.as_bytes()).unwrap() else {
        panic!()
    };
    assert_eq!(f.altitude_msl_m, Some(400.0));
    assert_eq!(
        f.height_ellipsoid_m, None,
        "no altHAE, no geoidSep: unknown"
    );
    let with_sep = OLD_TPV.replace(r#""alt":400.0"#, r#""alt":400.0,"geoidSep":49.5"#);
    let GpsdReport::Tpv(f) = parse_line(with_sep.as_bytes()).unwrap() else {
        panic!()
    };
    assert_eq!(f.height_ellipsoid_m, Some(449.5));
    // ep* are 95 %: one sigma is /1.96.
    let s = f.sigma.unwrap();
    assert!((s.lat_m - 12.0 / 1.96).abs() < 1e-12 && (s.lon_m - 10.0 / 1.96).abs() < 1e-12);
    assert_eq!(f.fix, FixQuality::Fix3d);
}

#[test]
fn mode_two_has_no_height_and_mode_one_is_no_fix() {
    let tpv2 = TPV.replace(r#""mode":3"#, r#""mode":2"#);
    let GpsdReport::Tpv(f) = parse_line(tpv2.as_bytes()).unwrap() else {
        panic!()
    };
    assert_eq!(f.fix, FixQuality::Fix2d);
    assert_eq!(f.height_ellipsoid_m, None);
    let tpv1 = r#"{"class":"TPV","device":"/dev/ttyACM0","mode":1}"#;
    assert_eq!(parse_line(tpv1.as_bytes()).unwrap_err(), GpsdError::NoFix);
}

#[test]
fn garbage_is_refused() {
    for bad in [
        &b"not json"[..],
        b"{\"class\":\"TPV\",\"lat\":\"north\"}",
        b"{\"class\":\"TPV\",\"mode\":3,\"lat\":1,\"lon\":2,\"time\":\"yesterday\"}",
        b"{\"lat\":1}",
        b"{\"class\":\"TPV\",\"mode\":3,\"lat\":1e999,\"lon\":2}",
        b"",
        &[0xFF, 0x00, 0x7B],
    ] {
        let e = parse_line(bad).unwrap_err();
        assert_eq!(
            e.reason(),
            DropReason::BadJson,
            "{:?}",
            String::from_utf8_lossy(bad)
        );
    }
    let long = vec![b' '; bridge::gpsd::MAX_LINE_LEN + 1];
    assert_eq!(
        parse_line(&long).unwrap_err().reason(),
        DropReason::Oversized
    );
}

#[test]
fn iso_times() {
    let t = parse_time("2024-12-31T23:59:60.123456789Z").unwrap();
    assert_eq!(t.nanos_of_day, 86_400_123_456_789, "leap second");
    assert!(parse_time("2024-13-01T00:00:00Z").is_none());
    assert!(parse_time("2024-01-01T00:00:00").is_none());
    assert!(parse_time("2024-01-01T00:00:00.Z").is_none());
    assert!(parse_time("2024-01-01T00:00:00.1234567890Z").is_none());
    assert_eq!(
        parse_time("2024-01-01T00:00:01Z").unwrap().nanos_of_day,
        1_000_000_000
    );
}

proptest! {
    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let _ = GpsdFixBuilder::new().push(&bytes);
    }

    #[test]
    fn mutated_lines_never_panic(which in 0usize..4, flips in prop::collection::vec((any::<usize>(), any::<u8>()), 1..6), cut in any::<usize>()) {
        let mut b: Vec<u8> = [TPV, SKY, GST, OLD_TPV][which].bytes().collect();
        for (i, v) in flips {
            let n = b.len();
            b[i % n] = v;
        }
        b.truncate(cut % (b.len() + 1));
        let _ = parse_line(&b);
    }

    #[test]
    fn random_strings_never_panic(s in "\\PC{0,60}") {
        let _ = parse_time(&s);
        let _ = parse_line(s.as_bytes());
    }
}
