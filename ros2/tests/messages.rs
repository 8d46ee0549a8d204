//! Every message round-trips; the byte layouts match CDR's rules at known
//! offsets; truncated or corrupted payloads are errors, not panics.

use aim_ros2::msg::{
    ColorRgba, Header, LaserScan, MapMetaData, Marker, MarkerArray, OccupancyGrid, Odometry, Point,
    Pose, PoseStamped, Quaternion, TfMessage, Time, TransformStamped, Twist, Vector3,
};
use aim_ros2::{decode, encode, Distro, Message};

fn header(frame: &str) -> Header {
    Header {
        stamp: Time {
            sec: 12,
            nanosec: 345,
        },
        frame_id: frame.into(),
    }
}

fn scan() -> LaserScan {
    LaserScan {
        header: header("laser"),
        angle_min: -1.5,
        angle_max: 1.5,
        angle_increment: 0.5,
        time_increment: 0.0,
        scan_time: 0.1,
        range_min: 0.1,
        range_max: 3.5,
        ranges: vec![1.0, 2.0, f32::INFINITY, 0.5, 3.0, 1.25, 2.5],
        intensities: vec![],
    }
}

fn grid() -> OccupancyGrid {
    OccupancyGrid {
        header: header("map"),
        info: MapMetaData {
            map_load_time: Time::default(),
            resolution: 0.05,
            width: 3,
            height: 2,
            origin: Pose {
                position: Point {
                    x: -1.0,
                    y: -2.0,
                    z: 0.0,
                },
                orientation: Quaternion::from_yaw(0.0),
            },
        },
        data: vec![-1, 0, 100, 0, 0, -1],
    }
}

fn round_trip<M: Message + PartialEq + std::fmt::Debug>(m: &M) {
    let bytes = encode(m);
    assert_eq!(&bytes[..4], &[0, 1, 0, 0], "{}", M::TYPE_NAME);
    let back: M = decode(&bytes).unwrap_or_else(|e| panic!("{}: {e}", M::TYPE_NAME));
    assert_eq!(&back, m, "{}", M::TYPE_NAME);
    // Every strict prefix is an error (a truncated sample), never a panic.
    for n in 0..bytes.len() {
        if let Ok(partial) = decode::<M>(&bytes[..n]) {
            // Only possible when the cut falls in trailing padding.
            assert_eq!(&partial, m, "{} cut at {n}", M::TYPE_NAME);
        }
    }
    // Flipped bytes never panic.
    for i in 4..bytes.len() {
        let mut b = bytes.clone();
        b[i] ^= 0xA5;
        let _ = decode::<M>(&b);
    }
}

#[test]
fn every_message_round_trips() {
    round_trip(&scan());
    round_trip(&grid());
    round_trip(&PoseStamped {
        header: header("map"),
        pose: Pose {
            position: Point {
                x: 1.0,
                y: 2.0,
                z: 0.0,
            },
            orientation: Quaternion::from_yaw(0.7),
        },
    });
    round_trip(&Twist {
        linear: Vector3 {
            x: 0.2,
            y: 0.0,
            z: 0.0,
        },
        angular: Vector3 {
            x: 0.0,
            y: 0.0,
            z: -0.5,
        },
    });
    round_trip(&TfMessage {
        transforms: vec![
            TransformStamped {
                header: header("odom"),
                child_frame_id: "base_link".into(),
                translation: Vector3 {
                    x: 1.0,
                    y: -1.0,
                    z: 0.0,
                },
                rotation: Quaternion::from_yaw(-2.0),
            },
            TransformStamped {
                header: header("map"),
                child_frame_id: "odom".into(),
                ..TransformStamped::default()
            },
        ],
    });
    round_trip(&Odometry {
        header: header("odom"),
        child_frame_id: "base_link".into(),
        pose: Pose::default(),
        pose_covariance: (0..36).map(f64::from).collect(),
        twist: Twist::default(),
        twist_covariance: vec![0.0; 36],
    });
}

#[test]
fn a_laser_scan_has_cdr_offsets() {
    let b = encode(&scan());
    let body = &b[4..];
    // stamp (8), frame_id: length 6 at 8, "laser\0" at 12..18, pad to 20,
    // seven f32 at 20..48, ranges: count at 48, values from 52.
    assert_eq!(&body[0..4], &12i32.to_le_bytes());
    assert_eq!(&body[4..8], &345u32.to_le_bytes());
    assert_eq!(&body[8..12], &6u32.to_le_bytes());
    assert_eq!(&body[12..18], b"laser\0");
    assert_eq!(&body[18..20], &[0, 0]);
    assert_eq!(&body[20..24], &(-1.5f32).to_le_bytes());
    assert_eq!(&body[44..48], &3.5f32.to_le_bytes());
    assert_eq!(&body[48..52], &7u32.to_le_bytes());
    assert_eq!(&body[52..56], &1.0f32.to_le_bytes());
    // intensities: an empty sequence at the end.
    assert_eq!(&body[80..84], &0u32.to_le_bytes());
    assert_eq!(body.len(), 84);
}

