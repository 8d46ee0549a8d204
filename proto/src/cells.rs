//! Cell encodings of `CellPatch.cells` (see `CellEncoding` in the `.proto`).

use aim_mapping::CellState;

use crate::pb::CellEncoding;
use crate::WireError;

/// The ROS byte of each [`CellState`] (by discriminant).
const ROS_BYTE: [u8; 3] = [
    CellState::Unknown.to_ros() as u8,
    CellState::Free.to_ros() as u8,
    CellState::Occupied.to_ros() as u8,
];

/// The cell of each ROS byte, and whether the byte is valid at all.
const FROM_ROS: [(CellState, bool); 256] = {
    let mut t = [(CellState::Unknown, false); 256];
    t[CellState::Unknown.to_ros() as u8 as usize] = (CellState::Unknown, true);
    t[CellState::Free.to_ros() as u8 as usize] = (CellState::Free, true);
    t[CellState::Occupied.to_ros() as u8 as usize] = (CellState::Occupied, true);
    t
};

/// Encodes cells with the given encoding. `Unspecified` encodes as ROS_I8.
pub fn encode_cells(cells: &[CellState], encoding: CellEncoding) -> Vec<u8> {
    let mut out = Vec::new();
    encode_cells_into(cells, encoding, &mut out);
    out
}

pub fn encode_cells_into(cells: &[CellState], encoding: CellEncoding, out: &mut Vec<u8>) {
    out.clear();
    out.reserve(encoded_cells_len(cells, encoding));
    write_cells(cells, encoding, out);
}

/// Bytes [`write_cells`] writes for `cells`.
pub fn encoded_cells_len(cells: &[CellState], encoding: CellEncoding) -> usize {
    match encoding {
        CellEncoding::RleRosI8 => runs(cells)
            .map(|(run, _)| prost::encoding::encoded_len_varint(run) + 1)
            .sum(),
        CellEncoding::RosI8 | CellEncoding::Unspecified => cells.len(),
    }
}

/// Writes the encoded cells straight into `out` (a loaned transport buffer,
/// say), through a small staging block rather than one call per byte.
pub fn write_cells(
    cells: &[CellState],
    encoding: CellEncoding,
    out: &mut impl prost::bytes::BufMut,
) {
    const BLOCK: usize = 4096;
    let mut block = [0u8; BLOCK];
    match encoding {
        CellEncoding::RleRosI8 => {
            let mut used = 0;
            for (run, state) in runs(cells) {
                if used + 11 > BLOCK {
                    out.put_slice(&block[..used]);
                    used = 0;
                }
                let mut v = run;
                while v >= 0x80 {
                    block[used] = (v as u8) | 0x80;
                    used += 1;
                    v >>= 7;
                }
                block[used] = v as u8;
                block[used + 1] = state.to_ros() as u8;
                used += 2;
            }
            out.put_slice(&block[..used]);
        }
        CellEncoding::RosI8 | CellEncoding::Unspecified => {
            for chunk in cells.chunks(BLOCK) {
                for (b, &c) in block.iter_mut().zip(chunk) {
                    *b = ROS_BYTE[c as usize];
                }
                out.put_slice(&block[..chunk.len()]);
            }
        }
    }
}

/// Runs of equal cells: `(length, state)`.
fn runs(cells: &[CellState]) -> impl Iterator<Item = (u64, CellState)> + '_ {
    let mut rest = cells;
    std::iter::from_fn(move || {
        let (&first, _) = rest.split_first()?;
        let len = rest.iter().take_while(|&&c| c == first).count();
        rest = &rest[len..];
        Some((len as u64, first))
    })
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
            // Table lookups with validity folded into the same pass: far
            // faster than collecting a `Result` per cell.
            let mut valid = true;
            let cells: Vec<CellState> = bytes
                .iter()
                .map(|&b| {
                    let (c, ok) = FROM_ROS[b as usize];
                    valid &= ok;
                    c
                })
                .collect();
            if !valid {
                let bad = bytes
                    .iter()
                    .find(|&&b| !FROM_ROS[b as usize].1)
                    .copied()
                    .unwrap_or(0);
                return Err(WireError::CellValue(bad as i8));
            }
            Ok(cells)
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
