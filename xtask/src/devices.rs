//! `cargo xtask devices [--json]`: the Vulkan devices in selection order.

use crate::args::{Args, Arity};
use anyhow::Result;

/// Runs `devices`.
pub fn run(argv: &[String]) -> Result<()> {
    let a = Args::parse(argv, &[("json", Arity::Switch)])?;
    let devs = cast_vulkan::devices()?;
    if a.has("json") {
        let v: Vec<serde_json::Value> = devs
            .iter()
            .map(|d| {
                serde_json::json!({
                    "index": d.index, "name": d.name, "kind": format!("{:?}", d.kind),
                    "api_version": format!("{}.{}.{}", d.api_version.0, d.api_version.1, d.api_version.2),
                    "float64": d.float64, "subgroup_size": d.subgroup_size,
                    "subgroup_ballot": d.subgroup_ballot,
                    "max_storage_buffer_range": d.max_storage_buffer_range,
                    "timestamp_period_ns": d.timestamp_period_ns,
                })
            })
            .collect();
        println!("{}", serde_json::Value::Array(v));
    } else {
        for d in &devs {
            println!("{d}");
        }
    }
    Ok(())
}
