//! Top views of the GRASPA board drawn with plotters: the reachability test's poses and the
//! virtual benchmark's layouts with their planned grasps.
//!
//! The views are the robot's: forward (root -x) is up, the robot's right (root +y) is right.
//! The axes are the root frame's, in metres, at one scale in both directions. The text comes
//! from DejaVu Sans embedded in the crate (`fonts/DejaVuSans.ttf`), so the pictures draw the
//! same on any machine.

use std::io::Cursor;
use std::sync::OnceLock;

use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::GraspaError;
use crate::board::{Board, REGIONS, region_of};
use crate::reaching::PoseScore;
use crate::scene::Scene;

/// The embedded font, registered with plotters as its `sans-serif` family.
static FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");

/// The font family the pictures' text uses.
const FAMILY: &str = "sans-serif";

/// Coordinates further from the root than this (metres) are not drawn.
const FAR: f64 = 100.0;

/// The offset between pose sets, pixels.
const SET_OFFSET_PX: f64 = 9.0;

const BACKGROUND: RGBColor = WHITE;
const GREEN_DOT: RGBColor = RGBColor(0, 160, 0);
const RED_DOT: RGBColor = RGBColor(210, 0, 0);
const REACH_LINE: RGBColor = RGBColor(150, 150, 150);
const REGION_LINE: RGBColor = RGBColor(175, 175, 175);
const BOARD_LINE: RGBColor = RGBColor(60, 60, 60);
const REGION_TEXT: RGBColor = RGBColor(110, 110, 200);
const ARM: RGBColor = RGBColor(150, 95, 0);
const COUNTED: RGBColor = RGBColor(40, 110, 210);
const NOT_COUNTED: RGBColor = RGBColor(235, 150, 60);
const NO_QUALITY: RGBColor = RGBColor(120, 120, 120);

/// What the reachability top view shows.
#[derive(Debug, Clone, Copy)]
pub struct ReachabilityView<'a> {
    /// The board's placement in the root frame.
    pub board: &'a Board,
    /// Per pose set, the IK's scores.
    pub predicted: &'a [Vec<PoseScore>],
    /// Per pose set, the real robot's scores (may be empty).
    pub real: &'a [Vec<PoseScore>],
    /// The arm's frames at q = 0, root frame, metres (a polyline from the root), may be empty.
    pub arm: &'a [Vector3<f64>],
    /// The picture's title.
    pub title: &'a str,
}

/// One planned grasp to draw on a layout view.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspMark {
    /// The object's name (label).
    pub object: String,
    /// The grasp point, root frame, metres.
    pub position: Vector3<f64>,
    /// The approach direction (unit, root frame): drawn as a short arrow ending at the position.
    pub approach: Vector3<f64>,
    /// Its rank among the object's grasps (0 = best), drawn as a small number.
    pub rank: usize,
    /// Its grasp quality if known, in [0, 1] (colour scale), else grey.
    pub quality: Option<f64>,
}

/// What a layout view shows: the board with its regions, each layout object at its position
/// (a filled circle with its name; colour by whether it was counted), the planned grasps.
///
/// An object is drawn as counted when its position is in one of the board's regions: GRASPA
/// counts no object outside them.
#[derive(Debug, Clone, Copy)]
pub struct LayoutView<'a> {
    /// The board's placement in the root frame.
    pub board: &'a Board,
    /// The layout's objects, board frame, millimetres.
    pub layout: &'a Scene,
    /// The planned grasps.
    pub grasps: &'a [GraspMark],
    /// The picture's title.
    pub title: &'a str,
}

/// PNG bytes of the reachability top view (800 x 800).
///
/// Each pose is a dot at its desired position, green where the IK reached it and red where
/// it did not, with a grey line to where the IK reached; a ring around it gives the real
/// robot's outcome. Pose sets are offset by 9 px around a circle so that they do not hide
/// each other. Non-finite positions are left out.
///
/// # Errors
/// [`GraspaError::Invalid`] for a non-finite board placement, or if the picture cannot be
/// drawn or encoded.
pub fn reachability_png(view: &ReachabilityView) -> Result<Vec<u8>, GraspaError> {
    let (w, h) = (800, 800);
    render_png(w, h, |root| draw_reachability(root, view))
}

