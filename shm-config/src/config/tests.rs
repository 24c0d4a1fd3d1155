//! Config parsing: defaults, unknown keys and bad values name the key.

use super::*;

const MINIMAL: &str = "[source]\nkind = \"replay\"\ndir = \"x\"\n";

fn err_of(text: &str) -> String {
    SystemConfig::from_toml_str(text, "test.toml")
        .expect_err("config should be refused")
        .to_string()
}

#[test]
fn minimal_config_gets_the_documented_defaults() {
    let c = SystemConfig::from_toml_str(MINIMAL, "t").unwrap();
    assert_eq!(c.prefix, "gs");
    assert_eq!(c.services.max_frame_bytes, 921_600);
    assert_eq!(c.estimator.method, "moire");
    match c.source {
        SourceConfig::Replay {
            fps,
            looping,
            as_fast_as_possible,
            publish_truth,
            ..
        } => {
            assert_eq!(fps, None);
            assert!(!looping && !as_fast_as_possible && publish_truth);
        }
        other => panic!("wrong source {other:?}"),
    }
}

#[test]
fn embedded_default_and_shipped_file_parse() {
    let _ = SystemConfig::embedded_default();
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/groundstation.toml");
    let c = SystemConfig::load(&shipped).unwrap();
    // Relative paths are resolved against the file's directory.
    if let SourceConfig::Replay { dir, .. } = &c.source {
        assert!(dir.starts_with(shipped.parent().unwrap()));
    }
    // Round trip through TOML keeps everything.
    let again = SystemConfig::from_toml_str(&c.to_toml_string(), "round trip").unwrap();
    assert_eq!(again, c);
}

#[test]
fn unknown_keys_are_errors_naming_the_key() {
    let e = err_of("fsp = 3\n[source]\nkind = \"replay\"\ndir = \"x\"\n");
    assert!(e.contains("fsp"), "{e}");
    let e = err_of("[source]\nkind = \"replay\"\ndir = \"x\"\nfsp = 20\n");
    assert!(e.contains("fsp"), "{e}");
    let e = err_of(&format!("{MINIMAL}[services]\nmax_frame_byte = 3\n"));
    assert!(e.contains("max_frame_byte"), "{e}");
    let e = err_of(&format!("{MINIMAL}[estimator]\nmethd = \"moire\"\n"));
    assert!(e.contains("methd"), "{e}");
    let e = err_of("[source]\nkind = \"usb\"\n");
    assert!(e.contains("usb"), "{e}");
}

#[test]
fn missing_source_is_an_error() {
    let e = err_of("prefix = \"a\"\n");
    assert!(e.contains("source"), "{e}");
}

#[test]
fn bad_values_are_errors_naming_the_key() {
    let cases = [
        (format!("prefix = \"a/b\"\n{MINIMAL}"), "prefix"),
        (
            format!("{MINIMAL}[services]\nmax_frame_bytes = 0\n"),
            "services.max_frame_bytes",
        ),
        (
            format!("{MINIMAL}[services]\nframe_subscriber_buffer = 0\n"),
            "services.frame_subscriber_buffer",
        ),
        (
            format!("{MINIMAL}[services]\nframe_history = 9\n"),
            "services.frame_history",
        ),
        (
            "[source]\nkind = \"replay\"\ndir = \"x\"\nfps = -1.0\n".to_string(),
            "source.fps",
        ),
        (
            format!("{MINIMAL}[estimator]\nmethod = \"magic\"\n"),
            "estimator.method",
        ),
        (
            "[source]\nkind = \"v4l\"\ndevice = \"/dev/video0\"\nwidth = 640\nheight = 480\npixel_format = \"rgb\"\n"
                .to_string(),
            "source.pixel_format",
        ),
        (
            "[source]\nkind = \"v4l\"\ndevice = \"/dev/video0\"\nwidth = 4000\nheight = 3000\n"
                .to_string(),
            "source.width",
        ),
        (
            format!("{MINIMAL}[realtime]\npriority = 120\n"),
            "realtime.priority",
        ),
        (
            format!("{MINIMAL}[supervisor]\nrestart_backoff_ms = 0\n"),
            "supervisor.restart_backoff_ms",
        ),
    ];
    for (text, key) in cases {
        let e = err_of(&text);
        assert!(e.contains(key), "error for {key} does not name it: {e}");
    }
}

#[test]
fn wrong_types_are_errors_naming_the_key() {
    let e = err_of(&format!(
        "{MINIMAL}[services]\nmax_subscribers = \"many\"\n"
    ));
    assert!(e.contains("max_subscribers"), "{e}");
}

#[test]
fn missing_file_is_a_clear_error() {
    let e = SystemConfig::load(Path::new("/nonexistent/gs.toml")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/gs.toml"));
}
