//! Frame sources of the ground station (modules land with issues 3 and 4).
