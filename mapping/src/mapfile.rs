//! Map files: ROS map_server YAML + PGM/PNG, the dungeon PNGs, and conversion of
//! any of them into a ground-truth world grid.
//!
//! Images store their top row first; grids store row 0 at the origin, so rows are
//! flipped on the way in and out.

use std::path::{Path, PathBuf};

use crate::{Cell, CellState, GridGeometry, MapError, OccupancyGrid, WorldPoint};

/// Resolution of the dungeon PNGs when nothing else is said (metres per pixel).
pub const DUNGEON_RESOLUTION_M: f64 = 0.04;
/// Dungeon luminance above this is free.
pub const DUNGEON_FREE_ABOVE: u8 = 150;
/// Dungeon luminance of the start marker.
pub const DUNGEON_START_MARKER: u8 = 208;

/// A map as read from a file: a grid at the file's resolution plus its placement.
#[derive(Debug, Clone)]
pub struct MapFile {
    /// Cells at the file's resolution; `geometry.origin` is the ROS origin (x, y).
    pub grid: OccupancyGrid,
    /// Rotation of the map about its origin (ROS origin yaw), radians.
    pub origin_yaw_rad: f64,
    /// Start markers (dungeon maps), world frame.
    pub starts: Vec<WorldPoint>,
    pub source: PathBuf,
}

/// How a map_server image is interpreted (the YAML's fields).
#[derive(Debug, Clone, PartialEq)]
pub struct MapServerMeta {
    pub image: PathBuf,
    pub resolution_m: f64,
    pub origin: [f64; 3],
    pub negate: bool,
    pub occupied_thresh: f64,
    pub free_thresh: f64,
    pub mode: ThresholdMode,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ThresholdMode {
    Trinary,
    Scale,
    Raw,
}

/// Options for loading maps.
#[derive(Debug, Clone, Copy)]
pub struct LoadOptions {
    /// Metres per pixel of a bare PNG without YAML (the dungeon maps).
    pub png_resolution_m: f64,
}

impl Default for LoadOptions {
    fn default() -> Self {
        Self {
            png_resolution_m: DUNGEON_RESOLUTION_M,
        }
    }
}

/// Loads a map by extension: `.yaml`/`.yml` (map_server) or `.png` (dungeon style).
pub fn load_map(path: &Path, options: LoadOptions) -> Result<MapFile, MapError> {
    match extension(path).as_str() {
        "yaml" | "yml" => load_map_server(path),
        "png" => load_dungeon_png(path, options.png_resolution_m),
        other => Err(MapError::Format {
            path: path.to_owned(),
            reason: format!("unsupported map extension {other:?} (expected .yaml, .yml or .png)"),
        }),
    }
}

fn extension(path: &Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or_default()
        .to_ascii_lowercase()
}

fn read(path: &Path) -> Result<Vec<u8>, MapError> {
    std::fs::read(path).map_err(|source| MapError::Io {
        path: path.to_owned(),
        source,
    })
}

fn format_err(path: &Path, reason: impl Into<String>) -> MapError {
    MapError::Format {
        path: path.to_owned(),
        reason: reason.into(),
    }
}

/// Parses the flat map_server YAML (the keys ROS uses; unknown keys are ignored as
/// map_server does).
pub fn parse_map_server_yaml(path: &Path, text: &str) -> Result<MapServerMeta, MapError> {
    let mut image = None;
    let mut resolution_m = None;
    let mut origin = None;
    let mut negate = false;
    let mut occupied_thresh = 0.65;
    let mut free_thresh = 0.196;
    let mut mode = ThresholdMode::Trinary;
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or_default().trim();
        let Some((key, value)) = line.split_once(':') else {
            continue;
        };
        let value = value.trim().trim_matches('"').trim_matches('\'');
        let number = |v: &str| {
            v.trim()
                .parse::<f64>()
                .map_err(|_| format_err(path, format!("{key}: {v:?} is not a number")))
        };
        match key.trim() {
            "image" => image = Some(PathBuf::from(value)),
            "resolution" => resolution_m = Some(number(value)?),
            "origin" => {
                let inner = value.trim_start_matches('[').trim_end_matches(']');
                let parts: Vec<f64> = inner.split(',').map(number).collect::<Result<_, _>>()?;
                let [x, y, yaw] = parts[..] else {
                    return Err(format_err(path, "origin must be [x, y, yaw]"));
                };
                origin = Some([x, y, yaw]);
            }
            "negate" => negate = number(value)? != 0.0,
            "occupied_thresh" => occupied_thresh = number(value)?,
            "free_thresh" => free_thresh = number(value)?,
            "mode" => {
                mode = match value {
                    "trinary" => ThresholdMode::Trinary,
                    "scale" => ThresholdMode::Scale,
                    "raw" => ThresholdMode::Raw,
                    other => return Err(format_err(path, format!("unknown mode {other:?}"))),
                }
            }
            _ => {}
        }
    }
    let image = image.ok_or_else(|| format_err(path, "missing key `image`"))?;
    let resolution_m = resolution_m.ok_or_else(|| format_err(path, "missing key `resolution`"))?;
    if !(resolution_m.is_finite() && resolution_m > 0.0) {
        return Err(format_err(
            path,
            format!("resolution {resolution_m} must be positive"),
        ));
    }
    let origin = origin.ok_or_else(|| format_err(path, "missing key `origin`"))?;
    if origin.iter().any(|v| !v.is_finite()) {
        return Err(format_err(path, "origin must be finite"));
    }
    Ok(MapServerMeta {
        image,
        resolution_m,
        origin,
        negate,
        occupied_thresh,
        free_thresh,
        mode,
    })
}

