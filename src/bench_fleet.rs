//! `mountnet bench-fleet`: a simulated fleet on one machine, over real Zenoh
//! sessions.
//!
//! One Zenoh **router** runs in this process (listening on a free loopback TCP
//! port, multicast scouting off). Every simulated vehicle is a replay of a real
//! drive (`--drives`, round robin) with its own seeded mounting rotation, run
//! through the stage chain ([`Pipeline`], default parameters) and published as
//! [`YawJson`] on `mountnet/veh-<i>/yaw` by its own Zenoh **client** session —
//! the bridge's publishing code path: `YawJson::new(e, unix_ns())`, JSON,
//! `Encoding::APPLICATION_JSON`, `express(true)`, default congestion control
//! (drop). Vehicles are paced at `--speed` × real time with a random phase
//! each (a real fleet is not synchronised; `--sync` publishes in lock step).
//! Drives shorter than `--seconds × --speed` loop (with a 1 s gap: the
//! pipeline starts a new segment).
//!
//! The estimates are computed before the clock starts (on a vehicle that is
//! the vehicle's own CPU, not the back end's); the measured phase is the
//! network side only: N publisher threads, N + K client sessions, the router.
//!
//! `--subscribers K` client sessions subscribe `mountnet/*/yaw`; each must
//! receive every message of every vehicle. Reported: deliveries, losses,
//! throughput, latency publisher → subscriber from `sent_unix_ns` (one process,
//! one clock), how late the publishers ran against their schedule, CPU by
//! thread group, threads, file descriptors and RSS per session.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{mpsc, Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use clap::{Args, ValueEnum};
use mountnet_bridge::{unix_ns, YawJson};
use mountnet_core::convention::rotate_samples;
use mountnet_core::message::{ImuSample, YawEstimate};
use mountnet_core::pipeline::{Pipeline, PipelineConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

/// Simulate a fleet over Zenoh: vehicles publishing estimates through one router.
#[derive(Args, Debug)]
pub struct BenchFleetArgs {
    /// Number of simulated vehicles (one client session and one thread each).
    #[arg(long, default_value_t = 50)]
    pub vehicles: usize,
    /// Wall-clock seconds of publishing (drives loop when shorter than seconds × speed).
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Replay speed, × real time (10: an 87 s drive takes 8.7 s; 20 estimates/s per vehicle).
    #[arg(long, default_value_t = 10.0)]
    pub speed: f64,
    /// Subscriber client sessions, each on `mountnet/*/yaw`.
    #[arg(long, default_value_t = 2)]
    pub subscribers: usize,
    /// Folder of drives (`*.mcap`), assigned to vehicles round robin.
    #[arg(long, default_value = "recordings")]
    pub drives: PathBuf,
    /// Seed of the per-vehicle rotations and phases.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Congestion control of the publishers (the bridge uses Zenoh's default, drop).
    #[arg(long, value_enum, default_value_t = Congestion::Drop)]
    pub congestion: Congestion,
    /// Publish without the express flag (the bridge sets it): Zenoh may then batch messages.
    #[arg(long)]
    pub no_express: bool,
    /// Publish in lock step (every vehicle at the same instants: worst-case bursts).
    #[arg(long)]
    pub sync: bool,
    /// Also print a one-line JSON summary as the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// Zenoh config override for the router and every client, KEY=JSON5 (repeatable),
    /// e.g. `transport/link/tx/queue/congestion_control/drop/wait_before_drop=10000`.
    #[arg(long = "zenoh-set", value_name = "KEY=VALUE")]
    pub zenoh_set: Vec<String>,
}

/// Publisher congestion control.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Congestion {
    /// Drop a message when the link's queue stays full (Zenoh's default for put).
    Drop,
    /// Block the publisher until there is room.
    Block,
}

/// Per-process resource usage, from /proc.
#[derive(Clone, Copy, Debug, Default)]
struct ProcSnap {
    threads: u64,
    fds: u64,
    rss_kb: u64,
}

