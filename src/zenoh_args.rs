//! Options shared by the commands that join the Zenoh network.

use std::path::PathBuf;

use clap::Args;

/// How to join Zenoh.
#[derive(Args, Debug, Clone)]
pub struct ZenohArgs {
    /// Zenoh config file (JSON5) for this session; default: Zenoh's defaults
    /// with multicast scouting off.
    #[arg(long, help_heading = "Zenoh")]
    pub zenoh_config: Option<PathBuf>,
    /// Connect as a client to this endpoint: the vehicle's bridge (default, on
    /// this machine) or a router, e.g. tcp/10.0.0.5:7447 or tls/fleet:7447.
    #[arg(long, default_value = "tcp/127.0.0.1:7447", help_heading = "Zenoh")]
    pub connect: String,
}

impl ZenohArgs {
    /// Open the session.
    pub fn open(&self) -> anyhow::Result<zenoh::Session> {
        let o = vec![
            ("mode", "\"client\"".to_string()),
            ("connect/endpoints", serde_json::to_string(&[&self.connect])?),
            ("scouting/multicast/enabled", "false".to_string()),
        ];
        mountnet_bridge::open_session(self.zenoh_config.as_deref(), &o)
    }
}
