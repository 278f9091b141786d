//! The JSON form of each recorded message, matching the schemas in
//! `mountnet_core::mcap_io` (`IMU_RAW_SCHEMA`, `IMU_LEVEL_SCHEMA`, …).
//!
//! serde_json writes a non-finite float (NaN, ±inf) as `null`, and the schemas
//! allow `null` wherever a float may be non-finite (e.g. `yaw_rad` before the
//! first estimate). Raw IMU samples use the drive format's `mountnet.ImuRaw`
//! layout (with `"speed_m_s": null`), so a recording is also a drive file that
//! `mountnet estimate` reads — as long as no raw sample holds a non-finite
//! value (the drive reader rejects a `null` acc or gyro value).

use mountnet_core::convention::wrap_deg;
use mountnet_core::message::{Health, LevelSample, RawYaw, YawEstimate};
use serde::Serialize;

/// `/imu/level`.
#[derive(Serialize)]
pub struct LevelJson {
    t_ns: u64,
    seq: u64,
    acc: [f32; 3],
    gyro: [f32; 3],
    roll: f32,
    pitch: f32,
    segment: u32,
}

impl From<&LevelSample> for LevelJson {
    fn from(m: &LevelSample) -> Self {
        LevelJson { t_ns: m.t_ns, seq: m.seq, acc: m.acc, gyro: m.gyro, roll: m.roll, pitch: m.pitch, segment: m.segment }
    }
}

/// `/yaw/raw`.
#[derive(Serialize)]
pub struct RawYawJson {
    t_ns: u64,
    seq: u64,
    yaw_rad: f32,
    vector: [f32; 2],
    axis: [f32; 2],
    confidence: f32,
    roll: f32,
    pitch: f32,
    flags: u32,
    yaw_rate_bias: f32,
}

impl From<&RawYaw> for RawYawJson {
    fn from(m: &RawYaw) -> Self {
        RawYawJson {
            t_ns: m.t_ns,
            seq: m.seq,
            yaw_rad: m.yaw_rad,
            vector: m.vector,
            axis: m.axis,
            confidence: m.confidence,
            roll: m.roll,
            pitch: m.pitch,
            flags: m.flags,
            yaw_rate_bias: m.yaw_rate_bias,
        }
    }
}

/// `/yaw/estimate`, with the derived `yaw_deg`, `raw_yaw_deg` and `state_name`.
#[derive(Serialize)]
pub struct YawEstimateJson {
    t_ns: u64,
    seq: u64,
    yaw_rad: f32,
    raw_yaw_rad: f32,
    roll: f32,
    pitch: f32,
    quat: [f32; 4],
    confidence: f32,
    state: u8,
    n: u32,
    yaw_deg: Option<f64>,
    raw_yaw_deg: Option<f64>,
    state_name: &'static str,
}

/// Degrees in (−180, 180], `None` (JSON null) when there is no angle.
fn deg(r: f32) -> Option<f64> {
    r.is_finite().then(|| wrap_deg((r as f64).to_degrees()))
}

impl From<&YawEstimate> for YawEstimateJson {
    fn from(m: &YawEstimate) -> Self {
        YawEstimateJson {
            t_ns: m.t_ns,
            seq: m.seq,
            yaw_rad: m.yaw_rad,
            raw_yaw_rad: m.raw_yaw_rad,
            roll: m.roll,
            pitch: m.pitch,
            quat: m.quat,
            confidence: m.confidence,
            state: m.state,
            n: m.n,
            yaw_deg: deg(m.yaw_rad),
            raw_yaw_deg: deg(m.raw_yaw_rad),
            state_name: m.state().as_str(),
        }
    }
}

/// `/health`, with the node name as a string.
#[derive(Serialize)]
pub struct HealthJson<'a> {
    t_ns: u64,
    seq: u64,
    node: &'a str,
    received: u64,
    published: u64,
    dropped: u64,
    missing: u64,
    rate_hz: f32,
}

