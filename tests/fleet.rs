//! A simulated fleet over real Zenoh sessions (`mountnet bench-fleet`): 50
//! vehicles, each a replay of a bundled real drive with its own mounting
//! rotation, publishing estimates through one in-process router to 2
//! subscriber sessions. Every subscriber must receive every message of every
//! vehicle, in order. Latency and throughput are printed, not asserted.
//!
//! The publishers use congestion control "block": with Zenoh's default
//! ("drop", what the bridge uses today), the router drops messages on its
//! links to the subscribers whenever its transmit task stalls for more than
//! `wait_before_drop` (1 ms) while the 2-batch queue is full, which happens on
//! a loaded 2-core CI machine (see the report of `bench-fleet --congestion drop`).

use std::process::Command;
use std::time::Instant;

use serde_json::Value;

const VEHICLES: usize = 50;
const SUBSCRIBERS: usize = 2;

#[test]
fn fifty_vehicles_every_subscriber_gets_every_message() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let t0 = Instant::now();
    // 8 s at 20×: 160 s of drive per vehicle (the drives loop), ~320 estimates each.
    let out = Command::new(env!("CARGO_BIN_EXE_mountnet"))
        .args(["bench-fleet", "--vehicles", &VEHICLES.to_string(), "--subscribers", &SUBSCRIBERS.to_string()])
        .args(["--seconds", "8", "--speed", "20", "--congestion", "block", "--json", "--drives"])
        .arg(root.join("recordings"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "bench-fleet failed:\n{stdout}\n{stderr}");
    let (table, last) = stdout.trim_end().rsplit_once('\n').unwrap_or(("", &stdout));
    println!("{table}");
    let s: Value = serde_json::from_str(last).unwrap_or_else(|e| panic!("no JSON summary ({e}):\n{stdout}"));

    assert_eq!(s["vehicles"], VEHICLES);
    let planned: Vec<u64> = serde_json::from_value(s["planned_per_vehicle"].clone()).unwrap();
    let published: Vec<u64> = serde_json::from_value(s["published_per_vehicle"].clone()).unwrap();
    assert_eq!(published.len(), VEHICLES);
    // Every vehicle published its whole schedule (a real drive's estimates, 2 per drive second).
    assert_eq!(published, planned, "a vehicle did not publish all its estimates");
    assert!(published.iter().all(|p| *p >= 250), "too few estimates per vehicle: {published:?}");
    // Distinct rotations: each vehicle is its own mounting.
    let rot: Vec<f64> = s["drives"].as_array().unwrap().iter().map(|d| d["rotation_deg"].as_f64().unwrap()).collect();
    assert!(rot.windows(2).all(|w| w[0] != w[1]));

    let subs = s["subscriber"].as_array().unwrap();
    assert_eq!(subs.len(), SUBSCRIBERS);
    for (k, sub) in subs.iter().enumerate() {
        let got: Vec<u64> = serde_json::from_value(sub["received_per_vehicle"].clone()).unwrap();
        for (v, (g, p)) in got.iter().zip(&published).enumerate() {
            assert_eq!(g, p, "subscriber {k}, vehicle veh-{v}: received {g} of {p} messages");
        }
        assert_eq!(sub["out_of_order"], 0, "subscriber {k}: messages out of order");
        assert_eq!(sub["bad"], 0, "subscriber {k}: unparsable messages");
    }
    assert_eq!(s["lost"], 0);
    assert_eq!(s["duplicates"], 0);
    assert_eq!(s["delivered"].as_u64(), Some(published.iter().sum::<u64>() * SUBSCRIBERS as u64));

    let l = &s["latency_ms"];
    println!(
        "fleet test: {VEHICLES} vehicles × {SUBSCRIBERS} subscribers, {} messages published, {} delivered, {:.0} msg/s delivered; latency p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; CPU {:.0} %; test took {:.1} s",
        s["published"],
        s["delivered"],
        s["delivered_msgs_per_s"].as_f64().unwrap_or(f64::NAN),
        l["p50"].as_f64().unwrap_or(f64::NAN),
        l["p99"].as_f64().unwrap_or(f64::NAN),
        l["max"].as_f64().unwrap_or(f64::NAN),
        s["cpu_pct"].as_f64().unwrap_or(f64::NAN),
        t0.elapsed().as_secs_f64()
    );
}
