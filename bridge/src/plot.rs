//! `tracks.png`: the paper's Fig. 9 and 10 as one picture, drawn with plotters.
//!
//! Left, every driven track over its reference line (east and north in metres). Top right,
//! XTE along every line (the paper's Fig. 10, all lines at once). Bottom right, the mean XTE of
//! every line beside the paper's Table 2.

use std::path::Path;

use thiserror::Error;

use crate::error::FileError;
use plotters::prelude::*;
use plotters::style::FontStyle;
use tramline_core::geo::En;

/// DejaVu Sans, embedded so that the picture has text on any machine (see
/// `assets/DejaVuSans-LICENSE.txt`).
const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// One line to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotLine {
    /// Line number.
    pub line: u32,
    /// Start of the reference line, local metres.
    pub start: En,
    /// End of the reference line, local metres.
    pub end: En,
    /// The driven track, local metres.
    pub track: Vec<En>,
    /// (along-track distance m, signed XTE cm) samples.
    pub xte: Vec<(f64, f64)>,
    /// Mean |XTE| of the line, cm.
    pub mean_cm: f64,
    /// The paper's mean for the same line, cm.
    pub paper_mean_cm: Option<f64>,
}

/// Why a picture was not written.
#[derive(Debug, Error)]
pub enum PlotError {
    /// The embedded font could not be registered with plotters.
    #[error("the embedded font could not be loaded")]
    Font,
    /// Plotters could not draw or encode the picture (its errors are not `Send`: kept as text).
    #[error("drawing {}: {message}", path.display())]
    Draw {
        /// The picture.
        path: std::path::PathBuf,
        /// Plotters' message.
        message: String,
    },
    /// The finished picture could not be renamed into place.
    #[error(transparent)]
    File(#[from] FileError),
}

type Result<T, E = PlotError> = std::result::Result<T, E>;

fn register_font() -> Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    if ok { Ok(()) } else { Err(PlotError::Font) }
}

fn line_colour(i: usize, n: usize) -> HSLColor {
    HSLColor(0.75 * i as f64 / n.max(1) as f64, 0.8, 0.42)
}

/// Draws `lines` into the PNG at `path` (written to a temporary name, then renamed).
pub fn render(path: &Path, title: &str, lines: &[PlotLine]) -> Result<()> {
    write_png(path, ".tracks.tmp.png", |tmp| draw(tmp, title, lines))
}

/// Draws with `draw` into `tmp_name` beside `path`, then renames it to `path`; a failed
/// drawing leaves no file.
fn write_png(
    path: &Path,
    tmp_name: &str,
    draw: impl FnOnce(&Path) -> Result<(), Box<dyn std::error::Error>>,
) -> Result<()> {
    register_font()?;
    let tmp = path.with_file_name(tmp_name);
    draw(&tmp).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        PlotError::Draw {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    })?;
    std::fs::rename(&tmp, path).map_err(|e| FileError::at("writing", path)(e).into())
}

