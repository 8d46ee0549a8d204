//! Decoding map images: the Netpbm family (PBM, PGM, PPM, plain and binary, any
//! maxval up to 65535) and PNG (grey, grey+alpha, RGB, RGBA, palette, 1 to 16 bits).
//! The format is recognised by its first bytes, not by the file name, as ImageMagick
//! (nav2's image reader) does.

use std::path::Path;

use crate::MapError;

/// A decoded image at its own precision.
pub(super) struct Image {
    pub width: u32,
    pub height: u32,
    /// Samples per pixel: 1 grey, 2 grey + alpha, 3 RGB, 4 RGBA.
    channels: usize,
    /// The value of a full-intensity sample (255, 65535 or a Netpbm maxval).
    max: u16,
    /// Row-major samples, top row first, channels interleaved.
    samples: Vec<u16>,
}

/// One pixel as map_server sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Pixel {
    /// Red + green + blue (a grey sample counts for all three).
    pub colour_sum: u32,
    /// The alpha sample when the image has an alpha channel.
    pub alpha: Option<u16>,
    /// Full intensity of one sample.
    pub max: u16,
}

impl Image {
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }

    pub fn pixel(&self, index: usize) -> Pixel {
        let s = &self.samples[index * self.channels..(index + 1) * self.channels];
        let (colour_sum, alpha) = match *s {
            [v] => (3 * u32::from(v), None),
            [v, a] => (3 * u32::from(v), Some(a)),
            [r, g, b] => (u32::from(r) + u32::from(g) + u32::from(b), None),
            [r, g, b, a, ..] => (u32::from(r) + u32::from(g) + u32::from(b), Some(a)),
            [] => (0, None),
        };
        Pixel {
            colour_sum,
            alpha,
            max: self.max,
        }
    }

    /// ITU-R 709 luminance (scikit-image's rgb2gray weights) on 0..255, truncated,
    /// alpha ignored: how the dungeon maps' own loader reads a pixel.
    pub fn luminance(&self, index: usize) -> u8 {
        let s = &self.samples[index * self.channels..(index + 1) * self.channels];
        let (r, g, b) = match *s {
            [v] | [v, _] => (v, v, v),
            [r, g, b, ..] => (r, g, b),
            [] => (0, 0, 0),
        };
        let weighted = 0.2125 * f64::from(r) + 0.7154 * f64::from(g) + 0.0721 * f64::from(b);
        let scaled = if self.max == 255 {
            weighted
        } else {
            weighted * 255.0 / f64::from(self.max)
        };
        (scaled + 1e-6).floor().clamp(0.0, 255.0) as u8
    }

    /// Pixel indices in grid order: bottom image row first.
    pub fn grid_order(&self) -> impl Iterator<Item = usize> + '_ {
        let w = self.width as usize;
        (0..self.height as usize)
            .rev()
            .flat_map(move |row| row * w..(row + 1) * w)
    }
}

fn format_err(path: &Path, reason: impl Into<String>) -> MapError {
    MapError::Format {
        path: path.to_owned(),
        reason: reason.into(),
    }
}

/// Decodes a PNG or Netpbm image, recognised by its signature.
pub(super) fn decode(path: &Path, bytes: &[u8]) -> Result<Image, MapError> {
    match bytes {
        [0x89, b'P', b'N', b'G', ..] => decode_png(path, bytes),
        [b'P', b'1'..=b'6', ..] => decode_netpbm(path, bytes),
        [] => Err(format_err(path, "the image file is empty")),
        _ => Err(format_err(
            path,
            "not a PNG or Netpbm (PGM, PPM, PBM) image",
        )),
    }
}

/// Reads Netpbm headers and plain rasters: whitespace-separated decimal numbers,
/// `#` comments to the end of the line.
struct Tokens<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl Tokens<'_> {
    fn skip_space_and_comments(&mut self) {
        while let Some(&b) = self.bytes.get(self.pos) {
            if b == b'#' {
                while !matches!(self.bytes.get(self.pos), None | Some(b'\n' | b'\r')) {
                    self.pos += 1;
                }
            } else if b.is_ascii_whitespace() {
                self.pos += 1;
            } else {
                return;
            }
        }
    }

    /// The next unsigned number; `what` names it in errors.
    fn number(&mut self, what: &str) -> Result<u32, String> {
        self.skip_space_and_comments();
        let start = self.pos;
        let mut value: u64 = 0;
        while let Some(&b) = self.bytes.get(self.pos).filter(|b| b.is_ascii_digit()) {
            value = value * 10 + u64::from(b - b'0');
            if value > u64::from(u32::MAX) {
                return Err(format!("{what} is too large"));
            }
            self.pos += 1;
        }
        match self.bytes.get(self.pos) {
            _ if self.pos == start => Err(match self.bytes.get(self.pos) {
                None => format!("the file ends before the {what}"),
                Some(&b) => format!("expected the {what}, found {:?}", char::from(b)),
            }),
            None => Ok(value as u32),
            Some(&b) if b.is_ascii_whitespace() || b == b'#' => Ok(value as u32),
            Some(&b) => Err(format!("bad character {:?} in the {what}", char::from(b))),
        }
    }

    /// The next `0` or `1` of a plain PBM (digits need not be separated).
    fn bit(&mut self) -> Result<u16, String> {
        self.skip_space_and_comments();
        match self.bytes.get(self.pos) {
            Some(&b @ (b'0' | b'1')) => {
                self.pos += 1;
                Ok(u16::from(b - b'0'))
            }
            None => Err("the file ends inside the pixel data".to_owned()),
            Some(&b) => Err(format!(
                "expected 0 or 1 in the pixel data, found {:?}",
                char::from(b)
            )),
        }
    }
}

