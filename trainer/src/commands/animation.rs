//! Animated episodes: a GIF of one recorded [`Trajectory`], the trails growing step
//! by step over the target, each swimmer's current position (black once absorbed),
//! the field angle `theta_m` as an arrow from the free swimmers' mean, and the step
//! and absorbed count.
//!
//! Why a GIF written by hand (the `gif` crate) rather than plotters' GIF backend:
//! file size. Each frame is drawn by plotters into an RGB buffer, mapped onto a fixed
//! 16-colour palette, and only the rectangle that changed since the previous frame is
//! stored, with unchanged pixels transparent; long episodes are shown every k-th step
//! ([`AnimationOptions::max_frames`]). A 25-swimmer, 300-step episode takes about
//! 200 KB at 480 x 480 pixels.
//!
//! Obstacles: [`Trajectory::walls`] (segments in um) are drawn when present, for
//! environments that will have them; none of today's presets does.

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::Path;

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;

use super::plots::{register_font, Trajectory, COLOURS, FONT};
use crate::rundir::atomic::write_atomic;

/// How an episode is animated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AnimationOptions {
    /// Width and height of the square canvas (pixels).
    pub size: u32,
    /// At most this many frames: every k-th step is shown, the last always.
    pub max_frames: usize,
    /// Delay between frames (hundredths of a second).
    pub delay_cs: u16,
}

impl Default for AnimationOptions {
    fn default() -> Self {
        AnimationOptions {
            size: 480,
            max_frames: 100,
            delay_cs: 8,
        }
    }
}

/// The GIF's palette: the plots' 8 series colours, then the frame's own.
fn palette() -> Vec<[u8; 3]> {
    let mut p: Vec<[u8; 3]> = vec![
        [255, 255, 255], // background
        [0, 0, 0],       // text, absorbed swimmers, arrow
        [225, 225, 225], // mesh
        [140, 140, 140], // axis labels
        [199, 229, 237], // target fill
        [70, 130, 180],  // target edge
        [90, 60, 40],    // walls
    ];
    p.extend(COLOURS.iter().map(|c| [c.0, c.1, c.2]));
    p.push([255, 0, 255]); // the transparent index: never drawn
    p
}

/// Index of the palette colour nearest to `rgb` (squared RGB distance).
fn nearest(palette: &[[u8; 3]], rgb: [u8; 3]) -> u8 {
    let d = |c: &[u8; 3]| -> i32 {
        (0..3)
            .map(|k| {
                let e = c[k] as i32 - rgb[k] as i32;
                e * e
            })
            .sum()
    };
    // The last entry is the transparent index, never a drawn colour.
    let drawable = &palette[..palette.len() - 1];
    drawable
        .iter()
        .enumerate()
        .min_by_key(|(_, c)| d(c))
        .map_or(0, |(i, _)| i as u8)
}

/// The states shown: every k-th, the last always.
fn frame_steps(states: usize, max_frames: usize) -> Vec<usize> {
    if states == 0 {
        return Vec::new();
    }
    let stride = states.div_ceil(max_frames.max(2) - 1).max(1);
    let mut steps: Vec<usize> = (0..states).step_by(stride).collect();
    if steps.last() != Some(&(states - 1)) {
        steps.push(states - 1);
    }
    steps
}