fn proc_snap() -> ProcSnap {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| -> u64 {
        status.lines().find(|l| l.starts_with(name)).and_then(|l| l.split_whitespace().nth(1)).and_then(|v| v.parse().ok()).unwrap_or(0)
    };
    let fds = std::fs::read_dir("/proc/self/fd").map(|d| d.count() as u64).unwrap_or(0);
    ProcSnap { threads: field("Threads:"), fds, rss_kb: field("VmRSS:") }
}

/// CPU seconds of this process (user + system).
fn process_cpu_s() -> f64 {
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

/// CPU seconds per thread (tid → (name, seconds)).
fn thread_cpu() -> BTreeMap<u64, (String, f64)> {
    let tck = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    let mut out = BTreeMap::new();
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else { return out };
    for e in dir.flatten() {
        let Ok(tid) = e.file_name().to_string_lossy().parse::<u64>() else { continue };
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else { continue };
        let (Some(l), Some(r)) = (stat.find('('), stat.rfind(')')) else { continue };
        let name = stat[l + 1..r].to_string();
        let f: Vec<&str> = stat[r + 2..].split_whitespace().collect();
        let cpu = f.get(11).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0) + f.get(12).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
        out.insert(tid, (name, cpu / tck));
    }
    out
}

/// Thread group of a thread name: "rx-1" → "rx", "veh-17" → "veh", "bench-fleet" stays.
fn group_of(name: &str) -> String {
    match name.rsplit_once('-') {
        Some((g, n)) if !g.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) => g.to_string(),
        _ => name.to_string(),
    }
}

/// CPU % (of one core) per thread group between two snapshots over `wall_s`.
fn cpu_by_group(a: &BTreeMap<u64, (String, f64)>, b: &BTreeMap<u64, (String, f64)>, wall_s: f64) -> Vec<(String, f64)> {
    let mut g: BTreeMap<String, f64> = BTreeMap::new();
    for (tid, (name, cpu)) in b {
        let before = a.get(tid).map(|x| x.1).unwrap_or(0.0);
        *g.entry(group_of(name)).or_default() += cpu - before;
    }
    let mut v: Vec<(String, f64)> = g.into_iter().map(|(k, s)| (k, 100.0 * s / wall_s)).filter(|x| x.1 >= 0.5).collect();
    v.sort_by(|x, y| y.1.total_cmp(&x.1));
    v
}

fn percentile(sorted: &[u64], p: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn ms(ns: u64) -> f64 {
    ns as f64 * 1e-6
}

fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0").context("find a free TCP port")?.local_addr()?.port())
}

fn open(mode: &str, endpoint_key: &str, endpoint: &str, extra: &[(String, String)]) -> Result<zenoh::Session> {
    let mut o = vec![
        ("mode", format!("\"{mode}\"")),
        (endpoint_key, serde_json::to_string(&[endpoint])?),
        ("scouting/multicast/enabled", "false".to_string()),
        ("scouting/gossip/enabled", "false".to_string()),
    ];
    o.extend(extra.iter().map(|(k, v)| (k.as_str(), v.clone())));
    mountnet_bridge::open_session(None, &o)
}

/// One simulated vehicle's schedule: estimates and their wall offset from the start.
struct Schedule {
    estimates: Vec<YawEstimate>,
    due_s: Vec<f64>,
}

/// The samples of `drive` rotated by `delta_deg`, looped until they span `span_s`
/// seconds, through the pipeline; estimates kept while their offset (plus `phase_s`) ≤ `span_s`.
fn schedule(drive: &[ImuSample], delta_deg: f64, phase_s: f64, span_s: f64, speed: f64) -> Result<Schedule> {
    let mut base = drive.to_vec();
    rotate_samples(&mut base, delta_deg);
    let (t_first, t_last) = (base.first().map(|s| s.t_ns).unwrap_or(0), base.last().map(|s| s.t_ns).unwrap_or(0));
    let period_ns = t_last - t_first + 1_000_000_000; // a 1 s gap between loops
    let mut p = Pipeline::new(&PipelineConfig::default()).map_err(|e| anyhow!(e))?;
    let mut est = Vec::new();
    let mut loops = 0u64;
    'outer: loop {
        for s in &base {
            let mut s = *s;
            s.t_ns += loops * period_ns;
            if (s.t_ns - t_first) as f64 * 1e-9 + phase_s > span_s {
                break 'outer;
            }
            s.seq += loops * base.len() as u64;
            p.push(&s, &mut est);
        }
        loops += 1;
    }
    let due_s = est.iter().map(|e| ((e.t_ns.saturating_sub(t_first)) as f64 * 1e-9 + phase_s) / speed).collect();
    Ok(Schedule { estimates: est, due_s })
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    Setup,
    Go(Instant),
    Abort,
    Finish,
}