fn decode_netpbm(path: &Path, bytes: &[u8]) -> Result<Image, MapError> {
    let kind = bytes[1];
    let (name, channels, plain, bitmap) = match kind {
        b'1' => ("PBM", 1, true, true),
        b'2' => ("PGM", 1, true, false),
        b'3' => ("PPM", 3, true, false),
        b'4' => ("PBM", 1, false, true),
        b'5' => ("PGM", 1, false, false),
        _ => ("PPM", 3, false, false),
    };
    let err = |reason: String| format_err(path, format!("{name} (P{}): {reason}", kind - b'0'));
    let mut tokens = Tokens { bytes, pos: 2 };
    let width = tokens.number("width").map_err(err)?;
    let height = tokens.number("height").map_err(err)?;
    let maxval = if bitmap {
        1
    } else {
        tokens.number("maxval").map_err(err)?
    };
    if width == 0 || height == 0 || width > i32::MAX as u32 || height > i32::MAX as u32 {
        return Err(err(format!("bad size {width} x {height}")));
    }
    let max = u16::try_from(maxval)
        .ok()
        .filter(|&m| m > 0)
        .ok_or_else(|| err(format!("maxval {maxval} is not in 1..=65535")))?;
    let pixels = (width as usize)
        .checked_mul(height as usize)
        .ok_or_else(|| err(format!("bad size {width} x {height}")))?;
    let count = pixels * channels;
    // Samples above maxval are clamped to it.
    let mut samples = Vec::with_capacity(count.min(bytes.len()));
    if plain {
        for _ in 0..count {
            let v = if bitmap {
                // PBM 1 is black; as a grey sample that is 0.
                1 - tokens.bit().map_err(err)?
            } else {
                tokens.number("pixel data").map_err(err)?.min(maxval) as u16
            };
            samples.push(v);
        }
    } else {
        // Exactly one whitespace byte ends the header (a comment before it is
        // skipped, as libnetpbm does).
        if bytes.get(tokens.pos) == Some(&b'#') {
            while !matches!(bytes.get(tokens.pos), None | Some(b'\n' | b'\r')) {
                tokens.pos += 1;
            }
        }
        match bytes.get(tokens.pos) {
            Some(b) if b.is_ascii_whitespace() => tokens.pos += 1,
            None => return Err(err("the file ends before the pixel data".to_owned())),
            Some(&b) => {
                return Err(err(format!(
                    "expected whitespace after the header, found {:?}",
                    char::from(b)
                )))
            }
        }
        let data = &bytes[tokens.pos..];
        if bitmap {
            let row_bytes = (width as usize).div_ceil(8);
            let need = row_bytes * height as usize;
            let data = data.get(..need).ok_or_else(|| {
                err(format!(
                    "the pixel data holds {} of {need} bytes",
                    data.len()
                ))
            })?;
            for row in data.chunks_exact(row_bytes) {
                samples.extend(
                    (0..width as usize).map(|x| u16::from((row[x / 8] >> (7 - x % 8)) & 1 == 0)),
                );
            }
        } else {
            let wide = maxval > 255;
            let need = count * if wide { 2 } else { 1 };
            let data = data.get(..need).ok_or_else(|| {
                err(format!(
                    "the pixel data holds {} of {need} bytes",
                    data.len()
                ))
            })?;
            if wide {
                samples.extend(
                    data.chunks_exact(2)
                        .map(|b| u16::from_be_bytes([b[0], b[1]]).min(max)),
                );
            } else {
                samples.extend(data.iter().map(|&b| u16::from(b).min(max)));
            }
        }
    }
    Ok(Image {
        width,
        height,
        channels,
        max,
        samples,
    })
}

