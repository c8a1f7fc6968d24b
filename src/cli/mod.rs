//! The command line (SPEC §6): argument parsing and the subcommands.

pub mod bandwidth;
pub mod bench;
pub mod bench_perf;
pub mod bench_refine;
pub mod chart;
pub mod charts;
pub mod info;
pub mod probe;
pub mod render;
pub mod timing;

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// sfpview: explore confocal TIFF stacks in 3D with shadows, on the CPU.
#[derive(Debug, Parser)]
#[command(
    name = "sfpview",
    version,
    about,
    args_conflicts_with_subcommands = true
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// Stack to open in the GUI (a TIFF file or a folder of single-plane TIFFs); the bundled
    /// sample when none is given.
    pub path: Option<PathBuf>,
    /// Memory the program may use, e.g. 512M or 2G, instead of the measured budget (the
    /// smallest of the available memory, the address-space limit and the cgroup limit). Give
    /// it after the subcommand: `sfpview info --memory-limit 2G PATH`.
    #[arg(long, global = true, value_name = "SIZE", value_parser = crate::memory::parse_size)]
    pub memory_limit: Option<u64>,
    #[command(flatten)]
    pub window: WindowArgs,
}

/// Options of the window (`sfpview [PATH] …`).
#[derive(Debug, Clone, Default, Args)]
pub struct WindowArgs {
    /// Show this scene file (SPEC §7) once the stack is open; the render size is the scene's
    /// camera width × height.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Write the view image here once it is exact: `.png` (8-bit, the pixels `sfpview render`
    /// writes for the scene) or `.tif` (32-bit float).
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// Close the window after writing the screenshot (exit 0; an error exits non-zero).
    #[arg(long, requires = "screenshot")]
    pub exit_when_exact: bool,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Describe a file: dims, channels, sample type, voxel size, format, statistics.
    Info(info::InfoArgs),
    /// Render a view to PNG (8-bit display) or TIFF (32-bit float linear radiance).
    #[command(after_help = crate::scene::defaults::SCENE_DEFAULTS_HELP)]
    Render(Box<render::RenderArgs>),
    /// Print the probe's measurements (SPEC §3.6) as JSON.
    Probe(probe::ProbeArgs),
    /// Benchmarks: CSV files and PNG charts of speed against accuracy.
    #[command(subcommand)]
    Bench(bench::BenchArgs),
}

/// A volume source: a path, or the bundled sample.
#[derive(Debug, Clone, Args)]
pub struct VolumeSource {
    /// TIFF file or folder of single-plane TIFFs.
    #[arg(required_unless_present = "sample", conflicts_with = "sample")]
    pub path: Option<PathBuf>,
    /// Use the bundled two-channel retina-like sample instead of a file.
    #[arg(long)]
    pub sample: bool,
}

impl VolumeSource {
    /// The volume named: the file (through `volume::load`, with the path as error context)
    /// or the bundled sample.
    pub fn load(&self) -> anyhow::Result<crate::volume::Volume> {
        use anyhow::Context as _;
        if self.sample {
            return Ok(crate::sample::bundled());
        }
        let path = self
            .path
            .as_deref()
            .context("give a stack (a TIFF file or a folder), or --sample")?;
        let options = crate::volume::LoadOptions::default();
        crate::volume::load(path, &options).with_context(|| path.display().to_string())
    }
}

/// `base` with the camera options of the command line, each through the rule of its scene
/// key (`scene::validate::camera`: the same ranges as `camera.yaw`, `camera.width`, …). An
/// error names the option: `option_of` turns a key (`pan_x`) into its option (`--pan-x`,
/// [`option_of_key`]).
pub fn camera_with_options(
    base: crate::scene::Camera,
    given: &crate::scene::file::CameraFile,
    option_of: impl Fn(&str) -> String,
) -> anyhow::Result<crate::scene::Camera> {
    crate::scene::validate::camera(base, given)
        .map_err(|e| anyhow::anyhow!("{}: {}", option_of(e.key), e.message))
}

/// The option that sets scene key `key` of the camera: `pan_x` → `--pan-x` (clap's names).
pub fn option_of_key(key: &str) -> String {
    format!("--{}", key.replace('_', "-"))
}

/// A count option (`--runs`, `--repeat`, `--step-ms`): at least 1.
pub fn at_least_one(option: &str, value: u64) -> anyhow::Result<()> {
    if value == 0 {
        anyhow::bail!("{option}: must be at least 1, got 0");
    }
    Ok(())
}

/// Run a subcommand (`sfpview` without one opens the window: `app::run_from_args`, called by
/// the binary).
pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Info(args) => info::run(&args),
        Command::Render(args) => render::run(&args),
        Command::Probe(args) => probe::run(&args),
        Command::Bench(args) => bench::run(&args),
    }
}

/// Write `bytes` to `path` atomically: a temp file in the same folder, renamed into place, so
/// a failure leaves nothing behind (SPEC §6). The file gets the usual permissions (0666 less
/// the umask), not the temp file's private 0600.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> anyhow::Result<()> {
    use anyhow::Context as _;
    use std::io::Write as _;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => std::path::Path::new("."),
    };
    let mut builder = tempfile::Builder::new();
    builder.prefix(".sfpview-").suffix(".part");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut tmp = builder
        .tempfile_in(dir)
        .with_context(|| format!("{}: cannot create the output file", path.display()))?;
    tmp.write_all(bytes)
        .and_then(|()| tmp.flush())
        .with_context(|| format!("{}: cannot write the output file", path.display()))?;
    tmp.persist(path)
        .map_err(|e| e.error)
        .with_context(|| format!("{}: cannot write the output file", path.display()))?;
    Ok(())
}
