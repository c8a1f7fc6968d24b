//! Strict parsing of the scene file (SPEC §7) and the program's defaults.
