//! The live dashboard in a real browser: a real pipeline (`mountnet run`,
//! replaying a KITTI drive at 2× with the Zenoh bridge on), `mountnet
//! dashboard` subscribed to the bridge, and headless Chromium reading the page.
//!
//! Needs Debian's `chromium` (`apt-get install chromium`) and the node
//! binaries (`cargo build --workspace`).
//!
//! Chromium is driven over the DevTools protocol on a pipe
//! (`--remote-debugging-pipe`: commands on fd 3, replies on fd 4, NUL-terminated
//! JSON), because the one-shot modes cannot wait for live data: `--dump-dom`
//! and `--screenshot` fire at the load event (an empty page: "connecting…"),
//! `--timeout` does not delay them, and `--virtual-time-budget` never expires
//! while the server-sent-events request is open (Chromium hangs).
//!
//! Artifacts: `<target>/test-artifacts/dashboard.png` and `dashboard.html`.

mod common;

use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::io::{FromRawFd, RawFd};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use common::*;
use serde_json::{json, Value};

const CHROMIUM: &str = "/usr/bin/chromium";
const VEHICLE: &str = "dash-test";

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// `<target>/test-artifacts` (next to the profile folder of the binary under test).
fn artifacts_dir() -> PathBuf {
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_mountnet"));
    let d = bin.parent().and_then(|p| p.parent()).map(|t| t.join("test-artifacts")).unwrap_or_else(|| root().join("target/test-artifacts"));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Start a process with stdout and stderr going to files in `dir`.
fn spawn_logged(dir: &Path, tag: &str, cmd: &mut Command) -> (ChildGuard, PathBuf) {
    let log = dir.join(format!("{tag}.log"));
    let f = File::create(&log).unwrap();
    let child = cmd.stdout(Stdio::from(f.try_clone().unwrap())).stderr(Stdio::from(f)).spawn().unwrap_or_else(|e| panic!("cannot start {tag}: {e}"));
    (ChildGuard(Some(child)), log)
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_default()
}

/// Wait until `log` contains `what`; panic with the log after `timeout`.
fn wait_for_log(log: &Path, what: &str, timeout: Duration, guard: &mut ChildGuard) {
    let t0 = Instant::now();
    while !read(log).contains(what) {
        if let Some(st) = guard.0.as_mut().and_then(|c| c.try_wait().ok().flatten()) {
            panic!("{} exited ({st}) before printing '{what}':\n{}", log.display(), read(log));
        }
        assert!(t0.elapsed() < timeout, "no '{what}' after {timeout:?} in {}:\n{}", log.display(), read(log));
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Headless Chromium driven over `--remote-debugging-pipe`.
struct Browser {
    to: File,
    from: mpsc::Receiver<Value>,
    next_id: u64,
    session: Option<String>,
    pgid: i32,
    child: ChildGuard,
}

fn pipe() -> (RawFd, RawFd) {
    let mut fds = [0; 2];
    assert_eq!(unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) }, 0, "pipe2");
    (fds[0], fds[1])
}

impl Browser {
    /// The flags that work as root in a container, plus the DevTools pipe.
    fn flags(profile: &Path) -> Vec<String> {
        [
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-dev-shm-usage",
            "--hide-scrollbars",
            "--window-size=1280,800",
            "--remote-debugging-pipe",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([format!("--user-data-dir={}", profile.display()), "about:blank".to_string()])
        .collect()
    }

    fn launch(profile: &Path, log: &Path) -> Browser {
        let (cmd_r, cmd_w) = pipe(); // we write commands, Chromium reads them on fd 3
        let (ev_r, ev_w) = pipe(); // Chromium writes replies on fd 4, we read them
        let f = File::create(log).unwrap();
        let mut cmd = Command::new(CHROMIUM);
        cmd.args(Self::flags(profile)).stdin(Stdio::null()).stdout(Stdio::from(f.try_clone().unwrap())).stderr(Stdio::from(f));
        unsafe {
            cmd.pre_exec(move || {
                // Own process group, so that every Chromium helper process can be ended together.
                libc::setpgid(0, 0);
                if libc::dup2(cmd_r, 3) < 0 || libc::dup2(ev_w, 4) < 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = cmd.spawn().unwrap_or_else(|e| panic!("cannot start {CHROMIUM}: {e}"));
        let pgid = child.id() as i32;
        unsafe {
            libc::close(cmd_r);
            libc::close(ev_w);
        }
        let to = unsafe { File::from_raw_fd(cmd_w) };
        let from_file = unsafe { File::from_raw_fd(ev_r) };
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut r = BufReader::new(from_file);
            let mut buf = Vec::new();
            loop {
                buf.clear();
                match r.read_until(0, &mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(_) => {
                        if buf.last() == Some(&0) {
                            buf.pop();
                        }
                        if let Ok(v) = serde_json::from_slice::<Value>(&buf) {
                            if tx.send(v).is_err() {
                                break;
                            }
                        }
                    }
                }
            }
        });
        Browser { to, from: rx, next_id: 1, session: None, pgid, child: ChildGuard(Some(child)) }
    }

    /// Send a command (to the attached page, if any) and wait for its reply.
    fn call(&mut self, method: &str, params: Value) -> Result<Value, String> {
        let id = self.next_id;
        self.next_id += 1;
        let mut msg = json!({ "id": id, "method": method, "params": params });
        if let Some(s) = &self.session {
            msg["sessionId"] = json!(s);
        }
        let mut bytes = serde_json::to_vec(&msg).unwrap();
        bytes.push(0);
        self.to.write_all(&bytes).map_err(|e| format!("{method}: write to Chromium: {e}"))?;
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let v = self.from.recv_timeout(left).map_err(|e| format!("{method}: no reply from Chromium ({e})"))?;
            if v["id"].as_u64() == Some(id) {
                return match v.get("error") {
                    Some(e) => Err(format!("{method}: {e}")),
                    None => Ok(v["result"].clone()),
                };
            }
            // Anything else is an event: ignored.
        }
    }

    /// Open `url` in a new page and attach to it.
    fn open(&mut self, url: &str) -> Result<(), String> {
        let t = self.call("Target.createTarget", json!({ "url": url }))?;
        let target = t["targetId"].as_str().ok_or("Target.createTarget: no targetId")?.to_string();
        let a = self.call("Target.attachToTarget", json!({ "targetId": target, "flatten": true }))?;
        self.session = Some(a["sessionId"].as_str().ok_or("Target.attachToTarget: no sessionId")?.to_string());
        self.call("Emulation.setDeviceMetricsOverride", json!({ "width": 1280, "height": 800, "deviceScaleFactor": 1, "mobile": false }))?;
        Ok(())
    }

    /// Evaluate a JS expression in the page; its JSON value.
    fn eval(&mut self, expr: &str) -> Result<Value, String> {
        let r = self.call("Runtime.evaluate", json!({ "expression": expr, "returnByValue": true }))?;
        if let Some(e) = r.get("exceptionDetails") {
            return Err(format!("JS exception: {e}"));
        }
        Ok(r["result"]["value"].clone())
    }

    fn screenshot(&mut self) -> Result<Vec<u8>, String> {
        let r = self.call("Page.captureScreenshot", json!({ "format": "png" }))?;
        base64_decode(r["data"].as_str().ok_or("Page.captureScreenshot: no data")?)
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        self.session = None;
        let _ = self.call("Browser.close", json!({}));
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(3) {
            if let Some(c) = self.child.0.as_mut() {
                if c.try_wait().ok().flatten().is_some() {
                    break;
                }
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        // Chromium's helpers (zygote, renderer, …) are in its process group.
        unsafe {
            libc::kill(-self.pgid, libc::SIGKILL);
        }
    }
}

fn base64_decode(s: &str) -> Result<Vec<u8>, String> {
    let val = |c: u8| -> Result<u32, String> {
        Ok(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return Err(format!("base64: bad character {c}")),
        } as u32)
    };
    let bytes: Vec<u8> = s.bytes().filter(|c| !c.is_ascii_whitespace()).collect();
    let mut out = Vec::with_capacity(bytes.len() / 4 * 3);
    for chunk in bytes.chunks(4) {
        let pad = chunk.iter().filter(|c| **c == b'=').count();
        let mut n = 0u32;
        for (i, c) in chunk.iter().enumerate() {
            n |= if *c == b'=' { 0 } else { val(*c)? } << (18 - 6 * i);
        }
        let b = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
        out.extend_from_slice(&b[..3 - pad]);
    }
    Ok(out)
}

/// What the page shows for the test vehicle (null while there is no card).
const READ_CARD: &str = r#"(() => {
  const c = document.getElementById("vehicle-dash-test");
  if (!c) return null;
  const f = n => { const e = c.querySelector(`[data-field="${n}"]`); return e ? e.textContent : null; };
  return { yaw: f("yaw"), updates: f("updates"), state: f("state"), t: f("t"), confidence: f("confidence"),
           health: f("health"), status: document.getElementById("status").textContent,
           needle: (c.querySelector(".needle") || { getAttribute: () => null }).getAttribute("transform"),
           cards: document.querySelectorAll(".card").length };
})()"#;

fn is_angle(s: &str) -> bool {
    // "+1.2°", "-3.4°", "0.7°" (one decimal, a degree sign; not the "–" placeholder).
    let Some(num) = s.strip_suffix('°') else { return false };
    let num = num.strip_prefix(['+', '-', '−']).unwrap_or(num);
    let Some((a, b)) = num.split_once('.') else { return false };
    !a.is_empty() && a.bytes().all(|c| c.is_ascii_digit()) && b.len() == 1 && b.bytes().all(|c| c.is_ascii_digit()) && num.parse::<f64>().is_ok_and(|x| x <= 180.0)
}

/// Pixels of `png` for which `pred(r, g, b)` holds, and the image size.
fn count_pixels(png: &[u8], pred: impl Fn(i32, i32, i32) -> bool) -> (usize, u32, u32) {
    let dec = png::Decoder::new(png);
    let mut reader = dec.read_info().expect("screenshot: not a PNG");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("screenshot: cannot decode the PNG");
    let ch = match info.color_type {
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        other => panic!("screenshot: unexpected colour type {other:?}"),
    };
    let n = buf[..info.buffer_size()].chunks(ch).filter(|p| pred(p[0] as i32, p[1] as i32, p[2] as i32)).count();
    (n, info.width, info.height)
}

#[test]
fn dashboard_shows_a_live_vehicle_in_chromium() {
    assert!(Path::new(CHROMIUM).exists(), "{CHROMIUM} is missing: this test needs Debian's Chromium (apt-get install chromium)");
    let bin = mountnet_bin();
    let bridge = bin.parent().unwrap().join("mountnet-bridge");
    assert!(bridge.exists(), "{} is missing: run `cargo build --workspace` before the tests", bridge.display());
    let _lock = pipeline_lock();
    let t_start = Instant::now(); // after the lock: other tests may hold it for a while
    let dir = tmpdir("dashboard");

    // The pipeline with the bridge on a free loopback port.
    let zport = free_port();
    let zenoh_cfg = dir.join("zenoh.json5");
    std::fs::write(
        &zenoh_cfg,
        format!(
            "{{ mode: \"peer\", listen: {{ endpoints: [\"tcp/127.0.0.1:{zport}\"] }}, connect: {{ endpoints: [] }},\n  scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }} }}\n"
        ),
    )
    .unwrap();
    let drive = root().join("recordings/kitti_2011_10_03_drive_0047.mcap");
    let cfg = dir.join("pipeline.toml");
    std::fs::write(
        &cfg,
        format!(
            "[source]\nkind = \"replay\"\nfile = \"{}\"\nspeed = 2.0\n\n[params]\nestimator = \"classical\"\n\n[params.smoother]\nn = 30\nweighted = false\n\n[bridge]\nenabled = true\nvehicle = \"{VEHICLE}\"\nzenoh = \"{}\"\n",
            drive.display(),
            zenoh_cfg.display()
        ),
    )
    .unwrap();
    let (mut run, run_log) = spawn_logged(&dir, "run", Command::new(&bin).arg("run").arg("--config").arg(&cfg));
    wait_for_log(&run_log, "bridge: ready", Duration::from_secs(30), &mut run);
    let t_bridge = t_start.elapsed();

    // The dashboard, a Zenoh client of the bridge.
    let hport = free_port();
    let (mut dash, dash_log) = spawn_logged(
        &dir,
        "dashboard",
        Command::new(&bin).args(["dashboard", "--listen", &format!("127.0.0.1:{hport}"), "--connect", &format!("tcp/127.0.0.1:{zport}")]),
    );
    wait_for_log(&dash_log, "dashboard: http://", Duration::from_secs(20), &mut dash);
    let url = format!("http://127.0.0.1:{hport}/");

    // Chromium.
    let profile = dir.join("chromium-profile");
    std::fs::create_dir_all(&profile).unwrap();
    let chrome_log = dir.join("chromium.log");
    let mut b = Browser::launch(&profile, &chrome_log);
    let logs = |what: &str| format!("{what}\n--- mountnet run:\n{}\n--- dashboard:\n{}", read(&run_log), read(&dash_log));
    b.call("Browser.getVersion", json!({})).unwrap_or_else(|e| panic!("{e}\n--- chromium:\n{}", read(&chrome_log)));
    b.open(&url).unwrap();
    let t_page = t_start.elapsed();

    // First read: as soon as the card shows an angle.
    let t0 = Instant::now();
    let first = loop {
        let v = b.eval(READ_CARD).unwrap_or_else(|e| panic!("{}", logs(&e)));
        if v["yaw"].as_str().is_some_and(is_angle) {
            break v;
        }
        assert!(t0.elapsed() < Duration::from_secs(40), "{}", logs(&format!("no vehicle card with an angle after 40 s; the page shows {v}")));
        std::thread::sleep(Duration::from_millis(250));
    };
    let t_first = t_start.elapsed();
    // Second read, 2 s later (8 estimates at 2×: the page must have moved on).
    std::thread::sleep(Duration::from_secs(2));
    let second = b.eval(READ_CARD).unwrap();
    let html = b.eval("document.documentElement.outerHTML").unwrap();
    println!("first read  ({:.1} s after the page was opened): {first}", (t_first - t_page).as_secs_f64());
    println!("second read (2 s later): {second}");
    // If it has not, find out when it does, for the failure message.
    let stalled = if second["updates"] == first["updates"] {
        let t1 = Instant::now();
        let mut next = None;
        while t1.elapsed() < Duration::from_secs(15) {
            let v = b.eval(READ_CARD).unwrap();
            if v["updates"] != first["updates"] {
                next = Some((t1.elapsed().as_secs_f64() + 2.0, v));
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        Some(match next {
            Some((dt, v)) => format!("the page did not update for {dt:.1} s (8 estimates are due in 2 s), then jumped to {v}: the server-sent events arrive in bursts (tiny_http's chunked encoder buffers 8 KiB of body before it writes: src/dashboard.rs /events)"),
            None => "the page did not update for 17 s".to_string(),
        })
    } else {
        None
    };

    // The screenshot once the plot has some history: 30 s of drive (15 s at 2×).
    let t2 = Instant::now();
    while b.eval(READ_CARD).unwrap()["t"].as_str().and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0) < 30.0 && t2.elapsed() < Duration::from_secs(25) {
        std::thread::sleep(Duration::from_millis(250));
    }
    let shown = b.eval(READ_CARD).unwrap();
    println!("at the screenshot: {shown}");
    let art = artifacts_dir();
    std::fs::write(art.join("dashboard.html"), html.as_str().unwrap_or_default()).unwrap();
    let png = b.screenshot().unwrap();
    let shot = art.join("dashboard.png");
    std::fs::write(&shot, &png).unwrap();
    drop(b);

    // The card, live.
    if let Some(why) = stalled {
        panic!("{why}");
    }
    assert_eq!(first["cards"], 1, "one vehicle card: {first}");
    assert_eq!(second["status"], "live", "{second}");
    let yaw = second["yaw"].as_str().unwrap_or_default();
    assert!(is_angle(yaw), "yaw field is '{yaw}', expected an angle like +1.2°");
    let (u1, u2) = (first["updates"].as_str().and_then(|s| s.parse::<u64>().ok()), second["updates"].as_str().and_then(|s| s.parse::<u64>().ok()));
    assert!(matches!((u1, u2), (Some(a), Some(b)) if b > a), "updates did not grow: {u1:?} → {u2:?}");
    let (t1, t2) = (first["t"].as_str().and_then(|s| s.parse::<f64>().ok()), second["t"].as_str().and_then(|s| s.parse::<f64>().ok()));
    assert!(matches!((t1, t2), (Some(a), Some(b)) if b > a), "pipeline time did not advance: {t1:?} → {t2:?}");
    assert!(second["state"] == "tracking" || second["state"] == "warming_up" || second["state"] == "stationary", "{second}");
    assert!(second["needle"].as_str().is_some_and(|s| s.starts_with("rotate(")), "the gauge needle was not turned: {second}");

    // The screenshot: a 1280×800 PNG with the gauge needle (#c33, the only red) and the
    // yaw plot line (#1f5fbf, the only blue) drawn; anti-aliased pixels count too.
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "{}: not a PNG", shot.display());
    let (red, w, h) = count_pixels(&png, |r, g, b| r - g > 80 && r - b > 80);
    let (blue, _, _) = count_pixels(&png, |r, g, b| b - r > 80 && b - g > 40);
    println!("screenshot {} ({} bytes, {w}×{h}): needle pixels {red}, plot-line pixels {blue}", shot.display(), png.len());
    assert_eq!((w, h), (1280, 800), "screenshot size");
    assert!(png.len() > 15_000, "screenshot is only {} bytes", png.len());
    assert!(red > 40, "no gauge needle in the screenshot ({red} red pixels)");
    assert!(blue > 60, "no yaw plot line in the screenshot ({blue} blue pixels)");

    drop(dash);
    drop(run);
    std::fs::remove_dir_all(&dir).ok();
    println!(
        "dashboard test: bridge ready after {:.1} s, page opened after {:.1} s, first angle on the page {:.1} s later, total {:.1} s",
        t_bridge.as_secs_f64(),
        t_page.as_secs_f64(),
        (t_first - t_page).as_secs_f64(),
        t_start.elapsed().as_secs_f64()
    );
}

#[test]
fn angle_format() {
    assert!(is_angle("+1.2°") && is_angle("-3.4°") && is_angle("0.7°") && is_angle("-179.9°"));
    assert!(!is_angle("–") && !is_angle("1.23°") && !is_angle("abc°") && !is_angle("1.2"));
    assert_eq!(base64_decode("aGVsbG8=").unwrap(), b"hello");
    assert_eq!(base64_decode("aGk=").unwrap(), b"hi");
}

/// A vehicle id is a Zenoh key chunk, and any publisher on the network can pick
/// one: the page must show it as text, never as markup.
#[test]
fn dashboard_shows_a_hostile_vehicle_id_as_text() {
    use zenoh::Wait;
    assert!(Path::new(CHROMIUM).exists(), "{CHROMIUM} is missing: this test needs Debian's Chromium (apt-get install chromium)");
    let bin = mountnet_bin();
    let dir = tmpdir("dashboard-xss");
    // A Zenoh peer standing in for a vehicle's bridge.
    let zport = free_port();
    let mut zc = zenoh::Config::default();
    zc.insert_json5("mode", "\"peer\"").unwrap();
    zc.insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{zport}\"]")).unwrap();
    zc.insert_json5("scouting/multicast/enabled", "false").unwrap();
    let z = zenoh::open(zc).wait().unwrap();
    let hport = free_port();
    let (mut dash, dash_log) = spawn_logged(
        &dir,
        "dashboard",
        Command::new(&bin).args(["dashboard", "--listen", &format!("127.0.0.1:{hport}"), "--connect", &format!("tcp/127.0.0.1:{zport}")]),
    );
    wait_for_log(&dash_log, "dashboard: http://", Duration::from_secs(20), &mut dash);
    let profile = dir.join("chromium-profile");
    std::fs::create_dir_all(&profile).unwrap();
    let mut b = Browser::launch(&profile, &dir.join("chromium.log"));
    b.open(&format!("http://127.0.0.1:{hport}/")).unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let evil = "<img src=x onerror=window.__xss=1>";
    let e = mountnet_core::message::YawEstimate { yaw_rad: 0.3, raw_yaw_rad: 0.3, confidence: 0.5, state: 1, quat: [1.0, 0.0, 0.0, 0.0], ..Default::default() };
    let body = serde_json::to_vec(&mountnet_bridge::YawJson::new(&e, mountnet_bridge::unix_ns())).unwrap();
    let t0 = Instant::now();
    let mut seen = Value::Null;
    while t0.elapsed() < Duration::from_secs(20) {
        // Enough events to get through the server's buffering, too.
        for _ in 0..10 {
            z.put(format!("mountnet/{evil}/yaw"), body.clone()).wait().unwrap();
            z.put("mountnet/good-1/yaw", body.clone()).wait().unwrap();
        }
        seen = b.eval(r#"({ cards: document.querySelectorAll(".card").length, injected: document.querySelectorAll(".card h2 *").length, xss: window.__xss === 1, titles: [...document.querySelectorAll(".card h2")].map(h => h.textContent) })"#).unwrap();
        // The hostile id was published before the good one in every round.
        if seen["titles"].as_array().is_some_and(|t| t.iter().any(|t| t == "good-1")) {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    drop(b);
    drop(dash);
    std::fs::remove_dir_all(&dir).ok();
    println!("{seen}");
    assert_eq!(seen["xss"], false, "a vehicle id ran script in the page: {seen}");
    assert_eq!(seen["injected"], 0, "a vehicle id was inserted as markup: {seen}");
}
