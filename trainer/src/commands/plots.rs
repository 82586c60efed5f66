//! Pictures: learning curves laid out as the paper's figures, and the
//! trajectories of one episode (the paper's figure 9).
//!
//! Text is drawn with the DejaVu Sans font compiled into the binary, so plots
//! look the same on every machine and need no system fonts. Every file is
//! written to a temporary name beside its destination and then renamed.

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{anyhow, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

pub(crate) const FONT: &str = "sans-serif";

pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is a valid TTF shipped by the `dejavu` crate: failure here would
        // only mean a broken build, and then text is simply missing.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

/// One line of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// `(x, y)` points in x order.
    pub points: Vec<(f64, f64)>,
}

/// One chart of a figure.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Title above the chart, e.g. "(a) episodic length, PPO".
    pub title: String,
    /// Label of the x axis.
    pub x_label: String,
    /// Label of the y axis.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
}

/// Rolling mean over the last `window` points (the smoothing the results use).
pub fn rolling_mean(points: &[(f64, f64)], window: usize) -> Vec<(f64, f64)> {
    let window = window.max(1);
    let mut out = Vec::with_capacity(points.len());
    let mut sum = 0.0;
    for (i, &(x, y)) in points.iter().enumerate() {
        sum += y;
        if i >= window {
            sum -= points[i - window].1;
        }
        out.push((x, sum / (i + 1).min(window) as f64));
    }
    out
}

fn temp_path(path: &Path) -> Result<PathBuf> {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| anyhow!("{} has no file name", path.display()))?;
    // Keep the extension last: plotters picks the image format from it.
    Ok(path
        .with_file_name(format!(".{name}.tmp.{}", std::process::id()))
        .with_extension(path.extension().and_then(|e| e.to_str()).unwrap_or("png")))
}

/// Draws with `draw` into `path` (PNG, or SVG for a `.svg` path) of `size`
/// pixels, atomically.
fn draw_file(
    path: &Path,
    size: (u32, u32),
    draw: impl Fn(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()>,
    draw_svg: impl Fn(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<()>,
) -> Result<()> {
    register_font();
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let tmp = temp_path(path)?;
    let is_svg = path.extension().is_some_and(|e| e == "svg");
    let result = if is_svg {
        let root = SVGBackend::new(&tmp, size).into_drawing_area();
        draw_svg(&root).and_then(|_| root.present().map_err(|e| anyhow!("{e}")))
    } else {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        draw(&root).and_then(|_| root.present().map_err(|e| anyhow!("{e}")))
    };
    match result {
        Ok(()) => {
            std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e.context(format!("cannot draw {}", path.display())))
        }
    }
}

pub(crate) const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// How a panel's y axis spans its data.
#[derive(Debug, Clone, Copy)]
enum YAxis {
    /// From 0 (or below, for negative data) to the data's top.
    FromZero,
    /// Fitted to the data: for differences of a few percent between lines.
    Fitted,
}

impl YAxis {
    /// The axis' bottom, for data from `y0` padded by `pad`.
    fn bottom(self, y0: f64, pad: f64) -> f64 {
        match self {
            YAxis::FromZero => (y0 - pad).min(0.0),
            YAxis::Fitted => y0 - pad,
        }
    }

    /// Where the legend goes. Fitted axes hold falling lines (steps per iteration):
    /// their upper right is free.
    fn legend(self) -> SeriesLabelPosition {
        match self {
            YAxis::FromZero => SeriesLabelPosition::LowerRight,
            YAxis::Fitted => SeriesLabelPosition::UpperRight,
        }
    }
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    y_axis: YAxis,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let pts = panel.series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = ((y1 - y0) * 0.05).max(0.1);
    let y0 = y_axis.bottom(y0, pad);
    let y1 = y1 + pad;
    let x1 = if x1 > x0 { x1 } else { x0 + 1.0 };
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 18))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .label_style((FONT, 13))
        .x_label_formatter(&|v| {
            if v.abs() >= 1e5 {
                format!("{:.1}M", v / 1e6)
            } else if x1 - x0 <= 5.0 {
                // Small ranges (world levels) need their decimals.
                format!("{v:.1}")
            } else {
                format!("{v:.0}")
            }
        })
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    for (k, s) in panel.series.iter().enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(
                s.points.iter().copied(),
                colour.stroke_width(2),
            ))
            .map_err(|e| anyhow!("{e}"))?
            .label(&s.label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
    }
    if panel.series.iter().any(|s| !s.label.is_empty()) {
        chart
            .configure_series_labels()
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(y_axis.legend())
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
    }
    Ok(())
}

