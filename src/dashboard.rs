//! `mountnet dashboard`: a web page fed live from a Zenoh subscriber through
//! server-sent events. The page is plain JS, embedded in the binary (no CDN).

use std::io::{Read, Write};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, Result};
use clap::Args;
use mountnet_bridge::vehicle_of;
use zenoh::Wait;

use crate::zenoh_args::ZenohArgs;

static PAGE: &str = include_str!("../assets/dashboard/index.html");

/// Serve a live dashboard of every vehicle (yaw gauge, state, confidence, health, plot).
#[derive(Args, Debug)]
pub struct DashboardArgs {
    /// Address to serve on.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub listen: String,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// The body of an SSE response: blocks until the next event arrives.
struct EventStream {
    rx: mpsc::Receiver<String>,
    buf: Vec<u8>,
    pos: usize,
}

impl Read for EventStream {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        while self.pos >= self.buf.len() {
            match self.rx.recv_timeout(Duration::from_secs(15)) {
                Ok(ev) => self.buf = ev.into_bytes(),
                // A comment line keeps the connection alive through idle periods.
                Err(mpsc::RecvTimeoutError::Timeout) => self.buf = b": keep-alive\n\n".to_vec(),
                Err(mpsc::RecvTimeoutError::Disconnected) => return Ok(0),
            }
            self.pos = 0;
        }
        let n = out.len().min(self.buf.len() - self.pos);
        out[..n].copy_from_slice(&self.buf[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}

type Clients = Arc<Mutex<Vec<mpsc::Sender<String>>>>;

fn broadcast(clients: &Clients, event: &str, vehicle: &str, payload: &[u8]) {
    let Ok(msg) = serde_json::from_slice::<serde_json::Value>(payload) else { return };
    let data = serde_json::json!({ "vehicle": vehicle, "msg": msg });
    let ev = format!("event: {event}\ndata: {data}\n\n");
    clients.lock().unwrap().retain(|c| c.send(ev.clone()).is_ok());
}

/// Run the command.
pub fn run(a: DashboardArgs) -> Result<()> {
    let server = tiny_http::Server::http(&a.listen).map_err(|e| anyhow!("cannot listen on {}: {e}", a.listen))?;
    let session = a.zenoh.open()?;
    let clients: Clients = Arc::new(Mutex::new(Vec::new()));
    let mut subs = Vec::new();
    for (sel, event) in [("mountnet/*/yaw", "yaw"), ("mountnet/*/health", "health")] {
        let c = clients.clone();
        subs.push(
            session
                .declare_subscriber(sel)
                .callback(move |s| {
                    // Only well-formed vehicle ids reach the page.
                    if let Some(v) = vehicle_of(s.key_expr().as_str()).filter(|v| mountnet_bridge::check_vehicle(v).is_ok()) {
                        broadcast(&c, event, v, &s.payload().to_bytes());
                    }
                })
                .wait()
                .map_err(|e| anyhow!("subscribe {sel}: {e}"))?,
        );
    }
    eprintln!("dashboard: http://{}/ (Ctrl-C to stop)", server.server_addr());
    for req in server.incoming_requests() {
        let clients = clients.clone();
        std::thread::spawn(move || {
            let html = tiny_http::Header::from_bytes("Content-Type", "text/html; charset=utf-8").unwrap();
            let res = match req.url() {
                "/" | "/index.html" => req.respond(tiny_http::Response::from_string(PAGE).with_header(html)),
                "/events" => {
                    // Written straight to the socket and flushed per event: tiny_http's
                    // chunked encoder would hold 8 KiB of events back.
                    let (tx, rx) = mpsc::channel();
                    clients.lock().unwrap().push(tx);
                    let mut body = EventStream { rx, buf: b"retry: 1000\n\n".to_vec(), pos: 0 };
                    let mut w = req.into_writer();
                    let head = "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-cache\r\nConnection: close\r\n\r\n";
                    let mut chunk = [0u8; 4096];
                    let mut res = w.write_all(head.as_bytes()).and_then(|_| w.flush());
                    while res.is_ok() {
                        match body.read(&mut chunk) {
                            Ok(0) | Err(_) => break,
                            Ok(n) => res = w.write_all(&chunk[..n]).and_then(|_| w.flush()),
                        }
                    }
                    Ok(())
                }
                _ => req.respond(tiny_http::Response::from_string("not found").with_status_code(404)),
            };
            let _ = res;
        });
    }
    drop(subs);
    Ok(())
}
