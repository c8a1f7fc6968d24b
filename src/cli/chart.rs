//! Every chart `sfpview bench` draws (plotters), in one place: the font, speed-against-accuracy
//! scatter panels with the Pareto front marked, line panels (error against time, cost against
//! size), and the PNG encoding.

use anyhow::Context as _;
use plotters::coord::Shift;
use plotters::prelude::*;

/// The font family the charts use (registered by [`register_font`]).
pub const FONT: &str = "sans-serif";

/// Register the bundled DejaVu Sans as plotters' [`FONT`] (charts need a font).
pub fn register_font() -> anyhow::Result<()> {
    static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
    plotters::style::register_font(FONT, plotters::style::FontStyle::Normal, FONT_BYTES)
        .map_err(|_| anyhow::anyhow!("the bundled chart font is invalid"))
}

/// The charts' colours (Okabe–Ito, colour-blind safe), handed out in list order.
pub const PALETTE: [RGBColor; 7] = [
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 158, 115),
    RGBColor(0, 114, 178),
    RGBColor(204, 121, 167),
    RGBColor(213, 94, 0),
    RGBColor(120, 120, 120),
];

/// The colour of series `i`.
pub fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// The bottom of a log error axis: an exact result (0 %) is drawn here.
pub const ERROR_FLOOR_PCT: f64 = 1e-3;

/// The "unnoticeable" bound of SPEC §5, drawn on every error axis.
const UNNOTICEABLE_PCT: f64 = 1.5;

/// Colour of the 1.5 % line.
const BOUND_COLOUR: RGBColor = RGBColor(200, 60, 60);

/// Colour of the Pareto fronts.
const FRONT_COLOUR: RGBColor = RGBColor(60, 60, 60);

/// Radius of a point, px.
const POINT_RADIUS_PX: i32 = 5;

/// One measured point of a scatter panel: its cost `x`, its error `y` and, drawn as a thin
/// whisker above it, its tail error (the 99th-percentile pixel error).
#[derive(Clone, Debug, PartialEq)]
pub struct Mark {
    /// Cost (ms).
    pub x: f64,
    /// Mean error (Eq. 1 %).
    pub y: f64,
    /// The tail error (%), when measured.
    pub tail: Option<f64>,
    /// The text beside the point.
    pub label: String,
    /// Index into the chart's series (colour and legend).
    pub series: usize,
    /// The points that compete with each other (the same task, e.g. one zoom): each group
    /// has its own Pareto front.
    pub group: usize,
}

/// One panel of error against cost.
#[derive(Clone, Debug, PartialEq)]
pub struct ScatterPanel {
    /// The panel's caption.
    pub caption: String,
    /// The x axis, with its unit.
    pub x_desc: String,
    /// The y axis, with its unit.
    pub y_desc: String,
    /// The points.
    pub marks: Vec<Mark>,
    /// Draw the "unnoticeable" 1.5 % bound (for image errors).
    pub bound: bool,
}

/// The Pareto front of `points` `(cost, error)`, both to be minimised: the indices of the
/// points no other point beats on both (at most equal on one and better on the other), by
/// rising cost. Of equal points the first is kept.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].0.is_finite() && points[i].1.is_finite())
        .collect();
    order.sort_by(|&a, &b| {
        points[a]
            .0
            .total_cmp(&points[b].0)
            .then(points[a].1.total_cmp(&points[b].1))
            .then(a.cmp(&b))
    });
    let mut front = Vec::new();
    let mut best = f64::INFINITY;
    for i in order {
        if points[i].1 < best {
            best = points[i].1;
            front.push(i);
        }
    }
    front
}

/// A chart of scatter panels on a `grid` (rows, columns) of `size_px`: error (log, exact
/// drawn at [`ERROR_FLOOR_PCT`]) against cost (log), one colour per series (legend in the
/// first panel), the 1.5 % bound when asked, tails as whiskers, and the Pareto front (on the
/// mean error) of each group of points as a dashed line through ringed points. Returns the
/// PNG file's bytes.
pub fn scatter_png(
    title: &str,
    series: &[String],
    panels: &[ScatterPanel],
    grid: (usize, usize),
    size_px: (u32, u32),
) -> anyhow::Result<Vec<u8>> {
    register_font()?;
    let (w, h) = size_px;
    let mut rgb = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(title, (FONT, 22))?;
        for (i, (area, panel)) in root.split_evenly(grid).iter().zip(panels).enumerate() {
            scatter_panel(area, panel, series, i == 0)?;
        }
        root.present()?;
    }
    encode_png(&rgb, w, h)
}