/// PNG bytes of the layout view (900 x 800).
///
/// The right-hand strip is the colour scale of the grasps' quality. Non-finite positions
/// are left out; a grasp with a non-finite or zero approach is drawn without its arrow.
///
/// # Errors
/// [`GraspaError::Invalid`] for a non-finite board placement, or if the picture cannot be
/// drawn or encoded.
pub fn layout_png(view: &LayoutView) -> Result<Vec<u8>, GraspaError> {
    let (w, h) = (900, 800);
    render_png(w, h, |root| draw_layout(root, view))
}

type Area<'b> = DrawingArea<BitMapBackend<'b>, Shift>;
type DrawResult = Result<(), GraspaError>;

fn draw_err<E: std::fmt::Display>(e: E) -> GraspaError {
    GraspaError::Invalid(format!("cannot draw the picture: {e}"))
}

/// Registers the embedded font with plotters, once.
fn font() -> Result<(), GraspaError> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FAMILY, FontStyle::Normal, FONT)
                .map_err(|_| "the embedded font DejaVuSans.ttf is not a valid font".to_owned())
        })
        .clone()
        .map_err(GraspaError::Invalid)
}

/// Draws into an RGB buffer of `w x h` and encodes it as PNG.
fn render_png(
    w: u32,
    h: u32,
    draw: impl FnOnce(&Area) -> DrawResult,
) -> Result<Vec<u8>, GraspaError> {
    font()?;
    let mut buf = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&BACKGROUND).map_err(draw_err)?;
        draw(&root)?;
        root.present().map_err(draw_err)?;
    }
    let img = image::RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| GraspaError::Invalid("picture buffer of the wrong size".to_owned()))?;
    let mut png = Cursor::new(Vec::new());
    img.write_to(&mut png, image::ImageFormat::Png)
        .map_err(|e| GraspaError::Invalid(format!("cannot encode the picture as PNG: {e}")))?;
    Ok(png.into_inner())
}

/// Whether a root-frame point (metres) can be drawn.
fn usable(p: &Vector3<f64>) -> bool {
    p.iter().all(|v| v.is_finite() && v.abs() <= FAR)
}

/// A root-frame point on the chart's plane: right is root +y, up is root -x.
fn plane(p: &Vector3<f64>) -> (f64, f64) {
    (p.y, -p.x)
}

/// A board point (millimetres) on the chart's plane, if it can be drawn.
fn board_plane(board: &Board, x: f64, y: f64) -> Option<(f64, f64)> {
    let p = board.point_to_root(&Vector3::new(x, y, 0.0));
    usable(&p).then(|| plane(&p))
}

/// The drawing area under the picture's title, once the board is known to be drawable.
fn board_area<'b>(root: &Area<'b>, board: &Board, title: &str) -> Result<Area<'b>, GraspaError> {
    check_board(board)?;
    root.margin(6, 0, 0, 0)
        .titled(title, (FAMILY, 22))
        .map_err(draw_err)
}

fn check_board(board: &Board) -> DrawResult {
    if board.origin.iter().all(|v| v.is_finite()) && board.yaw_deg.is_finite() {
        Ok(())
    } else {
        Err(GraspaError::Invalid(format!(
            "cannot draw a board placed at {:?}, yaw {} deg",
            board.origin.as_slice(),
            board.yaw_deg
        )))
    }
}