/// Largest decoded PNG accepted (a 23,000-pixel-square RGBA map), so a header cannot
/// make us allocate without bound.
const MAX_PNG_BYTES: usize = 1 << 31;

fn decode_png(path: &Path, bytes: &[u8]) -> Result<Image, MapError> {
    let png_err = |e: png::DecodingError| MapError::Png {
        path: path.to_owned(),
        reason: e.to_string(),
    };
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    // Palettes, transparency chunks and bit depths below 8 become plain samples;
    // 16-bit samples stay 16-bit.
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().map_err(png_err)?;
    let size = reader.output_buffer_size();
    if size > MAX_PNG_BYTES {
        return Err(format_err(
            path,
            format!("the decoded PNG would take {size} bytes, more than {MAX_PNG_BYTES}"),
        ));
    }
    let mut buf = vec![0; size];
    let info = reader.next_frame(&mut buf).map_err(png_err)?;
    let (width, height) = (info.width, info.height);
    if width == 0 || height == 0 || width > i32::MAX as u32 || height > i32::MAX as u32 {
        return Err(format_err(path, format!("bad PNG size {width} x {height}")));
    }
    let channels = info.color_type.samples();
    let wide = match info.bit_depth {
        png::BitDepth::Eight => false,
        png::BitDepth::Sixteen => true,
        other => {
            return Err(format_err(
                path,
                format!("unexpected PNG output bit depth {other:?}"),
            ))
        }
    };
    let row_len = width as usize * channels * if wide { 2 } else { 1 };
    let mut samples = Vec::with_capacity(width as usize * height as usize * channels);
    for row in buf.chunks(info.line_size).take(height as usize) {
        let row = row
            .get(..row_len)
            .ok_or_else(|| format_err(path, "PNG rows are shorter than the image width"))?;
        if wide {
            samples.extend(
                row.chunks_exact(2)
                    .map(|b| u16::from_be_bytes([b[0], b[1]])),
            );
        } else {
            samples.extend(row.iter().map(|&b| u16::from(b)));
        }
    }
    if samples.len() != width as usize * height as usize * channels {
        return Err(format_err(path, "PNG holds fewer rows than its height"));
    }
    Ok(Image {
        width,
        height,
        channels,
        max: if wide { u16::MAX } else { 255 },
        samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode_ok(bytes: &[u8]) -> Image {
        decode(Path::new("t"), bytes).unwrap_or_else(|e| panic!("{e}"))
    }

    fn greys(img: &Image) -> Vec<u16> {
        (0..img.len())
            .map(|i| (img.pixel(i).colour_sum / 3) as u16)
            .collect()
    }

    #[test]
    fn netpbm_headers_comments_whitespace_and_maxval() {
        let img = decode_ok(b"P2\n# a comment\n  3\t# width\n\n1 15\n15 0\n7\n");
        assert_eq!((img.width, img.height, img.max), (3, 1, 15));
        assert_eq!(greys(&img), [15, 0, 7]);
        let img = decode_ok(b"P5 2#c\n1\n65535\n\xff\xff\x01\x02");
        assert_eq!((img.width, img.max), (2, 65535));
        assert_eq!(greys(&img), [65535, 258]);
        // A comment right before the single whitespace that ends the header.
        let img = decode_ok(b"P5\n1 1\n255# c\n\x20");
        assert_eq!(greys(&img), [32]);
        let img = decode_ok(b"P1\n3 2\n1 0 1\n011");
        assert_eq!(greys(&img), [0, 1, 0, 1, 0, 0]);
        let img = decode_ok(b"P4\n3 1\n\xa0");
        assert_eq!(greys(&img), [0, 1, 0]);
        let img = decode_ok(b"P6\n1 1\n255\n\x0a\x14\x1e");
        assert_eq!(img.pixel(0).colour_sum, 60);
        // Values above maxval are clamped.
        assert_eq!(greys(&decode_ok(b"P2 1 1 15 40")), [15]);
    }

    #[test]
    fn netpbm_errors_are_reported() {
        for (bytes, needle) in [
            (&b"P5\n3 1\n255\n\x01"[..], "holds 1 of 3 bytes"),
            (b"P2\n3 1\n255\n1 2", "ends before the pixel data"),
            (b"P2\n3 x\n", "expected the height"),
            (b"P2\n0 1 255\n", "bad size"),
            (b"P5\n1 1 70000\n", "maxval"),
            (b"P5\n1 1", "ends before the maxval"),
            (b"P7\n", "not a PNG or Netpbm"),
            (b"", "empty"),
        ] {
            let e = decode(Path::new("t.pgm"), bytes).err().expect("an error");
            assert!(e.to_string().contains(needle), "{e} lacks {needle:?}");
            assert!(e.to_string().contains("t.pgm"), "{e} names the file");
        }
    }
}