fn draw_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel],
    cols: usize,
    y_axis: YAxis,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let root = root.titled(title, (FONT, 22)).map_err(|e| anyhow!("{e}"))?;
    let rows = panels.len().div_ceil(cols.max(1)).max(1);
    let areas = root.split_evenly((rows, cols.max(1)));
    for (area, panel) in areas.iter().zip(panels) {
        draw_panel(area, panel, y_axis)?;
    }
    Ok(())
}

/// A figure of `panels` in a grid of `cols` columns, written to `path`; every y axis
/// starts at 0 or below.
pub fn figure(path: &Path, title: &str, panels: &[Panel], cols: usize) -> Result<()> {
    figure_of(path, title, panels, cols, YAxis::FromZero)
}

/// As [`figure`], with each y axis fitted to its panel's data instead of starting at 0:
/// for differences of a few percent between lines.
pub fn figure_fitted(path: &Path, title: &str, panels: &[Panel], cols: usize) -> Result<()> {
    figure_of(path, title, panels, cols, YAxis::Fitted)
}

fn figure_of(path: &Path, title: &str, panels: &[Panel], cols: usize, y_axis: YAxis) -> Result<()> {
    let cols = cols.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(cols).max(1) as u32;
    let size = (520 * cols as u32, 380 * rows + 40);
    draw_file(
        path,
        size,
        |r| draw_panels(r, title, panels, cols, y_axis),
        |r| draw_panels(r, title, panels, cols, y_axis),
    )
}

/// The recorded states of one episode, for [`episode`].
#[derive(Debug, Clone, Default)]
pub struct Trajectory {
    /// Positions `(x, y)` of every swimmer, one vector per step (step 0 = reset).
    pub positions: Vec<Vec<(f32, f32)>>,
    /// Absorbed flags, one vector per step.
    pub absorbed: Vec<Vec<bool>>,
    /// Target `(x, y, r)`.
    pub target: (f32, f32, f32),
    /// Field angle of each step.
    pub theta_m: Vec<f32>,
    /// Walls as segments `((x0, y0), (x1, y1))` (um), for environments with obstacles
    /// (`super::render::walls_of`): the figure-9 picture and the animation draw them.
    pub walls: Vec<((f32, f32), (f32, f32))>,
}

