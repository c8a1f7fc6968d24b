//! `sfpview probe`: print the probe's measurements (SPEC §3.6).

use super::VolumeSource;
use crate::probe::{ProbeMeasurement, measure_scene};
use crate::scene::json;
use anyhow::{Context as _, anyhow};
use clap::Args;
use std::io::Write as _;
use std::path::PathBuf;

/// Arguments of `sfpview probe`.
#[derive(Debug, Args)]
pub struct ProbeArgs {
    /// The stack (a path) or `--sample`.
    #[command(flatten)]
    pub source: VolumeSource,
    /// Scene file (SPEC §7) with a `probe` key: `{"probe": {"a": [x, y, z], "b": [x, y, z],
    /// "radius": r}}`, positions in µm from the box corner.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Print one JSON object (fields: see `sfpview::probe::measure`).
    #[arg(long)]
    pub json: bool,
}

/// Run `sfpview probe`.
pub fn run(args: &ProbeArgs) -> anyhow::Result<()> {
    let scene_path = args.scene.as_ref().ok_or_else(|| {
        anyhow!("no probe to measure: give a scene file with a `probe` key (--scene FILE.json)")
    })?;
    let volume = args.source.load()?;
    let text = std::fs::read_to_string(scene_path)
        .with_context(|| format!("{}: cannot read", scene_path.display()))?;
    let scene = json::parse(&text, &volume).with_context(|| scene_path.display().to_string())?;
    let measurement = measure_scene(&volume, &scene)
        .ok_or_else(|| anyhow!("{}: the scene has no `probe` key", scene_path.display()))?;

    let text = if args.json {
        let mut s = serde_json::to_string_pretty(&measurement)?;
        s.push('\n');
        s
    } else {
        summary(&measurement)
    };
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .context("cannot write to standard output")
}

fn fmt_value(v: Option<f64>) -> String {
    v.map_or_else(|| "outside".to_owned(), |v| format!("{v:.6}"))
}

fn fmt_triple(v: [f64; 3]) -> String {
    format!("({:.4}, {:.4}, {:.4})", v[0], v[1], v[2])
}

/// The readable form: ends, length, values at the ends, then the profile as a table.
fn summary(m: &ProbeMeasurement) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "a: {} um, index {}",
        fmt_triple(m.a_um),
        fmt_triple(m.a_index)
    );
    let _ = writeln!(
        s,
        "b: {} um, index {}",
        fmt_triple(m.b_um),
        fmt_triple(m.b_index)
    );
    let _ = writeln!(
        s,
        "length: {:.4} um, radius {:.4} um",
        m.length_um, m.radius_um
    );
    for c in &m.channels {
        let name = c.name.as_deref().unwrap_or("-");
        let _ = writeln!(
            s,
            "channel {} ({name}, {}): at a {}, at b {}",
            c.channel,
            c.kind,
            fmt_value(c.value_at_a),
            fmt_value(c.value_at_b)
        );
    }
    let _ = writeln!(
        s,
        "profile: {} samples every {:.4} um{}",
        m.profile_distance_um.len(),
        m.profile_step_um,
        if m.profile_truncated {
            " (truncated)"
        } else {
            ""
        }
    );
    let _ = write!(s, "distance_um");
    for c in &m.channels {
        let _ = write!(s, "\tchannel_{}", c.channel);
    }
    s.push('\n');
    for (k, d) in m.profile_distance_um.iter().enumerate() {
        let _ = write!(s, "{d:.4}");
        for c in &m.channels {
            let _ = write!(s, "\t{}", fmt_value(c.profile.get(k).copied().flatten()));
        }
        s.push('\n');
    }
    s
}