impl<'a> From<&'a Health> for HealthJson<'a> {
    fn from(m: &'a Health) -> Self {
        HealthJson {
            t_ns: m.t_ns,
            seq: m.seq,
            node: m.node_name(),
            received: m.received,
            published: m.published,
            dropped: m.dropped,
            missing: m.missing,
            rate_hz: m.rate_hz,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mountnet_core::mcap_io::*;
    use mountnet_core::message::{EstimateState, ImuSample};
    use serde_json::Value;

    /// The keys of a message are exactly the schema's properties, every required key is
    /// there, and each value has one of the schema's types.
    fn conforms(msg: &Value, schema: &str) {
        let schema: Value = serde_json::from_str(schema).unwrap();
        let props = schema["properties"].as_object().unwrap();
        let obj = msg.as_object().unwrap();
        let mut a: Vec<&String> = obj.keys().collect();
        let mut b: Vec<&String> = props.keys().collect();
        a.sort();
        b.sort();
        assert_eq!(a, b, "message keys vs schema properties");
        for r in schema["required"].as_array().unwrap() {
            assert!(obj.contains_key(r.as_str().unwrap()), "required {r} missing");
        }
        fn type_ok(v: &Value, t: &Value) -> bool {
            let one = |t: &str| match t {
                "integer" => v.is_u64() || v.is_i64(),
                "number" => v.is_number(),
                "null" => v.is_null(),
                "string" => v.is_string(),
                "array" => v.is_array(),
                "object" => v.is_object(),
                _ => false,
            };
            match t {
                Value::String(s) => one(s),
                Value::Array(ts) => ts.iter().any(|t| one(t.as_str().unwrap())),
                _ => false,
            }
        }
        for (k, v) in obj {
            let p = &props[k];
            assert!(type_ok(v, &p["type"]), "{k} = {v} is not {}", p["type"]);
            if let (Some(items), Some(arr)) = (p.get("items"), v.as_array()) {
                for x in arr {
                    assert!(type_ok(x, &items["type"]), "{k} item {x}");
                }
                assert_eq!(arr.len() as u64, p["minItems"].as_u64().unwrap(), "{k} length");
            }
        }
    }

    #[test]
    fn every_message_matches_its_schema_nan_becomes_null() {
        let imu = ImuRawJson::new(&ImuSample { t_ns: 5, seq: 1, acc: [0.0, 0.1, 9.8], gyro: [0.0; 3], flags: 1 }, f32::NAN);
        conforms(&serde_json::to_value(imu).unwrap(), IMU_RAW_SCHEMA);

        let l = LevelSample { t_ns: 50_000_000, seq: 3, acc: [f32::NAN, 1.0, 2.0], roll: 0.1, segment: 2, ..Default::default() };
        let v = serde_json::to_value(LevelJson::from(&l)).unwrap();
        assert!(v["acc"][0].is_null());
        conforms(&v, IMU_LEVEL_SCHEMA);

        let r = RawYaw { yaw_rad: f32::NAN, ..Default::default() };
        let v = serde_json::to_value(RawYawJson::from(&r)).unwrap();
        assert!(v["yaw_rad"].is_null());
        conforms(&v, YAW_RAW_SCHEMA);

        let e = YawEstimate { yaw_rad: f32::NAN, raw_yaw_rad: f32::NAN, ..Default::default() };
        let v = serde_json::to_value(YawEstimateJson::from(&e)).unwrap();
        assert!(v["yaw_deg"].is_null() && v["raw_yaw_deg"].is_null() && v["yaw_rad"].is_null());
        assert_eq!(v["state_name"], "warming_up");
        conforms(&v, YAW_ESTIMATE_SCHEMA);
        let e = YawEstimate { yaw_rad: 1.0, raw_yaw_rad: -0.5, state: EstimateState::Tracking as u8, ..Default::default() };
        let v = serde_json::to_value(YawEstimateJson::from(&e)).unwrap();
        assert!((v["yaw_deg"].as_f64().unwrap() - 57.29578).abs() < 1e-4, "{v}");
        assert!((v["raw_yaw_deg"].as_f64().unwrap() + 28.647889).abs() < 1e-4, "{v}");
        assert_eq!(v["state_name"], "tracking");
        conforms(&v, YAW_ESTIMATE_SCHEMA);

        let mut h = Health { received: 7, rate_hz: 99.5, ..Default::default() };
        h.set_node("preprocess");
        let v = serde_json::to_value(HealthJson::from(&h)).unwrap();
        assert_eq!(v["node"], "preprocess");
        conforms(&v, HEALTH_SCHEMA);
    }
}