/// Loads a map_server YAML and its PGM or PNG image.
pub fn load_map_server(path: &Path) -> Result<MapFile, MapError> {
    let text = String::from_utf8(read(path)?).map_err(|_| format_err(path, "not UTF-8"))?;
    let meta = parse_map_server_yaml(path, &text)?;
    let image_path = if meta.image.is_absolute() {
        meta.image.clone()
    } else {
        path.parent().unwrap_or(Path::new(".")).join(&meta.image)
    };
    let image = load_image(&image_path)?;
    let geometry = GridGeometry::new(
        image.width,
        image.height,
        meta.resolution_m,
        WorldPoint::new(meta.origin[0], meta.origin[1]),
    );
    let cells = image
        .flipped_rows()
        .map(|(value, _)| classify_map_server(value, &meta))
        .collect();
    Ok(MapFile {
        grid: OccupancyGrid::from_cells(geometry, cells)?,
        origin_yaw_rad: meta.origin[2],
        starts: Vec::new(),
        source: path.to_owned(),
    })
}

fn classify_map_server(value: f64, meta: &MapServerMeta) -> CellState {
    if meta.mode == ThresholdMode::Raw {
        return match value.round() as i32 {
            0 => CellState::Free,
            v if v as f64 >= meta.occupied_thresh * 100.0 && v <= 100 => CellState::Occupied,
            _ => CellState::Unknown,
        };
    }
    let p = if meta.negate {
        value / 255.0
    } else {
        (255.0 - value) / 255.0
    };
    if p > meta.occupied_thresh {
        CellState::Occupied
    } else if p < meta.free_thresh {
        CellState::Free
    } else {
        CellState::Unknown
    }
}

/// Loads a dungeon-style PNG: luminance (ITU-R 709, truncated to 0..255) above 150
/// is free, the rest is an obstacle; pixels of luminance 208 are start markers.
pub fn load_dungeon_png(path: &Path, resolution_m: f64) -> Result<MapFile, MapError> {
    let image = load_image(path)?;
    let geometry = GridGeometry::new(
        image.width,
        image.height,
        resolution_m,
        WorldPoint::default(),
    );
    let mut cells = Vec::with_capacity(geometry.len());
    let mut marker_sum = (0.0, 0.0, 0usize);
    for (i, (_, luminance)) in image.flipped_rows().enumerate() {
        cells.push(if luminance > DUNGEON_FREE_ABOVE {
            CellState::Free
        } else {
            CellState::Occupied
        });
        if luminance == DUNGEON_START_MARKER {
            let c = geometry.cell_at_index(i);
            let p = geometry.center_of(c);
            marker_sum = (marker_sum.0 + p.x_m, marker_sum.1 + p.y_m, marker_sum.2 + 1);
        }
    }
    let starts = if marker_sum.2 > 0 {
        vec![WorldPoint::new(
            marker_sum.0 / marker_sum.2 as f64,
            marker_sum.1 / marker_sum.2 as f64,
        )]
    } else {
        Vec::new()
    };
    Ok(MapFile {
        grid: OccupancyGrid::from_cells(geometry, cells)?,
        origin_yaw_rad: 0.0,
        starts,
        source: path.to_owned(),
    })
}

/// A decoded 8-bit image: per pixel the map_server value (mean of colour channels)
/// and the ITU-R 709 luminance, top row first.
struct Image {
    width: u32,
    height: u32,
    mean: Vec<f64>,
    luminance: Vec<u8>,
}

