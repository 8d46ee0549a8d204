//! Colour PNG renders of grids with robots, trajectories, frontiers and goals, and
//! labelled line plots (PNG and SVG).

use std::path::Path;

pub mod font;

use crate::{Cell, CellState, GridGeometry, MapError, OccupancyGrid, WorldPoint};

pub type Rgb = [u8; 3];

pub const UNKNOWN: Rgb = [128, 128, 128];
pub const FREE: Rgb = [255, 255, 255];
pub const OCCUPIED: Rgb = [0, 0, 0];
pub const FRONTIER: Rgb = [0, 170, 255];

/// A distinct colour per robot.
pub fn robot_colour(robot: usize) -> Rgb {
    const PALETTE: [Rgb; 8] = [
        [230, 25, 75],
        [60, 180, 75],
        [0, 130, 200],
        [245, 130, 48],
        [145, 30, 180],
        [70, 240, 240],
        [240, 50, 230],
        [128, 128, 0],
    ];
    PALETTE[robot % PALETTE.len()]
}

/// An RGB raster, row 0 at the top (image convention).
#[derive(Debug, Clone)]
pub struct Canvas {
    width: u32,
    height: u32,
    pixels: Vec<Rgb>,
    /// Grid placement when the canvas shows a map (for world-frame drawing).
    geometry: Option<GridGeometry>,
    scale: u32,
}

impl Canvas {
    pub fn new(width: u32, height: u32, background: Rgb) -> Self {
        Self {
            width,
            height,
            pixels: vec![background; width as usize * height as usize],
            geometry: None,
            scale: 1,
        }
    }