/// The board's outline, board frame, millimetres: the union of the regions.
fn board_corners() -> [(f64, f64); 4] {
    let (x0, x1, y0, y1) = REGIONS.iter().fold(
        (f64::MAX, f64::MIN, f64::MAX, f64::MIN),
        |(a, b, c, d), r| (a.min(r[0]), b.max(r[1]), c.min(r[2]), d.max(r[3])),
    );
    [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
}

/// The extent of the drawn points on the chart's plane.
#[derive(Debug, Clone, Copy)]
struct Bounds {
    x: (f64, f64),
    y: (f64, f64),
}

impl Bounds {
    fn new() -> Self {
        Self {
            x: (f64::MAX, f64::MIN),
            y: (f64::MAX, f64::MIN),
        }
    }

    fn add(&mut self, (x, y): (f64, f64)) {
        if x.is_finite() && y.is_finite() {
            self.x = (self.x.0.min(x), self.x.1.max(x));
            self.y = (self.y.0.min(y), self.y.1.max(y));
        }
    }

    /// Ranges for a plotting area of `px` pixels: padded by `pad` metres and widened to one
    /// scale in both directions. Also the scale, pixels per metre.
    fn ranges(&self, px: (u32, u32), pad: f64) -> ((f64, f64), (f64, f64), f64) {
        let (mut x, mut y) = (self.x, self.y);
        if x.0 > x.1 || y.0 > y.1 {
            (x, y) = ((-0.5, 0.5), (-0.5, 0.5));
        }
        let (x, y) = ((x.0 - pad, x.1 + pad), (y.0 - pad, y.1 + pad));
        let (pw, ph) = (f64::from(px.0.max(1)), f64::from(px.1.max(1)));
        let scale = (pw / (x.1 - x.0).max(1e-3)).min(ph / (y.1 - y.0).max(1e-3));
        let widen = |r: (f64, f64), size: f64| {
            let (mid, half) = ((r.0 + r.1) / 2.0, size / scale / 2.0);
            (mid - half, mid + half)
        };
        (widen(x, pw), widen(y, ph), scale)
    }
}

type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A chart of the root frame's plane over `area`, at one scale, holding `bounds`; with its
/// scale, pixels per metre.
fn chart<'a, 'b>(area: &'a Area<'b>, bounds: &Bounds) -> Result<(Chart<'a, 'b>, f64), GraspaError> {
    let builder = |x: (f64, f64), y: (f64, f64)| {
        ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(62)
            .build_cartesian_2d(x.0..x.1, y.0..y.1)
            .map_err(draw_err)
    };
    // A first chart to learn the plotting area's size; building one draws nothing.
    let px = builder((0.0, 1.0), (0.0, 1.0))?
        .plotting_area()
        .dim_in_pixel();
    let (x, y, scale) = bounds.ranges(px, 0.04);
    let mut chart = builder(x, y)?;
    let zero = |v: f64| if v.abs() < 1e-9 { 0.0 } else { v };
    chart
        .configure_mesh()
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215))
        .x_desc("root y (m), the robot's right \u{2192}")
        .y_desc("root x (m), forward \u{2191}")
        .x_label_formatter(&|v| format!("{:.2}", zero(*v)))
        .y_label_formatter(&|v| format!("{:.2}", zero(-*v)))
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 15))
        .draw()
        .map_err(draw_err)?;
    Ok((chart, scale))
}

fn text_style(size: u32, color: RGBColor, pos: Pos) -> TextStyle<'static> {
    TextStyle {
        font: (FAMILY, size).into_font(),
        color: color.to_backend_color(),
        pos,
    }
}

/// The board's outline and its regions with their names.
fn draw_board(chart: &mut Chart, board: &Board) -> DrawResult {
    let outline = |c: &[(f64, f64)]| -> Option<Vec<(f64, f64)>> {
        let mut pts = c
            .iter()
            .map(|&(x, y)| board_plane(board, x, y))
            .collect::<Option<Vec<_>>>()?;
        pts.push(*pts.first()?);
        Some(pts)
    };
    let regions: Vec<Vec<(f64, f64)>> = REGIONS
        .iter()
        .filter_map(|r| outline(&[(r[0], r[2]), (r[1], r[2]), (r[1], r[3]), (r[0], r[3])]))
        .collect();
    chart
        .draw_series(
            regions
                .into_iter()
                .map(|p| PathElement::new(p, REGION_LINE)),
        )
        .map_err(draw_err)?;
    let style = text_style(17, REGION_TEXT, Pos::new(HPos::Center, VPos::Center));
    let labels: Vec<_> = REGIONS
        .iter()
        .enumerate()
        .filter_map(|(i, r)| {
            let at = board_plane(board, (r[0] + r[1]) / 2.0, (r[2] + r[3]) / 2.0)?;
            Some(Text::new(format!("R{}", i + 1), at, style.clone()))
        })
        .collect();
    chart.draw_series(labels).map_err(draw_err)?;
    if let Some(p) = outline(&board_corners()) {
        chart
            .draw_series(std::iter::once(PathElement::new(
                p,
                BOARD_LINE.stroke_width(2),
            )))
            .map_err(draw_err)?
            .label("board, regions R1-R6")
            .legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], BOARD_LINE.stroke_width(2))
            });
    }
    Ok(())
}