impl Image {
    /// Pixels in grid order (bottom row first).
    fn flipped_rows(&self) -> impl Iterator<Item = (f64, u8)> + '_ {
        let w = self.width as usize;
        (0..self.height as usize).rev().flat_map(move |row| {
            (0..w).map(move |col| {
                let i = row * w + col;
                (self.mean[i], self.luminance[i])
            })
        })
    }
}

fn load_image(path: &Path) -> Result<Image, MapError> {
    let bytes = read(path)?;
    match extension(path).as_str() {
        "pgm" => decode_pgm(path, &bytes),
        "png" => decode_png(path, &bytes),
        other => Err(format_err(
            path,
            format!("unsupported image type {other:?}"),
        )),
    }
}

fn decode_pgm(path: &Path, bytes: &[u8]) -> Result<Image, MapError> {
    let magic = bytes
        .get(..2)
        .ok_or_else(|| format_err(path, "empty PGM"))?;
    let binary = match magic {
        b"P5" => true,
        b"P2" => false,
        _ => return Err(format_err(path, "not a P5 or P2 PGM")),
    };
    let mut pos = 2;
    let mut header = [0u32; 3];
    for slot in &mut header {
        *slot = next_pgm_number(bytes, &mut pos)
            .ok_or_else(|| format_err(path, "truncated PGM header"))?;
    }
    let [width, height, maxval] = header;
    if width == 0 || height == 0 || maxval == 0 || maxval > 65535 {
        return Err(format_err(
            path,
            format!("bad PGM header {width} x {height}, max {maxval}"),
        ));
    }
    let n = width as usize * height as usize;
    let mut raw = Vec::with_capacity(n);
    if binary {
        pos += 1; // the single whitespace after maxval
        let wide = maxval > 255;
        let need = n * if wide { 2 } else { 1 };
        let data = bytes
            .get(pos..pos + need)
            .ok_or_else(|| format_err(path, format!("PGM data holds fewer than {n} pixels")))?;
        if wide {
            raw.extend(
                data.chunks_exact(2)
                    .map(|b| u16::from_be_bytes([b[0], b[1]]) as u32),
            );
        } else {
            raw.extend(data.iter().map(|&b| b as u32));
        }
    } else {
        for _ in 0..n {
            raw.push(
                next_pgm_number(bytes, &mut pos)
                    .ok_or_else(|| format_err(path, "truncated P2 data"))?,
            );
        }
    }
    let scale = 255.0 / maxval as f64;
    let mean: Vec<f64> = raw.iter().map(|&v| (v as f64 * scale).round()).collect();
    let luminance = mean.iter().map(|&v| v as u8).collect();
    Ok(Image {
        width,
        height,
        mean,
        luminance,
    })
}

fn next_pgm_number(bytes: &[u8], pos: &mut usize) -> Option<u32> {
    loop {
        match bytes.get(*pos)? {
            b'#' => {
                while *bytes.get(*pos)? != b'\n' {
                    *pos += 1;
                }
            }
            b if b.is_ascii_whitespace() => *pos += 1,
            _ => break,
        }
    }
    let start = *pos;
    while bytes.get(*pos).is_some_and(u8::is_ascii_digit) {
        *pos += 1;
    }
    std::str::from_utf8(&bytes[start..*pos]).ok()?.parse().ok()
}

fn decode_png(path: &Path, bytes: &[u8]) -> Result<Image, MapError> {
    let png_err = |e: png::DecodingError| MapError::Png {
        path: path.to_owned(),
        reason: e.to_string(),
    };
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().map_err(png_err)?;
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).map_err(png_err)?;
    let (width, height) = (info.width, info.height);
    let channels = info.color_type.samples();
    let n = width as usize * height as usize;
    let mut mean = Vec::with_capacity(n);
    let mut luminance = Vec::with_capacity(n);
    for row in 0..height as usize {
        let line = &buf[row * info.line_size..row * info.line_size + width as usize * channels];
        for px in line.chunks_exact(channels) {
            let (r, g, b) = match channels {
                1 | 2 => (px[0], px[0], px[0]),
                _ => (px[0], px[1], px[2]),
            };
            let (r, g, b) = (r as f64, g as f64, b as f64);
            mean.push((r + g + b) / 3.0);
            // scikit-image's rgb2gray weights; truncation as in the dungeon loader.
            luminance.push(
                (0.2125 * r + 0.7154 * g + 0.0721 * b + 1e-6)
                    .floor()
                    .min(255.0) as u8,
            );
        }
    }
    Ok(Image {
        width,
        height,
        mean,
        luminance,
    })
}