/// The square data window that holds every position and the target.
fn window(t: &Trajectory) -> (f64, f64, f64) {
    let (tx, ty, tr) = (t.target.0 as f64, t.target.1 as f64, t.target.2 as f64);
    let (mut x0, mut x1, mut y0, mut y1) = (tx - tr, tx + tr, ty - tr, ty + tr);
    let points = t
        .positions
        .iter()
        .flatten()
        .map(|&(x, y)| (x as f64, y as f64));
    let walls = t
        .walls
        .iter()
        .flat_map(|&(a, b)| [a, b])
        .map(|(x, y)| (x as f64, y as f64));
    for (x, y) in points
        .chain(walls)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
    {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    let half = ((x1 - x0).max(y1 - y0) / 2.0 + 6.0).max(10.0);
    ((x0 + x1) / 2.0, (y0 + y1) / 2.0, half)
}

/// Draws state `k` of the episode into `root`.
fn draw_frame<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    t: &Trajectory,
    title: &str,
    k: usize,
    (cx, cy, half): (f64, f64, f64),
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e}");
    root.fill(&WHITE).map_err(e)?;
    let n = t.positions.first().map_or(0, Vec::len);
    let absorbed = t.absorbed.get(k).map(|a| a.iter().filter(|&&b| b).count());
    let steps = t.positions.len().saturating_sub(1);
    let caption = format!(
        "step {k} of {steps}, {} of {n} swimmers absorbed (arrow: theta_m)",
        absorbed.unwrap_or(0)
    );
    let (head, body) = root.split_vertically(44);
    head.draw_text(title, &(FONT, 14).into_font().color(&BLACK), (10, 6))
        .map_err(e)?;
    head.draw_text(&caption, &(FONT, 14).into_font().color(&BLACK), (10, 24))
        .map_err(e)?;
    let mut chart = ChartBuilder::on(&body)
        .margin(8)
        .x_label_area_size(26)
        .y_label_area_size(34)
        .build_cartesian_2d((cx - half)..(cx + half), (cy - half)..(cy + half))
        .map_err(e)?;
    chart
        .configure_mesh()
        .label_style((FONT, 11).into_font().color(&RGBColor(140, 140, 140)))
        .bold_line_style(RGBColor(225, 225, 225))
        .light_line_style(WHITE)
        .draw()
        .map_err(e)?;
    let (tx, ty, tr) = (t.target.0 as f64, t.target.1 as f64, t.target.2 as f64);
    let disc: Vec<(f64, f64)> = (0..=64)
        .map(|j| {
            let a = j as f64 / 64.0 * std::f64::consts::TAU;
            (tx + tr * a.cos(), ty + tr * a.sin())
        })
        .collect();
    chart
        .draw_series(std::iter::once(Polygon::new(
            disc.clone(),
            RGBColor(199, 229, 237).filled(),
        )))
        .map_err(e)?;
    chart
        .draw_series(std::iter::once(PathElement::new(
            disc,
            RGBColor(70, 130, 180).stroke_width(2),
        )))
        .map_err(e)?;
    for &((x0, y0), (x1, y1)) in &t.walls {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(x0 as f64, y0 as f64), (x1 as f64, y1 as f64)],
                RGBColor(90, 60, 40).stroke_width(3),
            )))
            .map_err(e)?;
    }
    let now = t.positions.get(k).map_or(&[][..], Vec::as_slice);
    let flags = t.absorbed.get(k).map_or(&[][..], Vec::as_slice);
    for i in 0..n {
        let colour = COLOURS[i % COLOURS.len()];
        let trail: Vec<(f64, f64)> = t.positions[..=k.min(steps)]
            .iter()
            .filter_map(|f| f.get(i))
            .map(|&(x, y)| (x as f64, y as f64))
            .collect();
        chart
            .draw_series(std::iter::once(PathElement::new(
                trail,
                colour.stroke_width(1),
            )))
            .map_err(e)?;
    }
    for (i, &(x, y)) in now.iter().enumerate() {
        let style = if flags.get(i).copied().unwrap_or(false) {
            BLACK.filled()
        } else {
            COLOURS[i % COLOURS.len()].filled()
        };
        chart
            .draw_series(std::iter::once(Circle::new((x as f64, y as f64), 3, style)))
            .map_err(e)?;
    }
    // theta_m of the step about to be taken (the last one's on the final frame), from
    // the free swimmers' mean (all swimmers' once none is free).
    if let Some(&theta) = t.theta_m.get(k).or(t.theta_m.last()) {
        let free: Vec<&(f32, f32)> = now
            .iter()
            .zip(flags)
            .filter(|(_, &a)| !a)
            .map(|(p, _)| p)
            .collect();
        let pts: Vec<&(f32, f32)> = if free.is_empty() {
            now.iter().collect()
        } else {
            free
        };
        if !pts.is_empty() {
            let m = pts.len() as f64;
            let mx = pts.iter().map(|p| p.0 as f64).sum::<f64>() / m;
            let my = pts.iter().map(|p| p.1 as f64).sum::<f64>() / m;
            let len = 0.18 * half;
            let (c, s) = ((theta as f64).cos(), (theta as f64).sin());
            let tip = (mx + len * c, my + len * s);
            let head = |turn: f64| {
                let a = theta as f64 + std::f64::consts::PI + turn;
                (tip.0 + 0.35 * len * a.cos(), tip.1 + 0.35 * len * a.sin())
            };
            chart
                .draw_series([
                    PathElement::new(vec![(mx, my), tip], BLACK.stroke_width(2)),
                    PathElement::new(vec![head(0.45), tip, head(-0.45)], BLACK.stroke_width(2)),
                ])
                .map_err(e)?;
        }
    }
    Ok(())
}

