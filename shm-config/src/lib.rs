//! The shared-memory contract of the ground station (modules land with issue 3).
