use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let port = &args[1];
    let mode = &args[2];
    let mut cfg = aim_transport::TransportConfig::default();
    cfg.zenoh.listen = vec![format!("tcp/127.0.0.1:{port}")];
    let t = aim_transport::open(&cfg).unwrap();
    let n = Arc::new(AtomicU64::new(0));
    let mut keep: Vec<Box<dyn std::any::Any>> = Vec::new();
    let mut pubs = Vec::new();
    if mode.contains('p') {
        pubs.push(t.publisher("aim/dbg/planner/goals").unwrap());
    }
    let n2 = Arc::clone(&n);
    let s = t
        .subscribe(
            "aim/dbg/agent/*/pose",
            Box::new(move |_| {
                n2.fetch_add(1, Ordering::Relaxed);
            }),
        )
        .unwrap();
    if mode.contains('t') {
        let tok = t.declare_token("aim/dbg/alive/planner").unwrap();
        keep.push(Box::new(std::sync::Mutex::new(tok)));
    }
    if mode.contains('w') {
        let w = t
            .watch_liveliness("aim/dbg/alive/agent/*", Box::new(|_| {}))
            .unwrap();
        keep.push(Box::new(std::sync::Mutex::new(w)));
    }
    if mode.contains('s') {
        for _ in 0..10 {
            if let Some(p) = pubs.first() {
                let _ = p.put(&[1, 2, 3]);
            }
            std::thread::sleep(std::time::Duration::from_millis(300));
        }
    } else {
        std::thread::sleep(std::time::Duration::from_secs(3));
    }
    println!("mode {mode}: {} poses", n.load(Ordering::Relaxed));
    drop(s);
}