#[test]
fn an_occupancy_grid_has_cdr_offsets() {
    let b = encode(&grid());
    let body = &b[4..];
    // stamp 0..8, "map\0" length at 8, text 12..16, map_load_time 16..24,
    // resolution 24..28, width 28..32, height 32..36, pad to 40, origin
    // (7 f64) 40..96, data count at 96, cells from 100.
    assert_eq!(&body[8..12], &4u32.to_le_bytes());
    assert_eq!(&body[12..16], b"map\0");
    assert_eq!(&body[24..28], &0.05f32.to_le_bytes());
    assert_eq!(&body[28..32], &3u32.to_le_bytes());
    assert_eq!(&body[32..36], &2u32.to_le_bytes());
    assert_eq!(&body[40..48], &(-1.0f64).to_le_bytes());
    assert_eq!(&body[96..100], &6u32.to_le_bytes());
    assert_eq!(&body[100..106], &[0xff, 0, 100, 0, 0, 0xff]);
}

#[test]
fn markers_round_trip_in_each_distributions_layout() {
    let array = MarkerArray {
        markers: vec![
            Marker {
                header: header("map"),
                ns: "goals".into(),
                id: 3,
                kind: Marker::SPHERE,
                action: Marker::ADD,
                pose: Pose::default(),
                scale: Vector3 {
                    x: 0.3,
                    y: 0.3,
                    z: 0.3,
                },
                color: ColorRgba {
                    r: 1.0,
                    g: 0.0,
                    b: 0.0,
                    a: 1.0,
                },
                text: "robot0".into(),
                ..Marker::default()
            },
            Marker {
                header: header("map"),
                ns: "frontiers".into(),
                kind: Marker::POINTS,
                points: vec![Point::default(); 3],
                colors: vec![ColorRgba::default(); 3],
                ..Marker::default()
            },
        ],
    };
    let humble = array.encode(Distro::Humble);
    let jazzy = array.encode(Distro::Jazzy);
    assert!(jazzy.len() > humble.len(), "Jazzy's marker has more fields");
    assert_eq!(MarkerArray::decode(&humble, Distro::Humble).unwrap(), array);
    assert_eq!(MarkerArray::decode(&jazzy, Distro::Jazzy).unwrap(), array);
    for n in 0..jazzy.len() - 1 {
        assert!(MarkerArray::decode(&jazzy[..n], Distro::Jazzy).is_err());
    }
}

#[test]
fn yaw_survives_the_quaternion() {
    for yaw in [-3.0, -1.0, 0.0, 0.5, std::f64::consts::FRAC_PI_2, 3.1] {
        assert!(
            (Quaternion::from_yaw(yaw).yaw() - yaw).abs() < 1e-9,
            "{yaw}"
        );
    }
    assert_eq!(
        Time::from_ns(12_000_000_345),
        Time {
            sec: 12,
            nanosec: 345
        }
    );
    assert_eq!(Time::from_ns(12_000_000_345).as_ns(), 12_000_000_345);
}

/// The bytes of `vals` as little-endian f64s.
fn f64s(vals: &[f64]) -> Vec<u8> {
    vals.iter().flat_map(|v| v.to_le_bytes()).collect()
}

#[test]
fn a_twist_is_six_doubles_after_the_header() {
    // geometry_msgs/Twist: Vector3 linear, Vector3 angular; each three
    // float64, so 48 bytes after the CDR_LE encapsulation header.
    let t = Twist {
        linear: Vector3 {
            x: 0.25,
            y: 0.0,
            z: 0.0,
        },
        angular: Vector3 {
            x: 0.0,
            y: 0.0,
            z: -1.5,
        },
    };
    let mut want = vec![0x00, 0x01, 0x00, 0x00];
    want.extend(f64s(&[0.25, 0.0, 0.0, 0.0, 0.0, -1.5]));
    assert_eq!(encode(&t), want);
    assert_eq!(decode::<Twist>(&want), Ok(t));
}

#[test]
fn a_pose_stamped_is_written_as_its_idl_says() {
    // std_msgs/Header (int32 sec, uint32 nanosec, string frame_id), then
    // geometry_msgs/Pose (Point: 3 float64, Quaternion: 4 float64), the
    // doubles aligned to 8 from the end of the encapsulation header.
    let p = PoseStamped {
        header: header("map"),
        pose: Pose {
            position: Point {
                x: 1.5,
                y: -2.0,
                z: 0.0,
            },
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.5,
                w: 0.75,
            },
        },
    };
    let mut want = vec![0x00, 0x01, 0x00, 0x00];
    want.extend(12i32.to_le_bytes());
    want.extend(345u32.to_le_bytes());
    want.extend(4u32.to_le_bytes());
    want.extend(b"map\0");
    // 16 bytes so far: already aligned for the doubles.
    want.extend(f64s(&[1.5, -2.0, 0.0, 0.0, 0.0, 0.5, 0.75]));
    assert_eq!(encode(&p), want);
    assert_eq!(decode::<PoseStamped>(&want), Ok(p));
    // A frame id of another length moves the doubles to the next multiple
    // of 8: "odom\0" (5 bytes) ends at 17, padding to 24.
    let q = PoseStamped {
        header: header("odom"),
        ..PoseStamped::default()
    };
    let b = encode(&q);
    assert_eq!(&b[4 + 12..4 + 17], b"odom\0");
    assert_eq!(&b[4 + 17..4 + 24], &[0u8; 7]);
    assert_eq!(b.len(), 4 + 24 + 56);
}
