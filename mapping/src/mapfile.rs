//! Map files: ROS map_server YAML + image, the dungeon PNGs, and conversion of
//! any of them into a ground-truth world grid.
//!
//! Images store their top row first; grids store row 0 at the origin, so rows are
//! flipped on the way in and out.
//!
//! # map_server maps, read the way nav2 reads them
//!
//! [`load_map_server`] follows nav2's map_server: `loadMapYaml` and
//! `loadMapFromFile` in `nav2_map_server/src/map_io.cpp` of ros-navigation/navigation2,
//! as on its `humble` branch.
//!
//! **The YAML** ([`parse_map_server_yaml`]; the YAML subset is described in the
//! private `yaml` module: block mapping, plain or quoted scalars, flow or block lists,
//! comments only at a `#` after whitespace and outside quotes):
//!
//! - `image` (required): a non-empty string. A relative path is relative to the
//!   YAML's directory, an absolute one is used as it is.
//! - `resolution` (required): metres per pixel. Here it must also be finite and > 0.
//! - `origin` (required): a list of exactly three numbers `[x, y, yaw]`, either flow
//!   style (`[-10, 2.5, 0]`) or block style (`- -10` lines). Here they must be finite.
//! - `negate`: read as an integer first (non-zero is true), then as a YAML boolean
//!   (`true`/`false`, `yes`/`no`, `on`/`off`, `y`/`n`; lower, Capitalised or UPPER case).
//! - `occupied_thresh`, `free_thresh`: numbers. Here they must be finite.
//! - `mode`: `trinary` (the default), `scale` or `raw`, in any letter case.
//! - Scalars may be quoted (`resolution: "0.05"`): yaml-cpp converts the text either
//!   way. Other keys are ignored. Of duplicate keys the first one counts, as with
//!   yaml-cpp's lookup.
//!
//! nav2 also requires `negate`, `occupied_thresh` and `free_thresh`. Here they default
//! to `0`, `0.65` and `0.196` (what map_saver writes for trinary maps), so files without
//! them still load. Any missing required key or bad value is a [`MapError::MissingKey`]
//! or [`MapError::BadValue`] naming the file and the key (and the line). A text that is
//! not YAML this reader understands is a [`MapError::Format`] with the line.
//!
//! **The image** may be a PGM, PPM or PBM (plain or binary, any maxval up to 65535,
//! 16-bit samples big-endian) or a PNG (grey, grey + alpha, RGB, RGBA or palette,
//! 1 to 16 bits). The format is recognised by its first bytes, as ImageMagick (nav2's
//! reader) does. Each pixel gets a *shade* in 0..1: the mean of its red, green and blue
//! samples over full intensity (a grey sample counts for all three channels, full
//! intensity is 255, 65535 or the file's maxval). In trinary mode an image with an
//! alpha channel has alpha averaged in as a fourth channel, `(r + g + b + a) / 4`
//! (nav2 keeps this "to preserve existing behavior"). The occupancy is
//! `p = 1 - shade`, or `p = shade` with `negate`. nav2 then publishes one value per
//! cell:
//!
//! - **trinary**: `p > occupied_thresh` gives 100, else `p < free_thresh` gives 0,
//!   else -1.
//! - **scale**: a pixel whose alpha is below full gives -1. Otherwise
//!   `p > occupied_thresh` gives 100, `p < free_thresh` gives 0, and in between
//!   `(p - free_thresh) / (occupied_thresh - free_thresh) * 100`, rounded half to even
//!   (C's `rint`).
//! - **raw**: `v = round(shade * 255)`, with alpha, `negate` and the thresholds unused.
//!   `0 <= v <= 100` is published as `v`, any other value as -1.
//!
//! **Our three cell states** come from that nav2 value:
//!
//! | nav2 value | trinary | scale | raw |
//! | --- | --- | --- | --- |
//! | 0 | Free | Free | Free |
//! | 100 | Occupied | Occupied | Occupied |
//! | -1 | Unknown | Unknown | Unknown |
//! | 1..=99 | (never) | Unknown | `v/100 >= occupied_thresh`: Occupied, else `v/100 <= free_thresh`: Free, else Unknown |
//!
//! Why. In scale mode, 1..=99 is exactly the band between the two thresholds: the
//! map says the cell is neither free enough nor occupied enough. That is unknown, and
//! [`to_ground_truth`] treats unknown as impassable, so a simulated robot never drives
//! through a cell the map calls maybe-occupied. (The end points of the band round to 0
//! and 100 as in nav2, so p at a threshold is free or occupied.) In raw mode the
//! value is itself an occupancy percentage that nav2 passes on without thresholds;
//! we cut it with the descriptor's own thresholds (inclusive, so 0 and 100 stay free
//! and occupied). For a raw map with only 0, 100 and unknown, this is the identity.
//!
//! Newer nav2 (main since PR #5071 of 2025-04-24, kilted, and jazzy since its
//! 2025-05-29 sync) reads images differently: ImageMagick's grayscale conversion (a
//! weighted luma, not the channel mean), `p >= occupied_thresh` and `p <= free_thresh`
//! (inclusive), and alpha below 255 gives unknown in trinary mode too. For the usual
//! grey maps (pixels 0, 205, 254 and 255 under the usual thresholds) both readings
//! give the same cells (all four maps in `shared/maps/ros` load to the same counts
//! either way). This module follows the Humble reading, the long-term-support
//! release's; the differences above only matter for coloured or translucent images
//! and for pixels exactly at a threshold.

mod image;
mod yaml;

use std::path::{Path, PathBuf};

use crate::{Cell, CellState, GridGeometry, MapError, OccupancyGrid, WorldPoint};
use image::{Image, Pixel};
use yaml::{Entry, Node};

/// Resolution of the dungeon PNGs when nothing else is said (metres per pixel).
pub const DUNGEON_RESOLUTION_M: f64 = 0.04;
/// Dungeon luminance above this is free.
pub const DUNGEON_FREE_ABOVE: u8 = 150;
/// Dungeon luminance of the start marker.
pub const DUNGEON_START_MARKER: u8 = 208;