    /// A map render, `scale` pixels per cell.
    pub fn from_grid(grid: &OccupancyGrid, scale: u32) -> Self {
        let scale = scale.max(1);
        let g = *grid.geometry();
        let mut canvas = Canvas::new(g.width * scale, g.height * scale, UNKNOWN);
        canvas.geometry = Some(g);
        canvas.scale = scale;
        for y in 0..g.height as i32 {
            for x in 0..g.width as i32 {
                let colour = match grid.get(Cell::new(x, y)) {
                    CellState::Unknown => continue,
                    CellState::Free => FREE,
                    CellState::Occupied => OCCUPIED,
                };
                canvas.fill_cell(Cell::new(x, y), colour);
            }
        }
        canvas
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn pixel(&self, x: u32, y: u32) -> Option<Rgb> {
        (x < self.width && y < self.height).then(|| self.pixels[(y * self.width + x) as usize])
    }

    pub fn put(&mut self, x: i64, y: i64, colour: Rgb) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            self.pixels[(y as u32 * self.width + x as u32) as usize] = colour;
        }
    }

    /// Fills one grid cell (map canvases).
    pub fn fill_cell(&mut self, cell: Cell, colour: Rgb) {
        let Some(g) = self.geometry else { return };
        if !g.contains(cell) {
            return;
        }
        let s = self.scale as i64;
        let top = (g.height as i64 - 1 - cell.y as i64) * s;
        for dy in 0..s {
            for dx in 0..s {
                self.put(cell.x as i64 * s + dx, top + dy, colour);
            }
        }
    }

    pub fn fill_cells(&mut self, cells: &[Cell], colour: Rgb) {
        for &c in cells {
            self.fill_cell(c, colour);
        }
    }

    fn to_pixel(&self, p: WorldPoint) -> Option<(f64, f64)> {
        let g = self.geometry?;
        let (gx, gy) = g.grid_coords_of(p);
        let s = self.scale as f64;
        Some((gx * s, (g.height as f64 - gy) * s))
    }

    /// A world-frame polyline (map canvases).
    pub fn polyline(&mut self, points: &[WorldPoint], colour: Rgb) {
        let pix: Vec<(f64, f64)> = points.iter().filter_map(|&p| self.to_pixel(p)).collect();
        self.pixel_polyline(&pix, colour);
    }

    /// A polyline in pixel coordinates.
    pub fn pixel_polyline(&mut self, points: &[(f64, f64)], colour: Rgb) {
        for pair in points.windows(2) {
            let (x0, y0) = pair[0];
            let (x1, y1) = pair[1];
            let steps = (x1 - x0).abs().max((y1 - y0).abs()).ceil().max(1.0) as usize;
            for k in 0..=steps {
                let t = k as f64 / steps as f64;
                self.put(
                    (x0 + t * (x1 - x0)).floor() as i64,
                    (y0 + t * (y1 - y0)).floor() as i64,
                    colour,
                );
            }
        }
    }

    /// `text` in the built-in 5 x 7 font ([`font`]), `scale` pixels per
    /// font pixel, its top edge at `top` and placed on `x` by `anchor`.
    pub fn text(&mut self, x: i64, top: i64, text: &str, anchor: Anchor, scale: u32, colour: Rgb) {
        let scale = scale.max(1);
        let width = i64::from(font::text_width(text, scale));
        let left = match anchor {
            Anchor::Start => x,
            Anchor::Middle => x - width / 2,
            Anchor::End => x - width,
        };
        self.glyphs(text, scale, colour, |along, across| {
            (left + along, top + across)
        });
    }

    /// `text` reading upwards (turned a quarter turn anticlockwise), its
    /// glyphs' tops towards `left` and centred on `y_centre`.
    pub fn text_up(&mut self, left: i64, y_centre: i64, text: &str, scale: u32, colour: Rgb) {
        let scale = scale.max(1);
        let start = y_centre + i64::from(font::text_width(text, scale)) / 2;
        self.glyphs(text, scale, colour, |along, across| {
            (left + across, start - along)
        });
    }

    /// Draws the set font pixels of `text`; `place` maps a pixel's offset
    /// along the line and across it (down the glyph) to the canvas.
    fn glyphs(
        &mut self,
        text: &str,
        scale: u32,
        colour: Rgb,
        place: impl Fn(i64, i64) -> (i64, i64),
    ) {
        let s = i64::from(scale);
        for (i, c) in text.chars().enumerate() {
            let origin = i as i64 * i64::from(font::ADVANCE) * s;
            for row in 0..font::GLYPH_H {
                for col in 0..font::GLYPH_W {
                    if !font::set(c, col, row) {
                        continue;
                    }
                    for dy in 0..s {
                        for dx in 0..s {
                            let (x, y) =
                                place(origin + i64::from(col) * s + dx, i64::from(row) * s + dy);
                            self.put(x, y, colour);
                        }
                    }
                }
            }
        }
    }

    /// A filled disc of `radius_m` at a world point (map canvases).
    pub fn disc(&mut self, centre: WorldPoint, radius_m: f64, colour: Rgb) {
        let (Some((cx, cy)), Some(g)) = (self.to_pixel(centre), self.geometry) else {
            return;
        };
        let r = (radius_m / g.resolution_m * self.scale as f64).max(2.0);
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if ((dx * dx + dy * dy) as f64) <= r * r {
                    self.put(cx as i64 + dx, cy as i64 + dy, colour);
                }
            }
        }
    }

    /// An X marker (goals) of half-size `size_px`.
    pub fn cross(&mut self, centre: WorldPoint, size_px: i64, colour: Rgb) {
        let Some((cx, cy)) = self.to_pixel(centre) else {
            return;
        };
        let (cx, cy) = (cx as i64, cy as i64);
        for d in -size_px..=size_px {
            for w in -1..=1 {
                self.put(cx + d + w, cy + d, colour);
                self.put(cx + d + w, cy - d, colour);
            }
        }
    }

    /// The part of a map canvas showing the grid cells `region` (with its
    /// placement kept for world-frame drawing).
    pub fn crop_to_cells(&self, region: crate::CellRegion) -> Canvas {
        let Some(g) = self.geometry else {
            return self.clone();
        };
        let s = self.scale;
        let x0 = region.x.min(g.width) * s;
        let w = region.width.min(g.width.saturating_sub(region.x)) * s;
        let top_row = (region.y + region.height).min(g.height);
        let y0 = (g.height - top_row) * s;
        let h = region.height.min(top_row) * s;
        let mut out = Canvas::new(w, h, UNKNOWN);
        out.scale = s;
        out.geometry = Some(GridGeometry::new(
            w / s,
            h / s,
            g.resolution_m,
            WorldPoint::new(
                g.origin.x_m + f64::from(x0 / s) * g.resolution_m,
                g.origin.y_m + f64::from(top_row - h / s) * g.resolution_m,
            ),
        ));
        for y in 0..h {
            for x in 0..w {
                out.pixels[(y * w + x) as usize] =
                    self.pixels[((y0 + y) * self.width + x0 + x) as usize];
            }
        }
        out
    }

    /// A scale bar at the bottom left of a map canvas: black on a white
    /// box, 1, 2 or 5 times a power of ten metres, about a fifth of the
    /// width. Returns its length in metres (`None` without a map).
    pub fn scale_bar(&mut self) -> Option<f64> {
        let g = self.geometry?;
        let px_per_m = f64::from(self.scale) / g.resolution_m;
        let target_m = f64::from(self.width) / 5.0 / px_per_m;
        if !(target_m.is_finite() && target_m > 0.0) {
            return None;
        }
        let base = 10f64.powf(target_m.log10().floor());
        let length_m = [5.0, 2.0, 1.0]
            .iter()
            .map(|k| k * base)
            .find(|&l| l <= target_m)
            .unwrap_or(base);
        let len_px = (length_m * px_per_m).round() as i64;
        let (x0, y0) = (8i64, i64::from(self.height) - 14);
        for y in y0 - 6..y0 + 8 {
            for x in x0 - 4..x0 + len_px + 4 {
                self.put(x, y, [255, 255, 255]);
            }
        }
        for y in y0..y0 + 3 {
            for x in x0..=x0 + len_px {
                self.put(x, y, [0, 0, 0]);
            }
        }
        for x in [x0, x0 + len_px] {
            for y in y0 - 4..y0 + 3 {
                self.put(x, y, [0, 0, 0]);
            }
        }
        Some(length_m)
    }

    pub fn save_png(&self, path: &Path) -> Result<(), MapError> {
        let io = |source| MapError::Io {
            path: path.to_owned(),
            source,
        };
        let png_err = |e: png::EncodingError| MapError::Png {
            path: path.to_owned(),
            reason: e.to_string(),
        };
        let file = std::fs::File::create(path).map_err(io)?;
        let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), self.width, self.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(png_err)?;
        let data: Vec<u8> = self.pixels.iter().flatten().copied().collect();
        writer.write_image_data(&data).map_err(png_err)?;
        writer.finish().map_err(png_err)
    }
}

