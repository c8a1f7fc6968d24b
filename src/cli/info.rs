//! `sfpview info PATH [--json]`: describe a file (SPEC §6).

use crate::volume::stats::{self, ChannelStats};
use crate::volume::{LoadOptions, SampleType, Volume};
use anyhow::Context as _;
use clap::Args;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Arguments of `sfpview info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// TIFF file or folder of single-plane TIFFs.
    pub path: PathBuf,
    /// Print SPEC §6's JSON object instead of a readable summary.
    #[arg(long)]
    pub json: bool,
}

/// Run `sfpview info`.
pub fn run(args: &InfoArgs) -> anyhow::Result<()> {
    let volume = crate::volume::load(&args.path, &LoadOptions::default())
        .with_context(|| args.path.display().to_string())?;
    let stats = stats::volume_stats(&volume);
    let text = if args.json {
        info_json(&volume, &stats)?
    } else {
        summary(&args.path.display().to_string(), &volume, &stats)
    };
    println!("{text}");
    Ok(())
}

/// SPEC §6's `info --json` object, keys in the specified order.
#[derive(Serialize)]
struct InfoJson {
    width: usize,
    height: usize,
    depth: usize,
    channels: usize,
    dtype: &'static str,
    voxel_size: Option<[f64; 3]>,
    channel_stats: Vec<StatJson>,
}

/// One channel's statistics; integers print as integers, undefined (all-NaN) as null.
#[derive(Serialize)]
struct StatJson {
    min: Option<serde_json::Value>,
    max: Option<serde_json::Value>,
    mean: Option<f64>,
}

/// A raw value as JSON: an integer for integer sample types, else a float; null if not finite.
fn raw_value(v: Option<f64>, t: SampleType) -> Option<serde_json::Value> {
    let v = v.filter(|v| v.is_finite())?;
    Some(if t.is_integer() {
        serde_json::Value::from(v as i64)
    } else {
        serde_json::Value::from(v)
    })
}

/// The JSON text of `info --json`.
pub fn info_json(volume: &Volume, stats: &[ChannelStats]) -> anyhow::Result<String> {
    let t = volume.sample_type();
    let obj = InfoJson {
        width: volume.dims[0],
        height: volume.dims[1],
        depth: volume.dims[2],
        channels: volume.channels.len(),
        dtype: t.name(),
        voxel_size: volume.voxel_size_um,
        channel_stats: stats
            .iter()
            .map(|s| StatJson {
                min: raw_value(s.min, t),
                max: raw_value(s.max, t),
                mean: s.mean.filter(|m| m.is_finite()),
            })
            .collect(),
    };
    Ok(serde_json::to_string(&obj)?)
}

/// A number with up to `digits` significant decimals, trailing zeros dropped.
fn num(v: f64, digits: usize) -> String {
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        s
    }
}

/// The sample type, with the stored bit depth where it differs ("uint16, 12-bit samples").
fn sample_type_line(volume: &Volume) -> String {
    let t = volume.sample_type();
    match volume.source.stored.bits {
        Some(1) => format!(
            "{} (1-bit bilevel samples stored, read as 0 and 1)",
            t.name()
        ),
        Some(16) if t == SampleType::F32 => format!("{} (float16 samples stored)", t.name()),
        Some(bits) => format!("{} ({bits}-bit samples stored)", t.name()),
        None => t.name().to_owned(),
    }
}

/// The readable summary of `info` without `--json`.
pub fn summary(path: &str, volume: &Volume, stats: &[ChannelStats]) -> String {
    let src = &volume.source;
    let [nx, ny, nz] = volume.dims;
    let mut s = String::new();
    let mut container = vec![if src.big_endian {
        "big-endian"
    } else {
        "little-endian"
    }];
    if src.bigtiff {
        container.push("BigTIFF");
    }
    let _ = writeln!(s, "file         {path}");
    let _ = writeln!(
        s,
        "format       {} ({})",
        src.format.name(),
        container.join(", ")
    );
    let _ = writeln!(s, "dimensions   {nx} × {ny} × {nz} voxels (x × y × z)");
    let _ = writeln!(s, "sample type  {}", sample_type_line(volume));
    if src.stored.min_is_white {
        let _ = writeln!(
            s,
            "photometric  MinIsWhite (0 means white; values shown as stored)"
        );
    }
    if let Some(palette) = &src.stored.palette {
        let _ = writeln!(
            s,
            "palette      {} colours (values are indices, offered as labels in their colours)",
            palette.len()
        );
    }
    match volume.voxel_size_um {
        Some([sx, sy, sz]) => {
            let unit = src
                .unit
                .as_deref()
                .map_or(String::new(), |u| format!(" (file unit: {u})"));
            let _ = writeln!(
                s,
                "voxel size   {} × {} × {} µm{unit}",
                num(sx, 6),
                num(sy, 6),
                num(sz, 6)
            );
            let [ex, ey, ez] = volume.extent_um();
            let _ = writeln!(
                s,
                "extent       {} × {} × {} µm",
                num(ex, 3),
                num(ey, 3),
                num(ez, 3)
            );
        }
        None => {
            let _ = writeln!(s, "voxel size   not stated in the file (shown in pixels)");
            let _ = writeln!(s, "extent       {nx} × {ny} × {nz} pixels");
        }
    }
    let _ = writeln!(s, "compression  {}", src.compression);
    let frames = if src.time_points > 1 {
        format!("{} (only the first is loaded)", src.time_points)
    } else {
        "1".to_owned()
    };
    let _ = writeln!(s, "time points  {frames}");
    let _ = writeln!(s, "channels     {}", volume.channels.len());
    let candidates = stats::label_candidates(volume);
    for (i, (ch, st)) in volume.channels.iter().zip(stats).enumerate() {
        let name = ch
            .name
            .as_deref()
            .map_or(String::new(), |n| format!(" \"{n}\""));
        let f = |v: Option<f64>| v.map_or("n/a".to_owned(), |v| num(v, 6));
        let labels = if src.stored.offers_labels() {
            "  (labels by the file)"
        } else if candidates.contains(&i) {
            "  (looks like labels)"
        } else {
            ""
        };
        let _ = write!(
            s,
            "  {i}{name}: min {}  max {}  mean {}{labels}",
            f(st.min),
            f(st.max),
            f(st.mean)
        );
        if i + 1 < volume.channels.len() {
            s.push('\n');
        }
    }
    s
}