/// nav2's default for a descriptor without `occupied_thresh` (see the module docs).
const DEFAULT_OCCUPIED_THRESH: f64 = 0.65;
/// nav2's default for a descriptor without `free_thresh` (see the module docs).
const DEFAULT_FREE_THRESH: f64 = 0.196;

/// nav2's cell values (`nav2_util/occ_grid_values.hpp`).
const NAV2_UNKNOWN: i8 = -1;
const NAV2_FREE: i8 = 0;
const NAV2_OCCUPIED: i8 = 100;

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
    /// The `image` value as written; relative to the YAML's directory unless absolute.
    pub image: PathBuf,
    pub resolution_m: f64,
    pub origin: [f64; 3],
    pub negate: bool,
    pub occupied_thresh: f64,
    pub free_thresh: f64,
    pub mode: ThresholdMode,
}

/// map_server's `mode`: how pixels become cell values (see the module docs).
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

/// The top-level keys of one descriptor, for typed look-ups.
struct Descriptor<'a> {
    path: &'a Path,
    entries: Vec<Entry>,
}

impl Descriptor<'_> {
    /// The first entry of `key` (yaml-cpp's lookup finds the first).
    fn get(&self, key: &str) -> Option<&Entry> {
        self.entries.iter().find(|e| e.key == key)
    }

    fn bad(&self, key: &'static str, entry: &Entry, reason: impl std::fmt::Display) -> MapError {
        MapError::BadValue {
            path: self.path.to_owned(),
            key,
            reason: format!("line {}: {reason}", entry.line),
        }
    }

    fn missing(&self, key: &'static str) -> MapError {
        MapError::MissingKey {
            path: self.path.to_owned(),
            key,
        }
    }

    /// The scalar text of `key`, or an error saying what was found instead.
    fn scalar<'e>(&self, key: &'static str, entry: &'e Entry) -> Result<&'e str, MapError> {
        match &entry.value {
            Node::Scalar(text) => Ok(text),
            Node::Null => Err(self.bad(key, entry, "has no value")),
            Node::Seq(_) => Err(self.bad(key, entry, "expected a single value, found a list")),
            Node::Unsupported(what) => Err(self.bad(
                key,
                entry,
                format_args!("expected a single value, found {what}"),
            )),
        }
    }

    fn number_of(&self, key: &'static str, entry: &Entry, node: &Node) -> Result<f64, MapError> {
        match node {
            Node::Scalar(text) => parse_yaml_float(text)
                .ok_or_else(|| self.bad(key, entry, format_args!("{text:?} is not a number"))),
            Node::Null => Err(self.bad(key, entry, "expected a number, found no value")),
            Node::Seq(_) => Err(self.bad(key, entry, "expected a number, found a list")),
            Node::Unsupported(what) => {
                Err(self.bad(key, entry, format_args!("expected a number, found {what}")))
            }
        }
    }

    /// An optional finite number.
    fn finite(&self, key: &'static str) -> Result<Option<f64>, MapError> {
        let Some(entry) = self.get(key) else {
            return Ok(None);
        };
        let v = self.number_of(key, entry, &entry.value)?;
        if !v.is_finite() {
            return Err(self.bad(key, entry, format_args!("{v} is not finite")));
        }
        Ok(Some(v))
    }
}

/// A number as yaml-cpp reads one into a `double`: decimal with optional sign,
/// fraction and exponent, or `.inf`/`.nan` spelled the YAML way.
fn parse_yaml_float(text: &str) -> Option<f64> {
    let t = text.trim();
    let (sign, body) = match t.strip_prefix('-') {
        Some(rest) => (-1.0, rest),
        None => (1.0, t.strip_prefix('+').unwrap_or(t)),
    };
    if matches!(body, ".inf" | ".Inf" | ".INF") {
        return Some(sign * f64::INFINITY);
    }
    if matches!(t, ".nan" | ".NaN" | ".NAN") {
        return Some(f64::NAN);
    }
    // Rust also reads "inf", "nan" and "infinity"; a C++ stream does not.
    if !body.starts_with(|c: char| c.is_ascii_digit() || c == '.') {
        return None;
    }
    t.parse().ok()
}

/// An integer as yaml-cpp reads one into an `int` (decimal, `0x` hex, `0o`/`0` octal).
fn parse_yaml_int(text: &str) -> Option<i64> {
    let t = text.trim();
    let (negative, body) = match t.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, t.strip_prefix('+').unwrap_or(t)),
    };
    let magnitude = if let Some(hex) = body.strip_prefix("0x").or(body.strip_prefix("0X")) {
        i64::from_str_radix(hex, 16).ok()?
    } else if let Some(oct) = body.strip_prefix("0o") {
        i64::from_str_radix(oct, 8).ok()?
    } else if body.len() > 1 && body.starts_with('0') {
        i64::from_str_radix(&body[1..], 8).ok()?
    } else if !body.is_empty() && body.bytes().all(|b| b.is_ascii_digit()) {
        body.parse().ok()?
    } else {
        return None;
    };
    Some(if negative { -magnitude } else { magnitude })
}

/// A boolean as yaml-cpp reads one: y/n, yes/no, true/false, on/off, each in lower,
/// Capitalised or UPPER case.
fn parse_yaml_bool(text: &str) -> Option<bool> {
    let t = text.trim();
    let lower = t.to_ascii_lowercase();
    let value = match lower.as_str() {
        "y" | "yes" | "true" | "on" => true,
        "n" | "no" | "false" | "off" => false,
        _ => return None,
    };
    let mut capitalised = lower.clone();
    capitalised[..1].make_ascii_uppercase();
    (t == lower || t == capitalised || t == lower.to_ascii_uppercase()).then_some(value)
}