/// An arrow from `from` to `to` on the chart's plane, its head `head` metres long.
fn arrow(from: (f64, f64), to: (f64, f64), head: f64) -> Vec<Vec<(f64, f64)>> {
    let (dx, dy) = (to.0 - from.0, to.1 - from.1);
    let len = dx.hypot(dy);
    if len.is_nan() || len <= 1e-9 {
        return Vec::new();
    }
    let (ux, uy) = (dx / len, dy / len);
    let h = head.min(len * 0.6);
    let (c, s) = (0.9, 0.45);
    let wing = |sign: f64| {
        (
            to.0 - h * (c * ux - sign * s * uy),
            to.1 - h * (c * uy + sign * s * ux),
        )
    };
    vec![vec![from, to], vec![wing(1.0), to, wing(-1.0)]]
}

/// The robot's root (a black dot) and its forward direction (an arrow).
fn draw_root(chart: &mut Chart) -> DrawResult {
    let o = (0.0, 0.0);
    let fwd = plane(&Vector3::new(-0.08, 0.0, 0.0));
    chart
        .draw_series(
            arrow(o, fwd, 0.02)
                .into_iter()
                .map(|p| PathElement::new(p, BLACK.stroke_width(2))),
        )
        .map_err(draw_err)?;
    chart
        .draw_series(std::iter::once(Circle::new(o, 6, BLACK.filled())))
        .map_err(draw_err)?
        .label("robot root, forward (root -x)")
        .legend(|(x, y)| Circle::new((x + 9, y), 5, BLACK.filled()));
    Ok(())
}

fn draw_reachability(root: &Area, view: &ReachabilityView) -> DrawResult {
    let board = view.board;
    let area = board_area(root, board, view.title)?;

    let mut bounds = Bounds::new();
    bounds.add((0.0, 0.0));
    for &(x, y) in &board_corners() {
        if let Some(p) = board_plane(board, x, y) {
            bounds.add(p);
        }
    }
    let arm: Vec<(f64, f64)> = std::iter::once((0.0, 0.0))
        .chain(view.arm.iter().filter(|p| usable(p)).map(plane))
        .collect();
    arm.iter().for_each(|&p| bounds.add(p));
    let at = |p: &Vector3<f64>| board_plane(board, p.x, p.y);
    for s in view.predicted.iter().chain(view.real).flatten() {
        at(&s.desired).into_iter().for_each(|p| bounds.add(p));
        s.reached_at
            .as_ref()
            .and_then(at)
            .into_iter()
            .for_each(|p| bounds.add(p));
    }

    let (mut chart, scale) = chart(&area, &bounds)?;
    draw_board(&mut chart, board)?;

    // Per set, its offset around the circle, metres on the chart's plane.
    let n = view.predicted.len().max(view.real.len());
    let offset = |i: usize| -> (f64, f64) {
        if n > 1 {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            let r = SET_OFFSET_PX / scale;
            (r * a.cos(), -r * a.sin())
        } else {
            (0.0, 0.0)
        }
    };
    let shifted = |(x, y): (f64, f64), (dx, dy): (f64, f64)| (x + dx, y + dy);

    draw_root(&mut chart)?;
    if arm.len() > 1 {
        chart
            .draw_series(std::iter::once(PathElement::new(
                arm.clone(),
                ARM.stroke_width(2),
            )))
            .map_err(draw_err)?
            .label("arm at q = 0")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], ARM.stroke_width(2)));
        chart
            .draw_series(arm[1..].iter().map(|&p| Circle::new(p, 3, ARM.filled())))
            .map_err(draw_err)?;
    }

    // Where the IK reached: grey lines under the dots.
    let mut lines = Vec::new();
    let mut dots = (Vec::new(), Vec::new());
    for (i, set) in view.predicted.iter().enumerate() {
        let off = offset(i);
        for s in set {
            let Some(d) = at(&s.desired) else { continue };
            let d = shifted(d, off);
            if let Some(r) = s.reached_at.as_ref().and_then(at) {
                lines.push(vec![d, shifted(r, off)]);
            }
            if s.reached {
                dots.0.push(d)
            } else {
                dots.1.push(d)
            }
        }
    }
    let mut rings = (Vec::new(), Vec::new());
    for (i, set) in view.real.iter().enumerate() {
        let off = offset(i);
        for s in set {
            let Some(d) = at(&s.desired) else { continue };
            let d = shifted(d, off);
            if s.reached {
                rings.0.push(d)
            } else {
                rings.1.push(d)
            }
        }
    }
    if !lines.is_empty() {
        chart
            .draw_series(
                lines
                    .into_iter()
                    .map(|p| PathElement::new(p, REACH_LINE.stroke_width(2))),
            )
            .map_err(draw_err)?
            .label("where the IK reached")
            .legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], REACH_LINE.stroke_width(2))
            });
    }
    for (pts, color, name) in [
        (&rings.0, GREEN_DOT, "robot: reached"),
        (&rings.1, RED_DOT, "robot: missed"),
    ] {
        if pts.is_empty() {
            continue;
        }
        let ring = color.stroke_width(2);
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 8, ring)))
            .map_err(draw_err)?
            .label(name)
            .legend(move |(x, y)| Circle::new((x + 9, y), 7, ring));
    }
    for (pts, color, name) in [
        (&dots.0, GREEN_DOT, "IK: reached"),
        (&dots.1, RED_DOT, "IK: missed"),
    ] {
        if pts.is_empty() {
            continue;
        }
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 5, color.filled())))
            .map_err(draw_err)?
            .label(name)
            .legend(move |(x, y)| Circle::new((x + 9, y), 5, color.filled()));
    }
    legend(&mut chart)
}