/// The cells of `grid` whose state `keep` accepts, as one region grown by
/// `margin_m` on every side (clipped to the grid); `None` if there are none.
/// What a picture of a map is cropped to.
pub fn region_of(
    grid: &OccupancyGrid,
    margin_m: f64,
    keep: impl Fn(CellState) -> bool,
) -> Option<crate::CellRegion> {
    let mut bounds = crate::region::RegionBuilder::default();
    let g = grid.geometry();
    for (i, c) in grid.cells().iter().enumerate() {
        if keep(*c) {
            bounds.add(g.cell_at_index(i));
        }
    }
    let r = bounds.region()?;
    let m = (margin_m / g.resolution_m).max(0.0) as u32;
    let (x, y) = (r.x.saturating_sub(m), r.y.saturating_sub(m));
    let right = (r.x + r.width + m).min(g.width);
    let top = (r.y + r.height + m).min(g.height);
    Some(crate::CellRegion::new(x, y, right - x, top - y))
}

/// One named series of a line plot.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub colour: Rgb,
}

/// A line chart: a title, axis labels, tick values and a legend with the
/// series' names, drawn the same way as a PNG ([`LinePlot::canvas`], in the
/// built-in bitmap font) and as SVG text ([`LinePlot::svg`]). Axes start at
/// 0 and end at `x_max` / `y_max`.
#[derive(Debug, Clone, Copy)]
pub struct LinePlot<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub series: &'a [Series],
    pub x_max: f64,
    pub y_max: f64,
}

/// Where a line of text sits on its anchor point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    Start,
    Middle,
    End,
}

/// Ticks per axis, the plot margins (left, right, top, bottom), pixels.
const TICKS: usize = 5;
const MARGINS_PX: (f64, f64, f64, f64) = (70.0, 20.0, 40.0, 50.0);

/// Where a plot's axes lie in a `w` x `h` picture, and where a value goes:
/// the one layout of both renderings.
struct Frame {
    left: f64,
    right: f64,
    top: f64,
    bottom: f64,
    x_max: f64,
    y_max: f64,
}