struct Gate {
    phase: Mutex<Phase>,
    cv: Condvar,
}

impl Gate {
    fn set(&self, p: Phase) {
        *self.phase.lock().unwrap() = p;
        self.cv.notify_all();
    }
    fn wait_while(&self, f: impl Fn(&Phase) -> bool) -> Phase {
        *self.cv.wait_while(self.phase.lock().unwrap(), |p| f(p)).unwrap()
    }
}

struct Ready {
    open_ns: u64,
    planned: usize,
}

#[derive(Default)]
struct Published {
    count: u64,
    late_ns: Vec<u64>,
    /// (t in ms, publication offset from the start in s) of every message.
    sent: Vec<(u64, f64)>,
    put_max_ns: u64,
    first: Option<Instant>,
    last: Option<Instant>,
}

enum VehMsg {
    Ready(usize, Result<Ready>),
    Done(usize, Result<Published>),
}

/// What one subscriber saw.
struct SubState {
    counts: Vec<u64>,
    seen: Vec<std::collections::HashSet<u64>>,
    last_t: Vec<f64>,
    out_of_order: u64,
    bad: u64,
    lat_ns: Vec<u64>,
    first: Option<Instant>,
    last: Option<Instant>,
}

fn vehicle_index(key: &str) -> Option<usize> {
    key.strip_prefix("mountnet/veh-")?.strip_suffix("/yaw")?.parse().ok()
}

/// Subscribe `mountnet/*/yaw` on `session`, recording into a new [`SubState`].
fn subscribe(session: &zenoh::Session, n: usize) -> Result<(zenoh::pubsub::Subscriber<()>, Arc<Mutex<SubState>>)> {
    let st = Arc::new(Mutex::new(SubState {
        counts: vec![0; n],
        seen: vec![Default::default(); n],
        last_t: vec![f64::NEG_INFINITY; n],
        out_of_order: 0,
        bad: 0,
        lat_ns: Vec::with_capacity(1 << 16),
        first: None,
        last: None,
    }));
    let s2 = st.clone();
    let sub = session
        .declare_subscriber("mountnet/*/yaw")
        .callback(move |s| {
            let now_ns = unix_ns();
            let now = Instant::now();
            let mut st = s2.lock().unwrap();
            st.first.get_or_insert(now);
            st.last = Some(now);
            let parsed = serde_json::from_slice::<YawJson>(&s.payload().to_bytes()).ok();
            match (vehicle_index(s.key_expr().as_str()), parsed) {
                (Some(v), Some(y)) if v < st.counts.len() => {
                    st.counts[v] += 1;
                    st.seen[v].insert((y.t_s * 1e3).round() as u64);
                    if y.t_s <= st.last_t[v] {
                        st.out_of_order += 1;
                    }
                    st.last_t[v] = y.t_s;
                    st.lat_ns.push(now_ns.saturating_sub(y.sent_unix_ns));
                }
                _ => st.bad += 1,
            }
        })
        .wait()
        .map_err(|e| anyhow!("declare subscriber: {e}"))?;
    Ok((sub, st))
}