fn legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>) -> DrawResult {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .margin(8)
        .legend_area_size(26)
        .label_font((FAMILY, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(150, 150, 150))
        .draw()
        .map_err(draw_err)
}

/// The colour of a grasp quality in [0, 1] (clamped): a viridis-like scale.
fn quality_color(q: f64) -> RGBColor {
    const STOPS: [(f64, [f64; 3]); 5] = [
        (0.0, [68.0, 1.0, 84.0]),
        (0.25, [59.0, 82.0, 139.0]),
        (0.5, [33.0, 145.0, 140.0]),
        (0.75, [94.0, 201.0, 98.0]),
        (1.0, [253.0, 231.0, 37.0]),
    ];
    let q = if q.is_finite() {
        q.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let k = STOPS
        .iter()
        .position(|s| s.0 >= q)
        .unwrap_or(STOPS.len() - 1)
        .max(1);
    let ((q0, c0), (q1, c1)) = (STOPS[k - 1], STOPS[k]);
    let t = ((q - q0) / (q1 - q0)).clamp(0.0, 1.0);
    let mix = |j: usize| (c0[j] + (c1[j] - c0[j]) * t).round().clamp(0.0, 255.0) as u8;
    RGBColor(mix(0), mix(1), mix(2))
}

fn grasp_color(g: &GraspMark) -> RGBColor {
    match g.quality {
        Some(q) if q.is_finite() => quality_color(q),
        _ => NO_QUALITY,
    }
}

/// The quality scale: a vertical bar from 0 (bottom) to 1 (top), and the grey of unknown.
fn draw_scale(area: &Area) -> DrawResult {
    let h = i32::try_from(area.dim_in_pixel().1).unwrap_or(i32::MAX);
    let (x0, x1) = (14, 34);
    let (top, bottom) = (90, (h - 160).max(120));
    let centre_left = Pos::new(HPos::Left, VPos::Center);
    area.draw(&Text::new(
        "quality",
        (x0 - 4, top - 26),
        text_style(15, BLACK, Pos::new(HPos::Left, VPos::Center)),
    ))
    .map_err(draw_err)?;
    for y in top..bottom {
        let q = f64::from(bottom - 1 - y) / f64::from((bottom - top - 1).max(1));
        area.draw(&Rectangle::new(
            [(x0, y), (x1, y + 1)],
            quality_color(q).filled(),
        ))
        .map_err(draw_err)?;
    }
    area.draw(&Rectangle::new([(x0, top), (x1, bottom)], BLACK))
        .map_err(draw_err)?;
    for k in 0..=4 {
        let q = f64::from(k) / 4.0;
        let y = bottom - 1 - (q * f64::from(bottom - top - 1)).round() as i32;
        area.draw(&PathElement::new(vec![(x1, y), (x1 + 5, y)], BLACK))
            .map_err(draw_err)?;
        area.draw(&Text::new(
            format!("{q:.2}"),
            (x1 + 8, y),
            text_style(13, BLACK, centre_left),
        ))
        .map_err(draw_err)?;
    }
    let y = bottom + 30;
    area.draw(&Rectangle::new(
        [(x0, y), (x1, y + 14)],
        NO_QUALITY.filled(),
    ))
    .map_err(draw_err)?;
    area.draw(&Text::new(
        "unknown",
        (x1 + 8, y + 7),
        text_style(13, BLACK, centre_left),
    ))
    .map_err(draw_err)?;
    Ok(())
}

/// A grasp as drawn: its point, the tail of its arrow (if any), its colour, its rank.
type Drawn = ((f64, f64), Option<(f64, f64)>, RGBColor, usize);

fn draw_layout(root: &Area, view: &LayoutView) -> DrawResult {
    let board = view.board;
    let area = board_area(root, board, view.title)?;
    let (w, _) = area.dim_in_pixel();
    let (left, right) = area.split_horizontally(w.saturating_sub(100));
    draw_scale(&right)?;

    const APPROACH: f64 = 0.06;
    let objects: Vec<(&str, (f64, f64), bool)> = view
        .layout
        .objects
        .iter()
        .filter_map(|o| {
            let p = board.point_to_root(&o.position);
            let counted = region_of(o.position.x, o.position.y).is_some();
            usable(&p).then(|| (o.name.as_str(), plane(&p), counted))
        })
        .collect();
    let grasps: Vec<Drawn> = view
        .grasps
        .iter()
        .filter(|g| usable(&g.position))
        .map(|g| {
            let n = g.approach.norm();
            let tail = (n.is_finite() && n > 1e-9)
                .then(|| g.position - g.approach / n * APPROACH)
                .filter(usable)
                .map(|t| plane(&t))
                .filter(|t| {
                    let p = plane(&g.position);
                    (t.0 - p.0).hypot(t.1 - p.1) > 1e-3
                });
            (plane(&g.position), tail, grasp_color(g), g.rank)
        })
        .collect();

    let mut bounds = Bounds::new();
    bounds.add((0.0, 0.0));
    for &(x, y) in &board_corners() {
        if let Some(p) = board_plane(board, x, y) {
            bounds.add(p);
        }
    }
    objects.iter().for_each(|o| bounds.add(o.1));
    for g in &grasps {
        bounds.add(g.0);
        g.1.into_iter().for_each(|t| bounds.add(t));
    }

    let (mut chart, _) = chart(&left, &bounds)?;
    draw_board(&mut chart, board)?;
    draw_root(&mut chart)?;

    for (counted, color, name) in [
        (true, COUNTED, "object in a region (counted)"),
        (
            false,
            NOT_COUNTED,
            "object outside the regions (not counted)",
        ),
    ] {
        let pts: Vec<_> = objects.iter().filter(|o| o.2 == counted).collect();
        if pts.is_empty() {
            continue;
        }
        chart
            .draw_series(
                pts.iter()
                    .map(|o| Circle::new(o.1, 10, color.mix(0.75).filled())),
            )
            .map_err(draw_err)?
            .label(name)
            .legend(move |(x, y)| Circle::new((x + 9, y), 7, color.mix(0.75).filled()));
    }
    if !grasps.is_empty() {
        let arrows: Vec<_> = grasps
            .iter()
            .filter_map(|g| g.1.map(|t| (t, g.0, g.2)))
            .flat_map(|(t, p, c)| arrow(t, p, 0.015).into_iter().map(move |a| (a, c)))
            .collect();
        chart
            .draw_series(
                arrows
                    .into_iter()
                    .map(|(a, c)| PathElement::new(a, c.stroke_width(2))),
            )
            .map_err(draw_err)?;
        chart
            .draw_series(
                grasps.iter().map(|g| {
                    EmptyElement::at(g.0) + Rectangle::new([(-4, -4), (4, 4)], g.2.filled())
                }),
            )
            .map_err(draw_err)?
            .label("grasp: approach arrow, rank")
            .legend(|(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (14, 0)], NO_QUALITY.stroke_width(2))
                    + Rectangle::new([(12, -4), (20, 4)], NO_QUALITY.filled())
            });
        let rank_style = text_style(12, BLACK, Pos::new(HPos::Left, VPos::Bottom));
        chart
            .draw_series(grasps.iter().map(|g| {
                EmptyElement::at(g.0) + Text::new(g.3.to_string(), (5, -4), rank_style.clone())
            }))
            .map_err(draw_err)?;
    }
    // The names last, over the grasps.
    let name_style = text_style(14, BLACK, Pos::new(HPos::Center, VPos::Top));
    chart
        .draw_series(objects.iter().map(|o| {
            EmptyElement::at(o.1) + Text::new(o.0.to_owned(), (0, 12), name_style.clone())
        }))
        .map_err(draw_err)?;

    legend(&mut chart)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    use crate::board::DEFAULT_BOARD;
    use crate::scene::SceneObject;

    fn pose(name: &str, x: f64, y: f64, reached: bool) -> PoseScore {
        PoseScore {
            name: name.to_owned(),
            region: region_of(x, y),
            desired: Vector3::new(x, y, 150.0),
            reached_at: Some(Vector3::new(x + 20.0, y - 15.0, 150.0)),
            pos_err: 0.025,
            ori_err: 0.1,
            reached,
            reached_by_script: reached,
        }
    }

    fn decode(png: &[u8]) -> image::RgbImage {
        image::load_from_memory(png).expect("a PNG").to_rgb8()
    }

    fn count(img: &image::RgbImage, c: RGBColor) -> usize {
        img.pixels().filter(|p| p.0 == [c.0, c.1, c.2]).count()
    }

    fn scene(objects: Vec<SceneObject>) -> Scene {
        Scene {
            path: "layout.xml".into(),
            name: Some("Layout_0".to_owned()),
            objects,
            skipped: Vec::new(),
        }
    }

    fn object(name: &str, x: f64, y: f64) -> SceneObject {
        SceneObject {
            name: name.to_owned(),
            rotation: Matrix3::identity(),
            position: Vector3::new(x, y, 30.0),
        }
    }

    #[test]
    fn reachability_draws_reached_and_missed() {
        let board = Board::new(DEFAULT_BOARD);
        let predicted = vec![
            vec![pose("a", 0.0, 0.0, true), pose("b", -181.33, 0.0, false)],
            vec![
                pose("a", -362.66, 140.0, true),
                pose("b", -544.0, 280.0, false),
            ],
        ];
        let real = vec![vec![pose("a", 0.0, 0.0, false)]];
        let arm = [Vector3::new(0.0, 0.1, -0.1), Vector3::new(-0.05, 0.2, -0.3)];
        let view = ReachabilityView {
            board: &board,
            predicted: &predicted,
            real: &real,
            arm: &arm,
            title: "Reachability, set 1",
        };
        let img = decode(&reachability_png(&view).unwrap());
        assert_eq!(img.dimensions(), (800, 800));
        let empty = ReachabilityView {
            predicted: &[],
            real: &[],
            arm: &[],
            ..view
        };
        let img0 = decode(&reachability_png(&empty).unwrap());
        assert_eq!(img0.dimensions(), (800, 800));
        assert!(count(&img, GREEN_DOT) > 50);
        assert!(count(&img, RED_DOT) > 50);
        assert_eq!(count(&img0, GREEN_DOT), 0);
        assert_eq!(count(&img0, RED_DOT), 0);
        // The board is drawn in both.
        assert!(count(&img0, BOARD_LINE) > 200);
    }

    #[test]
    fn layout_draws_grasps_in_their_colour() {
        let board = Board::new(DEFAULT_BOARD);
        let layout = scene(vec![
            object("mustard", -100.0, 50.0),
            object("far", 900.0, 50.0),
        ]);
        let grasp = |q: Option<f64>, rank| GraspMark {
            object: "mustard".to_owned(),
            position: board.point_to_root(&Vector3::new(-100.0, 50.0, 80.0)),
            approach: Vector3::new(-0.6, 0.0, -0.8),
            rank,
            quality: q,
        };
        let grasps = [grasp(None, 0), grasp(None, 1)];
        let view = LayoutView {
            board: &board,
            layout: &layout,
            grasps: &grasps,
            title: "Layout 0",
        };
        let img = decode(&layout_png(&view).unwrap());
        assert_eq!(img.dimensions(), (900, 800));
        let without = decode(
            &layout_png(&LayoutView {
                grasps: &[],
                ..view
            })
            .unwrap(),
        );
        assert!(count(&img, NO_QUALITY) > count(&without, NO_QUALITY) + 40);
        let best = [grasp(Some(1.0), 0)];
        let img = decode(
            &layout_png(&LayoutView {
                grasps: &best,
                ..view
            })
            .unwrap(),
        );
        let top = quality_color(1.0);
        assert!(count(&img, top) > count(&without, top) + 40);
    }

    #[test]
    fn empty_inputs_still_give_pictures() {
        let board = Board::new(DEFAULT_BOARD);
        let view = ReachabilityView {
            board: &board,
            predicted: &[vec![]],
            real: &[],
            arm: &[],
            title: "",
        };
        assert_eq!(
            decode(&reachability_png(&view).unwrap()).dimensions(),
            (800, 800)
        );
        let layout = scene(Vec::new());
        let view = LayoutView {
            board: &board,
            layout: &layout,
            grasps: &[],
            title: "",
        };
        assert_eq!(decode(&layout_png(&view).unwrap()).dimensions(), (900, 800));
    }

    #[test]
    fn non_finite_positions_are_skipped() {
        let board = Board::new(DEFAULT_BOARD);
        let mut bad = pose("nan", f64::NAN, 0.0, true);
        bad.reached_at = Some(Vector3::new(f64::INFINITY, 0.0, 0.0));
        let mut half = pose("half", 0.0, 0.0, false);
        half.reached_at = Some(Vector3::new(f64::NAN, 1e300, 0.0));
        let huge = pose("huge", 1e300, -1e300, true);
        let predicted = vec![vec![bad, half, huge]];
        let arm = [
            Vector3::new(f64::NAN, 0.0, 0.0),
            Vector3::new(0.0, 0.1, 0.0),
        ];
        let view = ReachabilityView {
            board: &board,
            predicted: &predicted,
            real: &predicted,
            arm: &arm,
            title: "non-finite",
        };
        let img = decode(&reachability_png(&view).unwrap());
        assert_eq!(img.dimensions(), (800, 800));
        assert!(count(&img, RED_DOT) > 0);

        let layout = scene(vec![
            object("nan", f64::NAN, 0.0),
            object("ok", -100.0, 50.0),
        ]);
        let grasps = [
            GraspMark {
                object: "nan".to_owned(),
                position: Vector3::new(f64::NAN, 0.0, 0.0),
                approach: Vector3::z(),
                rank: 0,
                quality: Some(f64::NAN),
            },
            GraspMark {
                object: "ok".to_owned(),
                position: Vector3::new(-0.2, 0.1, 0.0),
                approach: Vector3::new(f64::NAN, 0.0, 0.0),
                rank: 3,
                quality: Some(7.0),
            },
            GraspMark {
                object: "ok".to_owned(),
                position: Vector3::new(-0.2, 0.1, 0.0),
                approach: Vector3::zeros(),
                rank: 4,
                quality: Some(-1.0),
            },
        ];
        let view = LayoutView {
            board: &board,
            layout: &layout,
            grasps: &grasps,
            title: "non-finite",
        };
        assert_eq!(decode(&layout_png(&view).unwrap()).dimensions(), (900, 800));

        let nan_board = Board::new([f64::NAN, 0.0, 0.0, 90.0]);
        let view = LayoutView {
            board: &nan_board,
            ..view
        };
        assert!(matches!(layout_png(&view), Err(GraspaError::Invalid(_))));
    }

    #[test]
    fn quality_scale_ends() {
        assert_eq!(quality_color(0.0), RGBColor(68, 1, 84));
        assert_eq!(quality_color(1.0), RGBColor(253, 231, 37));
        assert_eq!(quality_color(2.0), quality_color(1.0));
        assert_eq!(quality_color(f64::NAN), quality_color(0.0));
    }
}
