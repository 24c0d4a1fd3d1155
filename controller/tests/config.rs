//! The configuration as a user writes it: TOML with defaults, unknown fields refused,
//! bad values refused with the field's name.

use controller::{ConfigError, Controller, ControllerConfig, PlanKind};

#[test]
fn defaults_validate_and_an_empty_file_means_defaults() {
    ControllerConfig::default().validate().unwrap();
    let cfg: ControllerConfig = toml::from_str("").unwrap();
    assert_eq!(cfg, ControllerConfig::default());
}

#[test]
fn a_partial_file_overrides_only_what_it_names() {
    let cfg: ControllerConfig = toml::from_str(
        "[plan]\nsetpoint = [0.1, 0.2, 1.0]\nkind = \"hover\"\n[estimator]\nkind = \"butterworth\"\n",
    )
    .unwrap();
    assert_eq!(cfg.plan.kind, PlanKind::Hover);
    assert_eq!(cfg.plan.setpoint.z, 1.0);
    assert_eq!(
        cfg.plan.descent_rate,
        ControllerConfig::default().plan.descent_rate
    );
    assert!(Controller::new(cfg).is_ok());
}

#[test]
fn unknown_fields_are_refused() {
    let err = toml::from_str::<ControllerConfig>("[control]\nkp = 3.0\n").unwrap_err();
    assert!(err.to_string().contains("kp"), "{err}");
}

/// A field name and what spoils it.
type Spoiler = (&'static str, fn(&mut ControllerConfig));

#[test]
fn bad_values_name_their_field() {
    let cases: [Spoiler; 6] = [
        ("control.kp_xy", |c| c.control.kp_xy = f64::NAN),
        ("control.thrust_max_n", |c| c.control.thrust_max_n = 10.0),
        ("vehicle.mass_kg", |c| c.vehicle.mass_kg = -1.0),
        ("estimator.butterworth_cutoff_hz", |c| {
            c.estimator.butterworth_cutoff_hz = 15.0
        }),
        ("modes.touchdown_margin", |c| c.modes.touchdown_margin = 1.0),
        ("plan.descent_rate", |c| c.plan.descent_rate = 0.0),
    ];
    for (field, spoil) in cases {
        let mut cfg = ControllerConfig::default();
        spoil(&mut cfg);
        match Controller::new(cfg) {
            Err(ConfigError::Invalid { field: f, .. }) => assert_eq!(f, field),
            Ok(_) => panic!("{field} accepted"),
        }
    }
}
