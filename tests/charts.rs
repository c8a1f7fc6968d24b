//! `sfpview bench charts` (issue 12 §2): every CSV with its columns and sweeps, the charts,
//! Table 1, on a tiny synthetic specimen and a tiny sweep.

use sfpview::cli::charts::{self, Bench, Sweep, interp, scaling};
use sfpview::viewing::Interp;
use std::collections::BTreeSet;

/// The sweep's dials at their smallest.
fn tiny_sweep() -> Sweep {
    Sweep {
        view_px: 24,
        interp_px: 20,
        zooms: vec![1.0, 16.0],
        runs: 1,
        rhos: vec![1, 4],
        reduces: vec![1, 2],
        refine_px: 24,
        refine_repeat: 1,
        scaling_n: vec![8, 12],
        scaling_view_px: 16,
        scaling_views: vec![16, 24],
        scaling_view_n: 12,
    }
}

/// The fields of each line after the header `header`.
fn rows_of(csv: &str, header: &str) -> Vec<Vec<String>> {
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(header));
    let width = header.split(',').count();
    lines
        .map(|l| {
            let f: Vec<String> = l.split(',').map(str::to_owned).collect();
            assert_eq!(f.len(), width, "{l}");
            f
        })
        .collect()
}

fn num(field: &str) -> f64 {
    field.parse().unwrap_or_else(|e| panic!("{field:?}: {e}"))
}

#[test]
fn the_command_line_parses() {
    use clap::Parser as _;
    let cli = sfpview::cli::Cli::try_parse_from([
        "sfpview",
        "bench",
        "charts",
        "--sample",
        "--quick",
        "--out-dir",
        "out",
    ])
    .expect("parses");
    assert!(matches!(
        cli.command,
        Some(sfpview::cli::Command::Bench(
            sfpview::cli::bench::BenchArgs::Charts(ref a)
        )) if a.quick && a.source.sample
    ));
    let only = sfpview::cli::Cli::try_parse_from([
        "sfpview",
        "bench",
        "charts",
        "--sample",
        "--only",
        "refine,table1",
        "--out-dir",
        "out",
    ])
    .expect("parses");
    assert!(matches!(
        only.command,
        Some(sfpview::cli::Command::Bench(
            sfpview::cli::bench::BenchArgs::Charts(ref a)
        )) if a.only == [charts::Part::Refine, charts::Part::Table1]
    ));
    // `bench methods` is gone: `bench charts` replaces it.
    assert!(
        sfpview::cli::Cli::try_parse_from(["sfpview", "bench", "methods", "--out-dir", "o"])
            .is_err()
    );
}

#[test]
fn only_the_parts_asked_for_are_written_and_table1_brings_the_refinement() {
    let bench = Bench::new("specimen".into(), scaling::specimen(12), tiny_sweep()).unwrap();
    for (parts, files) in [
        (
            &[charts::Part::Table1][..],
            &["refine.csv", "refine.png", "table1.csv", "table1.md"][..],
        ),
        (
            &[charts::Part::Scaling][..],
            &["scaling.csv", "scaling.png"][..],
        ),
    ] {
        let dir = tempfile::tempdir().unwrap();
        charts::write_parts(&bench, dir.path(), parts, |_| {}).unwrap();
        let mut names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, files, "{parts:?}");
    }
}