/// Parses a map_server YAML descriptor (the keys nav2 reads; unknown keys are ignored
/// as map_server does). `path` names the file in errors. See the module docs.
pub fn parse_map_server_yaml(path: &Path, text: &str) -> Result<MapServerMeta, MapError> {
    let entries = yaml::parse_document(text).map_err(|e| format_err(path, e.to_string()))?;
    let doc = Descriptor { path, entries };

    let entry = doc.get("image").ok_or_else(|| doc.missing("image"))?;
    let image = doc.scalar("image", entry)?;
    if image.is_empty() {
        return Err(doc.bad("image", entry, "the image path is empty"));
    }
    let image = PathBuf::from(image);

    let entry = doc
        .get("resolution")
        .ok_or_else(|| doc.missing("resolution"))?;
    let resolution_m = doc.number_of("resolution", entry, &entry.value)?;
    if !(resolution_m.is_finite() && resolution_m > 0.0) {
        return Err(doc.bad(
            "resolution",
            entry,
            format_args!("resolution {resolution_m} must be positive and finite"),
        ));
    }

    let entry = doc.get("origin").ok_or_else(|| doc.missing("origin"))?;
    let Node::Seq(items) = &entry.value else {
        return Err(doc.bad(
            "origin",
            entry,
            "origin must be a list of three numbers [x, y, yaw]",
        ));
    };
    let values = items
        .iter()
        .map(|item| doc.number_of("origin", entry, item))
        .collect::<Result<Vec<f64>, _>>()?;
    let [x, y, yaw] = values[..] else {
        return Err(doc.bad(
            "origin",
            entry,
            format_args!("origin must be [x, y, yaw], found {} numbers", values.len()),
        ));
    };
    if !(x.is_finite() && y.is_finite() && yaw.is_finite()) {
        return Err(doc.bad("origin", entry, "origin must be finite"));
    }

    let negate = match doc.get("negate") {
        None => false,
        Some(entry) => {
            let text = doc.scalar("negate", entry)?;
            parse_yaml_int(text)
                .map(|v| v != 0)
                .or_else(|| parse_yaml_bool(text))
                .ok_or_else(|| {
                    doc.bad(
                        "negate",
                        entry,
                        format_args!("{text:?} is neither an integer nor a boolean"),
                    )
                })?
        }
    };
    let occupied_thresh = doc
        .finite("occupied_thresh")?
        .unwrap_or(DEFAULT_OCCUPIED_THRESH);
    let free_thresh = doc.finite("free_thresh")?.unwrap_or(DEFAULT_FREE_THRESH);
    let mode = match doc.get("mode") {
        None => ThresholdMode::Trinary,
        Some(entry) => {
            let text = doc.scalar("mode", entry)?;
            match text.to_ascii_lowercase().as_str() {
                "trinary" => ThresholdMode::Trinary,
                "scale" => ThresholdMode::Scale,
                "raw" => ThresholdMode::Raw,
                _ => {
                    return Err(doc.bad(
                        "mode",
                        entry,
                        format_args!("unknown mode {text:?} (expected trinary, scale or raw)"),
                    ))
                }
            }
        }
    };
    Ok(MapServerMeta {
        image,
        resolution_m,
        origin: [x, y, yaw],
        negate,
        occupied_thresh,
        free_thresh,
        mode,
    })
}

/// Loads a map_server YAML and its image (see the module docs for the rules).
pub fn load_map_server(path: &Path) -> Result<MapFile, MapError> {
    let text = String::from_utf8(read(path)?).map_err(|_| format_err(path, "not UTF-8"))?;
    let meta = parse_map_server_yaml(path, &text)?;
    let image_path = if meta.image.is_absolute() {
        meta.image.clone()
    } else {
        path.parent().unwrap_or(Path::new("")).join(&meta.image)
    };
    let image = load_image(&image_path)?;
    let geometry = GridGeometry::new(
        image.width,
        image.height,
        meta.resolution_m,
        WorldPoint::new(meta.origin[0], meta.origin[1]),
    );
    let cells = image
        .grid_order()
        .map(|i| cell_state(nav2_cell_value(image.pixel(i), &meta), &meta))
        .collect();
    Ok(MapFile {
        grid: OccupancyGrid::from_cells(geometry, cells)?,
        origin_yaw_rad: meta.origin[2],
        starts: Vec::new(),
        source: path.to_owned(),
    })
}

/// The value nav2's map_server publishes for one pixel (Humble's `loadMapFromFile`).
fn nav2_cell_value(px: Pixel, meta: &MapServerMeta) -> i8 {
    let max = f64::from(px.max);
    let colour_shade = f64::from(px.colour_sum) / (3.0 * max);
    if meta.mode == ThresholdMode::Raw {
        let v = (f64::from(px.colour_sum) * 255.0 / (3.0 * max)).round();
        return if (0.0..=100.0).contains(&v) {
            v as i8
        } else {
            NAV2_UNKNOWN
        };
    }
    let shade = match (meta.mode, px.alpha) {
        (ThresholdMode::Scale, Some(a)) if a < px.max => return NAV2_UNKNOWN,
        (ThresholdMode::Trinary, Some(a)) => f64::from(px.colour_sum + u32::from(a)) / (4.0 * max),
        _ => colour_shade,
    };
    let p = if meta.negate { shade } else { 1.0 - shade };
    if p > meta.occupied_thresh {
        NAV2_OCCUPIED
    } else if p < meta.free_thresh {
        NAV2_FREE
    } else if meta.mode == ThresholdMode::Trinary {
        NAV2_UNKNOWN
    } else {
        let scaled = ((p - meta.free_thresh) / (meta.occupied_thresh - meta.free_thresh) * 100.0)
            .round_ties_even();
        if (0.0..=100.0).contains(&scaled) {
            scaled as i8
        } else {
            NAV2_UNKNOWN // free_thresh == occupied_thresh: 0 / 0
        }
    }
}