/// Run the command.
pub fn run(a: BenchFleetArgs) -> Result<()> {
    if a.vehicles == 0 || a.subscribers == 0 {
        bail!("--vehicles and --subscribers must be at least 1");
    }
    if !(a.speed > 0.0 && a.speed.is_finite() && a.seconds > 0.0 && a.seconds.is_finite()) {
        bail!("--speed and --seconds must be positive");
    }
    // Drives.
    let mut files: Vec<PathBuf> = std::fs::read_dir(&a.drives)
        .with_context(|| format!("{}: cannot read the drives folder", a.drives.display()))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("{}: no *.mcap drives", a.drives.display());
    }
    let drives: Vec<Arc<Vec<ImuSample>>> = files
        .iter()
        .map(|f| mountnet_core::mcap_io::read_drive_mcap(f).map(|d| Arc::new(d.samples)).map_err(|e| anyhow!("{e}")))
        .collect::<Result<_>>()?;
    let names: Vec<String> = files.iter().map(|f| f.file_stem().unwrap_or_default().to_string_lossy().into_owned()).collect();

    let snap0 = proc_snap();
    let load_before = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    // The router.
    let port = free_port()?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let extra: Vec<(String, String)> = a
        .zenoh_set
        .iter()
        .map(|kv| kv.split_once('=').map(|(k, v)| (k.to_string(), v.to_string())).ok_or_else(|| anyhow!("--zenoh-set '{kv}': expected KEY=VALUE")))
        .collect::<Result<_>>()?;
    let extra = Arc::new(extra);
    let router = open("router", "listen/endpoints", &endpoint, &extra).context("router")?;
    let snap_router = proc_snap();

    // Subscribers, declared before any vehicle exists.
    let n = a.vehicles;
    // A local subscriber on the router itself (no network link): tells where a lost message was lost.
    let (tap_sub, tap) = subscribe(&router, n).context("router tap")?;
    let mut subs = Vec::new();
    let mut sub_states = Vec::new();
    for k in 0..a.subscribers {
        let session = open("client", "connect/endpoints", &endpoint, &extra).with_context(|| format!("subscriber {k}"))?;
        let (sub, st) = subscribe(&session, n).with_context(|| format!("subscriber {k}"))?;
        subs.push((session, sub));
        sub_states.push(st);
    }
    let snap_subs = proc_snap();
    // Let the router learn the subscriptions before the publishers look for matches.
    std::thread::sleep(Duration::from_millis(300));

    // Vehicles.
    let gate = Arc::new(Gate { phase: Mutex::new(Phase::Setup), cv: Condvar::new() });
    let (tx, rx) = mpsc::channel::<VehMsg>();
    let span_s = a.seconds * a.speed;
    let mut rng = ChaCha8Rng::seed_from_u64(a.seed);
    let mut assignment = Vec::new();
    let mut handles = Vec::new();
    for i in 0..n {
        let d = i % drives.len();
        let delta: f64 = rng.gen_range(-180.0..180.0);
        let phase_s: f64 = if a.sync { 0.0 } else { rng.gen_range(0.0..0.5) };
        assignment.push((d, delta));
        let (drive, gate, tx, endpoint, extra) = (drives[d].clone(), gate.clone(), tx.clone(), endpoint.clone(), extra.clone());
        let (speed, congestion, express) = (a.speed, a.congestion, !a.no_express);
        let h = std::thread::Builder::new()
            .name(format!("veh-{i}"))
            .spawn(move || {
                let setup = || -> Result<(zenoh::Session, zenoh::pubsub::Publisher<'static>, Schedule, u64)> {
                    let sch = schedule(&drive, delta, phase_s, span_s, speed)?;
                    let t0 = Instant::now();
                    let session = open("client", "connect/endpoints", &endpoint, &extra)?;
                    let open_ns = t0.elapsed().as_nanos() as u64;
                    let cc = match congestion {
                        Congestion::Drop => CongestionControl::Drop,
                        Congestion::Block => CongestionControl::Block,
                    };
                    let publisher = session
                        .declare_publisher(format!("mountnet/veh-{i}/yaw"))
                        .encoding(Encoding::APPLICATION_JSON)
                        .express(express)
                        .congestion_control(cc)
                        .wait()
                        .map_err(|e| anyhow!("declare publisher: {e}"))?;
                    // Wait until the router reports a matching subscriber.
                    let until = Instant::now() + Duration::from_secs(10);
                    while !publisher.matching_status().wait().map_err(|e| anyhow!("matching status: {e}"))?.matching() {
                        if Instant::now() > until {
                            bail!("no matching subscriber after 10 s");
                        }
                        std::thread::sleep(Duration::from_millis(10));
                    }
                    Ok((session, publisher, sch, open_ns))
                };
                let (session, publisher, sch) = match setup() {
                    Ok((s, p, sch, open_ns)) => {
                        let _ = tx.send(VehMsg::Ready(i, Ok(Ready { open_ns, planned: sch.estimates.len() })));
                        (s, p, sch)
                    }
                    Err(e) => {
                        let _ = tx.send(VehMsg::Ready(i, Err(e)));
                        return;
                    }
                };
                let start = match gate.wait_while(|p| *p == Phase::Setup) {
                    Phase::Go(t) => t,
                    _ => return,
                };
                let mut out = Published { late_ns: Vec::with_capacity(sch.estimates.len()), ..Default::default() };
                let mut result = Ok(());
                for (e, due_s) in sch.estimates.iter().zip(&sch.due_s) {
                    let due = start + Duration::from_secs_f64(*due_s);
                    let now = Instant::now();
                    if due > now {
                        std::thread::sleep(due - now);
                    }
                    let now = Instant::now();
                    out.late_ns.push(now.saturating_duration_since(due).as_nanos() as u64);
                    // The bridge's code path.
                    let y = YawJson::new(e, unix_ns());
                    out.sent.push(((y.t_s * 1e3).round() as u64, (now - start).as_secs_f64()));
                    let body = match serde_json::to_vec(&y) {
                        Ok(b) => b,
                        Err(e) => {
                            result = Err(anyhow!("serialise: {e}"));
                            break;
                        }
                    };
                    if let Err(e) = publisher.put(body).wait() {
                        result = Err(anyhow!("put: {e}"));
                        break;
                    }
                    let done = Instant::now();
                    out.put_max_ns = out.put_max_ns.max((done - now).as_nanos() as u64);
                    out.first.get_or_insert(now);
                    out.last = Some(done);
                    out.count += 1;
                }
                let _ = tx.send(VehMsg::Done(i, result.map(|_| out)));
                // Keep the session open until every vehicle is done and the subscribers drained.
                gate.wait_while(|p| !matches!(p, Phase::Finish | Phase::Abort));
                drop(publisher);
                let _ = session.close().wait();
            })
            .context("spawn vehicle thread")?;
        handles.push(h);
    }
    drop(tx);

    let setup_t0 = Instant::now();
    let mut planned = vec![0usize; n];
    let mut open_ns = Vec::with_capacity(n);
    let mut errors = Vec::new();
    for _ in 0..n {
        match rx.recv() {
            Ok(VehMsg::Ready(i, Ok(r))) => {
                planned[i] = r.planned;
                open_ns.push(r.open_ns);
            }
            Ok(VehMsg::Ready(i, Err(e))) => errors.push(format!("vehicle {i}: {e:#}")),
            Ok(VehMsg::Done(..)) => unreachable!(),
            Err(_) => break,
        }
    }
    let setup_s = setup_t0.elapsed().as_secs_f64();
    let snap_veh = proc_snap();
    if !errors.is_empty() {
        gate.set(Phase::Abort);
        for h in handles {
            let _ = h.join();
        }
        let hint = if errors.iter().any(|e| e.contains("Unable to connect")) {
            format!(
                " (load average {}; the router closes a new link at once while `transport/unicast/accept_pending` = 100 handshakes are pending \
                 or `transport/unicast/max_sessions` = 1000 sessions are open ({} here), and a client tries only once: \
                 try --zenoh-set transport/unicast/accept_pending=1000 or …/max_sessions=2000)",
                std::fs::read_to_string("/proc/loadavg").unwrap_or_default().split_whitespace().next().unwrap_or("?"),
                n + a.subscribers
            )
        } else {
            String::new()
        };
        bail!("{} of {n} vehicles failed to start; first: {}{hint}", errors.len(), errors[0]);
    }

    // Publish.
    let cpu0 = process_cpu_s();
    let th0 = thread_cpu();
    let start = Instant::now() + Duration::from_millis(50);
    gate.set(Phase::Go(start));
    let mut published: Vec<Option<Published>> = (0..n).map(|_| None).collect();
    for _ in 0..n {
        match rx.recv() {
            Ok(VehMsg::Done(i, Ok(p))) => published[i] = Some(p),
            Ok(VehMsg::Done(i, Err(e))) => errors.push(format!("vehicle {i}: {e:#}")),
            Ok(VehMsg::Ready(..)) => unreachable!(),
            Err(_) => break,
        }
    }
    let pub_end = Instant::now();
    let total_pub: u64 = published.iter().flatten().map(|p| p.count).sum();
    // Drain: until every subscriber has every message, or 3 s without progress.
    let received = |st: &Arc<Mutex<SubState>>| st.lock().unwrap().counts.iter().sum::<u64>();
    let mut last_progress = Instant::now();
    let mut last_total = 0;
    loop {
        let got: u64 = sub_states.iter().map(received).sum();
        if got >= total_pub * a.subscribers as u64 || last_progress.elapsed() > Duration::from_secs(3) {
            break;
        }
        if got != last_total {
            last_total = got;
            last_progress = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let wall_s = (Instant::now() - start).as_secs_f64();
    let cpu_s = process_cpu_s() - cpu0;
    let th1 = thread_cpu();
    let snap_run = proc_snap();
    gate.set(Phase::Finish);
    for h in handles {
        let _ = h.join();
    }
    drop(subs);
    drop(tap_sub);
    let _ = router.close().wait();
    if !errors.is_empty() {
        bail!("{} vehicles failed while publishing; first: {}", errors.len(), errors[0]);
    }

    // Results.
    let per_vehicle: Vec<u64> = published.iter().map(|p| p.as_ref().map(|p| p.count).unwrap_or(0)).collect();
    let mut late: Vec<u64> = published.iter().flatten().flat_map(|p| p.late_ns.iter().copied()).collect();
    late.sort_unstable();
    let put_max = published.iter().flatten().map(|p| p.put_max_ns).max().unwrap_or(0);
    let pub_first = published.iter().flatten().filter_map(|p| p.first).min();
    let pub_last = published.iter().flatten().filter_map(|p| p.last).max();
    let pub_window = match (pub_first, pub_last) {
        (Some(f), Some(l)) if l > f => (l - f).as_secs_f64(),
        _ => f64::NAN,
    };
    let mut lat: Vec<u64> = Vec::new();
    let mut sub_rows = Vec::new();
    let (mut lost, mut dup, mut ooo, mut bad) = (0u64, 0u64, 0u64, 0u64);
    let (mut rx_first, mut rx_last): (Option<Instant>, Option<Instant>) = (None, None);
    let mut lost_at: Vec<f64> = Vec::new();
    let mut lost_by: BTreeMap<(usize, u64), usize> = BTreeMap::new();
    let mut lost_vehicles = std::collections::BTreeSet::new();
    for st in &sub_states {
        let st = st.lock().unwrap();
        for (v, p) in published.iter().enumerate() {
            for (t, off) in p.iter().flat_map(|p| p.sent.iter()) {
                if !st.seen[v].contains(t) {
                    lost_at.push(*off);
                    *lost_by.entry((v, *t)).or_default() += 1;
                    lost_vehicles.insert(v);
                }
            }
        }
        let l: u64 = st.counts.iter().zip(&per_vehicle).map(|(c, p)| p.saturating_sub(*c)).sum();
        let d: u64 = st.counts.iter().zip(&per_vehicle).map(|(c, p)| c.saturating_sub(*p)).sum();
        let short = st.counts.iter().zip(&per_vehicle).filter(|(c, p)| c < p).count();
        lost += l;
        dup += d;
        ooo += st.out_of_order;
        bad += st.bad;
        lat.extend_from_slice(&st.lat_ns);
        rx_first = match (rx_first, st.first) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (x, y) => x.or(y),
        };
        rx_last = rx_last.max(st.last);
        sub_rows.push(serde_json::json!({
            "received": st.counts.iter().sum::<u64>(),
            "received_per_vehicle": st.counts,
            "lost": l, "duplicates": d, "vehicles_short": short,
            "out_of_order": st.out_of_order, "bad": st.bad,
        }));
    }
    lat.sort_unstable();
    let delivered: u64 = sub_states.iter().map(received).sum();
    let rx_window = match (rx_first, rx_last) {
        (Some(f), Some(l)) if l > f => (l - f).as_secs_f64(),
        _ => f64::NAN,
    };
    let groups = cpu_by_group(&th0, &th1, wall_s);
    let cpu_pct = 100.0 * cpu_s / wall_s;
    let mut open_sorted = open_ns.clone();
    open_sorted.sort_unstable();
    let per_session = |a: u64, b: u64| (b as f64 - a as f64) / n as f64;

    // Print.
    let drives_used: Vec<String> = names.iter().take(n).cloned().collect();
    println!(
        "bench-fleet: {n} vehicles × {} subscribers, speed {}×, {} s, congestion {:?}{}, {}, router {endpoint} (in process), drives: {}",
        a.subscribers,
        a.speed,
        a.seconds,
        a.congestion,
        if a.no_express { ", not express" } else { ", express" },
        if a.sync { "lock step" } else { "random phases" },
        drives_used.join(", ")
    );
    let load_after = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let load1 = |s: &str| s.split_whitespace().next().unwrap_or("?").to_string();
    println!(
        "machine: {} cores, load average (1 min) {} before, {} after (other processes compete for the same cores)",
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
        load1(&load_before),
        load1(&load_after)
    );
    println!(
        "setup: {setup_s:.2} s (estimates precomputed, {} + {n} client sessions opened); vehicle session open p50 {:.1} ms, max {:.1} ms",
        a.subscribers,
        ms(percentile(&open_sorted, 0.5)),
        ms(percentile(&open_sorted, 1.0))
    );
    println!(
        "process: router {:+} threads {:+} fds {:+} MB; per client session {:.2} threads, {:.2} fds, {:.0} kB RSS; running: {} threads, {} fds, {:.0} MB RSS",
        snap_router.threads as i64 - snap0.threads as i64,
        snap_router.fds as i64 - snap0.fds as i64,
        (snap_router.rss_kb as i64 - snap0.rss_kb as i64) / 1024,
        per_session(snap_subs.threads, snap_veh.threads).max(0.0) - 1.0, // minus the vehicle's own thread
        per_session(snap_subs.fds, snap_veh.fds),
        per_session(snap_subs.rss_kb, snap_veh.rss_kb),
        snap_run.threads,
        snap_run.fds,
        snap_run.rss_kb as f64 / 1024.0
    );
    println!();
    println!(
        "| vehicles | subs | published | delivered | lost | dup | pub msg/s | delivered msg/s | lat p50 ms | lat p99 ms | lat max ms | late p99 ms | put max ms | CPU % (200 = 2 cores) |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    println!(
        "| {n} | {} | {total_pub} | {delivered} / {} | {lost} | {dup} | {:.0} | {:.0} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.0} |",
        a.subscribers,
        total_pub * a.subscribers as u64,
        total_pub as f64 / pub_window,
        delivered as f64 / rx_window,
        ms(percentile(&lat, 0.5)),
        ms(percentile(&lat, 0.99)),
        ms(percentile(&lat, 1.0)),
        ms(percentile(&late, 0.99)),
        ms(put_max),
        cpu_pct
    );
    println!();
    println!("CPU by thread group (% of one core): {}", groups.iter().map(|(g, p)| format!("{g} {p:.0}")).collect::<Vec<_>>().join(", "));
    let short_any = sub_rows.iter().any(|r| r["vehicles_short"].as_u64().unwrap_or(0) > 0);
    if lost > 0 || dup > 0 || ooo > 0 || bad > 0 || short_any {
        println!("WARNING: lost {lost}, duplicates {dup}, out of order {ooo}, unparsable {bad}");
        if !lost_at.is_empty() {
            lost_at.sort_by(|x, y| x.total_cmp(y));
            let mut per_s = BTreeMap::new();
            for t in &lost_at {
                *per_s.entry(t.floor() as u64).or_insert(0u64) += 1;
            }
            println!(
                "lost messages: {} of {} vehicles affected, published between +{:.2} s and +{:.2} s; per second of the run: {}",
                lost_vehicles.len(),
                n,
                lost_at[0],
                lost_at[lost_at.len() - 1],
                per_s.iter().map(|(s, c)| format!("{s}s:{c}")).collect::<Vec<_>>().join(" ")
            );
            let tap = tap.lock().unwrap();
            let before_router = lost_by.keys().filter(|(v, t)| !tap.seen[*v].contains(t)).count();
            let all = lost_by.values().filter(|c| **c == a.subscribers).count();
            println!(
                "  {} distinct messages lost: {before_router} never reached the router (publisher → router), {} reached it and were lost router → subscriber; {all} were lost by every subscriber",
                lost_by.len(),
                lost_by.len() - before_router
            );
        }
    } else {
        println!("every subscriber received every message of every vehicle, in order");
    }
    if a.json {
        let summary = serde_json::json!({
            "vehicles": n, "subscribers": a.subscribers, "speed": a.speed, "seconds": a.seconds,
            "congestion": format!("{:?}", a.congestion).to_lowercase(), "express": !a.no_express, "sync": a.sync,
            "zenoh_set": a.zenoh_set,
            "drives": assignment.iter().map(|(d, delta)| serde_json::json!({"drive": names[*d], "rotation_deg": delta})).collect::<Vec<_>>(),
            "planned_per_vehicle": planned,
            "published_per_vehicle": per_vehicle,
            "published": total_pub,
            "delivered": delivered,
            "lost": lost, "lost_vehicles": lost_vehicles.len(), "duplicates": dup, "out_of_order": ooo, "bad": bad,
            "subscriber": sub_rows,
            "pub_msgs_per_s": total_pub as f64 / pub_window,
            "delivered_msgs_per_s": delivered as f64 / rx_window,
            "latency_ms": { "p50": ms(percentile(&lat, 0.5)), "p99": ms(percentile(&lat, 0.99)), "max": ms(percentile(&lat, 1.0)) },
            "late_ms": { "p50": ms(percentile(&late, 0.5)), "p99": ms(percentile(&late, 0.99)), "max": ms(percentile(&late, 1.0)) },
            "put_max_ms": ms(put_max),
            "cpu_pct": cpu_pct,
            "cpu_by_group_pct": groups.iter().map(|(g, p)| (g.clone(), serde_json::json!(p))).collect::<serde_json::Map<_, _>>(),
            "setup_s": setup_s,
            "session_open_ms": { "p50": ms(percentile(&open_sorted, 0.5)), "max": ms(percentile(&open_sorted, 1.0)) },
            "threads": snap_run.threads, "fds": snap_run.fds, "rss_mb": snap_run.rss_kb as f64 / 1024.0,
            "publish_s": (pub_end - start).as_secs_f64(),
            "loadavg_before": load1(&load_before), "loadavg_after": load1(&load_after),
        });
        println!("{summary}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn thread_groups_and_keys() {
        assert_eq!(group_of("rx-1"), "rx");
        assert_eq!(group_of("veh-17"), "veh");
        assert_eq!(group_of("mountnet"), "mountnet");
        assert_eq!(vehicle_index("mountnet/veh-12/yaw"), Some(12));
        assert_eq!(vehicle_index("mountnet/dash/yaw"), None);
        assert_eq!(percentile(&[1, 2, 3, 4, 5], 0.5), 3);
    }

    #[test]
    fn a_schedule_loops_and_is_paced() {
        let drive = mountnet_core::mcap_io::read_drive_mcap(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/kitti_2011_10_03_drive_0047.mcap"))).unwrap();
        let s = schedule(&drive.samples, 30.0, 0.25, 200.0, 10.0).unwrap();
        // 200 s of drive (two loops of 87.3 s plus gaps), one estimate per 0.5 s, minus warm-up after each gap.
        assert!(s.estimates.len() > 350 && s.estimates.len() <= 400, "{}", s.estimates.len());
        assert!(s.due_s.windows(2).all(|w| w[1] >= w[0]));
        assert!(*s.due_s.last().unwrap() <= 20.0);
    }
}