/// The centre (east, north) of `pts` and the half-size of a square that holds them with a
/// margin, metres (a 2 m square about the origin without points).
fn extent(pts: impl Iterator<Item = En>) -> (f64, f64, f64) {
    let (mut e0, mut e1, mut n0, mut n1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in pts {
        e0 = e0.min(p.east_m);
        e1 = e1.max(p.east_m);
        n0 = n0.min(p.north_m);
        n1 = n1.max(p.north_m);
    }
    if e0 > e1 {
        (e0, e1, n0, n1) = (-1.0, 1.0, -1.0, 1.0);
    }
    let span = (e1 - e0).max(n1 - n0) * 0.55 + 0.5;
    ((e0 + e1) / 2.0, (n0 + n1) / 2.0, span)
}

fn draw(path: &Path, title: &str, lines: &[PlotLine]) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::new(path, (1800, 1100)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 28))?;
    let (left, right) = root.split_horizontally(620);
    let (top, bottom) = right.split_vertically(560);
    let n = lines.len();

    // Map: reference lines and tracks, equal scales.
    let (ce, cn, span) = extent(
        lines
            .iter()
            .flat_map(|l| l.track.iter().copied().chain([l.start, l.end])),
    );
    let mut map = ChartBuilder::on(&left)
        .caption("Tracks over the reference lines", ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(ce - span * 0.6..ce + span * 0.6, cn - span..cn + span)?;
    map.configure_mesh()
        .x_desc("east (m)")
        .y_desc("north (m)")
        .label_style(("sans-serif", 15))
        .draw()?;
    for (i, l) in lines.iter().enumerate() {
        map.draw_series(LineSeries::new(
            [
                (l.start.east_m, l.start.north_m),
                (l.end.east_m, l.end.north_m),
            ],
            ShapeStyle::from(&RGBColor(170, 170, 170)).stroke_width(1),
        ))?;
        map.draw_series(LineSeries::new(
            l.track.iter().map(|p| (p.east_m, p.north_m)),
            ShapeStyle::from(&line_colour(i, n)).stroke_width(2),
        ))?;
    }

    // XTE along every line.
    let max_along = lines
        .iter()
        .flat_map(|l| l.xte.iter().map(|x| x.0))
        .fold(1.0, f64::max);
    let max_xte = lines
        .iter()
        .flat_map(|l| l.xte.iter().map(|x| x.1.abs()))
        .fold(1.0, f64::max)
        * 1.1;
    let mut xte = ChartBuilder::on(&top)
        .caption(
            "Cross-track error along each line (true position, + = right of the line)",
            ("sans-serif", 22),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..max_along, -max_xte..max_xte)?;
    xte.configure_mesh()
        .x_desc("distance along the line (m)")
        .y_desc("XTE (cm)")
        .label_style(("sans-serif", 15))
        .draw()?;
    for (i, l) in lines.iter().enumerate() {
        xte.draw_series(LineSeries::new(
            l.xte.iter().copied(),
            ShapeStyle::from(&line_colour(i, n)).stroke_width(1),
        ))?
        .label(format!("line {}", l.line))
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], line_colour(i, n)));
    }
    if n <= 20 {
        xte.configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 12))
            .draw()?;
    }

    // Mean XTE per line, ours beside the paper's.
    let top_mean = lines
        .iter()
        .flat_map(|l| [l.mean_cm, l.paper_mean_cm.unwrap_or(0.0)])
        .fold(1.0, f64::max)
        * 1.15;
    let mut bars = ChartBuilder::on(&bottom)
        .caption(
            "Mean |XTE| per line: simulated (blue) and the paper's Table 2 (orange)",
            ("sans-serif", 22),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..(n as f64 + 1.0), 0.0..top_mean)?;
    bars.configure_mesh()
        .x_desc("line")
        .y_desc("mean |XTE| (cm)")
        .x_labels(n.min(30) + 2)
        .label_style(("sans-serif", 15))
        .draw()?;
    let blue = RGBColor(40, 90, 200);
    let orange = RGBColor(235, 130, 30);
    for (i, l) in lines.iter().enumerate() {
        let x = i as f64 + 1.0;
        bars.draw_series([Rectangle::new(
            [(x - 0.38, 0.0), (x, l.mean_cm)],
            blue.filled(),
        )])?;
        if let Some(p) = l.paper_mean_cm {
            bars.draw_series([Rectangle::new([(x, 0.0), (x + 0.38, p)], orange.filled())])?;
        }
    }
    root.present()?;
    Ok(())
}

/// What `whatif.png` shows: the logged run's track and the what-if's two on the first ground,
/// over the legs, and every ground's mean of means beside the logged run's.
#[derive(Debug, Clone, PartialEq)]
pub struct WhatIfPlot {
    /// The legs driven (start, end), local metres.
    pub legs: Vec<(En, En)>,
    /// The logged run's track (its GPS fixes), local metres.
    pub logged: Vec<En>,
    /// The what-if's true track with the logged autopilot, first ground.
    pub simulated_logged: Vec<En>,
    /// The same with the changed autopilot.
    pub simulated_changed: Vec<En>,
    /// Each ground's mean of means, cm: (logged autopilot, changed autopilot).
    pub grounds: Vec<(f64, f64)>,
    /// The logged run's mean of means, cm.
    pub logged_cm: f64,
    /// The legend's names of the two autopilots.
    pub names: (String, String),
}