fn draw_episode<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    t: &Trajectory,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let root = root.titled(title, (FONT, 22)).map_err(|e| anyhow!("{e}"))?;
    let (left, right) = root.split_horizontally((58).percent_width());
    let n = t.positions.first().map_or(0, Vec::len);
    let (tx, ty, tr) = (t.target.0 as f64, t.target.1 as f64, t.target.2 as f64);
    let (mut x0, mut x1, mut y0, mut y1) = (tx - tr, tx + tr, ty - tr, ty + tr);
    let wall_ends = t.walls.iter().flat_map(|&(a, b)| [a, b]);
    for (x, y) in t.positions.iter().flatten().copied().chain(wall_ends) {
        x0 = x0.min(x as f64);
        x1 = x1.max(x as f64);
        y0 = y0.min(y as f64);
        y1 = y1.max(y as f64);
    }
    // Square axes so that circles look round.
    let half = ((x1 - x0).max(y1 - y0) / 2.0 + 5.0).max(10.0);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let mut chart = ChartBuilder::on(&left)
        .caption("trajectories (um)", (FONT, 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d((cx - half)..(cx + half), (cy - half)..(cy + half))
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .label_style((FONT, 13))
        .x_desc("x (um)")
        .y_desc("y (um)")
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    // The target: a filled disc drawn as a polygon in data coordinates.
    let disc: Vec<(f64, f64)> = (0..=96)
        .map(|k| {
            let a = k as f64 / 96.0 * std::f64::consts::TAU;
            (tx + tr * a.cos(), ty + tr * a.sin())
        })
        .collect();
    chart
        .draw_series(std::iter::once(Polygon::new(
            disc.clone(),
            RGBColor(173, 216, 230).mix(0.6).filled(),
        )))
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .draw_series(std::iter::once(PathElement::new(
            disc,
            RGBColor(70, 130, 180).stroke_width(2),
        )))
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .draw_series(t.walls.iter().map(|&((ax, ay), (bx, by))| {
            PathElement::new(
                vec![(ax as f64, ay as f64), (bx as f64, by as f64)],
                RGBColor(90, 60, 40).stroke_width(3),
            )
        }))
        .map_err(|e| anyhow!("{e}"))?;
    let last = t.absorbed.last();
    for i in 0..n {
        let colour = COLOURS[i % COLOURS.len()];
        let path: Vec<(f64, f64)> = t
            .positions
            .iter()
            .filter_map(|f| f.get(i))
            .map(|&(x, y)| (x as f64, y as f64))
            .collect();
        chart
            .draw_series(std::iter::once(PathElement::new(
                path.clone(),
                colour.mix(0.8).stroke_width(1),
            )))
            .map_err(|e| anyhow!("{e}"))?;
        if let Some(&start) = path.first() {
            chart
                .draw_series(std::iter::once(Circle::new(start, 3, colour.filled())))
                .map_err(|e| anyhow!("{e}"))?;
        }
        if let Some(&end) = path.last() {
            let absorbed = last.and_then(|a| a.get(i)).copied().unwrap_or(false);
            let marker = if absorbed {
                BLACK.filled()
            } else {
                RED.stroke_width(2)
            };
            chart
                .draw_series(std::iter::once(Cross::new(end, 4, marker)))
                .map_err(|e| anyhow!("{e}"))?;
        }
    }

    let (top, bottom) = right.split_vertically((50).percent_height());
    let steps = t.absorbed.len().saturating_sub(1).max(1) as f64;
    let counts: Vec<(f64, f64)> = t
        .absorbed
        .iter()
        .enumerate()
        .map(|(k, a)| (k as f64, a.iter().filter(|&&b| b).count() as f64))
        .collect();
    let mut c2 = ChartBuilder::on(&top)
        .caption("absorbed swimmers", (FONT, 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(40)
        .build_cartesian_2d(0.0..steps, 0.0..(n as f64 + 0.5))
        .map_err(|e| anyhow!("{e}"))?;
    c2.configure_mesh()
        .label_style((FONT, 13))
        .x_desc("step")
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    c2.draw_series(LineSeries::new(counts, COLOURS[2].stroke_width(2)))
        .map_err(|e| anyhow!("{e}"))?;
    let theta: Vec<(f64, f64)> = t
        .theta_m
        .iter()
        .enumerate()
        .map(|(k, &a)| (k as f64, a as f64))
        .collect();
    let mut c3 = ChartBuilder::on(&bottom)
        .caption("field angle theta_m (rad)", (FONT, 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(40)
        .build_cartesian_2d(0.0..steps, -3.3..3.3)
        .map_err(|e| anyhow!("{e}"))?;
    c3.configure_mesh()
        .label_style((FONT, 13))
        .x_desc("step")
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    c3.draw_series(LineSeries::new(theta, COLOURS[0].stroke_width(1)))
        .map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// The figure-9 picture of one episode: trajectories over the target, absorbed
/// swimmers over time and the field angle, written to `path` (PNG or SVG).
pub fn episode(path: &Path, title: &str, trajectory: &Trajectory) -> Result<()> {
    if trajectory.positions.is_empty() {
        return Err(anyhow!("the episode has no recorded step"));
    }
    draw_file(
        path,
        (1200, 720),
        |r| draw_episode(r, title, trajectory),
        |r| draw_episode(r, title, trajectory),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rolling_mean_by_hand() {
        let p = [(0.0, 1.0), (1.0, 3.0), (2.0, 5.0), (3.0, 7.0)];
        assert_eq!(
            rolling_mean(&p, 2),
            vec![(0.0, 1.0), (1.0, 2.0), (2.0, 4.0), (3.0, 6.0)]
        );
    }

    #[test]
    fn writes_png_and_svg_atomically() {
        let dir = tempfile::tempdir().unwrap();
        let panel = Panel {
            title: "(a) return".into(),
            x_label: "steps".into(),
            y_label: "return".into(),
            series: vec![Series {
                label: "4 swimmers".into(),
                points: vec![(0.0, 0.0), (1e6, 4.0)],
            }],
        };
        for name in ["f.png", "f.svg"] {
            let path = dir.path().join(name);
            figure(&path, "test", &[panel.clone(), panel.clone()], 2).unwrap();
            let bytes = std::fs::read(&path).unwrap();
            assert!(bytes.len() > 1000, "{name} is too small");
        }
        let png = std::fs::read(dir.path().join("f.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let leftovers: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .file_name()
                    .to_string_lossy()
                    .contains("tmp")
            })
            .collect();
        assert!(leftovers.is_empty());
        let t = Trajectory {
            positions: vec![vec![(0.0, 0.0), (6.0, 0.0)], vec![(1.0, 0.0), (7.0, 0.0)]],
            absorbed: vec![vec![false, false], vec![true, false]],
            target: (1.0, 0.0, 0.5),
            theta_m: vec![0.0],
            walls: Vec::new(),
        };
        episode(&dir.path().join("e.png"), "episode", &t).unwrap();
        assert!(episode(&dir.path().join("x.png"), "empty", &Trajectory::default()).is_err());
        assert!(figure(Path::new("/proc/forbidden/f.png"), "t", &[panel], 1).is_err());
    }

    /// `figure` keeps 0 on every y axis; `figure_fitted` spans the data only, so lines
    /// between 140 and 160 fill the panel (read from the SVG's tick labels).
    #[test]
    fn fitted_axes_leave_out_zero() {
        let dir = tempfile::tempdir().unwrap();
        let panel = Panel {
            title: "steps".into(),
            x_label: "iteration".into(),
            y_label: "steps".into(),
            series: vec![Series {
                label: "seed 1".into(),
                points: vec![(0.0, 160.0), (10.0, 140.0)],
            }],
        };
        // The texts of the SVG: titles, tick labels, the legend.
        let labels = |fitted: bool| -> Vec<String> {
            let path = dir.path().join(format!("f{fitted}.svg"));
            let draw = if fitted { figure_fitted } else { figure };
            draw(&path, "t", std::slice::from_ref(&panel), 1).unwrap();
            let svg = std::fs::read_to_string(&path).unwrap();
            svg.split('>')
                .filter_map(|t| t.split('<').next())
                .map(|t| t.trim().to_owned())
                .filter(|t| !t.is_empty())
                .collect()
        };
        let (zero, fitted) = (labels(false), labels(true));
        let has = |l: &[String], t: &str| l.iter().any(|x| x == t);
        // The x ticks are whole numbers ("0", "1", ...): "0.0" is the y axis's 0.
        assert!(has(&zero, "0.0") && has(&zero, "160.0"), "{zero:?}");
        assert!(
            !has(&fitted, "0.0"),
            "the fitted y axis still reaches 0: {fitted:?}"
        );
        let y_ticks: Vec<f64> = fitted
            .iter()
            .filter(|t| t.contains('.'))
            .filter_map(|t| t.parse().ok())
            .collect();
        assert!(y_ticks.len() >= 3, "{fitted:?}");
        assert!(
            y_ticks.iter().all(|&y| (135.0..=165.0).contains(&y)),
            "{y_ticks:?}"
        );
    }
}
