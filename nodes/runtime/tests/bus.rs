//! The bus delivers every message in order, with backpressure instead of drops.

use std::time::Duration;

use mountnet_core::message::ImuSample;
use mountnet_runtime::bus::{open_node, BusPublisher, BusSubscriber};

#[test]
fn fast_publisher_loses_nothing() {
    let topic = format!("mountnet/test/bus/{}", std::process::id());
    let n = 20_000u64;
    let t2 = topic.clone();
    let node = open_node("bus-test-sub").unwrap();
    let sub = BusSubscriber::<ImuSample>::new(&node, &topic).unwrap();
    let publisher = std::thread::spawn(move || {
        let node = open_node("bus-test-pub").unwrap();
        let p = BusPublisher::<ImuSample>::new(&node, &t2).unwrap();
        p.wait_for_subscribers(&node, 1, Duration::from_secs(5)).unwrap();
        for i in 0..n {
            p.send(&ImuSample { seq: i, t_ns: i, ..Default::default() }).unwrap();
        }
    });
    let mut next = 0u64;
    let start = std::time::Instant::now();
    while next < n && start.elapsed() < Duration::from_secs(20) {
        sub.wait_and_drain(Duration::from_millis(50), |m| {
            assert_eq!(m.seq, next, "out of order or lost");
            next += 1;
            Ok(())
        })
        .unwrap();
        // A slow consumer: the publisher must wait, not drop.
        std::thread::sleep(Duration::from_micros(200));
    }
    publisher.join().unwrap();
    assert_eq!(next, n);
}