/// Draws one [`ScatterPanel`] on `area`.
fn scatter_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    panel: &ScatterPanel,
    series: &[String],
    legend: bool,
) -> anyhow::Result<()> {
    let shown = |y: f64| y.max(ERROR_FLOOR_PCT);
    let xs = panel.marks.iter().map(|m| m.x).filter(|x| *x > 0.0);
    let x_min = xs.clone().fold(f64::INFINITY, f64::min);
    let x_max = xs.fold(0.0, f64::max);
    if !x_min.is_finite() {
        return Ok(());
    }
    let y_max = panel
        .marks
        .iter()
        .map(|m| m.tail.unwrap_or(m.y).max(m.y))
        .fold(2.0 * UNNOTICEABLE_PCT, f64::max);
    let (x0, x1) = (x_min / 1.6, x_max * 2.5);
    let (y0, y1) = (ERROR_FLOOR_PCT / 1.5, y_max * 2.0);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.caption, (FONT, 17))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(58)
        .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?;
    chart
        .configure_mesh()
        .x_desc(&panel.x_desc)
        .y_desc(&panel.y_desc)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .draw()?;
    if panel.bound {
        chart.draw_series(LineSeries::new(
            [(x0, UNNOTICEABLE_PCT), (x1, UNNOTICEABLE_PCT)],
            BOUND_COLOUR.stroke_width(1),
        ))?;
        chart.draw_series(std::iter::once(Text::new(
            "1.5 % (unnoticeable)",
            (x0 * 1.05, UNNOTICEABLE_PCT * 1.12),
            (FONT, 12).into_font().color(&BOUND_COLOUR),
        )))?;
    }
    // The Pareto front of each group under the points.
    let points: Vec<(f64, f64)> = panel.marks.iter().map(|m| (m.x, shown(m.y))).collect();
    let mut groups: Vec<usize> = panel.marks.iter().map(|m| m.group).collect();
    groups.sort_unstable();
    groups.dedup();
    for (n, &g) in groups.iter().enumerate() {
        let members: Vec<usize> = (0..points.len())
            .filter(|&i| panel.marks[i].group == g)
            .collect();
        let of_group: Vec<(f64, f64)> = members.iter().map(|&i| points[i]).collect();
        let front: Vec<(f64, f64)> = pareto_front(&of_group)
            .into_iter()
            .map(|i| of_group[i])
            .collect();
        let anno = chart.draw_series(DashedLineSeries::new(
            front.clone(),
            6,
            4,
            FRONT_COLOUR.stroke_width(1),
        ))?;
        if n == 0 {
            anno.label("Pareto front").legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], FRONT_COLOUR.stroke_width(1))
            });
        }
        chart.draw_series(
            front
                .iter()
                .map(|&p| Circle::new(p, POINT_RADIUS_PX + 3, FRONT_COLOUR.stroke_width(1))),
        )?;
    }
    // Tails as whiskers.
    for m in &panel.marks {
        if let Some(tail) = m.tail.filter(|t| *t > m.y) {
            let c = colour(m.series);
            chart.draw_series(LineSeries::new(
                [(m.x, shown(m.y)), (m.x, shown(tail))],
                c.stroke_width(1),
            ))?;
            chart.draw_series(std::iter::once(Circle::new(
                (m.x, shown(tail)),
                2,
                c.stroke_width(1),
            )))?;
        }
    }
    // The points, one legend entry per series.
    for (s, name) in series.iter().enumerate() {
        let c = colour(s);
        let anno = chart.draw_series(
            panel
                .marks
                .iter()
                .filter(|m| m.series == s)
                .map(|m| Circle::new((m.x, shown(m.y)), POINT_RADIUS_PX, c.filled())),
        )?;
        anno.label(name.as_str())
            .legend(move |(x, y)| Circle::new((x + 9, y), POINT_RADIUS_PX, c.filled()));
    }
    // Labels where they cover no other label or point.
    let font = (FONT, 12).into_font();
    let at: Vec<(i32, i32)> = points.iter().map(|p| chart.backend_coord(p)).collect();
    let sizes = panel
        .marks
        .iter()
        .map(|m| area.estimate_text_size(&m.label, &TextStyle::from(font.clone())))
        .collect::<Result<Vec<_>, _>>()?;
    let (px, py) = chart.plotting_area().get_pixel_range();
    let offsets = place_labels(&at, &sizes, (px.start, py.start, px.end, py.end));
    for ((m, p), offset) in panel.marks.iter().zip(&points).zip(offsets) {
        chart.draw_series(std::iter::once(
            EmptyElement::at(*p)
                + Text::new(
                    m.label.clone(),
                    offset,
                    font.clone().color(&colour(m.series)),
                ),
        ))?;
    }
    if legend {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 13))
            .draw()?;
    }
    Ok(())
}