/// Our state for a nav2 cell value (the table in the module docs).
fn cell_state(value: i8, meta: &MapServerMeta) -> CellState {
    match value {
        NAV2_FREE => CellState::Free,
        NAV2_OCCUPIED => CellState::Occupied,
        1..=99 if meta.mode == ThresholdMode::Raw => {
            let p = f64::from(value) / 100.0;
            if p >= meta.occupied_thresh {
                CellState::Occupied
            } else if p <= meta.free_thresh {
                CellState::Free
            } else {
                CellState::Unknown
            }
        }
        _ => CellState::Unknown,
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
    for (i, pixel) in image.grid_order().enumerate() {
        let luminance = image.luminance(pixel);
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

fn load_image(path: &Path) -> Result<Image, MapError> {
    image::decode(path, &read(path)?)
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
        "image: {}\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        yaml_string(&image_name),
        g.resolution_m,
        g.origin.x_m,
        g.origin.y_m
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

/// A string as a YAML scalar: plain when that reads back unchanged, else double-quoted.
fn yaml_string(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-/+".contains(c))
        && !s.starts_with('-')
        && parse_yaml_float(s).is_none()
        && parse_yaml_bool(s).is_none()
        && !matches!(s, "~" | "null" | "Null" | "NULL");
    if plain {
        return s.to_owned();
    }
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if c.is_control() => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    use CellState::{Free, Occupied, Unknown};

    /// A scratch directory, removed on drop.
    struct Scratch(tempfile::TempDir);

    impl Scratch {
        fn new(name: &str) -> Self {
            let dir = tempfile::Builder::new()
                .prefix(&format!("aim-mapfile-{name}-"))
                .tempdir()
                .expect("temp dir");
            Self(dir)
        }

        fn write(&self, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
            let path = self.0.path().join(name);
            if let Some(parent) = path.parent() {
                std::fs::create_dir_all(parent).expect("dir");
            }
            std::fs::write(&path, bytes).expect("write");
            path
        }

        /// Writes `image` and a descriptor `yaml` (with `{image}` filled in) and loads it.
        fn load(&self, yaml: &str, image: &str, bytes: &[u8]) -> Result<MapFile, MapError> {
            self.write(image, bytes);
            load_map(&self.write("map.yaml", yaml), LoadOptions::default())
        }
    }

    const BASE: &str =
        "resolution: 0.05\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

    /// Cells in image order (top row first).
    fn image_order(map: &MapFile) -> Vec<CellState> {
        let (w, h) = (map.grid.width() as i32, map.grid.height() as i32);
        (0..h)
            .rev()
            .flat_map(|y| (0..w).map(move |x| map.grid.get(Cell::new(x, y))))
            .collect()
    }

    fn loaded(result: Result<MapFile, MapError>) -> Vec<CellState> {
        image_order(&result.unwrap_or_else(|e| panic!("{e}")))
    }

    fn png(
        width: u32,
        height: u32,
        colour: png::ColorType,
        depth: png::BitDepth,
        data: &[u8],
    ) -> Vec<u8> {
        png_with(width, height, colour, depth, data, |_| {})
    }

    fn png_with(
        width: u32,
        height: u32,
        colour: png::ColorType,
        depth: png::BitDepth,
        data: &[u8],
        setup: impl FnOnce(&mut png::Encoder<'_, &mut Vec<u8>>),
    ) -> Vec<u8> {
        let mut out = Vec::new();
        {
            let mut encoder = png::Encoder::new(&mut out, width, height);
            encoder.set_color(colour);
            encoder.set_depth(depth);
            setup(&mut encoder);
            let mut writer = encoder.write_header().expect("png header");
            writer.write_image_data(data).expect("png data");
        }
        out
    }

    fn meta(mode: ThresholdMode, negate: bool) -> MapServerMeta {
        MapServerMeta {
            image: PathBuf::from("a.pgm"),
            resolution_m: 0.05,
            origin: [0.0; 3],
            negate,
            occupied_thresh: 0.65,
            free_thresh: 0.196,
            mode,
        }
    }

    fn grey(v: u16) -> Pixel {
        Pixel {
            colour_sum: 3 * u32::from(v),
            alpha: None,
            max: 255,
        }
    }

    #[test]
    fn map_server_round_trip_keeps_cells_and_origin() {
        let dir = Scratch::new("round-trip");
        let g = GridGeometry::new(7, 5, 0.05, WorldPoint::new(-1.0, 2.5));
        let mut grid = OccupancyGrid::unknown(g);
        for x in 0..7 {
            grid.set(Cell::new(x, 1), Free);
            grid.set(Cell::new(x, 0), Occupied);
        }
        grid.set(Cell::new(3, 4), Free);
        // A name that needs quoting in YAML.
        for name in ["room.yaml", "my room #2.yaml"] {
            let yaml = dir.0.path().join(name);
            write_map_server(&grid, &yaml).expect("write");
            let back = load_map(&yaml, LoadOptions::default()).expect("read");
            assert_eq!(back.grid, grid);
            assert_eq!(back.origin_yaw_rad, 0.0);
        }
    }

    #[test]
    fn negate_accepts_bool_and_int() {
        let dir = Scratch::new("negate");
        let image = b"P2 2 1 255 0 255";
        let plain = [Occupied, Free];
        let inverted = [Free, Occupied];
        for (value, want) in [
            ("0", plain),
            ("1", inverted),
            ("false", plain),
            ("true", inverted),
            ("False", plain),
            ("TRUE", inverted),
            ("no", plain),
            ("yes", inverted),
            ("off", plain),
            ("on", inverted),
            ("\"1\"", inverted),
            ("0x0", plain),
        ] {
            let yaml = format!("image: a.pgm\n{BASE}negate: {value}\n");
            assert_eq!(
                loaded(dir.load(&yaml, "a.pgm", image)),
                want,
                "negate: {value}"
            );
        }
        let no_negate = format!("image: a.pgm\n{BASE}");
        assert_eq!(loaded(dir.load(&no_negate, "a.pgm", image)), plain);
        for value in ["1.0", "maybe", "tRUE", "", "[1]"] {
            let yaml = format!("image: a.pgm\n{BASE}negate: {value}\n");
            let e = dir.load(&yaml, "a.pgm", image).expect_err(value);
            assert!(
                matches!(&e, MapError::BadValue { key: "negate", path, .. } if path.ends_with("map.yaml")),
                "negate: {value:?} gives {e}"
            );
        }
    }

    #[test]
    fn origin_as_flow_or_block_list() {
        let dir = Scratch::new("origin");
        for origin in [
            "origin: [-10.0, 2.5, 0.5]",
            "origin: [-10, 2.5, 0.5] # x, y, yaw",
            "origin:\n  - -10.0\n  - 2.5\n  - 0.5",
            "origin:\n- -10.0\n- 2.5 # y\n- 0.5",
            "origin:   [ -10.0,\n    2.5,\n    0.5 ]",
            "origin: [\"-10.000\", '2.500', 0.5]",
            "origin: [-1e1, +2.5, .5]",
        ] {
            let yaml = format!("image: a.pgm\nresolution: 0.05\n{origin}\nnegate: 0\n");
            let map = dir
                .load(&yaml, "a.pgm", b"P2 1 1 255 0")
                .unwrap_or_else(|e| panic!("{origin}: {e}"));
            let o = map.grid.geometry().origin;
            assert_eq!(
                (o.x_m, o.y_m, map.origin_yaw_rad),
                (-10.0, 2.5, 0.5),
                "{origin}"
            );
        }
        for (origin, needle) in [
            ("origin: [0, 0]", "found 2 numbers"),
            ("origin: [0, 0, 0, 0]", "found 4 numbers"),
            ("origin: 0", "list of three numbers"),
            (
                "origin:\n  - 0\n  - zero\n  - 0",
                "\"zero\" is not a number",
            ),
            ("origin: [0, .nan, 0]", "finite"),
            ("origin:\n  x: 0", "list of three numbers"),
        ] {
            let yaml = format!("image: a.pgm\nresolution: 0.05\n{origin}\n");
            let e = dir.load(&yaml, "a.pgm", b"P2 1 1 255 0").expect_err(origin);
            assert!(
                matches!(e, MapError::BadValue { key: "origin", .. })
                    && e.to_string().contains(needle),
                "{origin:?}: {e}"
            );
        }
    }

    #[test]
    fn hash_in_quoted_image_path_is_not_a_comment() {
        let dir = Scratch::new("hash");
        dir.write("my#map.pgm", b"P2 1 1 255 0");
        dir.write("plain.pgm", b"P2 1 1 255 254");
        for (image, want) in [
            ("image: \"my#map.pgm\"", Occupied),
            ("image: 'my#map.pgm' # a comment", Occupied),
            ("image: \"my#map.pgm\"   #comment", Occupied),
            // YAML only starts a comment at a `#` after whitespace.
            ("image: my#map.pgm", Occupied),
            ("image: plain.pgm # a comment", Free),
            ("image: plain.pgm\t# a comment", Free),
            ("image: 'plain.pgm'", Free),
        ] {
            let yaml =
                format!("# header comment\n{image}\nresolution: 0.05 # m\norigin: [0, 0, 0] # o\n");
            let map = load_map(&dir.write("map.yaml", yaml), LoadOptions::default())
                .unwrap_or_else(|e| panic!("{image}: {e}"));
            assert_eq!(image_order(&map), [want], "{image}");
        }
        let m = parse_map_server_yaml(
            Path::new("x.yaml"),
            "image: 'a # b.pgm'\nresolution: 1\norigin: [0, 0, 0]\n",
        )
        .expect("valid");
        assert_eq!(m.image, PathBuf::from("a # b.pgm"));
    }

    #[test]
    fn trinary_is_the_default_with_strict_nav2_thresholds() {
        // p = (255 - v) / 255: 89 -> 0.651 (> 0.65), 90 -> 0.647, 205 -> 0.19608
        // (not < 0.196), 206 -> 0.192.
        let values = [0u16, 89, 90, 150, 205, 206, 254, 255];
        let trinary = meta(ThresholdMode::Trinary, false);
        let got: Vec<i8> = values
            .iter()
            .map(|&v| nav2_cell_value(grey(v), &trinary))
            .collect();
        assert_eq!(got, [100, 100, -1, -1, -1, 0, 0, 0]);
        // negate: p = v / 255.
        let negated = meta(ThresholdMode::Trinary, true);
        let got: Vec<i8> = values
            .iter()
            .map(|&v| nav2_cell_value(grey(v), &negated))
            .collect();
        assert_eq!(got, [0, -1, -1, -1, 100, 100, 100, 100]);

        let dir = Scratch::new("trinary");
        let image = format!("P2 8 1 255 {}", values.map(|v| v.to_string()).join(" "));
        let want = [
            Occupied, Occupied, Unknown, Unknown, Unknown, Free, Free, Free,
        ];
        for mode in ["", "mode: trinary\n", "mode: Trinary\n", "mode: TRINARY\n"] {
            let yaml = format!("image: a.pgm\n{mode}{BASE}negate: 0\n");
            assert_eq!(
                loaded(dir.load(&yaml, "a.pgm", image.as_bytes())),
                want,
                "{mode:?}"
            );
        }
        let yaml = format!("image: a.pgm\nmode: fancy\n{BASE}");
        let e = dir
            .load(&yaml, "a.pgm", image.as_bytes())
            .expect_err("bad mode");
        assert!(matches!(e, MapError::BadValue { key: "mode", .. }), "{e}");
    }

    #[test]
    fn scale_mode_scales_between_thresholds_and_alpha_is_unknown() {
        let scale = meta(ThresholdMode::Scale, false);
        // 90: (0.647 - 0.196) / 0.454 * 100 = 99.4 -> 99; 150: 47.5 -> 48;
        // 205: 0.017 -> 0, so the band's end is free.
        let values = [0u16, 89, 90, 150, 205, 206, 255];
        let got: Vec<i8> = values
            .iter()
            .map(|&v| nav2_cell_value(grey(v), &scale))
            .collect();
        assert_eq!(got, [100, 100, 99, 48, 0, 0, 0]);
        let states: Vec<CellState> = got.iter().map(|&v| cell_state(v, &scale)).collect();
        assert_eq!(
            states,
            [Occupied, Occupied, Unknown, Unknown, Free, Free, Free]
        );
        // Any transparency is unknown in scale mode, even black.
        let translucent = |v: u16, a: u16| Pixel {
            alpha: Some(a),
            ..grey(v)
        };
        assert_eq!(nav2_cell_value(translucent(0, 254), &scale), -1);
        assert_eq!(nav2_cell_value(translucent(0, 255), &scale), 100);
        // free_thresh == occupied_thresh leaves no band: 0 / 0 is unknown.
        let flat = MapServerMeta {
            free_thresh: 0.5,
            occupied_thresh: 0.5,
            ..scale.clone()
        };
        assert_eq!(
            nav2_cell_value(
                Pixel {
                    colour_sum: 3 * 51,
                    alpha: None,
                    max: 102
                },
                &flat
            ),
            -1
        );

        let dir = Scratch::new("scale");
        let image = png(
            4,
            1,
            png::ColorType::GrayscaleAlpha,
            png::BitDepth::Eight,
            &[0, 255, 0, 128, 150, 255, 254, 255],
        );
        let yaml = format!("image: a.png\nmode: scale\n{BASE}negate: 0\n");
        assert_eq!(
            loaded(dir.load(&yaml, "a.png", &image)),
            [Occupied, Unknown, Unknown, Free]
        );
        let yaml = format!("image: a.png\nmode: scale\n{BASE}negate: 1\n");
        assert_eq!(
            loaded(dir.load(&yaml, "a.png", &image)),
            [Free, Unknown, Unknown, Occupied]
        );
    }

    #[test]
    fn raw_mode_uses_pixel_values_as_cell_values() {
        let raw = meta(ThresholdMode::Raw, false);
        let values = [0u16, 19, 20, 50, 65, 100, 101, 205, 255];
        let got: Vec<i8> = values
            .iter()
            .map(|&v| nav2_cell_value(grey(v), &raw))
            .collect();
        assert_eq!(got, [0, 19, 20, 50, 65, 100, -1, -1, -1]);
        let dir = Scratch::new("raw");
        let image = format!("P2 9 1 255 {}", values.map(|v| v.to_string()).join(" "));
        let want = [
            Free, Free, Unknown, Unknown, Occupied, Occupied, Unknown, Unknown, Unknown,
        ];
        // negate does not apply to raw values.
        for negate in ["0", "1"] {
            let yaml = format!("image: a.pgm\nmode: raw\n{BASE}negate: {negate}\n");
            assert_eq!(loaded(dir.load(&yaml, "a.pgm", image.as_bytes())), want);
        }
        // Raw values of other bit depths are round(shade * 255): 16-bit 100 * 257 is 100.
        let yaml = format!("image: b.pgm\nmode: raw\n{BASE}");
        let image = [
            b"P5 3 1 65535\n".as_slice(),
            &[0x64, 0x64, 0, 0, 0xff, 0xff],
        ]
        .concat();
        assert_eq!(
            loaded(dir.load(&yaml, "b.pgm", &image)),
            [Occupied, Free, Unknown]
        );
    }

    #[test]
    fn pgm_plain_and_binary_with_comments_maxval_and_whitespace() {
        let dir = Scratch::new("pgm");
        let yaml = |image: &str| format!("image: {image}\n{BASE}negate: 0\n");
        // P2, maxval 15: 13 -> p = 2/15 (free), 12 -> p = 0.2 (unknown), 5 -> 0.667.
        let p2 = b"P2\n# a comment\n  4\t\t# width\n\n\r\n 1\n# between\n15\n0   15\n\n12\t5\n";
        assert_eq!(
            loaded(dir.load(&yaml("a.pgm"), "a.pgm", p2)),
            [Occupied, Free, Unknown, Occupied]
        );
        // P5, 16-bit big-endian: 0x3333 is shade 0.2, 0xcccc shade 0.8.
        let p5 = [
            b"P5 # CREATOR: test\n4 # w\n1\n65535\n".as_slice(),
            &[0, 0, 0xff, 0xff, 0x33, 0x33, 0xcc, 0xcc],
        ]
        .concat();
        assert_eq!(
            loaded(dir.load(&yaml("b.pgm"), "b.pgm", &p5)),
            [Occupied, Free, Occupied, Unknown]
        );
        // P5 8-bit, two rows: the top image row is the grid's last row.
        let p5 = [b"P5\t2  2\t255\n".as_slice(), &[0, 254, 205, 0]].concat();
        let map = dir.load(&yaml("c.pgm"), "c.pgm", &p5).expect("c.pgm");
        assert_eq!(map.grid.get(Cell::new(0, 1)), Occupied);
        assert_eq!(map.grid.get(Cell::new(1, 1)), Free);
        assert_eq!(map.grid.get(Cell::new(0, 0)), Unknown);
        // The format comes from the bytes: a PNG named .pgm still loads.
        let png = png(1, 1, png::ColorType::Grayscale, png::BitDepth::Eight, &[0]);
        assert_eq!(loaded(dir.load(&yaml("d.pgm"), "d.pgm", &png)), [Occupied]);
        // PPM and PBM too.
        assert_eq!(
            loaded(dir.load(&yaml("e.ppm"), "e.ppm", b"P3 2 1 255 255 0 0 254 254 254")),
            [Occupied, Free]
        );
        assert_eq!(
            loaded(dir.load(&yaml("f.pbm"), "f.pbm", b"P1 2 1 10")),
            [Occupied, Free]
        );
    }

    #[test]
    fn png_grey_grey_alpha_rgb_rgba_follow_nav2() {
        use png::{BitDepth, ColorType};
        let dir = Scratch::new("png");
        let trinary = format!("image: a.png\n{BASE}negate: 0\n");
        let scale = format!("image: a.png\nmode: scale\n{BASE}negate: 0\n");
        let check = |yaml: &str, bytes: Vec<u8>, want: &[CellState]| {
            assert_eq!(loaded(dir.load(yaml, "a.png", &bytes)), want);
        };
        check(
            &trinary,
            png(3, 1, ColorType::Grayscale, BitDepth::Eight, &[0, 254, 205]),
            &[Occupied, Free, Unknown],
        );
        check(
            &trinary,
            png(
                2,
                1,
                ColorType::Grayscale,
                BitDepth::Sixteen,
                &[0, 0, 0xff, 0xff],
            ),
            &[Occupied, Free],
        );
        check(
            &trinary,
            png(2, 1, ColorType::Grayscale, BitDepth::One, &[0b0100_0000]),
            &[Occupied, Free],
        );
        // RGB: the plain mean of the channels. Red is mean 85 (p = 0.667, occupied);
        // cyan is mean 170 (p = 0.333, unknown); grey 200 is p = 0.216 (unknown).
        let rgb = [255, 0, 0, 0, 255, 255, 254, 254, 254, 200, 200, 200];
        check(
            &trinary,
            png(4, 1, ColorType::Rgb, BitDepth::Eight, &rgb),
            &[Occupied, Unknown, Free, Unknown],
        );
        // RGBA in trinary mode averages alpha in: opaque 200 is (600 + 255) / 4 =
        // 213.75 (free); opaque black 63.75 (occupied); transparent white 190.5
        // (unknown); transparent black 0 (occupied).
        let rgba = [
            200, 200, 200, 255, 0, 0, 0, 255, 255, 255, 255, 0, 0, 0, 0, 0,
        ];
        check(
            &trinary,
            png(4, 1, ColorType::Rgba, BitDepth::Eight, &rgba),
            &[Free, Occupied, Unknown, Occupied],
        );
        // Scale mode ignores alpha in the shade but makes any transparency unknown.
        check(
            &scale,
            png(4, 1, ColorType::Rgba, BitDepth::Eight, &rgba),
            &[Unknown, Occupied, Unknown, Unknown],
        );
        // Grey + alpha: (3 * 254 + 0) / 4 = 190.5 (unknown) and (0 + 255) / 4 (occupied).
        let ga = [254, 0, 0, 255, 254, 255];
        check(
            &trinary,
            png(3, 1, ColorType::GrayscaleAlpha, BitDepth::Eight, &ga),
            &[Unknown, Occupied, Free],
        );
        check(
            &scale,
            png(3, 1, ColorType::GrayscaleAlpha, BitDepth::Eight, &ga),
            &[Unknown, Occupied, Free],
        );
        // A palette with a transparency chunk becomes RGBA.
        let palette = png_with(2, 1, ColorType::Indexed, BitDepth::Eight, &[0, 1], |e| {
            e.set_palette(vec![0, 0, 0, 254, 254, 254]);
            e.set_trns(vec![255, 0]);
        });
        check(&trinary, palette.clone(), &[Occupied, Unknown]);
        check(&scale, palette, &[Occupied, Unknown]);
    }

    #[test]
    fn image_paths_resolve_against_the_yaml_directory() {
        let dir = Scratch::new("paths");
        dir.write("maps/sub/a.pgm", b"P2 1 1 255 0");
        let yaml = dir.write("maps/m.yaml", format!("image: sub/a.pgm\n{BASE}"));
        let map = load_map(&yaml, LoadOptions::default()).expect("relative");
        assert_eq!(image_order(&map), [Occupied]);
        assert_eq!(map.source, yaml);
        let absolute = dir.0.path().join("maps/sub/a.pgm");
        let yaml = dir.write(
            "elsewhere/m.yaml",
            format!(
                "image: {}\n{BASE}",
                yaml_string(&absolute.to_string_lossy())
            ),
        );
        let map = load_map(&yaml, LoadOptions::default()).expect("absolute");
        assert_eq!(image_order(&map), [Occupied]);
        // The image is looked for beside the YAML, not in the working directory.
        let yaml = dir.write("elsewhere/n.yaml", format!("image: sub/a.pgm\n{BASE}"));
        let e = load_map(&yaml, LoadOptions::default()).expect_err("not beside");
        assert!(
            matches!(&e, MapError::Io { path, .. } if path.ends_with("elsewhere/sub/a.pgm")),
            "{e}"
        );
    }

    #[test]
    fn missing_keys_and_bad_values_are_typed_errors() {
        let p = Path::new("dir/x.yaml");
        let full = "image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n";
        for key in ["image", "resolution", "origin"] {
            let text: String = full
                .lines()
                .filter(|l| !l.starts_with(key))
                .map(|l| format!("{l}\n"))
                .collect();
            let e = parse_map_server_yaml(p, &text).expect_err(key);
            assert!(
                matches!(&e, MapError::MissingKey { key: k, .. } if *k == key),
                "{e}"
            );
            let msg = e.to_string();
            assert!(msg.contains("dir/x.yaml") && msg.contains(key), "{msg}");
        }
        assert!(matches!(
            parse_map_server_yaml(p, ""),
            Err(MapError::MissingKey { key: "image", .. })
        ));
        for (text, key, needle) in [
            (
                "image: a.pgm\nresolution: abc\norigin: [0,0,0]",
                "resolution",
                "not a number",
            ),
            (
                "image: a.pgm\nresolution: -1\norigin: [0,0,0]",
                "resolution",
                "positive",
            ),
            (
                "image: a.pgm\nresolution: inf\norigin: [0,0,0]",
                "resolution",
                "not a number",
            ),
            (
                "image: a.pgm\nresolution: .inf\norigin: [0,0,0]",
                "resolution",
                "positive and finite",
            ),
            (
                "image: a.pgm\nresolution:\norigin: [0,0,0]",
                "resolution",
                "no value",
            ),
            (
                "image: a.pgm\nresolution: [1]\norigin: [0,0,0]",
                "resolution",
                "a list",
            ),
            (
                "image: \"\"\nresolution: 1\norigin: [0,0,0]",
                "image",
                "empty",
            ),
            (
                "image:\nresolution: 1\norigin: [0,0,0]",
                "image",
                "no value",
            ),
            (
                "image: [a, b]\nresolution: 1\norigin: [0,0,0]",
                "image",
                "a list",
            ),
            (
                "image: a.pgm\nresolution: 1\norigin: [0,0,0]\noccupied_thresh: high",
                "occupied_thresh",
                "not a number",
            ),
            (
                "image: a.pgm\nresolution: 1\norigin: [0,0,0]\nfree_thresh: .nan",
                "free_thresh",
                "not finite",
            ),
            (
                "image: a.pgm\nresolution: 1\norigin: [0,0,0]\nmode: [raw]",
                "mode",
                "a list",
            ),
        ] {
            let e = parse_map_server_yaml(p, text).expect_err(text);
            let msg = e.to_string();
            assert!(
                matches!(&e, MapError::BadValue { key: k, .. } if *k == key)
                    && msg.contains(needle)
                    && msg.contains("dir/x.yaml")
                    && msg.contains("line "),
                "{text:?}: {msg}"
            );
        }
        // Text that is not YAML of this shape is a format error with its line.
        let e = parse_map_server_yaml(p, "image: \"a.pgm\nresolution: 1\n").expect_err("quote");
        assert!(
            matches!(e, MapError::Format { .. }) && e.to_string().contains("line 1"),
            "{e}"
        );
        // The first of duplicate keys counts; unknown keys and nested values are ignored.
        let m = parse_map_server_yaml(
            p,
            "image: a.pgm\nresolution: 0.05\nresolution: 9\norigin: [1, 2, 3]\nmeta:\n  by: me\n  tags: [a, b]\n",
        )
        .expect("valid");
        assert_eq!((m.resolution_m, m.origin), (0.05, [1.0, 2.0, 3.0]));
        assert_eq!(
            (m.negate, m.occupied_thresh, m.free_thresh),
            (false, 0.65, 0.196)
        );
        assert_eq!(m.mode, ThresholdMode::Trinary);
    }

    #[test]
    fn broken_files_are_errors_not_panics() {
        let dir = Scratch::new("broken");
        let yaml = format!("image: a.img\nmode: scale\n{BASE}negate: 1\n");
        let yaml_path = dir.write("map.yaml", &yaml);
        // (image, trailing bytes it can lose and still be whole: a PNG's IEND chunk)
        let images = [
            (
                b"P5 # c\n3 2\n65535\n\x00\x01\x02\x03\x04\x05\x06\x07\x08\x09\x0a\x0b".to_vec(),
                0,
            ),
            (b"P2 3 2 15 1 2 3 4 5 6".to_vec(), 0),
            (
                png(2, 2, png::ColorType::Rgba, png::BitDepth::Sixteen, &[7; 32]),
                12,
            ),
        ];
        for (image, optional_tail) in &images {
            for cut in 0..image.len() {
                dir.write("a.img", &image[..cut]);
                let result = load_map(&yaml_path, LoadOptions::default());
                if cut < image.len() - optional_tail {
                    assert!(result.is_err(), "cut at {cut}");
                }
            }
            dir.write("a.img", image);
            load_map(&yaml_path, LoadOptions::default()).expect("whole image loads");
        }
        for cut in 0..yaml.len() {
            let _ = parse_map_server_yaml(&yaml_path, &yaml[..cut]);
        }
        dir.write("a.img", b"GIF89a");
        let e = load_map(&yaml_path, LoadOptions::default()).expect_err("gif");
        assert!(e.to_string().contains("a.img"), "{e}");
        let e =
            load_map(&dir.0.path().join("none.yaml"), LoadOptions::default()).expect_err("missing");
        assert!(matches!(e, MapError::Io { .. }), "{e}");
    }

    fn shared_maps(sub: &str) -> Option<PathBuf> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../shared/maps")
            .join(sub);
        if dir.is_dir() {
            Some(dir)
        } else {
            eprintln!("SKIPPED: {} does not exist", dir.display());
            None
        }
    }

    fn yaml_files(dir: &Path, out: &mut Vec<PathBuf>) {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .expect("read dir")
            .map(|e| e.expect("dir entry").path())
            .collect();
        entries.sort();
        for path in entries {
            if path.is_dir() {
                yaml_files(&path, out);
            } else if matches!(extension(&path).as_str(), "yaml" | "yml") {
                out.push(path);
            }
        }
    }

    #[test]
    fn every_shared_ros_map_loads() {
        let Some(ros) = shared_maps("ros") else {
            return;
        };
        let mut files = Vec::new();
        yaml_files(&ros, &mut files);
        assert!(!files.is_empty(), "no YAML under {}", ros.display());
        // Free / occupied / unknown under each YAML's thresholds (maps/ros/SOURCE.md).
        let published = [
            ("nav2_bringup/depot.yaml", (179_481, 5_947, 0)),
            ("nav2_bringup/tb3_sandbox.yaml", (7_903, 870, 138_683)),
            ("nav2_bringup/warehouse.yaml", (1_422_292, 30_951, 230_801)),
            ("turtlebot3_navigation2/map.yaml", (7_939, 795, 138_722)),
        ];
        for path in &files {
            let map = load_map(path, LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
            let counts = (
                map.grid.count(Free),
                map.grid.count(Occupied),
                map.grid.count(Unknown),
            );
            eprintln!(
                "{}: {} x {}, {counts:?}",
                path.display(),
                map.grid.width(),
                map.grid.height()
            );
            assert!(
                counts.0 > 0 && counts.1 > 0,
                "{}: {counts:?}",
                path.display()
            );
            if let Some((_, want)) = published.iter().find(|(name, _)| path.ends_with(name)) {
                assert_eq!(counts, *want, "{}", path.display());
            }
        }
    }

    #[test]
    fn shared_dungeon_pngs_load() {
        let Some(dungeon) = shared_maps("dungeon") else {
            return;
        };
        let csv = std::fs::read_to_string(dungeon.join("free_area.csv")).expect("free_area.csv");
        let mut checked = 0;
        for line in csv.lines().filter(|l| l.starts_with("test,")).step_by(6) {
            let f: Vec<&str> = line.split(',').collect();
            let path = dungeon.join("test").join(f[1]);
            let map = load_map(&path, LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
            let free: usize = f[2].parse().expect("free_px");
            let obstacle: usize = f[3].parse().expect("obstacle_px");
            assert_eq!((map.grid.width(), map.grid.height()), (640, 480));
            assert_eq!(map.grid.count(Free), free, "{}", f[1]);
            assert_eq!(map.grid.count(Occupied), obstacle, "{}", f[1]);
            assert_eq!(map.starts.len(), 1, "{}: the start marker", f[1]);
            checked += 1;
        }
        assert_eq!(checked, 10);
    }

    #[test]
    fn ground_truth_resampling_keeps_thin_walls() {
        // 0.05 m source with a one-pixel wall; 0.1 m target must keep it.
        let g = GridGeometry::new(40, 40, 0.05, WorldPoint::default());
        let mut grid = OccupancyGrid::filled(g, Free);
        for y in 0..40 {
            grid.set(Cell::new(21, y), Occupied);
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
            assert_ne!(truth.grid.get(c), Free, "wall survives at {c:?}");
        }
        let free = truth.grid.count(Free) as f64 * 0.01;
        assert!(
            free > 3.2 && free < 4.0,
            "about 2 m x 2 m minus the wall, got {free}"
        );
    }
}
