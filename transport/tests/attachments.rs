//! Zenoh carries an attachment beside each payload (what ROS 2's rmw_zenoh
//! needs), and keys in Zenoh's wider charset; iceoryx2 refuses attachments
//! with a typed error. Two real Zenoh sessions on loopback.

use std::sync::mpsc;
use std::time::Duration;

use aim_transport::{TransportConfig, TransportError, TransportKind};

/// A received sample: key, payload, attachment.
type Got = (String, Vec<u8>, Option<Vec<u8>>);

#[test]
fn a_zenoh_sample_carries_its_attachment() {
    let port = TransportConfig::free_loopback_port().expect("port");
    let (listen, connect) = TransportConfig::loopback_pair(TransportKind::Zenoh, port, "att");
    let a = aim_transport::open(&listen).expect("listener");
    let b = aim_transport::open(&connect).expect("connector");
    assert_ne!(a.session_id(), b.session_id());
    // Zenoh's text form of a ZID: its 128 bits in lowercase hex without
    // leading zeros (uhlc's `{:x}`), so 1 to 32 digits; one in 16 random
    // ZIDs has fewer than 32.
    for id in [a.session_id(), b.session_id()] {
        assert!(
            (1..=32).contains(&id.len())
                && !id.starts_with('0')
                && id
                    .bytes()
                    .all(|c| c.is_ascii_digit() || (b'a'..=b'f').contains(&c)),
            "{id}"
        );
    }
    let key = "0/robot1/scan/sensor_msgs::msg::dds_::LaserScan_/RIHS01_64c1";
    let (tx, rx) = mpsc::channel();
    let _sub = b
        .subscribe(
            "0/robot1/scan/*/*",
            Box::new(move |s| {
                let _ = tx.send((
                    s.key.to_owned(),
                    s.payload.to_vec(),
                    s.attachment.map(<[u8]>::to_vec),
                ));
            }),
        )
        .expect("subscribe");
    let publisher = a.publisher(key).expect("publisher");
    // Publish both kinds until both have arrived: the subscription may
    // match between two puts, so one round is not enough.
    let mut samples = Vec::new();
    let seen_both = |s: &[Got]| {
        s.iter()
            .any(|(k, p, a)| k == key && p == b"cdr" && a.as_deref() == Some(&[1, 2, 3][..]))
            && s.iter().any(|(_, p, a)| p == b"plain" && a.is_none())
    };
    for _ in 0..200 {
        publisher.put_attached(b"cdr", &[1, 2, 3]).expect("put");
        publisher.put(b"plain").expect("put");
        while let Ok(s) = rx.recv_timeout(Duration::from_millis(50)) {
            samples.push(s);
        }
        if seen_both(&samples) {
            break;
        }
    }
    assert!(seen_both(&samples), "{samples:?}");
    // Every sample is one of the two, its attachment intact or absent.
    assert!(samples.iter().all(
        |(_, p, a)| (p == b"cdr" && a.as_deref() == Some(&[1, 2, 3][..]))
            || (p == b"plain" && a.is_none())
    ));
}

#[cfg(feature = "iceoryx2")]
#[test]
fn iceoryx2_refuses_attachments() {
    let port = TransportConfig::free_loopback_port().expect("port");
    let (listen, _) = TransportConfig::loopback_pair(TransportKind::Iceoryx2, port, "attiox");
    let t = aim_transport::open(&listen).expect("iceoryx2");
    let p = t.publisher("att/x").expect("publisher");
    assert!(matches!(
        p.put_attached(b"x", b"y"),
        Err(TransportError::Unsupported("attachments"))
    ));
    assert!(
        t.publisher("0/a::b/x").is_err(),
        "iceoryx2 keeps the portable charset"
    );
}