/// One line of a [`LinePanel`].
#[derive(Clone, Debug, PartialEq)]
pub struct Line {
    /// The legend text.
    pub name: String,
    /// The points, in drawing order.
    pub points: Vec<(f64, f64)>,
}

/// One panel of lines.
#[derive(Clone, Debug, PartialEq)]
pub struct LinePanel {
    /// The panel's caption.
    pub caption: String,
    /// The x axis, with its unit.
    pub x_desc: String,
    /// The y axis, with its unit.
    pub y_desc: String,
    /// The lines, coloured in order.
    pub lines: Vec<Line>,
    /// A log x axis (else linear from 0).
    pub x_log: bool,
    /// The y axis is an error (%): log, exact drawn at [`ERROR_FLOOR_PCT`], the 1.5 % bound
    /// drawn; else a log cost axis.
    pub y_error: bool,
}

/// A chart of line panels on a `grid` (rows, columns) of `size_px`; the y axis is always log.
/// Returns the PNG file's bytes.
pub fn lines_png(
    title: &str,
    panels: &[LinePanel],
    grid: (usize, usize),
    size_px: (u32, u32),
) -> anyhow::Result<Vec<u8>> {
    register_font()?;
    let (w, h) = size_px;
    let mut rgb = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(title, (FONT, 22))?;
        for (area, panel) in root.split_evenly(grid).iter().zip(panels) {
            line_panel(area, panel)?;
        }
        root.present()?;
    }
    encode_png(&rgb, w, h)
}

/// Draws one [`LinePanel`] on `area`.
fn line_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    panel: &LinePanel,
) -> anyhow::Result<()> {
    let floor = if panel.y_error { ERROR_FLOOR_PCT } else { 0.0 };
    let all = || panel.lines.iter().flat_map(|l| l.points.iter().copied());
    let x_max = all().map(|p| p.0).fold(0.0, f64::max);
    let x_min = all()
        .map(|p| p.0)
        .filter(|x| *x > 0.0)
        .fold(f64::INFINITY, f64::min);
    let y_max = all().map(|p| p.1).fold(0.0, f64::max);
    let y_min = all()
        .map(|p| p.1.max(floor))
        .filter(|y| *y > 0.0)
        .fold(f64::INFINITY, f64::min);
    if !(x_min.is_finite() && y_min.is_finite()) {
        return Ok(());
    }
    let y_range = if panel.y_error {
        (ERROR_FLOOR_PCT / 1.5)..(y_max.max(2.0 * UNNOTICEABLE_PCT) * 2.0)
    } else {
        (y_min / 1.6)..(y_max * 1.6)
    };
    // A log x axis is drawn as a linear axis of log10(x), labelled with x: plotters' own log
    // axis labels only the powers of ten, and a sweep of sizes may span less than one.
    let to_x = |x: f64| if panel.x_log { x.log10() } else { x };
    let x_range = if panel.x_log {
        (x_min.log10() - 0.08)..(x_max.log10() + 0.08)
    } else {
        0.0..x_max.max(1e-3) * 1.05
    };
    let x_label = |v: &f64| {
        if panel.x_log {
            two_figures(10f64.powf(*v))
        } else {
            significant(*v)
        }
    };
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.caption, (FONT, 17))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(58)
        .build_cartesian_2d(x_range, y_range.log_scale())?;
    chart
        .configure_mesh()
        .x_desc(&panel.x_desc)
        .y_desc(&panel.y_desc)
        .x_labels(8)
        .x_label_formatter(&x_label)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .draw()?;
    if panel.y_error {
        let x_end = all().map(|p| to_x(p.0)).fold(0.0, f64::max);
        chart.draw_series(LineSeries::new(
            [(0.0, UNNOTICEABLE_PCT), (x_end, UNNOTICEABLE_PCT)],
            BOUND_COLOUR.stroke_width(1),
        ))?;
    }
    for (i, line) in panel.lines.iter().enumerate() {
        let c = colour(i);
        let points: Vec<(f64, f64)> = line
            .points
            .iter()
            .map(|&(x, y)| (to_x(x), y.max(floor)))
            .collect();
        chart
            .draw_series(LineSeries::new(points.clone(), c.stroke_width(2)))?
            .label(line.name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
        chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, c.filled())))?;
    }
    chart
        .configure_series_labels()
        // Errors fall to the lower right, costs rise to the upper right: keep clear of both.
        .position(if panel.y_error {
            SeriesLabelPosition::UpperRight
        } else {
            SeriesLabelPosition::UpperLeft
        })
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 13))
        .draw()?;
    Ok(())
}