impl Frame {
    fn new(plot: &LinePlot<'_>, w: f64, h: f64) -> Self {
        Self {
            left: MARGINS_PX.0,
            right: w - MARGINS_PX.1,
            top: MARGINS_PX.2,
            bottom: h - MARGINS_PX.3,
            x_max: plot.x_max.max(1e-9),
            y_max: plot.y_max.max(1e-9),
        }
    }

    fn px(&self, x: f64) -> f64 {
        self.left + (self.right - self.left) * (x / self.x_max).clamp(0.0, 1.0)
    }

    fn py(&self, y: f64) -> f64 {
        self.bottom - (self.bottom - self.top) * (y / self.y_max).clamp(0.0, 1.0)
    }

    /// The `k`-th of the ticks on each axis: its x and y values.
    fn tick_values(&self, k: usize) -> (f64, f64) {
        (
            self.x_max * k as f64 / TICKS as f64,
            self.y_max * k as f64 / TICKS as f64,
        )
    }
}

impl LinePlot<'_> {
    /// The plot as a `width` x `height` picture, with the legend in rows
    /// below it (so that it hides no line): the canvas is one text row per
    /// series taller.
    pub fn canvas(&self, width: u32, height: u32) -> Canvas {
        let line_px = font::GLYPH_H + 5;
        let legend_px = if self.series.is_empty() {
            0
        } else {
            line_px * self.series.len() as u32 + 6
        };
        let mut canvas = Canvas::new(width, height + legend_px, [255, 255, 255]);
        let (w, h) = (width as f64, height as f64);
        let f = Frame::new(self, w, h);
        let (left, right, top, bottom) = (f.left, f.right, f.top, f.bottom);
        let (grey, black) = ([221, 221, 221], [0, 0, 0]);
        let fit = |text: &str, room: f64| {
            if f64::from(font::text_width(text, 2)) <= room {
                2
            } else {
                1
            }
        };
        for k in 0..=TICKS {
            let (x, y) = f.tick_values(k);
            let (gx, gy) = (f.px(x), f.py(y));
            canvas.pixel_polyline(&[(gx, top), (gx, bottom)], grey);
            canvas.pixel_polyline(&[(left, gy), (right, gy)], grey);
            canvas.text(
                gx as i64,
                bottom as i64 + 6,
                &tick(x),
                Anchor::Middle,
                1,
                black,
            );
            canvas.text(
                left as i64 - 6,
                gy as i64 - font::GLYPH_H as i64 / 2,
                &tick(y),
                Anchor::End,
                1,
                black,
            );
        }
        canvas.pixel_polyline(&[(left, top), (left, bottom), (right, bottom)], black);
        let title_scale = fit(self.title, w - 20.0);
        canvas.text(
            (w / 2.0) as i64,
            10,
            self.title,
            Anchor::Middle,
            title_scale,
            black,
        );
        let x_scale = fit(self.x_label, right - left);
        canvas.text(
            ((left + right) / 2.0) as i64,
            h as i64 - 10 - (font::GLYPH_H * x_scale) as i64,
            self.x_label,
            Anchor::Middle,
            x_scale,
            black,
        );
        let y_scale = fit(self.y_label, bottom - top);
        canvas.text_up(
            12,
            ((top + bottom) / 2.0) as i64,
            self.y_label,
            y_scale,
            black,
        );
        for s in self.series {
            let pts: Vec<(f64, f64)> = s.points.iter().map(|&(x, y)| (f.px(x), f.py(y))).collect();
            canvas.pixel_polyline(&pts, s.colour);
        }
        // The legend, below the axis label: a swatch and the name per row.
        for (k, s) in self.series.iter().enumerate() {
            let ly = h + 2.0 + f64::from(line_px) * k as f64;
            let mid = ly + f64::from(font::GLYPH_H) / 2.0;
            for dy in -1..=1 {
                let y = mid + dy as f64;
                canvas.pixel_polyline(&[(left + 10.0, y), (left + 30.0, y)], s.colour);
            }
            canvas.text(
                (left + 36.0) as i64,
                ly as i64,
                &s.label,
                Anchor::Start,
                1,
                black,
            );
        }
        canvas
    }

    /// The plot as an 800 x 420 SVG document.
    pub fn svg(&self) -> String {
        use std::fmt::Write;
        let (w, h) = (800.0, 420.0);
        let f = Frame::new(self, w, h);
        let (left, right, top, bottom) = (f.left, f.right, f.top, f.bottom);
        let esc = |t: &str| {
            t.replace('&', "&amp;")
                .replace('<', "&lt;")
                .replace('>', "&gt;")
        };
        let mut out = String::new();
        let _ = write!(
            out,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">
<rect width="100%" height="100%" fill="white"/>
<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>
"#,
            w / 2.0,
            esc(self.title)
        );
        for k in 0..=TICKS {
            let (x, y) = f.tick_values(k);
            let _ = write!(
                out,
                r##"<line x1="{gx}" y1="{top}" x2="{gx}" y2="{bottom}" stroke="#ddd"/>
<line x1="{left}" y1="{gy}" x2="{right}" y2="{gy}" stroke="#ddd"/>
<text x="{gx}" y="{}" text-anchor="middle">{}</text>
<text x="{}" y="{}" text-anchor="end">{}</text>
"##,
                bottom + 16.0,
                tick(x),
                left - 6.0,
                f.py(y) + 4.0,
                tick(y),
                gx = f.px(x),
                gy = f.py(y),
            );
        }
        let _ = write!(
            out,
            r#"<polyline points="{left},{top} {left},{bottom} {right},{bottom}" fill="none" stroke="black"/>
<text x="{}" y="{}" text-anchor="middle">{}</text>
<text x="18" y="{}" text-anchor="middle" transform="rotate(-90 18 {})">{}</text>
"#,
            (left + right) / 2.0,
            h - 12.0,
            esc(self.x_label),
            (top + bottom) / 2.0,
            (top + bottom) / 2.0,
            esc(self.y_label)
        );
        for (k, s) in self.series.iter().enumerate() {
            let [r, g, b] = s.colour;
            let pts: Vec<String> = s
                .points
                .iter()
                .map(|&(x, y)| format!("{:.1},{:.1}", f.px(x), f.py(y)))
                .collect();
            let ly = top + 8.0 + 16.0 * k as f64;
            let _ = write!(
                out,
                r#"<polyline points="{}" fill="none" stroke="rgb({r},{g},{b})" stroke-width="1.5"/>
<line x1="{}" y1="{ly}" x2="{}" y2="{ly}" stroke="rgb({r},{g},{b})" stroke-width="3"/>
<text x="{}" y="{}">{}</text>
"#,
                pts.join(" "),
                left + 10.0,
                left + 30.0,
                left + 36.0,
                ly + 4.0,
                esc(&s.label)
            );
        }
        out.push_str("</svg>\n");
        out
    }
}

