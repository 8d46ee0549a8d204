//! ROS 2 nodes over two real Zenoh sessions: samples carry the rmw_zenoh
//! attachment, and a latched (transient local) topic's last sample reaches
//! a subscription that starts after it was published, from the node's
//! history queryable (`<data key>/@adv/pub/<zid>/uhlc/_`, as rmw_zenoh's
//! advanced subscriber asks it), attachment and all. A volatile
//! subscription that starts late gets nothing old.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aim_ros2::node::{NodeSettings, RosNode};
use aim_ros2::rmw::{Attachment, AttachmentFormat, Qos};
use aim_ros2::Distro;
use aim_transport::{TransportConfig, TransportKind};

fn settings(name: &str) -> NodeSettings {
    NodeSettings {
        domain_id: 3,
        distro: Distro::Jazzy,
        attachment: AttachmentFormat::Binary,
        namespace: "/robot1".into(),
        name: name.into(),
    }
}

const GRID: &str = "nav_msgs/msg/OccupancyGrid";

#[test]
fn a_latched_topic_reaches_a_late_subscriber() {
    let port = TransportConfig::free_loopback_port().expect("port");
    let (listen, connect) = TransportConfig::loopback_pair(TransportKind::Zenoh, port, "ros");
    let a = aim_transport::open(&listen).expect("publisher session");
    let b = aim_transport::open(&connect).expect("subscriber session");
    let mut pub_node = RosNode::new(a.as_ref(), settings("slam")).expect("node");
    let mut map = pub_node
        .publisher(a.as_ref(), "map", GRID, Qos::LATCHED)
        .expect("latched publisher");
    let mut chatter = pub_node
        .publisher(a.as_ref(), "chatter", GRID, Qos::DEFAULT)
        .expect("volatile publisher");
    map.put(b"the map").expect("put");
    chatter.put(b"old news").expect("put");
    // The history queryable must be known to the other session first: an
    // rmw-style query (the advanced subscriber's) is asked until answered.
    let key = "3/robot1/map/nav_msgs::msg::dds_::OccupancyGrid_/*/@adv/**?_max=1;_anyke";
    let deadline = Instant::now() + Duration::from_secs(10);
    let replies = loop {
        let r = b.get(key, None, Duration::from_secs(1)).expect("get");
        if !r.is_empty() || Instant::now() > deadline {
            break r;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(replies.len(), 1, "{replies:?}");
    assert!(replies[0]
        .key
        .starts_with("3/robot1/map/nav_msgs::msg::dds_::OccupancyGrid_/RIHS01_"));
    assert_eq!(replies[0].payload, b"the map");
    let att = Attachment::decode(replies[0].attachment.as_deref().expect("attachment"))
        .expect("rmw attachment");
    assert_eq!((att.sequence_number, att.gid), (1, map.gid()));

    // Our own latched subscription gets it during `subscribe`; a volatile one
    // started late hears nothing old.
    let mut sub_node = RosNode::new(b.as_ref(), settings("viewer")).expect("node");
    let got: Arc<Mutex<Vec<Vec<u8>>>> = Arc::default();
    let g = Arc::clone(&got);
    let latched = sub_node
        .subscribe(
            b.as_ref(),
            "map",
            GRID,
            Qos::LATCHED,
            Box::new(move |p, _| g.lock().expect("lock").push(p.to_vec())),
        )
        .expect("latched subscription");
    assert_eq!(*got.lock().expect("lock"), vec![b"the map".to_vec()]);
    assert_eq!(
        latched
            .counters()
            .received
            .load(std::sync::atomic::Ordering::Relaxed),
        1
    );
    let old: Arc<Mutex<Vec<Vec<u8>>>> = Arc::default();
    let o = Arc::clone(&old);
    let _volatile = sub_node
        .subscribe(
            b.as_ref(),
            "chatter",
            GRID,
            Qos::DEFAULT,
            Box::new(move |p, _| o.lock().expect("lock").push(p.to_vec())),
        )
        .expect("volatile subscription");
    std::thread::sleep(Duration::from_millis(300));
    assert!(old.lock().expect("lock").is_empty());
    // The latched publisher serves its newest sample.
    map.put(b"a newer map").expect("put");
    let r = b.get(key, None, Duration::from_secs(1)).expect("get");
    assert_eq!(
        r.first().map(|r| r.payload.clone()),
        Some(b"a newer map".to_vec())
    );
}
