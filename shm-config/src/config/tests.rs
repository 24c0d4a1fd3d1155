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
    assert_eq!(
        c.calibration.readout_ms, 0.0,
        "a global shutter unless told"
    );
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
    // The shipped default flies a scenario shipped in the repository (nothing
    // outside it, such as ../shared, is needed).
    match &c.source {
        SourceConfig::Synth { scenario, .. } => {
            assert!(scenario.starts_with(shipped.parent().unwrap()));
            assert!(scenario.is_file(), "{} missing", scenario.display());
        }
        other => panic!("shipped config source is {other:?}"),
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
            format!("{MINIMAL}[calibration]\nreadout_ms = -3.0\n"),
            "calibration.readout_ms",
        ),
        (
            format!("{MINIMAL}[calibration]\nreadout_ms = 500.0\n"),
            "calibration.readout_ms",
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

fn v4l(extra: &str) -> String {
    format!(
        "[source]\nkind = \"v4l\"\ndevice = \"/dev/video0\"\nwidth = 640\nheight = 480\n{extra}"
    )
}

#[test]
fn v4l_takes_yuyv_and_mjpg_published_as_rgb8() {
    for fmt in ["yuyv", "mjpg", "MJPG", "mjpeg", "YUY2"] {
        let c = SystemConfig::from_toml_str(&v4l(&format!("pixel_format = \"{fmt}\"\n")), "t")
            .unwrap_or_else(|e| panic!("{fmt}: {e}"));
        assert!(
            matches!(c.source, SourceConfig::V4l { ref pixel_format, .. } if pixel_format == fmt)
        );
    }
    // The default is YUYV.
    let c = SystemConfig::from_toml_str(&v4l(""), "t").unwrap();
    assert!(
        matches!(c.source, SourceConfig::V4l { ref pixel_format, .. } if pixel_format == "yuyv")
    );
    // 640x480 RGB8 is exactly the default frame size (921600 bytes), whatever the
    // camera sends; one pixel more does not fit.
    let e = err_of(&v4l("pixel_format = \"mjpg\"\n").replace("480", "481"));
    assert!(e.contains("source.width") && e.contains("921600"), "{e}");
    let e = err_of(&v4l("pixel_format = \"rgb8\"\n"));
    assert!(
        e.contains("source.pixel_format") && e.contains("rgb8"),
        "{e}"
    );
    let e = err_of(&v4l("pixel_format = \"yuyv\"\n").replace("640", "639"));
    assert!(e.contains("source.width") && e.contains("even"), "{e}");
}

#[test]
fn synth_names_a_builtin_scenario_or_a_file() {
    let c = SystemConfig::embedded_default();
    match &c.source {
        SourceConfig::Synth {
            scenario,
            fps,
            seed,
            frames,
            looping,
            publish_truth,
            render_nice,
            follow_vehicle,
        } => {
            assert_eq!(*render_nice, 10);
            assert!(!follow_vehicle, "the scenario flies the camera by default");
            assert_eq!(builtin_scenario(scenario), Some("descent"));
            assert_eq!((*fps, *seed, *frames, *looping), (None, None, None, false));
            assert!(publish_truth);
        }
        other => panic!("embedded default source is {other:?}"),
    }
    // A built-in name is not a path: resolving leaves it alone; a file is resolved.
    let mut c2 = c.clone();
    c2.resolve_paths(Path::new("/somewhere"));
    assert_eq!(c2, c);
    let text = "[source]\nkind = \"synth\"\nscenario = \"s/mine.toml\"\nfps = 30.0\nseed = 4\nframes = 10\nloop = true\n";
    let mut c = SystemConfig::from_toml_str(text, "t").unwrap();
    c.resolve_paths(Path::new("/cfg"));
    assert!(matches!(&c.source,
        SourceConfig::Synth { scenario, fps: Some(f), seed: Some(4), frames: Some(10), looping: true, .. }
            if scenario == Path::new("/cfg/s/mine.toml") && *f == 30.0));
    let e = err_of("[source]\nkind = \"synth\"\nscenario = \"desent\"\n");
    assert!(
        e.contains("source.scenario") && e.contains("descent"),
        "{e}"
    );
    let e = err_of("[source]\nkind = \"synth\"\nscenario = \"hover\"\nfps = 0.0\n");
    assert!(e.contains("source.fps"), "{e}");
    let e = err_of("[source]\nkind = \"synth\"\nscenario = \"hover\"\nrender_nice = 20\n");
    assert!(e.contains("source.render_nice"), "{e}");
    let e = err_of("[source]\nkind = \"synth\"\nscenario = \"hover\"\nframes = 0\n");
    assert!(e.contains("source.frames"), "{e}");
}

#[test]
fn mcap_source_defaults() {
    let c =
        SystemConfig::from_toml_str("[source]\nkind = \"mcap\"\nfile = \"a.mcap\"\n", "t").unwrap();
    assert_eq!(
        c.source,
        SourceConfig::Mcap {
            file: "a.mcap".into(),
            fps: None,
            looping: false,
            as_fast_as_possible: false,
            publish_truth: true
        }
    );
    let e = err_of("[source]\nkind = \"mcap\"\nfile = \"a.mcap\"\nfps = -2.0\n");
    assert!(e.contains("source.fps"), "{e}");
    // A rate beside back-to-back publishing would be silently ignored: refused.
    for kind in [
        "kind = \"mcap\"\nfile = \"a.mcap\"",
        "kind = \"replay\"\ndir = \"d\"",
    ] {
        let e = err_of(&format!(
            "[source]\n{kind}\nfps = 30.0\nas_fast_as_possible = true\n"
        ));
        assert!(
            e.contains("source.fps") && e.contains("as_fast_as_possible"),
            "{e}"
        );
    }
}
