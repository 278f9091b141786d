//! The bus delivers every message in order, with backpressure instead of drops.

use std::time::Duration;

use mountnet_core::message::ImuSample;
use mountnet_runtime::bus::{open_node, BusPublisher, BusSubscriber};

/// The orphan test finds its service's dynamic config as the one file that
/// appears in /dev/shm while it creates the service: the tests of this file
/// take turns, so that no other service is created meanwhile.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn fast_publisher_loses_nothing() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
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

/// A service whose creating process died between its static and its dynamic
/// config (iceoryx2 0.10 leaves the static one behind) makes every later
/// open fail with `HangsInCreation`; the start-up cleanup removes it, and
/// the topic opens again. The orphan is made here by hand: a service is
/// created, forgotten (so nothing removes its static config) and its
/// dynamic config deleted.
#[test]
fn a_half_created_service_left_by_a_crash_is_removed() {
    use iceoryx2::prelude::*;
    use mountnet_runtime::bus::cleanup_orphaned_services;
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let topic = format!("mountnet/test/orphan/{}", std::process::id());
    let name = ServiceName::new(&topic).unwrap();
    // The crashed creator's node, and the node of the process that comes after it.
    let (creator, node) = (open_node("orphan-creator").unwrap(), open_node("orphan-test").unwrap());
    let dynamic_files = || -> std::collections::BTreeSet<std::path::PathBuf> {
        std::fs::read_dir("/dev/shm").map(|d| d.flatten().map(|e| e.path()).filter(|p| p.to_string_lossy().ends_with(".dynamic")).collect()).unwrap_or_default()
    };
    let before = dynamic_files();
    let service = creator.service_builder(&name).publish_subscribe::<u64>().create().unwrap();
    let created: Vec<_> = dynamic_files().difference(&before).cloned().collect();
    assert_eq!(created.len(), 1, "the service's dynamic config: {created:?}");
    std::mem::forget(service);
    std::mem::forget(creator);
    std::fs::remove_file(&created[0]).unwrap();
    let err = node.service_builder(&name).publish_subscribe::<u64>().open_or_create().map(|_| ()).unwrap_err();
    assert!(format!("{err:?}").contains("HangsInCreation"), "{err:?}");
    // Younger than the minimum age: kept (it could be being created).
    assert!(!cleanup_orphaned_services(Duration::from_secs(3600)).contains(&topic));
    assert!(cleanup_orphaned_services(Duration::ZERO).contains(&topic));
    let again = node.service_builder(&name).publish_subscribe::<u64>().open_or_create();
    assert!(again.is_ok(), "{:?}", again.err());
}
