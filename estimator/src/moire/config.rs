//! [`MoireConfig`]: the thresholds and options of the `moire` solver.

use super::learn::LensConfig;

/// Thresholds and options of the solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoireConfig {
    /// Strip margin while the pose is still the seed's, m (covers its error).
    pub seed_margin: f64,
    /// Strip margin once refined, m, on top of 0.75 of a block's footprint.
    pub margin: f64,
    /// Floor of the light centroid noise, px.
    pub light_sigma_floor_px: f64,
    /// Floor of a window's phase noise, rad.
    pub phase_sigma_floor: f64,
    /// Fit and remove the rulings' predicted folded terms, one amplitude per term and
    /// strip (`DemodSettings::nuisance`); off, their predicted leakage is only
    /// accounted for in the windows' sigmas.
    pub fit_rulings: bool,
    /// Weight of the predicted ruling leakage in a window's phase sigma (0: ignored).
    pub leak_scale: f64,
    /// The joint fit takes the leakage as the pattern it is over a strip's windows (a
    /// correlated covariance) instead of inflating every window by all of it.
    pub correlated_leak: bool,
    /// How the camera file is trusted, tested and learnt from the frames.
    pub lens: LensConfig,
    /// Largest fine-strip mean residual against the lights + coarse prediction, rad.
    pub fine_limit: f64,
    /// Largest coarse-strip mean residual against the seed's prediction, rad.
    pub coarse_limit: f64,
    /// Largest RMS light reprojection error of the final fit, px.
    pub max_lights_rms_px: f64,
    /// Largest mean squared normalised residual of a strip in the final fit.
    pub max_strip_chi2: f64,
    /// Largest one-sigma position (m) given as a fix, the lens's uncertainty included.
    pub max_sigma_position: f64,
    /// Largest one-sigma roll/pitch and yaw (rad) the frame's own fringes allow.
    pub max_sigma_tilt: f64,
    /// The same for a rolling-shutter frame taken while moving, whose middle-row pose
    /// is extrapolated from the rows that see the target by a rate known only so well
    /// (a roll rate 1.5 deg/s off moves the middle row's roll 0.015 deg when the
    /// target sits 10 ms of readout away): held to the moving bar, 0.05 degrees at
    /// two sigma.
    pub max_sigma_tilt_moving: f64,
    /// Largest correction the joint fit may make to a rolling shutter's given rate, in
    /// that rate's sigmas (norm over the three axes).
    pub max_rate_correction: f64,
    pub max_sigma_yaw: f64,
    /// Largest one-sigma angle (rad) with the lens's uncertainty included (a principal
    /// point a pixel or two off tilts the camera frame by a tenth of a degree).
    pub max_sigma_angle_lens: f64,
    /// Frames further apart than this are not tracked, ns.
    pub track_gap_ns: u64,
    /// Demodulate the fine strips again against the joint fit's pose and refit, when
    /// some window's leak exceeds `redemodulate_leak` (rad): without ruling terms that
    /// could move a window, the second pass would measure the same phases.
    pub redemodulate: bool,
    pub redemodulate_leak: f64,
    /// A lens-test chi-square that by itself proves the camera file off. Measured: a
    /// file a percent off gives 600 to 3200 at 0.3-0.5 m; a right file, through what
    /// the alias model misses, at most 26.5 over 2300 frames of six render sets.
    pub decisive_lens_chi2: f64,
}

impl Default for MoireConfig {
    fn default() -> Self {
        MoireConfig {
            seed_margin: 0.004,
            margin: 0.001,
            light_sigma_floor_px: 0.03,
            phase_sigma_floor: 0.005,
            lens: LensConfig::default(),
            fit_rulings: true,
            leak_scale: 1.0,
            correlated_leak: true,
            fine_limit: 2.0,
            coarse_limit: 1.2,
            max_lights_rms_px: 1.0,
            max_strip_chi2: 16.0,
            max_sigma_position: 0.25e-3,
            max_sigma_tilt: 0.015f64.to_radians(),
            max_sigma_tilt_moving: 0.025f64.to_radians(),
            max_rate_correction: 3.0,
            max_sigma_yaw: 0.025f64.to_radians(),
            max_sigma_angle_lens: 0.15f64.to_radians(),
            track_gap_ns: 250_000_000,
            redemodulate: true,
            redemodulate_leak: 0.005,
            decisive_lens_chi2: 100.0,
        }
    }
}
