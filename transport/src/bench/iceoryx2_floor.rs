//! The floor of the iceoryx2 rows: the same messages through iceoryx2's own
//! API with nothing of ours in between (no `Transport`, no worker thread, no
//! handler): the publisher loans a slice, copies the header and body in and
//! sends; the subscriber spins on `receive`. What the project's path costs
//! above this is ours.

use std::time::{Duration, Instant};

use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use super::{send_phases, BenchOptions, LatencyRecorder, PeerReport, HEADER};
use crate::TransportError;

type Svc = ipc_threadsafe::Service;

fn err(what: &str, e: impl std::fmt::Debug) -> TransportError {
    TransportError::Iceoryx2(format!("{what}: {e:?}"))
}

fn node(prefix: &str) -> Result<Node<Svc>, TransportError> {
    let mut config = iceoryx2::config::Config::default();
    config.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(|e| err("iceoryx2 prefix", e))?;
    NodeBuilder::new()
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| err("iceoryx2 node", e))
}

fn service(
    node: &Node<Svc>,
    name: &str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [u8], ()>,
    TransportError,
> {
    let name = ServiceName::new(name).map_err(|e| err("iceoryx2 service name", e))?;
    node.service_builder(&name)
        .publish_subscribe::<[u8]>()
        .enable_safe_overflow(false)
        .subscriber_max_buffer_size(16)
        .subscriber_max_borrowed_samples(4)
        .open_or_create()
        .map_err(|e| err("iceoryx2 service", e))
}

/// The publishing side: the same phases as [`super::publish_side`].
pub(super) fn publish(
    prefix: &str,
    name: &str,
    payload: usize,
    options: &BenchOptions,
) -> Result<u64, TransportError> {
    let node = node(prefix)?;
    let service = service(&node, name)?;
    let publisher = service
        .publisher_builder()
        .initial_max_slice_len(payload.max(HEADER))
        .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
        .max_loaned_samples(2)
        .create()
        .map_err(|e| err("iceoryx2 publisher", e))?;
    let deadline = Instant::now() + Duration::from_secs(20);
    while service.dynamic_config().number_of_subscribers() == 0 {
        if Instant::now() > deadline {
            return Err(TransportError::Config("floor peer never matched".into()));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    publisher
        .update_connections()
        .map_err(|e| err("iceoryx2 update_connections", e))?;
    std::thread::sleep(Duration::from_millis(20));
    let body: Vec<u8> = (0..payload.saturating_sub(HEADER))
        .map(|i| (i * 7) as u8)
        .collect();
    let len = payload.max(HEADER);
    send_phases(options, Duration::from_micros(300), &mut |phase| {
        let stamp = super::monotonic_ns();
        let mut sample = publisher
            .loan_slice_uninit(len)
            .map_err(|e| err("iceoryx2 loan", e))?;
        let mut buf = crate::WriteBuf::from_uninit(sample.payload_mut());
        buf.write(&[phase]);
        buf.write(&stamp.to_le_bytes());
        buf.write(&body);
        // SAFETY: the header and body fill the whole slice (len bytes).
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| err("iceoryx2 send", e))?;
        Ok(())
    })
}

/// The receiving side: spins on `receive`, prints `READY` then the report.
pub(super) fn peer(prefix: &str, name: &str) -> Result<PeerReport, TransportError> {
    let node = node(prefix)?;
    let service = service(&node, name)?;
    let subscriber = service
        .subscriber_builder()
        .buffer_size(16)
        .create()
        .map_err(|e| err("iceoryx2 subscriber", e))?;
    println!("READY");
    let mut rec = LatencyRecorder::default();
    let mut last_seen = Instant::now();
    loop {
        match subscriber
            .receive()
            .map_err(|e| err("iceoryx2 receive", e))?
        {
            Some(sample) => {
                let now = super::monotonic_ns();
                last_seen = Instant::now();
                let p = sample.payload();
                if p.len() < HEADER {
                    continue;
                }
                let mut stamp = [0u8; 8];
                stamp.copy_from_slice(&p[1..9]);
                if !rec.record(p[0], u64::from_le_bytes(stamp), now, p.len()) {
                    break;
                }
            }
            None => {
                if last_seen.elapsed() > Duration::from_secs(30) {
                    break;
                }
                std::hint::spin_loop();
            }
        }
    }
    Ok(rec.report())
}
