//! How often a publisher created just after its subscriber (same process)
//! gets a burst beyond the subscriber's buffer through complete: the window
//! the iceoryx2 backend's module doc describes. A measurement, not a test.
//!
//! `cargo run --release -p aim-transport --example iceoryx2_late_publisher [RUNS]`

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use aim_transport::{TransportConfig, TransportKind};

const BURST: u32 = 500;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let runs: u32 = match std::env::args().nth(1) {
        Some(a) => a.parse()?,
        None => 60,
    };
    let mut complete = 0;
    for run in 0..runs {
        let port = TransportConfig::free_loopback_port()?;
        let prefix = format!("aimlate{}x{run}_", std::process::id());
        let (listen, _) = TransportConfig::loopback_pair(TransportKind::Iceoryx2, port, &prefix);
        let t = aim_transport::open(&listen)?;
        let heard = Arc::new(AtomicUsize::new(0));
        let sink = Arc::clone(&heard);
        let _sub = t.subscribe(
            "late/k",
            Box::new(move |_| {
                std::thread::sleep(Duration::from_micros(200));
                sink.fetch_add(1, Ordering::Relaxed);
            }),
        )?;
        // 0, 1 or 2 ms between the subscription and the publisher.
        std::thread::sleep(Duration::from_millis(u64::from(run % 3)));
        let publisher = t.publisher("late/k")?;
        for i in 0..BURST {
            publisher.put(&i.to_le_bytes())?;
        }
        let start = Instant::now();
        while heard.load(Ordering::Relaxed) < BURST as usize
            && start.elapsed() < Duration::from_secs(2)
        {
            std::thread::sleep(Duration::from_millis(5));
        }
        let n = heard.load(Ordering::Relaxed);
        if n == BURST as usize {
            complete += 1;
        }
        println!("run {run}: {n} of {BURST}");
    }
    println!("complete: {complete} of {runs} runs");
    Ok(())
}