/// A tick value with as many digits as it needs.
fn tick(v: f64) -> String {
    if v == 0.0 || v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_svg_plot_has_its_labels_and_one_line_per_series() {
        let series = [
            Series {
                label: "planner <pid 1>".into(),
                points: vec![(0.0, 1.0), (10.0, 2.0)],
                colour: [200, 0, 0],
            },
            Series {
                label: "sim".into(),
                points: vec![(0.0, 0.5)],
                colour: [0, 0, 200],
            },
        ];
        let plot = LinePlot {
            title: "RSS",
            x_label: "minutes",
            y_label: "MiB",
            series: &series,
            x_max: 10.0,
            y_max: 4.0,
        };
        let svg = plot.svg();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        for text in [
            ">RSS<",
            ">minutes<",
            ">MiB<",
            ">planner &lt;pid 1&gt;<",
            ">sim<",
        ] {
            assert!(svg.contains(text), "{text} in {svg}");
        }
        assert_eq!(svg.matches("stroke-width=\"1.5\"").count(), 2);
    }

    /// Dark pixels of `canvas` inside the rows `rows` (all columns).
    fn ink_in(canvas: &Canvas, rows: std::ops::Range<u32>) -> usize {
        rows.flat_map(|y| (0..canvas.width()).map(move |x| (x, y)))
            .filter(|&(x, y)| canvas.pixel(x, y).is_some_and(|p| p == [0, 0, 0]))
            .count()
    }

    #[test]
    fn text_is_drawn_where_its_anchor_puts_it_and_turned_for_the_y_axis() {
        let mut c = Canvas::new(40, 40, [255, 255, 255]);
        // 'L': the left column and the bottom row of its glyph.
        c.text(10, 5, "L", Anchor::Start, 1, [0, 0, 0]);
        assert_eq!(c.pixel(10, 5), Some([0, 0, 0]), "top of the stem");
        assert_eq!(c.pixel(14, 11), Some([0, 0, 0]), "end of the foot");
        assert_eq!(c.pixel(14, 5), Some([255, 255, 255]));
        let mut m = Canvas::new(40, 40, [255, 255, 255]);
        m.text(20, 0, "LL", Anchor::Middle, 2, [0, 0, 0]);
        // Two glyphs at scale 2: 22 pixels wide, so the first stem starts at 9.
        assert_eq!(m.pixel(9, 0), Some([0, 0, 0]));
        assert_eq!(m.pixel(8, 0), Some([255, 255, 255]));
        let mut e = Canvas::new(40, 40, [255, 255, 255]);
        e.text(30, 0, "L", Anchor::End, 1, [0, 0, 0]);
        assert_eq!(e.pixel(25, 0), Some([0, 0, 0]), "ends at x = 30");
        // Upwards: the stem lies along the bottom, the foot rises at its end.
        let mut u = Canvas::new(40, 40, [255, 255, 255]);
        u.text_up(2, 20, "L", 1, [0, 0, 0]);
        let start = 20 + 2; // half of the glyph's 5 pixels, rounded down
        assert_eq!(
            u.pixel(2, start),
            Some([0, 0, 0]),
            "the stem's top, leftmost"
        );
        assert_eq!(u.pixel(8, start), Some([0, 0, 0]), "the stem's foot");
        assert_eq!(
            u.pixel(8, start - 4),
            Some([0, 0, 0]),
            "the foot's end, above"
        );
        assert_eq!(u.pixel(2, start - 4), Some([255, 255, 255]));
    }

    #[test]
    fn the_png_plot_carries_its_title_ticks_and_legend() {
        let series = [Series {
            label: "coscan".into(),
            points: vec![(0.0, 0.0), (100.0, 1.0)],
            colour: [200, 0, 0],
        }];
        let plot = |title| LinePlot {
            title,
            x_label: "",
            y_label: "",
            series: &series,
            x_max: 100.0,
            y_max: 1.0,
        };
        let titled = plot("Mean coverage").canvas(800, 420);
        let bare = plot("").canvas(800, 420);
        assert!(ink_in(&titled, 10..24) > 50, "the title, at scale 2");
        assert_eq!(
            ink_in(&bare, 0..30),
            0,
            "nothing above the plot without a title"
        );
        // Tick values below the x axis (the axis line itself is at 370).
        assert!(ink_in(&bare, 376..384) > 20);
        // The legend below the plot: the canvas is one row taller, and the
        // row has the series' swatch and name.
        assert_eq!(bare.height(), 420 + 12 + 6);
        assert_eq!(bare.pixel(90, 425), Some([200, 0, 0]), "the swatch");
        let legend = (422..432)
            .flat_map(|y| (106..150).map(move |x| (x, y)))
            .filter(|&(x, y)| bare.pixel(x, y) == Some([0, 0, 0]))
            .count();
        assert!(legend > 20, "the series' label");
    }

    #[test]
    fn render_colours_and_orientation() {
        let g = GridGeometry::new(4, 3, 0.1, WorldPoint::default());
        let mut grid = OccupancyGrid::unknown(g);
        grid.set(Cell::new(0, 0), CellState::Free);
        grid.set(Cell::new(3, 2), CellState::Occupied);
        let canvas = Canvas::from_grid(&grid, 2);
        assert_eq!((canvas.width(), canvas.height()), (8, 6));
        assert_eq!(
            canvas.pixel(0, 5),
            Some(FREE),
            "row 0 is drawn at the bottom"
        );
        assert_eq!(canvas.pixel(7, 0), Some(OCCUPIED));
        assert_eq!(canvas.pixel(3, 3), Some(UNKNOWN));
        let scratch = tempfile::tempdir().expect("temp dir");
        let path = scratch.path().join("render.png");
        canvas.save_png(&path).expect("write");
        assert!(std::fs::metadata(&path).expect("exists").len() > 50);
    }
}
