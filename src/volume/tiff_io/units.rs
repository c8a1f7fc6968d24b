//! Length units as ImageJ and OME write them.

/// Micrometres per one `unit`, for the spellings ImageJ and OME-XML use: `micron`, `microns`,
/// `um`, `µm` (micro sign U+00B5 or Greek mu U+03BC), the ASCII escape `\u00B5m` ImageJ writes,
/// `nm`, `mm`, `cm`, `m`, `Å`, `pm`, `inch`… Case does not matter. `None` for `pixel`,
/// an empty string and anything unknown.
pub fn um_per_unit(unit: &str) -> Option<f64> {
    let u = normalise(unit);
    Some(match u.as_str() {
        "µm" | "um" | "micron" | "microns" | "micrometer" | "micrometers" | "micrometre"
        | "micrometres" => 1.0,
        "nm" | "nanometer" | "nanometers" | "nanometre" | "nanometres" => 1e-3,
        "pm" | "picometer" | "picometers" | "picometre" | "picometres" => 1e-6,
        "å" | "a" | "angstrom" | "angstroms" | "ångström" => 1e-4,
        "mm" | "millimeter" | "millimeters" | "millimetre" | "millimetres" => 1e3,
        "cm" | "centimeter" | "centimeters" | "centimetre" | "centimetres" => 1e4,
        "dm" => 1e5,
        "m" | "meter" | "meters" | "metre" | "metres" => 1e6,
        "in" | "inch" | "inches" => 25_400.0,
        "mil" | "thou" => 25.4,
        _ => return None,
    })
}

/// The unit as it should be displayed: escapes resolved, `um`/`micron` shown as `µm`.
pub fn display_unit(unit: &str) -> String {
    let u = normalise(unit);
    match um_per_unit(&u) {
        Some(1.0) => "µm".to_owned(),
        _ => u,
    }
}

/// Lower case, trimmed, quotes removed, `\u00B5`/`\u03BC` escapes and the Greek mu turned into µ.
fn normalise(unit: &str) -> String {
    let mut u = unit
        .trim()
        .trim_matches('"')
        .trim_matches('\'')
        .trim()
        .to_lowercase();
    for esc in ["\\u00b5", "\\u03bc", "\\xb5"] {
        u = u.replace(esc, "µ");
    }
    u.replace('μ', "µ").replace('Å', "å")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_micron_spelling_is_one_micrometre() {
        for s in [
            "micron", "um", "µm", "μm", "\\u00B5m", "\\u00b5m", "Micron", " um ", "microns",
        ] {
            assert_eq!(um_per_unit(s), Some(1.0), "unit {s:?}");
        }
    }

    #[test]
    fn other_units_scale() {
        assert_eq!(um_per_unit("nm"), Some(1e-3));
        assert_eq!(um_per_unit("mm"), Some(1e3));
        assert_eq!(um_per_unit("cm"), Some(1e4));
        assert_eq!(um_per_unit("inch"), Some(25_400.0));
        assert_eq!(um_per_unit("pixel"), None);
        assert_eq!(um_per_unit(""), None);
        assert_eq!(display_unit("\\u00B5m"), "µm");
        assert_eq!(display_unit("nm"), "nm");
    }
}