/// `v` with about three significant figures and no trailing zeros: 32, 1.5, 0.012, 2.6e5.
/// A positive tick value of a log axis with two significant figures, thousands as `k` and
/// millions as `M` (`31.6` → `32`, `63096` → `63k`): evenly spaced log ticks fall between
/// round numbers, and five digits read badly.
fn two_figures(v: f64) -> String {
    let (scaled, suffix) = if v >= 1e6 {
        (v / 1e6, "M")
    } else if v >= 1e3 {
        (v / 1e3, "k")
    } else {
        (v, "")
    };
    let digits = if scaled > 0.0 {
        scaled.log10().floor()
    } else {
        0.0
    };
    let step = 10f64.powf(digits - 1.0);
    let rounded = (scaled / step).round() * step;
    format!("{}{suffix}", significant(rounded))
}

fn significant(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".to_owned()
    } else if a >= 1e5 {
        format!("{v:.1e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else {
        let decimals = (2.0 - a.log10().floor()).clamp(0.0, 6.0) as usize;
        let s = format!("{v:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_owned()
        } else {
            s
        }
    }
}

/// Packed RGB → PNG bytes.
fn encode_png(rgb: &[u8], w: u32, h: u32) -> anyhow::Result<Vec<u8>> {
    let mut png = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut png),
        rgb,
        w,
        h,
        image::ExtendedColorType::Rgb8,
    )
    .context("cannot encode the chart")?;
    Ok(png)
}