/// Draws `p` into the PNG at `path` (written to a temporary name, then renamed).
///
/// # Errors
///
/// The font or the file.
pub fn render_what_if(path: &Path, title: &str, p: &WhatIfPlot) -> Result<()> {
    write_png(path, ".whatif.tmp.png", |tmp| draw_what_if(tmp, title, p))
}

fn draw_what_if(
    path: &Path,
    title: &str,
    p: &WhatIfPlot,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::new(path, (1600, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 26))?;
    let (left, right) = root.split_horizontally(760);
    let grey = RGBColor(120, 120, 120);
    let blue = RGBColor(40, 90, 200);
    let orange = RGBColor(235, 130, 30);

    // Map: the legs, the logged fixes and the two what-if tracks, equal scales.
    let (ce, cn, span) = extent(
        p.legs
            .iter()
            .flat_map(|l| [l.0, l.1])
            .chain(p.logged.iter().copied())
            .chain(p.simulated_logged.iter().copied())
            .chain(p.simulated_changed.iter().copied()),
    );
    let mut map = ChartBuilder::on(&left)
        .caption("Tracks over the legs (first ground)", ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(ce - span..ce + span, cn - span..cn + span)?;
    map.configure_mesh()
        .x_desc("east (m)")
        .y_desc("north (m)")
        .label_style(("sans-serif", 15))
        .draw()?;
    for l in &p.legs {
        map.draw_series(LineSeries::new(
            [(l.0.east_m, l.0.north_m), (l.1.east_m, l.1.north_m)],
            ShapeStyle::from(&RGBColor(200, 200, 200)).stroke_width(1),
        ))?;
    }
    let series: [(&[En], RGBColor, String); 3] = [
        (&p.logged, grey, "logged run (GPS fixes)".to_string()),
        (&p.simulated_logged, blue, format!("what-if, {}", p.names.0)),
        (
            &p.simulated_changed,
            orange,
            format!("what-if, {}", p.names.1),
        ),
    ];
    for (track, colour, name) in series {
        map.draw_series(LineSeries::new(
            track.iter().map(|q| (q.east_m, q.north_m)),
            ShapeStyle::from(&colour).stroke_width(2),
        ))?
        .label(name)
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour));
    }
    map.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()?;

    // Every ground's mean of means, beside the logged run's.
    let n = p.grounds.len();
    let top = p
        .grounds
        .iter()
        .flat_map(|g| [g.0, g.1])
        .chain([p.logged_cm])
        .filter(|v| v.is_finite())
        .fold(1.0, f64::max)
        * 1.15;
    let mut chart = ChartBuilder::on(&right)
        .caption("Mean of means on each simulated ground", ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..(n as f64 + 1.0), 0.0..top)?;
    chart
        .configure_mesh()
        .x_desc("ground (seed)")
        .y_desc("mean of means (cm)")
        .x_labels(n.min(30) + 2)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .label_style(("sans-serif", 15))
        .draw()?;
    chart
        .draw_series(LineSeries::new(
            [(0.0, p.logged_cm), (n as f64 + 1.0, p.logged_cm)],
            ShapeStyle::from(&BLACK).stroke_width(2),
        ))?
        .label(format!("logged run {:.2} cm", p.logged_cm))
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], BLACK));
    let dots = |k: usize| {
        p.grounds.iter().enumerate().map(move |(i, g)| {
            let v = if k == 0 { g.0 } else { g.1 };
            (i as f64 + 1.0, v)
        })
    };
    chart
        .draw_series(dots(0).map(|c| Circle::new(c, 6, blue.filled())))?
        .label(format!("what-if, {}", p.names.0))
        .legend(move |(x, y)| Circle::new((x + 9, y), 5, blue.filled()));
    chart
        .draw_series(dots(1).map(|c| Circle::new(c, 6, orange.filled())))?
        .label(format!("what-if, {}", p.names.1))
        .legend(move |(x, y)| Circle::new((x + 9, y), 5, orange.filled()));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()?;
    root.present()?;
    Ok(())
}
