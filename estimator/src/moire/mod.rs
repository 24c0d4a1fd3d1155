//! The `moire` method: sub-millimetre pose from one joint fit over lights and fringes.
//!
//! The fringe phase a pixel sees measures the angle of its ray through the layer stack
//! (exact refraction, [`model`]); the lights tie the image to the target. One
//! Levenberg-Marquardt problem ([`fit`]) takes both: the five lights' reprojection and
//! the phases of several windows along each of the four strips ([`demod`]), demodulated
//! against the phase the current pose predicts. The 2 pi integers are derived on every
//! frame from the target alone, coarse to fine, and cross-checked ([`integers`]); a
//! reference pose, when one is given, only seeds (re-)acquisition. The camera file is
//! tested against every frame and the lens learnt over frames ([`learn`]).
//!
//! Submodules, one job each:
//! - [`alias`]: where the rulings fold after sampling;
//! - [`model`]: the phase of a ray; [`rays`]: the per-camera ray table;
//! - [`footprint`]: a strip's pixels; [`demod`]: window phases;
//! - [`scatter`]: what the windows' amplitude scatter says they carry;
//! - [`lens`]: lens offsets as fit parameters; [`fit`]: the joint LM;
//! - [`learn`]: the lens belief; [`integers`]: the ladder;
//! - [`quality`]: the checks and gates a fit passes;
//! - [`config`]: the thresholds; [`solver`]: the per-frame sequence and the acquisition state.

// `!(x > limit)` is how this code rejects NaN along with out-of-range values, on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod alias;
pub mod config;
pub mod demod;
pub mod fit;
pub mod footprint;
pub mod integers;
pub mod learn;
pub mod lens;
pub mod model;
pub mod quality;
pub mod rays;
pub mod scatter;
pub mod solver;

pub use solver::{MoireConfig, MoireSolver};