/// The GIF of `t`, as bytes.
pub fn encode(t: &Trajectory, title: &str, opts: AnimationOptions) -> Result<Vec<u8>> {
    if t.positions.is_empty() {
        return Err(anyhow!("the episode has no recorded step"));
    }
    if !(64..=2048).contains(&opts.size) {
        return Err(anyhow!(
            "the canvas must be 64 to 2048 pixels wide, got {}",
            opts.size
        ));
    }
    register_font();
    let size = opts.size;
    let pixels = (size * size) as usize;
    let palette = palette();
    let transparent = (palette.len() - 1) as u8;
    let flat: Vec<u8> = palette.iter().flatten().copied().collect();
    let mut out = Vec::new();
    {
        let side = u16::try_from(size).context("canvas size")?;
        let mut enc = gif::Encoder::new(&mut out, side, side, &flat).context("GIF encoder")?;
        enc.set_repeat(gif::Repeat::Infinite)
            .context("GIF encoder")?;
        let view = window(t);
        let mut rgb = vec![0u8; pixels * 3];
        let mut prev: Option<Vec<u8>> = None;
        let mut cache: HashMap<[u8; 3], u8> = HashMap::new();
        let shown = frame_steps(t.positions.len(), opts.max_frames);
        for (f, &k) in shown.iter().enumerate() {
            {
                let root = BitMapBackend::with_buffer(&mut rgb, (size, size)).into_drawing_area();
                draw_frame(&root, t, title, k, view)?;
                root.present().map_err(|e| anyhow!("{e}"))?;
            }
            let idx: Vec<u8> = rgb
                .chunks_exact(3)
                .map(|p| {
                    let c = [p[0], p[1], p[2]];
                    *cache.entry(c).or_insert_with(|| nearest(&palette, c))
                })
                .collect();
            let last = f + 1 == shown.len();
            let delay = if last { 250 } else { opts.delay_cs };
            let frame = match &prev {
                None => gif::Frame {
                    width: side,
                    height: side,
                    buffer: Cow::Borrowed(&idx),
                    delay,
                    ..gif::Frame::default()
                },
                Some(p) => delta_frame(p, &idx, size as usize, transparent, delay),
            };
            enc.write_frame(&frame).context("GIF frame")?;
            prev = Some(idx);
        }
    }
    Ok(out)
}

/// The rectangle of `next` that differs from `prev`, unchanged pixels transparent
/// (a 1 x 1 transparent frame when nothing changed).
fn delta_frame<'a>(
    prev: &[u8],
    next: &[u8],
    size: usize,
    transparent: u8,
    delay: u16,
) -> gif::Frame<'a> {
    let (mut x0, mut x1, mut y0, mut y1) = (size, 0, size, 0);
    for (i, (a, b)) in prev.iter().zip(next).enumerate() {
        if a != b {
            let (x, y) = (i % size, i / size);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0, 0, 0, 0);
    }
    let mut buf = Vec::with_capacity((x1 - x0 + 1) * (y1 - y0 + 1));
    for y in y0..=y1 {
        for x in x0..=x1 {
            let i = y * size + x;
            buf.push(if prev[i] == next[i] {
                transparent
            } else {
                next[i]
            });
        }
    }
    gif::Frame {
        left: x0 as u16,
        top: y0 as u16,
        width: (x1 - x0 + 1) as u16,
        height: (y1 - y0 + 1) as u16,
        buffer: Cow::Owned(buf),
        transparent: Some(transparent),
        dispose: gif::DisposalMethod::Keep,
        delay,
        ..gif::Frame::default()
    }
}

/// Writes the animation of `t` to `path` atomically.
pub fn write(path: &Path, t: &Trajectory, title: &str, opts: AnimationOptions) -> Result<()> {
    let bytes = encode(t, title, opts)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    write_atomic(path, &bytes)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walk(steps: usize) -> Trajectory {
        let positions: Vec<Vec<(f32, f32)>> = (0..=steps)
            .map(|k| vec![(k as f32, 0.0), (k as f32, 6.0)])
            .collect();
        let absorbed = (0..=steps).map(|k| vec![k >= steps, false]).collect();
        Trajectory {
            positions,
            absorbed,
            target: (steps as f32, 0.0, 2.0),
            theta_m: vec![0.0; steps],
            walls: vec![((0.0, -5.0), (10.0, -5.0))],
        }
    }

    #[test]
    fn frames_skip_evenly_and_keep_the_last() {
        assert_eq!(frame_steps(5, 100), vec![0, 1, 2, 3, 4]);
        let f = frame_steps(501, 100);
        assert!(f.len() <= 100, "{}", f.len());
        assert_eq!((f[0], *f.last().unwrap()), (0, 500));
        assert!(frame_steps(0, 10).is_empty());
    }

    #[test]
    fn writes_a_small_animated_gif() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("e.gif");
        let opts = AnimationOptions {
            size: 160,
            max_frames: 12,
            delay_cs: 5,
        };
        write(&path, &walk(30), "walk", opts).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..6], b"GIF89a");
        let mut decoder = gif::DecodeOptions::new()
            .read_info(std::io::Cursor::new(&bytes))
            .unwrap();
        let mut frames = 0;
        while decoder.read_next_frame().unwrap().is_some() {
            frames += 1;
        }
        assert_eq!(frames, frame_steps(31, 12).len());
        assert!(encode(&Trajectory::default(), "empty", opts).is_err());
        let tiny = AnimationOptions { size: 8, ..opts };
        assert!(encode(&walk(3), "tiny", tiny).is_err());
    }

    #[test]
    fn palette_mapping_is_exact_for_palette_colours() {
        let p = palette();
        for (i, c) in p[..p.len() - 1].iter().enumerate() {
            assert_eq!(nearest(&p, *c) as usize, i);
        }
    }
}
