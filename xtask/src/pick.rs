//! `render --pick X,Y`: what made the surface a pixel sees — the point,
//! the structure, and for a machining job's volume the program lines, the
//! tool, how it moved, the operation and the move's ends.

use crate::job::JobInfo;
use anyhow::{bail, Result};
use gcode_job::MoveKind;
use grid::{Camera, HitBuffer, Scene};
use serde_json::{json, Value};

/// `--pick`'s `X,Y`, checked against the camera's size.
pub fn parse(s: &str, camera: &Camera) -> Result<(u32, u32)> {
    let parsed = s
        .split_once(',')
        .and_then(|(x, y)| Some((x.trim().parse::<u32>().ok()?, y.trim().parse::<u32>().ok()?)));
    let Some((x, y)) = parsed else {
        bail!("--pick {s}: expected a pixel as X,Y (column, row from the top left)");
    };
    if x >= camera.width || y >= camera.height {
        bail!(
            "--pick {x},{y}: outside the {}x{} picture",
            camera.width,
            camera.height
        );
    }
    Ok((x, y))
}

/// What pixel (`x`, `y`) of `hits` sees, as JSON.
pub fn pick(
    scene: &Scene,
    job: Option<&JobInfo>,
    camera: &Camera,
    hits: &HitBuffer,
    (x, y): (u32, u32),
) -> Value {
    let i = (y * hits.width + x) as usize;
    let (tri, s) = (hits.triangle[i], hits.structure[i]);
    if tri == u32::MAX {
        return json!({ "x": x, "y": y, "hit": false });
    }
    let ray = camera.ray(x, y);
    let t = f64::from(hits.t[i]);
    let p = ray.o + ray.d * t;
    let name = scene
        .structures()
        .get(s as usize)
        .map_or(String::new(), |st| st.name.clone());
    let mut v = json!({
        "x": x, "y": y, "hit": true, "t": t,
        "point": [p.x, p.y, p.z],
        "triangle": tri, "structure": s, "name": name,
    });
    if let Some((j, cut)) = job.and_then(|j| Some((j, j.cut_of(s)?))) {
        let moves = &j.job.program.moves;
        v["lines"] = json!([cut.lines.0, cut.lines.1]);
        v["tool"] = json!(cut.tool);
        v["move"] = json!(match cut.kind {
            MoveKind::Rapid => "rapid",
            MoveKind::Feed => "feed",
            MoveKind::Arc => "arc",
        });
        v["operation"] = json!(cut.operation.and_then(|k| j.job.program.operations.get(k)));
        if let (Some(a), Some(b)) = (moves.get(cut.moves.0), moves.get(cut.moves.1)) {
            v["from"] = json!(a.from.to_array());
            v["to"] = json!(b.to.to_array());
        }
    }
    v
}

/// Adds the picked point's signed distance to the design (`--design`):
/// `deviation` in scene units, negative for a gouge.
pub fn add_deviation(
    v: &mut Value,
    dev: &crate::deviation::Deviations,
    hits: &HitBuffer,
    (x, y): (u32, u32),
) {
    let d = dev
        .distance
        .get((y * hits.width + x) as usize)
        .copied()
        .unwrap_or(f32::NAN);
    if !d.is_nan() {
        v["deviation"] = json!(d);
    }
}

/// One line for a person: where the pixel's surface is and what made it.
pub fn describe(v: &Value) -> String {
    let xy = format!("pick {},{}", v["x"], v["y"]);
    if v["hit"] != json!(true) {
        return format!("{xy}: no surface");
    }
    let p = &v["point"];
    let mut s = format!(
        "{xy}: {} (structure {}) at ({:.4}, {:.4}, {:.4})",
        v["name"].as_str().unwrap_or(""),
        v["structure"],
        p[0].as_f64().unwrap_or(0.0),
        p[1].as_f64().unwrap_or(0.0),
        p[2].as_f64().unwrap_or(0.0)
    );
    if let Some(l) = v["lines"].as_array() {
        s += &format!(
            ", lines {}-{}, T{} {}",
            l[0],
            l[1],
            v["tool"],
            v["move"].as_str().unwrap_or("")
        );
        if let Some(op) = v["operation"].as_str() {
            s += &format!(", {op}");
        }
    }
    if let Some(d) = v["deviation"].as_f64() {
        let what = if d < 0.0 { "gouge" } else { "excess" };
        s += &format!(", {what} {:.4} from the design", d.abs());
    }
    s
}
