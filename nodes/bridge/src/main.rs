//! `mountnet-bridge`: republishes the pipeline's iceoryx2 topics on Zenoh
//! under `mountnet/<vehicle>/...`, answers `…/status` queries and turns
//! `…/cmd/reset` into an alignment reset of the stage nodes.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, Result};
use clap::Parser;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use mountnet_bridge::{check_vehicle, encode_raw_imu, key, open_session, unix_ns, HealthJson, LevelJson, RawYawJson, StatusJson, YawJson};
use mountnet_core::message::{Command, Health, ImuSample, LevelSample, RawYaw, YawEstimate, COMMAND_RESET_ALIGNMENT};
use mountnet_runtime::bus::{open_node, BusPublisher, BusSubscriber, CMD, HEALTH, IMU_LEVEL, IMU_RAW, YAW_ESTIMATE, YAW_RAW};
use mountnet_runtime::config::PipelineFile;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

/// Bridge node: iceoryx2 → Zenoh.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    /// Pipeline config (its `[bridge]` and `[params]` are used).
    #[arg(long, default_value = "config/pipeline.toml")]
    config: std::path::PathBuf,
}

fn zerr(what: &str, e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("{what}: {e}")
}

fn run() -> Result<()> {
    let args = Args::parse();
    let file = PipelineFile::load(&args.config).map_err(mountnet_runtime::node::permanent)?;
    let b = &file.bridge;
    check_vehicle(&b.vehicle).map_err(|e| anyhow!("{}: key 'bridge.vehicle': {e}", args.config.display()))?;
    let v = b.vehicle.clone();
    let session = open_session(b.zenoh.as_deref(), &[])?;
    let json = || Encoding::APPLICATION_JSON;
    // The 2 Hz estimate and health block rather than drop under congestion (a
    // fleet bench lost estimates with `drop`); the 20 Hz+ IMU streams may drop.
    let yaw_pub = session.declare_publisher(key(&v, "yaw")).encoding(json()).express(true).congestion_control(CongestionControl::Block).wait().map_err(|e| zerr("declare yaw publisher", e))?;
    let yaw_raw_pub = session.declare_publisher(key(&v, "yaw/raw")).encoding(json()).express(true).wait().map_err(|e| zerr("declare yaw/raw publisher", e))?;
    let level_pub = session.declare_publisher(key(&v, "imu/level")).encoding(json()).express(true).wait().map_err(|e| zerr("declare imu/level publisher", e))?;
    let raw_pub = session
        .declare_publisher(key(&v, "imu/raw"))
        .encoding(Encoding::ZENOH_BYTES.with_schema("mountnet.ImuRaw.v1"))
        .express(true)
        .wait()
        .map_err(|e| zerr("declare imu/raw publisher", e))?;
    let health_pub = session.declare_publisher(key(&v, "health")).encoding(json()).congestion_control(CongestionControl::Block).wait().map_err(|e| zerr("declare health publisher", e))?;

    let status = Arc::new(Mutex::new(StatusJson {
        vehicle: v.clone(),
        estimate: None,
        config: toml::to_string(&file).unwrap_or_default(),
        estimator: format!("{:?}", file.params.estimator).to_lowercase(),
        model_hash: mountnet_model::ModelIdentity::of(&file.params, file.model.weights.as_deref()).to_string(),
        version: env!("CARGO_PKG_VERSION").into(),
        resets: 0,
    }));
    let st = status.clone();
    let status_key = key(&v, "status");
    let _queryable = session
        .declare_queryable(&status_key)
        .callback(move |q| {
            let body = serde_json::to_vec(&*st.lock().unwrap()).unwrap_or_default();
            let _ = q.reply(q.key_expr().clone(), body).encoding(Encoding::APPLICATION_JSON).wait();
        })
        .wait()
        .map_err(|e| zerr("declare status queryable", e))?;
    let resets_requested = Arc::new(AtomicU64::new(0));
    let rr = resets_requested.clone();
    let _reset_sub = session
        .declare_subscriber(key(&v, "cmd/reset"))
        .callback(move |_| {
            rr.fetch_add(1, Ordering::Relaxed);
        })
        .wait()
        .map_err(|e| zerr("declare cmd/reset subscriber", e))?;

    let node = open_node("bridge")?;
    let est = BusSubscriber::<YawEstimate>::new(&node, YAW_ESTIMATE)?;
    let health = BusSubscriber::<Health>::new(&node, HEALTH)?;
    let yaw_raw = if b.yaw_raw { Some(BusSubscriber::<RawYaw>::new(&node, YAW_RAW)?) } else { None };
    let level = if b.imu_level { Some(BusSubscriber::<LevelSample>::new(&node, IMU_LEVEL)?) } else { None };
    let raw = if b.imu_raw { Some(BusSubscriber::<ImuSample>::new(&node, IMU_RAW)?) } else { None };
    let cmd = BusPublisher::<Command>::new(&node, CMD)?;
    // One WaitSet over every subscribed topic: woken by any of them, no polling.
    let waitset = WaitSetBuilder::new().create::<ipc::Service>().map_err(|e| anyhow!("waitset: {e:?}"))?;
    let mut guards = vec![waitset.attach_notification(est.listener()).map_err(|e| anyhow!("waitset: {e:?}"))?];
    guards.push(waitset.attach_notification(health.listener()).map_err(|e| anyhow!("waitset: {e:?}"))?);
    if let Some(y) = &yaw_raw {
        guards.push(waitset.attach_notification(y.listener()).map_err(|e| anyhow!("waitset: {e:?}"))?);
    }
    if let Some(l) = &level {
        guards.push(waitset.attach_notification(l.listener()).map_err(|e| anyhow!("waitset: {e:?}"))?);
    }
    if let Some(r) = &raw {
        guards.push(waitset.attach_notification(r.listener()).map_err(|e| anyhow!("waitset: {e:?}"))?);
    }
    eprintln!("bridge: ready (vehicle '{v}', Zenoh session {})", session.zid());
    let mut resets_done = 0u64;
    let mut published = 0u64;
    loop {
        match waitset.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, Duration::from_millis(250)) {
            Ok(WaitSetRunResult::Interrupt) | Ok(WaitSetRunResult::TerminationRequest) => break,
            Ok(_) => {}
            Err(e) => return Err(anyhow!("waitset wait: {e:?}")),
        }
        est.ack_and_drain(|e| {
            let y = YawJson::new(e, unix_ns());
            yaw_pub.put(serde_json::to_vec(&y)?).wait().map_err(|e| zerr("put yaw", e))?;
            status.lock().unwrap().estimate = Some(y);
            published += 1;
            Ok(())
        })?;
        health.ack_and_drain(|h| {
            health_pub.put(serde_json::to_vec(&HealthJson::from(h))?).wait().map_err(|e| zerr("put health", e))?;
            Ok(())
        })?;
        if let Some(y) = &yaw_raw {
            y.ack_and_drain(|r| {
                yaw_raw_pub.put(serde_json::to_vec(&RawYawJson::from(r))?).wait().map_err(|e| zerr("put yaw/raw", e))?;
                Ok(())
            })?;
        }
        if let Some(l) = &level {
            l.ack_and_drain(|s| {
                level_pub.put(serde_json::to_vec(&LevelJson::from(s))?).wait().map_err(|e| zerr("put imu/level", e))?;
                Ok(())
            })?;
        }
        if let Some(r) = &raw {
            r.ack_and_drain(|s| {
                raw_pub.put(encode_raw_imu(s).to_vec()).wait().map_err(|e| zerr("put imu/raw", e))?;
                Ok(())
            })?;
        }
        let wanted = resets_requested.load(Ordering::Relaxed);
        while resets_done < wanted {
            resets_done += 1;
            cmd.send(&Command { t_ns: unix_ns(), seq: resets_done, kind: COMMAND_RESET_ALIGNMENT, reserved: 0 })?;
            status.lock().unwrap().resets = resets_done;
            eprintln!("bridge: alignment reset requested over Zenoh (#{resets_done})");
        }
    }
    drop(guards);
    eprintln!("bridge: stopping ({published} estimates published)");
    Ok(())
}

fn main() {
    mountnet_runtime::node::node_main("bridge", run)
}
