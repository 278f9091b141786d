//! The remote side over real Zenoh sessions: a router-mode session (the same
//! engine as `zenohd`), client mode, TLS with a CA made here, access control,
//! and the bridge node of a running pipeline (status queryable, reset command).

mod common;

use std::path::Path;
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::*;
use zenoh::Wait;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn config(pairs: &[(&str, String)]) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    for (k, v) in pairs {
        c.insert_json5(k, v).unwrap_or_else(|e| panic!("{k} = {v}: {e}"));
    }
    c
}

fn router(endpoint: &str, extra: &[(&str, String)]) -> zenoh::Session {
    let mut pairs = vec![("mode", "\"router\"".to_string()), ("listen/endpoints", format!("[\"{endpoint}\"]"))];
    pairs.extend(extra.iter().cloned());
    zenoh::open(config(&pairs)).wait().expect("router session")
}

fn client(endpoint: &str, extra: &[(&str, String)]) -> zenoh::Result<zenoh::Session> {
    let mut pairs = vec![("mode", "\"client\"".to_string()), ("connect/endpoints", format!("[\"{endpoint}\"]"))];
    pairs.extend(extra.iter().cloned());
    zenoh::open(config(&pairs)).wait()
}

/// Collects every payload received on `key`.
fn collect(s: &zenoh::Session, key: &str) -> (Arc<Mutex<Vec<String>>>, zenoh::pubsub::Subscriber<()>) {
    let got = Arc::new(Mutex::new(Vec::new()));
    let g = got.clone();
    let sub = s
        .declare_subscriber(key)
        .callback(move |smp| g.lock().unwrap().push(String::from_utf8_lossy(&smp.payload().to_bytes()).into_owned()))
        .wait()
        .unwrap();
    (got, sub)
}