/// A ground-truth world: free cells where the robot can be, everything else an
/// obstacle (unknown counts as an obstacle), on a grid of at least
/// `min_width` x `min_height` cells at `resolution_m`, the map centred in it.
#[derive(Debug, Clone)]
pub struct GroundTruth {
    pub grid: OccupancyGrid,
    pub starts: Vec<WorldPoint>,
}

/// Resamples a map file onto a world grid. A target cell is free only if every
/// source sample inside it is free, so thin walls survive downsampling.
pub fn to_ground_truth(
    map: &MapFile,
    resolution_m: f64,
    min_width: u32,
    min_height: u32,
) -> GroundTruth {
    let src = map.grid.geometry();
    let (cos, sin) = (map.origin_yaw_rad.cos(), map.origin_yaw_rad.sin());
    let world_of = |mx: f64, my: f64| {
        WorldPoint::new(
            src.origin.x_m + cos * mx - sin * my,
            src.origin.y_m + sin * mx + cos * my,
        )
    };
    let corners = [
        world_of(0.0, 0.0),
        world_of(src.width_m(), 0.0),
        world_of(0.0, src.height_m()),
        world_of(src.width_m(), src.height_m()),
    ];
    let min_x = corners.iter().map(|p| p.x_m).fold(f64::INFINITY, f64::min);
    let max_x = corners
        .iter()
        .map(|p| p.x_m)
        .fold(f64::NEG_INFINITY, f64::max);
    let min_y = corners.iter().map(|p| p.y_m).fold(f64::INFINITY, f64::min);
    let max_y = corners
        .iter()
        .map(|p| p.y_m)
        .fold(f64::NEG_INFINITY, f64::max);
    // One cell of margin so the map never touches the grid border.
    let need_w = ((max_x - min_x) / resolution_m).ceil() as u32 + 2;
    let need_h = ((max_y - min_y) / resolution_m).ceil() as u32 + 2;
    let width = need_w.max(min_width);
    let height = need_h.max(min_height);
    let centre = WorldPoint::new((min_x + max_x) / 2.0, (min_y + max_y) / 2.0);
    let origin = WorldPoint::new(
        centre.x_m - width as f64 * resolution_m / 2.0,
        centre.y_m - height as f64 * resolution_m / 2.0,
    );
    let geometry = GridGeometry::new(width, height, resolution_m, origin);
    let samples = (resolution_m / src.resolution_m).ceil().max(1.0) as usize;
    let mut grid = OccupancyGrid::filled(geometry, CellState::Occupied);
    for y in 0..height as i32 {
        for x in 0..width as i32 {
            let corner = WorldPoint::new(
                origin.x_m + x as f64 * resolution_m,
                origin.y_m + y as f64 * resolution_m,
            );
            let mut all_free = true;
            'samples: for sy in 0..samples {
                for sx in 0..samples {
                    let wx = corner.x_m + (sx as f64 + 0.5) * resolution_m / samples as f64;
                    let wy = corner.y_m + (sy as f64 + 0.5) * resolution_m / samples as f64;
                    let (dx, dy) = (wx - src.origin.x_m, wy - src.origin.y_m);
                    let (mx, my) = (cos * dx + sin * dy, -sin * dx + cos * dy);
                    let c = Cell::new(
                        (mx / src.resolution_m).floor() as i32,
                        (my / src.resolution_m).floor() as i32,
                    );
                    if map.grid.get(c) != CellState::Free {
                        all_free = false;
                        break 'samples;
                    }
                }
            }
            if all_free {
                grid.set(Cell::new(x, y), CellState::Free);
            }
        }
    }
    GroundTruth {
        grid,
        starts: map.starts.clone(),
    }
}

