//! How the MCAP writer's memory grows with the length of one recording file,
//! and what `[record] split_s` bounds it to.
//!
//! The writer keeps an index entry for every chunk until the file is finished,
//! and the recorder ends a chunk every 0.5 s. This writes `--hours` of pipeline
//! time of 100 Hz `/imu/raw` samples (the recorder's own JSON form), a chunk
//! every 0.5 s, to a scratch file, and prints the process's RSS every simulated
//! hour; with `--split-s S` it starts a new file every S s, as the recorder does.
//!
//! `cargo run --release -p mountnet-core --example recording_memory -- --hours 6 [--split-s 3600]`

use std::fs::File;
use std::io::BufWriter;

use mountnet_core::mcap_io::{ImuRawJson, JsonMcapWriter, IMU_RAW_SCHEMA, IMU_RAW_SCHEMA_NAME, IMU_RAW_TOPIC};
use mountnet_core::message::ImuSample;

fn rss_kb() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines().find(|l| l.starts_with("VmRSS:")).and_then(|l| l.split_whitespace().nth(1)).and_then(|v| v.parse().ok()).unwrap_or(0)
}

fn arg(name: &str, default: f64) -> f64 {
    let args: Vec<String> = std::env::args().collect();
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).map(|v| v.parse().unwrap_or_else(|_| panic!("{name}: expected a number, got {v}"))).unwrap_or(default)
}

fn main() {
    let hours = arg("--hours", 6.0);
    let split_s = arg("--split-s", 0.0);
    let path = std::env::temp_dir().join(format!("mountnet-recording-memory-{}.mcap", std::process::id()));
    let open = || {
        let mut w = JsonMcapWriter::new(BufWriter::new(File::create(&path).expect("scratch file"))).unwrap();
        let ch = w.add_topic(IMU_RAW_TOPIC, IMU_RAW_SCHEMA_NAME, IMU_RAW_SCHEMA).unwrap();
        (w, ch)
    };
    let (mut w, mut ch) = open();
    let per_chunk = 50u64; // 0.5 s at 100 Hz
    let chunks = (hours * 7200.0) as u64;
    let split_chunks = (split_s * 2.0) as u64;
    println!("hours  chunks  RSS (MB)   [split_s = {split_s}]");
    println!("{:>5.1}  {:>6}  {:>8.1}", 0.0, 0, rss_kb() as f64 / 1024.0);
    for c in 0..chunks {
        if split_chunks > 0 && c > 0 && c % split_chunks == 0 {
            w.finish().unwrap();
            (w, ch) = open();
        }
        for i in 0..per_chunk {
            let n = c * per_chunk + i;
            let s = ImuSample { t_ns: n * 10_000_000, seq: n, acc: [0.1, -0.2, 9.81], gyro: [0.001, -0.002, 0.01 * (n as f32 * 0.01).sin()], flags: 1 };
            w.write(ch, s.t_ns, s.seq, &ImuRawJson::new(&s, f32::NAN)).unwrap();
        }
        w.flush().unwrap();
        if (c + 1) % 7200 == 0 {
            println!("{:>5.1}  {:>6}  {:>8.1}", (c + 1) as f64 / 7200.0, c + 1, rss_kb() as f64 / 1024.0);
        }
    }
    w.finish().unwrap();
    std::fs::remove_file(&path).ok();
}
