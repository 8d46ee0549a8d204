//! FMM against a scikit-fmm fixture on a map with walls and doors
//! (`fixtures/skfmm_walls.txt`, made with scikit-fmm order=1). scikit-fmm's zero
//! level set lies half a cell around the source centre, so its distances are
//! ours minus 0.5.

use aim_mapping::{Cell, FastMarching, GridGeometry, WorldPoint};

#[test]
fn matches_scikit_fmm_on_a_walled_map() {
    let text = include_str!("fixtures/skfmm_walls.txt");
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<i32> = lines
        .next()
        .expect("header")
        .split_whitespace()
        .map(|v| v.parse().expect("number"))
        .collect();
    let [w, h, sx, sy] = header[..] else {
        panic!("bad header")
    };
    let g = GridGeometry::new(w as u32, h as u32, 0.1, WorldPoint::default());
    let mut passable = Vec::new();
    for _ in 0..h {
        passable.extend(lines.next().expect("mask row").bytes().map(|b| b == b'1'));
    }
    let mut expected = Vec::new();
    for _ in 0..h {
        expected.extend(
            lines
                .next()
                .expect("distance row")
                .split_whitespace()
                .map(|v| v.parse::<f64>().unwrap_or(f64::NAN)),
        );
    }
    assert_eq!(passable.len(), g.len());
    assert_eq!(expected.len(), g.len());
    let field = FastMarching::new().solve(&g, &passable, &[Cell::new(sx, sy)]);
    let mut worst = 0.0f64;
    let mut compared = 0;
    for (i, (&ours, &sk)) in field.as_cells().iter().zip(&expected).enumerate() {
        if !passable[i] {
            assert!(ours.is_infinite(), "wall cell {i} must stay unreachable");
            continue;
        }
        assert_eq!(
            ours.is_finite(),
            sk.is_finite(),
            "reachability differs at cell {i}"
        );
        if ours.is_finite() {
            worst = worst.max((ours as f64 - (sk + 0.5)).abs());
            compared += 1;
        }
    }
    assert!(compared > 2000, "compared {compared} cells");
    assert!(worst < 0.25, "max difference {worst} cells");
}
