//! Writes the seed corpora of the fuzz targets from the bundled real drive
//! `tests/fixtures/kitti_0009_cut.csv` (KITTI, CC BY-NC-SA 3.0).
//!
//! Run from `fuzz/`: `cargo run --example gen_seeds` (stable toolchain, no fuzzing flags).
//! Seeds are small (< 20 KB); existing files of the same name are overwritten.

use std::path::Path;

use mountnet_core::csv_reader::{write_csv, CsvOptions};
use mountnet_core::drive::Drive;
use mountnet_core::mcap_io::{read_drive, write_drive_mcap};
use mountnet_core::witmotion::{
    encode_frame, encode_sample, encode_sample_with, TempScale, TYPE_ACCEL, TYPE_GYRO,
};

fn write(dir: &Path, name: &str, bytes: &[u8]) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join(name), bytes).unwrap();
    println!("{:>7} B  {}", bytes.len(), dir.join(name).display());
}

fn cut(d: &Drive, n: usize) -> Drive {
    let mut c = d.clone();
    c.samples.truncate(n);
    c.speed.truncate(n);
    c
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let fixture = root.join("../tests/fixtures/kitti_0009_cut.csv");
    let drive = read_drive(&fixture, &CsvOptions::default()).expect("read the fixture");
    let text = std::fs::read_to_string(&fixture).unwrap();
    let corpus = root.join("corpus");

    // ----------------------------------------------------------- witmotion --
    // 8 control bytes (little-endian u64: bit 0 = temperature scale, the rest
    // seeds chunking and host-clock jitter), then the serial stream.
    let w = corpus.join("witmotion");
    let stream = |ctl: u64, n: usize, skip: usize, temp: TempScale| -> Vec<u8> {
        let mut v = ctl.to_le_bytes().to_vec();
        for s in drive.samples.iter().skip(skip).take(n) {
            v.extend_from_slice(encode_sample_with(s, 31.5, temp).as_flattened());
        }
        v
    };
    write(
        &w,
        "clean_10_samples",
        &stream(0x2468_ace0, 10, 0, TempScale::Mpu6050),
    );
    write(
        &w,
        "clean_centi_5_samples",
        &stream(0x1357_9bdf, 5, 100, TempScale::Centi),
    );
    // Lost bytes, garbage with false headers, a frame of unknown type, a bad checksum.
    let mut v = 0xdead_beef_u64.to_le_bytes().to_vec();
    for (k, s) in drive.samples.iter().skip(200).take(8).enumerate() {
        let [a, g, ang] = encode_sample(s, 25.0);
        match k {
            1 => v.extend_from_slice(&a[..6]),
            2 => v.extend_from_slice(&[0x55, 0x12, 0x00, 0x55]),
            3 => v.extend_from_slice(&encode_frame(0x54, [0x5555, 0x0155, 0x5501, -1])),
            4 => {
                let mut bad = g;
                bad[10] ^= 0x20;
                v.extend_from_slice(&a);
                v.extend_from_slice(&bad);
                continue;
            }
            _ => v.extend_from_slice(&a),
        }
        v.extend_from_slice(&g);
        v.extend_from_slice(&ang);
    }
    write(&w, "corrupted_8_samples", &v);
    // Gyro before accel, two accels in a row, full-scale values.
    let mut v = 7u64.to_le_bytes().to_vec();
    v.extend_from_slice(&encode_frame(TYPE_GYRO, [1, 2, 3, 0]));
    v.extend_from_slice(&encode_frame(TYPE_ACCEL, [i16::MAX, i16::MIN, 0, i16::MIN]));
    v.extend_from_slice(&encode_frame(
        TYPE_ACCEL,
        [i16::MIN, i16::MAX, -1, i16::MAX],
    ));
    v.extend_from_slice(&encode_frame(TYPE_GYRO, [i16::MIN, i16::MAX, 0, 0]));
    write(&w, "order_and_full_scale", &v);

    // ----------------------------------------------------------------- csv --
    let c = corpus.join("csv");
    let lines: Vec<&str> = text.lines().collect();
    let head = |n: usize| lines[..n].join("\n") + "\n";
    let h50 = head(50);
    write(&c, "kitti_50_lines.csv", h50.as_bytes());
    write(
        &c,
        "kitti_50_lines_crlf.csv",
        h50.replace('\n', "\r\n").as_bytes(),
    );
    write(
        &c,
        "kitti_50_lines_semicolon.csv",
        h50.replace(',', ";").as_bytes(),
    );
    let mut wrong_fields = head(10);
    wrong_fields.push_str("16.1,1,2,3\n");
    write(&c, "wrong_field_count.csv", wrong_fields.as_bytes());
    let mut not_num = head(10);
    not_num.push_str("16.2,abc,0,9.8,0,0,0,1\n");
    write(&c, "not_a_number.csv", not_num.as_bytes());
    let mut odd = head(5);
    odd.push_str("16.3,,0,9.8,nan,inf,-0,\n16.2,1e3,-1e-40,9.8,0,0,0,x\n-1,0,0,0,0,0,0,0\n");
    write(&c, "empty_nan_backwards_negative.csv", odd.as_bytes());
    let reordered = "speed_m_s, gyro_z_rad_s ,gyro_y_rad_s,gyro_x_rad_s,acc_z_m_s2,acc_y_m_s2,acc_x_m_s2,t_s,extra\n\
                     1.5,0.1,0.2,0.3,9.8,0.1,-0.2,0.01,\"q,u\"\"o\"\n";
    write(&c, "reordered_quoted.csv", reordered.as_bytes());
    write(
        &c,
        "header_only.csv",
        (lines[0].to_string() + "\n").as_bytes(),
    );
    write(&c, "unknown_column.csv", b"t,ax,ay,az\n0,1,2,3\n");
    write(
        &c,
        "huge_time.csv",
        (lines[0].to_string() + "\n1.8e10,0,0,9.8,0,0,0,0\n1e300,0,0,0,0,0,0,0\n").as_bytes(),
    );
    let mut round = Vec::new();
    write_csv(&cut(&drive, 10), &mut round).unwrap();
    write(&c, "write_csv_10_rows.csv", &round);

    // ---------------------------------------------------------------- mcap --
    let m = corpus.join("mcap");
    std::fs::create_dir_all(&m).unwrap();
    for (name, n) in [("kitti_200.mcap", 200), ("kitti_10.mcap", 10)] {
        let p = m.join(name);
        write_drive_mcap(&cut(&drive, n), &p).unwrap();
        println!(
            "{:>7} B  {}",
            std::fs::metadata(&p).unwrap().len(),
            p.display()
        );
    }
    let full = std::fs::read(m.join("kitti_10.mcap")).unwrap();
    write(&m, "kitti_10_cut_short.mcap", &full[..full.len() * 2 / 3]);
}
