//! Zenoh queries: a queryable in one real session answers a `get` from
//! another (selector parameters and the query's payload reach it; replies
//! carry attachments); a `get` nobody answers comes back empty; iceoryx2
//! refuses queries with a typed error.

use std::time::{Duration, Instant};

use aim_transport::{Reply, TransportConfig, TransportError, TransportKind};

#[test]
fn a_zenoh_queryable_answers_a_get() {
    let port = TransportConfig::free_loopback_port().expect("port");
    let (listen, connect) = TransportConfig::loopback_pair(TransportKind::Zenoh, port, "qry");
    let a = aim_transport::open(&listen).expect("listener");
    let b = aim_transport::open(&connect).expect("connector");
    let _q = a
        .declare_queryable(
            "aim/q/**",
            Box::new(|mut q| {
                let answer = format!(
                    "{}|{}|{}",
                    q.key,
                    q.parameters,
                    String::from_utf8_lossy(q.payload.unwrap_or_default())
                );
                let key = q.key.to_owned();
                q.reply(&key, answer.as_bytes(), Some(&[7, 7]))
                    .expect("a reply on the key asked");
                // A reply on a key the query did not ask for is refused.
                assert!(q.reply("aim/elsewhere", b"x", None).is_err());
            }),
        )
        .expect("queryable");
    // The queryable may not be known to the other session at once: ask
    // until it answers (bounded).
    let deadline = Instant::now() + Duration::from_secs(10);
    let replies: Vec<Reply> = loop {
        let r = b
            .get("aim/q/ctl?x=1", Some(b"pause"), Duration::from_secs(2))
            .expect("get");
        if !r.is_empty() || Instant::now() > deadline {
            break r;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(
        replies,
        vec![Reply {
            key: "aim/q/ctl".into(),
            payload: b"aim/q/ctl|x=1|pause".to_vec(),
            attachment: Some(vec![7, 7]),
        }]
    );
    let none = b
        .get("aim/nobody/home", None, Duration::from_millis(500))
        .expect("get");
    assert!(none.is_empty());
}

#[cfg(feature = "iceoryx2")]
#[test]
fn iceoryx2_refuses_queries() {
    let (cfg, _) = TransportConfig::loopback_pair(TransportKind::Iceoryx2, 0, "aimqry");
    let t = aim_transport::open(&cfg).expect("iceoryx2");
    assert!(matches!(
        t.declare_queryable("aim/q", Box::new(|_| {})),
        Err(TransportError::Unsupported(_))
    ));
    assert!(matches!(
        t.get("aim/q", None, Duration::from_millis(10)),
        Err(TransportError::Unsupported(_))
    ));
}