/// Where to put each point's label (its top-left corner, relative to the point, px) so that
/// no label covers another or a point and all stay inside `area` (x0, y0, x1, y1): for each
/// point in turn, the first of a few places around it (right above, right below, left above,
/// left below, then further up or down) that is free; when none is, the first.
fn place_labels(
    points: &[(i32, i32)],
    sizes: &[(u32, u32)],
    area: (i32, i32, i32, i32),
) -> Vec<(i32, i32)> {
    type Rect = (i32, i32, i32, i32);
    let overlaps = |a: Rect, b: Rect| a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3;
    let r = POINT_RADIUS_PX;
    let dots: Vec<Rect> = points
        .iter()
        .map(|&(x, y)| (x - r, y - r, x + r, y + r))
        .collect();
    let mut placed: Vec<Rect> = Vec::new();
    points
        .iter()
        .zip(sizes)
        .enumerate()
        .map(|(i, (&(x, y), &(w, h)))| {
            let (w, h) = (w as i32, h as i32);
            let gap = r + 3;
            let candidates = [
                (gap, -h - 2),
                (gap, 2),
                (-gap - w, -h - 2),
                (-gap - w, 2),
                (gap, -2 * h - 4),
                (gap, h + 4),
                (-gap - w, -2 * h - 4),
                (-gap - w, h + 4),
            ];
            let free = |&(dx, dy): &(i32, i32)| {
                let rect = (x + dx, y + dy, x + dx + w, y + dy + h);
                let inside =
                    rect.0 >= area.0 && rect.1 >= area.1 && rect.2 <= area.2 && rect.3 <= area.3;
                inside
                    && !placed.iter().any(|&p| overlaps(p, rect))
                    && !dots
                        .iter()
                        .enumerate()
                        .any(|(j, &d)| j != i && overlaps(d, rect))
            };
            let (dx, dy) = candidates
                .iter()
                .copied()
                .find(|c| free(c))
                .unwrap_or(candidates[0]);
            placed.push((x + dx, y + dy, x + dx + w, y + dy + h));
            (dx, dy)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_ticks_read_as_two_figures() {
        let got: Vec<String> = [31.62, 39.81, 50.12, 63.1, 15849.0, 25119.0, 1.0e5, 2.5e6]
            .into_iter()
            .map(two_figures)
            .collect();
        assert_eq!(got, ["32", "40", "50", "63", "16k", "25k", "100k", "2.5M"]);
    }

    #[test]
    fn labels_of_crowded_points_do_not_overlap() {
        // Three points a few pixels apart (as the viewing modes at zoom 1), and a far one.
        let points = [(100, 200), (104, 212), (120, 205), (400, 50)];
        let sizes = [(110, 15), (90, 15), (100, 15), (80, 15)];
        let offsets = place_labels(&points, &sizes, (0, 0, 600, 400));
        let rects: Vec<(i32, i32, i32, i32)> = points
            .iter()
            .zip(&sizes)
            .zip(&offsets)
            .map(|((&(x, y), &(w, h)), &(dx, dy))| {
                (x + dx, y + dy, x + dx + w as i32, y + dy + h as i32)
            })
            .collect();
        for (i, a) in rects.iter().enumerate() {
            for b in &rects[i + 1..] {
                assert!(
                    !(a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3),
                    "{a:?} overlaps {b:?}"
                );
            }
        }
        // A lone point keeps the first place, right of it and above; at the right edge of the
        // plot its label goes to the left.
        let area = (0, 0, 600, 400);
        assert_eq!(place_labels(&[(50, 50)], &[(40, 15)], area), [(8, -17)]);
        assert_eq!(place_labels(&[(590, 50)], &[(40, 15)], area), [(-48, -17)]);
    }

    #[test]
    fn the_pareto_front_keeps_exactly_the_points_nothing_beats() {
        // (ms, error): b is beaten by a (cheaper and better), d by c (same cost, better),
        // f equals e (the first is kept); NaN is never on the front.
        let points = [
            (1.0, 5.0),      // a
            (2.0, 6.0),      // b
            (3.0, 1.0),      // c
            (3.0, 2.0),      // d
            (10.0, 0.0),     // e
            (10.0, 0.0),     // f
            (0.5, f64::NAN), // g
            (20.0, 0.5),     // h: dearer and worse than e
        ];
        assert_eq!(pareto_front(&points), [0, 2, 4]);
        assert!(pareto_front(&[]).is_empty());
    }

    #[test]
    fn axis_labels_have_three_significant_figures() {
        let labels = [32.0, 1.5, 0.0123, 256.0, 262_144.0, 0.0].map(significant);
        assert_eq!(labels, ["32", "1.5", "0.0123", "256", "2.6e5", "0"]);
    }

    #[test]
    fn charts_draw_at_their_size() {
        let mark = |x: f64, y: f64, s: usize| Mark {
            x,
            y,
            tail: Some(y * 3.0),
            label: format!("{x}"),
            series: s,
            group: 0,
        };
        let panel = ScatterPanel {
            caption: "panel".into(),
            x_desc: "time, ms".into(),
            y_desc: "error, %".into(),
            marks: vec![mark(1.0, 2.0, 0), mark(5.0, 0.1, 1), mark(50.0, 0.0, 1)],
            bound: true,
        };
        let png = scatter_png("t", &["a".into(), "b".into()], &[panel], (1, 1), (500, 300))
            .expect("scatter chart");
        let img = image::load_from_memory(&png).expect("a PNG");
        assert_eq!((img.width(), img.height()), (500, 300));
        let lines = LinePanel {
            caption: "p".into(),
            x_desc: "n".into(),
            y_desc: "ms".into(),
            lines: vec![Line {
                name: "l".into(),
                points: vec![(32.0, 1.0), (64.0, 8.0)],
            }],
            x_log: true,
            y_error: false,
        };
        let png = lines_png("t", &[lines], (1, 1), (400, 300)).expect("line chart");
        let img = image::load_from_memory(&png).expect("a PNG");
        assert_eq!((img.width(), img.height()), (400, 300));
    }
}
