//! Colour PNG renders of grids with robots, trajectories, frontiers and goals, and
//! simple line plots.

use std::path::Path;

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

/// A minimal line plot (axes box, grid lines, one colour per series, a colour
/// legend swatch per series at the top left). Text is not drawn: the caller states
/// the axes and labels next to the picture (in the report).
pub fn line_plot(series: &[Series], width: u32, height: u32, x_max: f64, y_max: f64) -> Canvas {
    let mut canvas = Canvas::new(width, height, [255, 255, 255]);
    let (left, right, top, bottom) = (40.0, width as f64 - 10.0, 10.0, height as f64 - 30.0);
    let grey = [220, 220, 220];
    for k in 0..=10 {
        let gx = left + (right - left) * k as f64 / 10.0;
        let gy = top + (bottom - top) * k as f64 / 10.0;
        canvas.pixel_polyline(&[(gx, top), (gx, bottom)], grey);
        canvas.pixel_polyline(&[(left, gy), (right, gy)], grey);
    }
    let black = [0, 0, 0];
    canvas.pixel_polyline(&[(left, top), (left, bottom), (right, bottom)], black);
    let to_px = |(x, y): (f64, f64)| {
        (
            left + (right - left) * (x / x_max.max(1e-9)).clamp(0.0, 1.0),
            bottom - (bottom - top) * (y / y_max.max(1e-9)).clamp(0.0, 1.0),
        )
    };
    for (k, s) in series.iter().enumerate() {
        let pts: Vec<(f64, f64)> = s.points.iter().copied().map(to_px).collect();
        canvas.pixel_polyline(&pts, s.colour);
        let (sx, sy) = (left + 8.0 + 18.0 * k as f64, top + 6.0);
        for dy in 0..8 {
            canvas.pixel_polyline(
                &[(sx, sy + dy as f64), (sx + 12.0, sy + dy as f64)],
                s.colour,
            );
        }
    }
    canvas
}

/// A line chart as SVG text, with what [`line_plot`] leaves out: a title,
/// axis labels, tick values and a legend with the series' names. Axes start
/// at 0 and end at `x_max` / `y_max`.
pub fn svg_line_plot(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    x_max: f64,
    y_max: f64,
) -> String {
    use std::fmt::Write;
    let (w, h) = (800.0, 420.0);
    let (left, right, top, bottom) = (70.0, w - 20.0, 40.0, h - 50.0);
    let esc = |t: &str| {
        t.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
    };
    let (x_max, y_max) = (x_max.max(1e-9), y_max.max(1e-9));
    let px = |x: f64| left + (right - left) * (x / x_max).clamp(0.0, 1.0);
    let py = |y: f64| bottom - (bottom - top) * (y / y_max).clamp(0.0, 1.0);
    let mut out = String::new();
    let _ = write!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">
<rect width="100%" height="100%" fill="white"/>
<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>
"#,
        w / 2.0,
        esc(title)
    );
    for k in 0..=5 {
        let (x, y) = (x_max * k as f64 / 5.0, y_max * k as f64 / 5.0);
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
            py(y) + 4.0,
            tick(y),
            gx = px(x),
            gy = py(y),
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
        esc(x_label),
        (top + bottom) / 2.0,
        (top + bottom) / 2.0,
        esc(y_label)
    );
    for (k, s) in series.iter().enumerate() {
        let [r, g, b] = s.colour;
        let pts: Vec<String> = s
            .points
            .iter()
            .map(|&(x, y)| format!("{:.1},{:.1}", px(x), py(y)))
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
        let svg = svg_line_plot("RSS", "minutes", "MiB", &series, 10.0, 4.0);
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