#[test]
fn every_file_is_written_with_its_columns_and_sweeps() {
    let sweep = tiny_sweep();
    let bench = Bench::new("specimen".into(), scaling::specimen(12), sweep.clone()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut printed = String::new();
    charts::write_all(&bench, dir.path(), |t| printed.push_str(t)).unwrap();
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "illum.csv",
            "illum.png",
            "interp.csv",
            "interp.png",
            "refine.csv",
            "refine.png",
            "scaling.csv",
            "scaling.png",
            "table1.csv",
            "table1.md"
        ],
        "and no temp file left"
    );
    let read = |f: &str| std::fs::read_to_string(dir.path().join(f)).unwrap();

    // interp.csv: every method × zoom × view once; the reference row is the reference
    // (error 0), and at zoom 16 the cheap modes differ from it somewhere.
    let rows = rows_of(&read("interp.csv"), interp::HEADER);
    assert_eq!(rows.len(), Interp::ALL.len() * 2 * interp::VIEWS.len());
    let keys: BTreeSet<(String, String, String, String)> = rows
        .iter()
        .map(|f| (f[1].clone(), f[2].clone(), f[3].clone(), f[4].clone()))
        .collect();
    assert_eq!(keys.len(), rows.len(), "each method × zoom × view once");
    for f in &rows {
        assert_eq!(f[0], "specimen");
        assert_eq!((f[5].as_str(), f[6].as_str()), ("20", "20"));
        if f[1] == "reference" {
            assert_eq!((num(&f[8]), num(&f[9])), (0.0, 0.0), "{f:?}");
        }
    }
    let worst_at_16 = |m: &str| {
        rows.iter()
            .filter(|f| f[1] == m && f[2] == "16")
            .map(|f| num(&f[9]))
            .fold(0.0, f64::max)
    };
    assert!(worst_at_16("template") > 0.0 && worst_at_16("nearest") > 0.0);

    // illum.csv: template at every ρ × r, layer, back; back is the per-point light itself,
    // and the coarser light lattice is further from it.
    let rows = rows_of(&read("illum.csv"), charts::illum::HEADER);
    assert_eq!(rows.len(), 2 * 2 + 2);
    let light_rms = |m: &str, rho: &str, r: &str| {
        rows.iter()
            .find(|f| f[1] == m && f[2] == rho && f[3] == r)
            .map(|f| num(&f[5]))
            .unwrap_or_else(|| panic!("no row {m} {rho} {r}"))
    };
    assert_eq!(light_rms("back", "1", "1"), 0.0);
    assert!(light_rms("template", "1", "2") > light_rms("template", "1", "1"));
    assert!(light_rms("layer", "1", "1") > 0.0);

    // refine.csv keeps `bench refine`'s columns.
    let rows = rows_of(&read("refine.csv"), sfpview::refine::measure::CSV_HEADER);
    let modes: BTreeSet<(String, String)> =
        rows.iter().map(|f| (f[0].clone(), f[1].clone())).collect();
    assert_eq!(modes.len(), 8, "four interactions × two modes");

    // scaling.csv: illumination, full view and first response at every n; the view stages at
    // every view side; each point once.
    let rows = rows_of(&read("scaling.csv"), scaling::HEADER);
    let points: BTreeSet<(String, String, String)> = rows
        .iter()
        .map(|f| (f[0].clone(), f[1].clone(), f[2].clone()))
        .collect();
    assert_eq!(points.len(), rows.len());
    let expected: BTreeSet<(String, String, String)> = [
        ("illumination", "8", "16"),
        ("illumination", "12", "16"),
        ("full view", "8", "16"),
        ("full view", "12", "16"),
        ("full view", "12", "24"),
        ("first response", "8", "16"),
        ("first response", "12", "16"),
        ("first response", "12", "24"),
    ]
    .iter()
    .map(|&(a, b, c)| (a.to_owned(), b.to_owned(), c.to_owned()))
    .collect();
    assert_eq!(points, expected);
    assert!(printed.contains("illumination ∝ n^"), "{printed}");

    // Table 1: every technique; the exact ones exact.
    let rows = rows_of(&read("table1.csv"), charts::table1::HEADER);
    let error_of = |t: &str| {
        rows.iter()
            .find(|f| f[0] == t)
            .map(|f| num(&f[5]))
            .unwrap_or_else(|| panic!("no row {t}"))
    };
    for t in [
        "strip-filled entry/exit",
        "selective re-illumination",
        "blur prevention (converged)",
        "local update (converged)",
        "view movement (converged)",
    ] {
        assert_eq!(error_of(t), 0.0, "{t}");
    }
    for t in [
        "template rays",
        "bilinear viewing",
        "template viewing",
        "adaptive termination",
        "first response",
    ] {
        assert!(error_of(t).is_finite(), "{t}");
    }
    for f in &rows {
        let speedup = num(&f[4]);
        assert!(
            (speedup - num(&f[3]) / num(&f[2])).abs() <= 1e-2 * speedup.max(1.0),
            "{f:?}"
        );
    }
    let md = read("table1.md");
    assert_eq!(
        md.lines().filter(|l| l.starts_with("| ")).count(),
        rows.len() + 1
    );

    for (png, size) in [
        ("interp.png", (1500, 1100)),
        ("illum.png", (1600, 700)),
        ("refine.png", (1200, 900)),
        ("scaling.png", (1500, 650)),
    ] {
        let img = image::open(dir.path().join(png)).unwrap();
        assert_eq!((img.width(), img.height()), size, "{png}");
    }
}
