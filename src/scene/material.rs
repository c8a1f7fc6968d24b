//! The numbered material list of SPEC §3 and the light-field grouping of §3.4.