/// Writes a grid as map_server YAML + binary PGM (254 free, 0 occupied, 205 unknown).
/// `yaml_path`'s stem names the image beside it.
pub fn write_map_server(grid: &OccupancyGrid, yaml_path: &Path) -> Result<(), MapError> {
    let g = grid.geometry();
    let pgm_path = yaml_path.with_extension("pgm");
    let image_name = pgm_path
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| format_err(yaml_path, "path has no file name"))?
        .to_owned();
    let mut pgm = format!("P5\n# aim-mapping\n{} {}\n255\n", g.width, g.height).into_bytes();
    for row in (0..g.height as i32).rev() {
        for col in 0..g.width as i32 {
            pgm.push(match grid.get(Cell::new(col, row)) {
                CellState::Free => 254,
                CellState::Occupied => 0,
                CellState::Unknown => 205,
            });
        }
    }
    let yaml = format!(
        "image: {image_name}\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        g.resolution_m, g.origin.x_m, g.origin.y_m
    );
    let write = |p: &Path, data: &[u8]| {
        std::fs::write(p, data).map_err(|source| MapError::Io {
            path: p.to_owned(),
            source,
        })
    };
    write(&pgm_path, &pgm)?;
    write(yaml_path, yaml.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_grid() -> OccupancyGrid {
        let g = GridGeometry::new(7, 5, 0.05, WorldPoint::new(-1.0, 2.5));
        let mut grid = OccupancyGrid::unknown(g);
        for x in 0..7 {
            grid.set(Cell::new(x, 1), CellState::Free);
            grid.set(Cell::new(x, 0), CellState::Occupied);
        }
        grid.set(Cell::new(3, 4), CellState::Free);
        grid
    }

    #[test]
    fn map_server_round_trip_keeps_cells_and_origin() {
        let dir = std::env::temp_dir().join(format!("aim-mapfile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let yaml = dir.join("room.yaml");
        let grid = sample_grid();
        write_map_server(&grid, &yaml).expect("write");
        let back = load_map(&yaml, LoadOptions::default()).expect("read");
        assert_eq!(back.grid, grid);
        assert_eq!(back.origin_yaw_rad, 0.0);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn yaml_errors_are_clear() {
        let p = Path::new("x.yaml");
        let e = parse_map_server_yaml(p, "image: a.pgm\norigin: [0, 0, 0]\n").unwrap_err();
        assert!(e.to_string().contains("resolution"), "{e}");
        let e =
            parse_map_server_yaml(p, "image: a.pgm\nresolution: abc\norigin: [0,0,0]").unwrap_err();
        assert!(e.to_string().contains("not a number"), "{e}");
        let m = parse_map_server_yaml(
            p,
            "image: a.pgm # c\nresolution: 0.05\norigin: [-10, -10.5, 0.3]\nnegate: 1\n",
        )
        .expect("valid");
        assert_eq!(m.origin, [-10.0, -10.5, 0.3]);
        assert!(m.negate);
    }

    #[test]
    fn ascii_pgm_and_thresholds() {
        let meta = MapServerMeta {
            image: PathBuf::from("a.pgm"),
            resolution_m: 0.05,
            origin: [0.0; 3],
            negate: false,
            occupied_thresh: 0.65,
            free_thresh: 0.196,
            mode: ThresholdMode::Trinary,
        };
        let img =
            decode_pgm(Path::new("a.pgm"), b"P2\n# comment\n3 1\n255\n254 0 205\n").expect("valid");
        let states: Vec<CellState> = img
            .mean
            .iter()
            .map(|&v| classify_map_server(v, &meta))
            .collect();
        assert_eq!(
            states,
            vec![CellState::Free, CellState::Occupied, CellState::Unknown]
        );
        assert!(decode_pgm(Path::new("a.pgm"), b"P5\n3 1\n255\n\x01").is_err());
        assert!(decode_pgm(Path::new("a.pgm"), b"P6\n").is_err());
    }

    #[test]
    fn ground_truth_resampling_keeps_thin_walls() {
        // 0.05 m source with a one-pixel wall; 0.1 m target must keep it.
        let g = GridGeometry::new(40, 40, 0.05, WorldPoint::default());
        let mut grid = OccupancyGrid::filled(g, CellState::Free);
        for y in 0..40 {
            grid.set(Cell::new(21, y), CellState::Occupied);
        }
        let map = MapFile {
            grid,
            origin_yaw_rad: 0.0,
            starts: Vec::new(),
            source: PathBuf::new(),
        };
        let truth = to_ground_truth(&map, 0.1, 30, 30);
        assert_eq!(truth.grid.width(), 30);
        let tg = *truth.grid.geometry();
        let wall_x = tg.cell_of(WorldPoint::new(21.5 * 0.05, 1.0)).x;
        for y in 0..30 {
            let c = Cell::new(wall_x, y);
            assert_ne!(truth.grid.get(c), CellState::Free, "wall survives at {c:?}");
        }
        let free = truth.grid.count(CellState::Free) as f64 * 0.01;
        assert!(
            free > 3.2 && free < 4.0,
            "about 2 m x 2 m minus the wall, got {free}"
        );
    }
}
