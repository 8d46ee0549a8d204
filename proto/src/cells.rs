//! Cell encodings of `CellPatch.cells` (see `CellEncoding` in the `.proto`).

use aim_mapping::CellState;

use crate::pb::CellEncoding;
use crate::WireError;

/// Encodes cells with the given encoding. `Unspecified` encodes as ROS_I8.
pub fn encode_cells(cells: &[CellState], encoding: CellEncoding) -> Vec<u8> {
    let mut out = Vec::new();
    encode_cells_into(cells, encoding, &mut out);
    out
}

pub fn encode_cells_into(cells: &[CellState], encoding: CellEncoding, out: &mut Vec<u8>) {
    out.clear();
    match encoding {
        CellEncoding::RleRosI8 => {
            let mut iter = cells.iter().peekable();
            while let Some(&first) = iter.next() {
                let mut run: u64 = 1;
                while iter.next_if_eq(&&first).is_some() {
                    run += 1;
                }
                write_varint(out, run);
                out.push(first.to_ros() as u8);
            }
        }
        CellEncoding::RosI8 | CellEncoding::Unspecified => {
            out.extend(cells.iter().map(|c| c.to_ros() as u8));
        }
    }
}

/// Decodes `bytes` into exactly `expected` cells.
pub fn decode_cells(
    bytes: &[u8],
    encoding: i32,
    expected: u64,
) -> Result<Vec<CellState>, WireError> {
    let encoding =
        CellEncoding::try_from(encoding).map_err(|_| WireError::UnknownEncoding(encoding))?;
    let value = |b: u8| CellState::from_ros(b as i8).ok_or(WireError::CellValue(b as i8));
    match encoding {
        CellEncoding::Unspecified => Err(WireError::UnknownEncoding(0)),
        CellEncoding::RosI8 => {
            if bytes.len() as u64 != expected {
                return Err(WireError::CellCount {
                    expected,
                    got: bytes.len() as u64,
                });
            }
            bytes.iter().map(|&b| value(b)).collect()
        }
        CellEncoding::RleRosI8 => {
            let mut cells = Vec::with_capacity(expected.min(1 << 24) as usize);
            let mut pos = 0usize;
            let mut total: u64 = 0;
            while pos < bytes.len() {
                let run = read_varint(bytes, &mut pos)?;
                if run == 0 {
                    return Err(WireError::RunLength("zero-length run"));
                }
                let &b = bytes
                    .get(pos)
                    .ok_or(WireError::RunLength("run without a value"))?;
                pos += 1;
                total = total.saturating_add(run);
                if total > expected {
                    return Err(WireError::CellCount {
                        expected,
                        got: total,
                    });
                }
                let state = value(b)?;
                cells.extend(std::iter::repeat_n(state, run as usize));
            }
            if total != expected {
                return Err(WireError::CellCount {
                    expected,
                    got: total,
                });
            }
            Ok(cells)
        }
    }
}

fn write_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn read_varint(bytes: &[u8], pos: &mut usize) -> Result<u64, WireError> {
    let mut v: u64 = 0;
    for shift in (0..64).step_by(7) {
        let &b = bytes
            .get(*pos)
            .ok_or(WireError::RunLength("truncated varint"))?;
        *pos += 1;
        v |= ((b & 0x7f) as u64) << shift;
        if b & 0x80 == 0 {
            return Ok(v);
        }
    }
    Err(WireError::RunLength("varint longer than 64 bits"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_encodings_round_trip() {
        let mut cells = vec![CellState::Unknown; 300];
        cells.extend(vec![CellState::Free; 5]);
        cells.push(CellState::Occupied);
        for enc in [CellEncoding::RosI8, CellEncoding::RleRosI8] {
            let bytes = encode_cells(&cells, enc);
            assert_eq!(
                decode_cells(&bytes, enc as i32, cells.len() as u64),
                Ok(cells.clone())
            );
        }
        assert_eq!(
            encode_cells(&cells, CellEncoding::RleRosI8).len(),
            2 + 1 + 1 + 1 + 1 + 1
        );
    }

    #[test]
    fn bad_cell_data_is_rejected() {
        assert_eq!(
            decode_cells(&[0, 0], 1, 3),
            Err(WireError::CellCount {
                expected: 3,
                got: 2
            })
        );
        assert_eq!(decode_cells(&[50], 1, 1), Err(WireError::CellValue(50)));
        assert_eq!(decode_cells(&[0], 9, 1), Err(WireError::UnknownEncoding(9)));
        assert_eq!(decode_cells(&[0], 0, 1), Err(WireError::UnknownEncoding(0)));
        assert!(matches!(
            decode_cells(&[5, 0], 2, 3),
            Err(WireError::CellCount { .. })
        ));
        assert!(matches!(
            decode_cells(&[0, 0], 2, 1),
            Err(WireError::RunLength(_))
        ));
        assert!(matches!(
            decode_cells(&[0x80], 2, 1),
            Err(WireError::RunLength(_))
        ));
        // A huge run cannot make the decoder allocate past the expected size.
        assert!(matches!(
            decode_cells(&[0xff, 0xff, 0xff, 0xff, 0x0f, 0], 2, 10),
            Err(WireError::CellCount { .. })
        ));
    }
}