fn wait_until(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let t = Instant::now();
    while t.elapsed() < timeout {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    f()
}

#[test]
fn clients_talk_through_a_router() {
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let _r = router(&ep, &[]);
    let vehicle = client(&ep, &[]).unwrap();
    let dash = client(&ep, &[]).unwrap();
    let (got, _sub) = collect(&dash, "mountnet/*/yaw");
    // Block, not drop, when the link is busy (a loaded CI machine), and
    // publish only once the router has passed the subscription on: a fixed
    // 300 ms wait lost the first sample under load.
    let p = vehicle.declare_publisher("mountnet/van-1/yaw").express(true).congestion_control(zenoh::qos::CongestionControl::Block).wait().unwrap();
    assert!(wait_until(Duration::from_secs(5), || p.matching_status().wait().is_ok_and(|m| m.matching())), "the subscription never reached the publisher");
    for i in 0..20 {
        p.put(format!("{{\"n\":{i}}}")).wait().unwrap();
    }
    assert!(wait_until(Duration::from_secs(5), || got.lock().unwrap().len() == 20), "got {}", got.lock().unwrap().len());
}

fn openssl(dir: &Path, args: &[&str]) {
    let out = Command::new("openssl").current_dir(dir).args(args).output().expect("openssl (Debian package openssl)");
    assert!(out.status.success(), "openssl {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// A CA and a server certificate for `localhost`, made with openssl.
fn make_ca(dir: &Path, name: &str) {
    openssl(dir, &["req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", &format!("/CN={name} test CA"), "-keyout", &format!("{name}-ca.key"), "-out", &format!("{name}-ca.pem")]);
    openssl(dir, &["req", "-newkey", "rsa:2048", "-nodes", "-subj", "/CN=localhost", "-keyout", &format!("{name}-server.key"), "-out", &format!("{name}-server.csr")]);
    std::fs::write(dir.join("san.ext"), "subjectAltName=DNS:localhost\n").unwrap();
    openssl(dir, &["x509", "-req", "-in", &format!("{name}-server.csr"), "-CA", &format!("{name}-ca.pem"), "-CAkey", &format!("{name}-ca.key"), "-CAcreateserial", "-days", "2", "-extfile", "san.ext", "-out", &format!("{name}-server.pem")]);
}

#[test]
fn tls_with_a_ca_made_here() {
    let dir = tmpdir("tls");
    make_ca(&dir, "good");
    make_ca(&dir, "other");
    let q = |p: &str| format!("\"{}\"", dir.join(p).display());
    let ep = format!("tls/localhost:{}", free_port());
    let _r = router(&ep, &[("transport/link/tls/listen_certificate", q("good-server.pem")), ("transport/link/tls/listen_private_key", q("good-server.key"))]);
    let trust = |ca: &str| vec![("transport/link/tls/root_ca_certificate", q(ca))];
    let vehicle = client(&ep, &trust("good-ca.pem")).expect("TLS client with the right CA");
    let dash = client(&ep, &trust("good-ca.pem")).unwrap();
    let (got, _sub) = collect(&dash, "mountnet/**");
    std::thread::sleep(Duration::from_millis(300));
    vehicle.put("mountnet/van-1/yaw", "{\"yaw_deg\":1.0}").wait().unwrap();
    assert!(wait_until(Duration::from_secs(5), || got.lock().unwrap().len() == 1), "nothing crossed the TLS link");
    // A client that trusts another CA cannot join.
    let t = Instant::now();
    let bad = client(&ep, &trust("other-ca.pem"));
    assert!(bad.is_err(), "a client trusting a different CA connected");
    eprintln!("wrong CA refused after {:?}", t.elapsed());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn acl_lets_dashboards_subscribe_and_query_but_not_publish() {
    let dir = tmpdir("acl");
    // The shipped router config, with its user file pointed at a copy and a free port.
    let text = std::fs::read_to_string(root().join("config/zenoh-router-acl.json5")).unwrap();
    let users = dir.join("users.txt");
    std::fs::write(&users, "vehicle:v-secret\ndashboard:d-secret\n").unwrap();
    let port = free_port();
    let text = text.replace("config/zenoh-users.txt", users.to_str().unwrap()).replace("tcp/127.0.0.1:7447", &format!("tcp/127.0.0.1:{port}"));
    let cfg_path = dir.join("router.json5");
    std::fs::write(&cfg_path, text).unwrap();
    let _r = zenoh::open(zenoh::Config::from_file(&cfg_path).unwrap()).wait().expect("ACL router");
    let ep = format!("tcp/127.0.0.1:{port}");
    let user = |u: &str, p: &str| vec![("transport/auth/usrpwd/user", format!("\"{u}\"")), ("transport/auth/usrpwd/password", format!("\"{p}\""))];
    let vehicle = client(&ep, &user("vehicle", "v-secret")).unwrap();
    let dash = client(&ep, &user("dashboard", "d-secret")).unwrap();
    // The vehicle answers status queries and listens for commands.
    let _q = vehicle
        .declare_queryable("mountnet/van-1/status")
        .callback(|q| {
            let st = mountnet_bridge::StatusJson { vehicle: "van-1".into(), estimate: None, config: String::new(), estimator: "classical".into(), model_hash: String::new(), version: "0".into(), resets: 0 };
            let _ = q.reply(q.key_expr().clone(), serde_json::to_vec(&st).unwrap()).wait();
        })
        .wait()
        .unwrap();
    let (commands, _c) = collect(&vehicle, "mountnet/van-1/cmd/**");
    let (vehicle_sees_yaw, _v) = collect(&vehicle, "mountnet/*/yaw");
    let (dash_sees, _d) = collect(&dash, "mountnet/*/yaw");
    std::thread::sleep(Duration::from_millis(500));
    // Allowed: the vehicle publishes, the dashboard receives.
    vehicle.put("mountnet/van-1/yaw", "{\"yaw_deg\":2.0}").wait().unwrap();
    assert!(wait_until(Duration::from_secs(5), || dash_sees.lock().unwrap().len() == 1), "the dashboard did not receive the vehicle's estimate");
    // Allowed: the dashboard queries the status.
    let replies: Vec<_> = dash.get("mountnet/van-1/status").timeout(Duration::from_secs(3)).wait().unwrap().iter().collect();
    assert_eq!(replies.len(), 1, "status query");
    assert!(replies[0].result().is_ok());
    // Denied: the dashboard publishes a command and a fake estimate; nobody receives them.
    dash.put("mountnet/van-1/cmd/reset", "1").wait().unwrap();
    dash.put("mountnet/van-2/yaw", "{\"yaw_deg\":99.0}").wait().unwrap();
    std::thread::sleep(Duration::from_secs(1));
    assert!(commands.lock().unwrap().is_empty(), "a dashboard's command got through: {:?}", commands.lock().unwrap());
    // `mountnet reset` with the dashboard's credentials: the status answers, the
    // command is dropped, and the command says so instead of claiming a reset.
    let dash_cfg = dir.join("dashboard.json5");
    std::fs::write(&dash_cfg, "{ transport: { auth: { usrpwd: { user: \"dashboard\", password: \"d-secret\" } } } }").unwrap();
    let out = Command::new(mountnet_bin()).args(["reset", "--vehicle", "van-1", "--timeout", "1", "--connect", &ep, "--zenoh-config"]).arg(&dash_cfg).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("van-1: the bridge did not pass the reset on within 1 s") && err.contains("access control"), "mountnet reset as a dashboard: {err}");
    assert!(commands.lock().unwrap().is_empty(), "mountnet reset got through as a dashboard");
    assert_eq!(vehicle_sees_yaw.lock().unwrap().len(), 1, "a dashboard's publication got through");
    // A wrong password cannot join at all.
    assert!(client(&ep, &user("dashboard", "wrong")).is_err(), "wrong password accepted");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bridge_publishes_answers_status_and_resets_alignment() {
    let _lock = pipeline_lock();
    let dir = tmpdir("bridge");
    let port = free_port();
    let zcfg = dir.join("zenoh.json5");
    std::fs::write(&zcfg, format!("{{ mode: \"peer\", listen: {{ endpoints: [\"tcp/127.0.0.1:{port}\"] }}, scouting: {{ multicast: {{ enabled: false }} }} }}")).unwrap();
    let cfg = dir.join("pipeline.toml");
    std::fs::write(
        &cfg,
        format!(
            "[source]\nkind = \"replay\"\nfile = \"{}\"\nspeed = 4.0\n[bridge]\nenabled = true\nvehicle = \"test-van\"\nzenoh = \"{}\"\nimu_raw = true\n",
            root().join("recordings/kitti_2011_10_03_drive_0047.mcap").display(),
            zcfg.display()
        ),
    )
    .unwrap();
    let mut g = start_run(&cfg, &[]);
    let stderr = g.0.as_mut().unwrap().stderr.take().unwrap();
    let log = Arc::new(Mutex::new(String::new()));
    let l2 = log.clone();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::BufReader::new(stderr).lines().map_while(Result::ok) {
            l2.lock().unwrap().push_str(&(line + "\n"));
        }
    });
    let ep = format!("tcp/127.0.0.1:{port}");
    assert!(wait_until(Duration::from_secs(15), || log.lock().unwrap().contains("bridge: ready")), "bridge never ready:\n{}", log.lock().unwrap());
    let s = client(&ep, &[]).expect("connect to the bridge");
    let (yaw, _y) = collect(&s, "mountnet/test-van/yaw");
    let (yaw_raw, _yr) = collect(&s, "mountnet/test-van/yaw/raw");
    let raw_n = Arc::new(Mutex::new(0usize));
    let rn = raw_n.clone();
    let _raw = s
        .declare_subscriber("mountnet/test-van/imu/raw")
        .callback(move |smp| {
            let b = smp.payload().to_bytes();
            mountnet_bridge::decode_raw_imu(&b).expect("valid binary raw IMU");
            *rn.lock().unwrap() += 1;
        })
        .wait()
        .unwrap();
    let n_of = |y: &Arc<Mutex<Vec<String>>>| y.lock().unwrap().last().and_then(|l| serde_json::from_str::<mountnet_bridge::YawJson>(l).ok()).map(|j| j.n).unwrap_or(0);
    assert!(wait_until(Duration::from_secs(20), || n_of(&yaw) >= 10), "no tracking estimates over Zenoh");
    let last: mountnet_bridge::YawJson = serde_json::from_str(yaw.lock().unwrap().last().unwrap()).unwrap();
    assert!(last.yaw_deg.is_some() && last.n > 0);
    assert!(*raw_n.lock().unwrap() > 100, "raw IMU not republished");
    // The raw estimator output: each estimate's raw angle is the raw output
    // of the same step, and the yaw-rate bias is there (this drive never
    // stops: the bias comes from the most common yaw rate).
    let raws: Vec<mountnet_bridge::RawYawJson> = yaw_raw.lock().unwrap().iter().map(|l| serde_json::from_str(l).expect("yaw/raw is RawYawJson")).collect();
    assert!(raws.len() >= 10 && raws.iter().any(|r| r.raw_deg.is_some() && r.moving), "yaw/raw: {} outputs", raws.len());
    let by_t = |t: f64| raws.iter().find(|r| (r.t_s - t).abs() < 1e-6);
    let matched = yaw.lock().unwrap().iter().filter_map(|l| serde_json::from_str::<mountnet_bridge::YawJson>(l).ok()).filter_map(|e| by_t(e.t_s).map(|r| (e.raw_deg, r.raw_deg))).collect::<Vec<_>>();
    assert!(matched.len() >= 5 && matched.iter().all(|(a, b)| a == b), "raw angles on yaw and yaw/raw: {matched:?}");
    assert!(raws.iter().any(|r| r.yaw_rate_bias_rad_s != 0.0), "no yaw-rate bias on yaw/raw");
    // The status queryable: estimate, config and model hash.
    let replies: Vec<_> = s.get("mountnet/test-van/status").timeout(Duration::from_secs(3)).wait().unwrap().iter().collect();
    let st: mountnet_bridge::StatusJson = serde_json::from_slice(&replies[0].result().unwrap().payload().to_bytes()).unwrap();
    assert_eq!(st.vehicle, "test-van");
    assert!(st.config.contains("kitti_2011_10_03_drive_0047") && !st.model_hash.is_empty() && st.estimate.is_some());
    // Reset: the stage nodes forget the alignment and the smoother restarts its count.
    let n_before = last.n;
    s.put("mountnet/test-van/cmd/reset", "").wait().unwrap();
    assert!(wait_until(Duration::from_secs(5), || log.lock().unwrap().contains("smooth: alignment reset")), "reset not applied:\n{}", log.lock().unwrap());
    assert!(log.lock().unwrap().contains("infer: alignment reset"));
    let seen = yaw.lock().unwrap().len();
    assert!(wait_until(Duration::from_secs(5), || yaw.lock().unwrap().len() > seen + 2));
    let after: mountnet_bridge::YawJson = serde_json::from_str(yaw.lock().unwrap().last().unwrap()).unwrap();
    assert!(after.n < n_before, "the smoother did not restart: n {} then {}", n_before, after.n);
    // `mountnet watch` on another session shows it live.
    let out = Command::new(mountnet_bin()).args(["watch", "--vehicle", "test-van", "--lines", "--count", "3", "--connect", &ep]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && text.lines().count() == 3 && text.contains("test-van t="), "watch: {text}\n{}", String::from_utf8_lossy(&out.stderr));
    // `mountnet status` reads the same queryable: as the bridge sent it, or a summary.
    let out = Command::new(mountnet_bin()).args(["status", "--vehicle", "test-van", "--json", "--connect", &ep]).output().unwrap();
    assert!(out.status.success(), "mountnet status --json: {}", String::from_utf8_lossy(&out.stderr));
    let st: mountnet_bridge::StatusJson = serde_json::from_slice(&out.stdout).expect("status --json prints the bridge's StatusJson");
    assert_eq!((st.vehicle.as_str(), st.resets, st.model_hash.as_str()), ("test-van", 1, "classical (no weights)"));
    assert!(st.config.contains("kitti_2011_10_03_drive_0047") && st.estimate.is_some());
    let out = Command::new(mountnet_bin()).args(["status", "--vehicle", "test-van", "--config", "--connect", &ep]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let head = format!("test-van: mountnet {} running classical (no weights), 1 reset since its bridge started\n  estimate at t = ", env!("CARGO_PKG_VERSION"));
    assert!(out.status.success() && text.starts_with(&head) && text.contains("  config:\n    [source]"), "mountnet status: {text}");
    eprintln!("{}", text.lines().take(2).collect::<Vec<_>>().join("\n"));
    // `mountnet reset` puts the same command and checks that it took effect: the
    // bridge's count of resets goes to 2 and the smoother's count starts again.
    assert!(wait_until(Duration::from_secs(10), || n_of(&yaw) >= 5), "the estimates did not come back after the first reset");
    let out = Command::new(mountnet_bin()).args(["reset", "--vehicle", "test-van", "--connect", &ep]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && text.contains("test-van: alignment reset (reset #2 since its bridge started); the estimates restarted"), "mountnet reset: {text}\n{}", String::from_utf8_lossy(&out.stderr));
    eprintln!("{}", text.trim());
    assert!(wait_until(Duration::from_secs(5), || log.lock().unwrap().matches("smooth: alignment reset").count() == 2), "the second reset did not reach the smoother:\n{}", log.lock().unwrap());
    // A vehicle nobody runs: a clear error after the timeout, not a hang.
    let out = Command::new(mountnet_bin()).args(["reset", "--vehicle", "no-such-van", "--timeout", "1", "--connect", &ep]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("no vehicle 'no-such-van' answered mountnet/no-such-van/status"), "mountnet reset of an unknown vehicle: {err}");
    let out = Command::new(mountnet_bin()).args(["status", "--vehicle", "no-such-van", "--timeout", "1", "--connect", &ep]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("no vehicle 'no-such-van' answered mountnet/no-such-van/status"), "mountnet status of an unknown vehicle: {err}");
    drop(g);
    std::fs::remove_dir_all(&dir).ok();
}
