//! The TOML scene description. See `scenes/example.toml` at the repository
//! root for a documented example.
//!
//! ```toml
//! name = "bracket"                     # optional, defaults to the file stem
//! [stock]
//! file = "stock.stl"                   # relative to this file; or
//! # box = { min = [-1, -1, -1], max = [1, 1, 1] }
//! transform = { scale = 1.0, rotate_deg = [0, 0, 0], translate = [0, 0, 0] }
//!
//! [[subtract]]                         # volumes, in order
//! files = ["tools/t001.stl", "tools/pass-*.stl"]   # globs sort by name
//! transform = { translate = [0, 0.5, 0] }
//!
//! [[subtract]]
//! box = { min = [-0.2, 0.8, -0.2], max = [0.2, 1.2, 0.2] }
//!
//! [camera]                             # every key optional
//! eye = [2.2, 1.8, 2.6]
//! target = [0, 0, 0]
//! up = [0, 1, 0]
//! fovy = 45.0
//! width = 1024
//! height = 768
//! near = 0.1
//! far = 100.0
//! # ortho = 2.5                        # an orthographic view 2.5 units high
//!
//! [grid]
//! resolution = [100, 100, 100]         # or "auto"
//!
//! [job]                                # a machining job (gcode-job), optional
//! gcode = "bracket.nc"                 # relative to this file
//! tools = "tools.toml"                 # or a LinuxCNC .tbl
//! tolerance = 0.01                     # mm, optional
//! tbl_units = "mm"                     # a .tbl table's units, optional
//! ```
//!
//! Transforms apply scale, then rotation (degrees about x, then y, then z),
//! then translation.

use super::load_mesh;
use crate::error::SceneError;
use crate::{Camera, JobSpec, Mesh, Scene};
use glam::{DMat4, DQuat, DVec3, EulerRot};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The parsed scene file (before meshes are loaded).
#[derive(Debug, Deserialize, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Scene name.
    pub name: Option<String>,
    /// The stock.
    pub stock: MeshSource,
    /// The subtraction volumes, in order.
    #[serde(default)]
    pub subtract: Vec<MeshSource>,
    /// Camera overrides.
    pub camera: Option<CameraSpec>,
    /// Grid settings.
    pub grid: Option<GridSpec>,
    /// A machining job whose swept volumes follow the `subtract` ones.
    pub job: Option<JobKeys>,
}

/// The keys of a scene file's `[job]` (paths relative to the file), read
/// into [`crate::JobSpec`] with the paths resolved.
#[derive(Debug, Deserialize, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JobKeys {
    /// The program.
    pub gcode: PathBuf,
    /// The tool table (`.toml`, or LinuxCNC `.tbl`).
    pub tools: PathBuf,
    /// The chord error of arcs and round tools, mm.
    pub tolerance: Option<f64>,
    /// The units of a `.tbl` table's numbers: "mm" or "in".
    pub tbl_units: Option<String>,
}

/// One or more meshes with an optional transform.
#[derive(Debug, Deserialize, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MeshSource {
    /// One file.
    pub file: Option<String>,
    /// Files or glob patterns (`*`, `?` in the last path component).
    pub files: Option<Vec<String>>,
    /// An axis-aligned box.
    #[serde(rename = "box")]
    pub cuboid: Option<BoxSpec>,
    /// Transform applied to each mesh.
    pub transform: Option<TransformSpec>,
}

/// An axis-aligned box.
#[derive(Debug, Deserialize, Clone, Copy, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// Lower corner.
    pub min: [f64; 3],
    /// Upper corner.
    pub max: [f64; 3],
}

/// Scale, rotate, translate.
#[derive(Debug, Deserialize, Clone, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct TransformSpec {
    /// Uniform (number) or per-axis (array) scale.
    pub scale: Option<Scale>,
    /// Rotation in degrees about x, y, z (applied in that order).
    pub rotate_deg: Option<[f64; 3]>,
    /// Translation.
    pub translate: Option<[f64; 3]>,
}

/// A scale factor.
#[derive(Debug, Deserialize, Clone, Copy, PartialEq)]
#[serde(untagged)]
pub enum Scale {
    /// Same on every axis.
    Uniform(f64),
    /// Per axis.
    PerAxis([f64; 3]),
}

/// Camera overrides (docs/CONVENTIONS.md defaults).
#[derive(Debug, Deserialize, Clone, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Eye.
    pub eye: Option<[f64; 3]>,
    /// Target.
    pub target: Option<[f64; 3]>,
    /// Up.
    pub up: Option<[f64; 3]>,
    /// Vertical field of view, degrees.
    pub fovy: Option<f64>,
    /// Width.
    pub width: Option<u32>,
    /// Height.
    pub height: Option<u32>,
    /// Near plane.
    pub near: Option<f64>,
    /// Far plane.
    pub far: Option<f64>,
    /// An orthographic view this many scene units high (replaces `fovy`).
    pub ortho: Option<f64>,
}

/// Grid settings.
#[derive(Debug, Deserialize, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    /// `[nx, ny, nz]` or `"auto"`.
    pub resolution: Option<ResolutionSpec>,
}

/// A resolution entry.
#[derive(Debug, Deserialize, Clone, PartialEq)]
#[serde(untagged)]
pub enum ResolutionSpec {
    /// Fixed cell counts.
    Fixed([u32; 3]),
    /// The word `auto`.
    Word(String),
}

impl TransformSpec {
    /// The transform as a matrix.
    pub fn matrix(&self) -> DMat4 {
        let s = match self.scale {
            None => DVec3::ONE,
            Some(Scale::Uniform(s)) => DVec3::splat(s),
            Some(Scale::PerAxis(a)) => DVec3::from_array(a),
        };
        let r = self.rotate_deg.map_or(DQuat::IDENTITY, |[x, y, z]| {
            DQuat::from_euler(
                EulerRot::ZYX,
                z.to_radians(),
                y.to_radians(),
                x.to_radians(),
            )
        });
        let t = DVec3::from_array(self.translate.unwrap_or([0.0; 3]));
        DMat4::from_scale_rotation_translation(s, r, t)
    }
}

impl CameraSpec {
    /// Applies the overrides to `base`.
    pub fn apply(&self, base: Camera) -> Camera {
        let v = |o: Option<[f64; 3]>, d: DVec3| o.map_or(d, DVec3::from_array);
        Camera {
            eye: v(self.eye, base.eye),
            target: v(self.target, base.target),
            up: v(self.up, base.up),
            fovy_deg: self.fovy.unwrap_or(base.fovy_deg),
            width: self.width.unwrap_or(base.width),
            height: self.height.unwrap_or(base.height),
            near: self.near.unwrap_or(base.near),
            far: self.far.unwrap_or(base.far),
            ortho: self.ortho.or(base.ortho),
        }
    }
}

/// Parses a scene file's text (`path` names it in errors).
pub fn parse_scene_file(path: &Path, text: &str) -> Result<SceneFile, SceneError> {
    toml::from_str(text).map_err(|e| SceneError::Parse {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Loads a scene file and every mesh it names; `progress` is called with
/// (meshes done, meshes in all).
pub fn load_scene_file(path: &Path, progress: &dyn Fn(usize, usize)) -> Result<Scene, SceneError> {
    let text = super::read::read_input_text(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let file = parse_scene_file(path, &text)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = file.name.clone().unwrap_or_else(|| {
        path.file_stem()
            .map_or("scene".into(), |s| s.to_string_lossy().into_owned())
    });
    let bad = |m: String| SceneError::Parse {
        path: path.to_path_buf(),
        message: m,
    };
    let stock = expand(dir, &file.stock, &bad)?;
    if stock.len() != 1 {
        return Err(bad(format!(
            "the stock must be exactly one mesh, found {}",
            stock.len()
        )));
    }
    let mut volumes = Vec::new();
    for s in &file.subtract {
        volumes.extend(expand(dir, s, &bad)?);
    }
    let total = volumes.len() + 1;
    let (stock_name, stock_mesh) = stock.into_iter().next().unwrap().load()?;
    progress(1, total);
    let mut scene = Scene::new(name, stock_mesh, &stock_name)?;
    for (k, v) in volumes.into_iter().enumerate() {
        let (n, m) = v.load()?;
        scene.add_volume(m, &n)?;
        progress(k + 2, total);
    }
    // A scene in its own units is framed unless the file places the
    // camera (a job's scene is framed by its stock once it is swept).
    let fitted = Camera::fitting(&scene.bounds());
    match &file.camera {
        Some(c) if c.eye.is_some() || c.target.is_some() => {
            scene.camera = Some(c.apply(Camera::default()));
        }
        Some(c) => scene.camera = Some(c.apply(fitted)),
        None if file.job.is_none() => scene.camera = Some(fitted),
        None => {}
    }
    scene.job = file.job.as_ref().map(|j| JobSpec {
        gcode: dir.join(&j.gcode),
        tools: dir.join(&j.tools),
        tolerance: j.tolerance,
        tbl_units: j.tbl_units.clone(),
    });
    if let Some(GridSpec {
        resolution: Some(r),
    }) = &file.grid
    {
        scene.resolution = match r {
            ResolutionSpec::Fixed(d) => Some(*d),
            ResolutionSpec::Word(w) if w == "auto" => None,
            ResolutionSpec::Word(w) => {
                return Err(bad(format!(
                    "grid.resolution: expected [nx, ny, nz] or \"auto\", got \"{w}\""
                )))
            }
        };
    }
    Ok(scene)
}

/// One mesh to load.
struct Pending {
    kind: PendingKind,
    transform: DMat4,
}

enum PendingKind {
    File(PathBuf),
    Box(BoxSpec),
}

impl Pending {
    fn load(self) -> Result<(String, Mesh), SceneError> {
        let (name, mesh) = match self.kind {
            PendingKind::File(p) => (p.display().to_string(), load_mesh(&p)?),
            PendingKind::Box(b) => (
                format!("box {:?}-{:?}", b.min, b.max),
                Mesh::cuboid(DVec3::from_array(b.min), DVec3::from_array(b.max)),
            ),
        };
        let m = self.transform;
        Ok((name, mesh.transformed(|p| m.transform_point3(p))))
    }
}

fn expand(
    dir: &Path,
    s: &MeshSource,
    bad: &dyn Fn(String) -> SceneError,
) -> Result<Vec<Pending>, SceneError> {
    let transform = s
        .transform
        .as_ref()
        .map_or(DMat4::IDENTITY, TransformSpec::matrix);
    let mut out = Vec::new();
    let given = s.file.is_some() as u8 + s.files.is_some() as u8 + s.cuboid.is_some() as u8;
    if given != 1 {
        return Err(bad(
            "each mesh entry needs exactly one of `file`, `files`, `box`".into(),
        ));
    }
    if s.files.as_ref().is_some_and(Vec::is_empty) {
        return Err(bad("`files = []` names no mesh".into()));
    }
    if let Some(b) = s.cuboid {
        if !(0..3).all(|a| b.min[a] < b.max[a]) {
            return Err(bad(format!(
                "box min {:?} must be below max {:?}",
                b.min, b.max
            )));
        }
        out.push(Pending {
            kind: PendingKind::Box(b),
            transform,
        });
    }
    let patterns: Vec<&String> = s.file.iter().chain(s.files.iter().flatten()).collect();
    for pat in patterns {
        for p in glob(dir, pat)? {
            out.push(Pending {
                kind: PendingKind::File(p),
                transform,
            });
        }
    }
    Ok(out)
}

/// Expands `*` and `?` in the last path component, sorted by name. A
/// pattern without wildcards is returned as is (a missing file then fails
/// when loaded, with its path).
fn glob(dir: &Path, pattern: &str) -> Result<Vec<PathBuf>, SceneError> {
    let full = dir.join(pattern);
    let name = full
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if !name.contains(['*', '?']) {
        return Ok(vec![full]);
    }
    let parent = full.parent().unwrap_or(Path::new("."));
    let mut hits: Vec<PathBuf> = std::fs::read_dir(parent)
        .map_err(|source| SceneError::Io {
            path: parent.to_path_buf(),
            source,
        })?
        .filter_map(|e| e.ok())
        .filter(|e| wildcard_match(name.as_bytes(), e.file_name().to_string_lossy().as_bytes()))
        .map(|e| e.path())
        .collect();
    hits.sort();
    if hits.is_empty() {
        return Err(SceneError::NoMatch {
            pattern: full.display().to_string(),
        });
    }
    Ok(hits)
}

fn wildcard_match(p: &[u8], s: &[u8]) -> bool {
    match (p.first(), s.first()) {
        (None, None) => true,
        (Some(b'*'), _) => {
            wildcard_match(&p[1..], s) || (!s.is_empty() && wildcard_match(p, &s[1..]))
        }
        (Some(b'?'), Some(_)) => wildcard_match(&p[1..], &s[1..]),
        (Some(a), Some(b)) if a == b => wildcard_match(&p[1..], &s[1..]),
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_camera_may_be_orthographic() {
        let f = parse_scene_file(
            Path::new("s.toml"),
            "[stock]\nbox = { min = [0, 0, 0], max = [1, 1, 1] }\n[camera]\northo = 2.5\n",
        )
        .unwrap();
        let c = f.camera.unwrap().apply(Camera::default());
        assert_eq!(c.ortho, Some(2.5));
        assert_eq!(c.eye, Camera::default().eye);
    }

    #[test]
    fn wildcards() {
        assert!(wildcard_match(b"*.stl", b"a.stl"));
        assert!(wildcard_match(b"t?.stl", b"t1.stl"));
        assert!(!wildcard_match(b"t?.stl", b"t12.stl"));
        assert!(wildcard_match(b"*", b""));
    }

    #[test]
    fn unknown_keys_are_errors_with_position() {
        let e = parse_scene_file(
            Path::new("s.toml"),
            "[stock]\nfile = \"a.stl\"\ncolour = 3\n",
        )
        .unwrap_err();
        let m = e.to_string();
        assert!(m.contains("s.toml") && m.contains("colour"), "{m}");
    }

    #[test]
    fn transform_order_is_scale_rotate_translate() {
        let t = TransformSpec {
            scale: Some(Scale::Uniform(2.0)),
            rotate_deg: Some([0.0, 0.0, 90.0]),
            translate: Some([1.0, 0.0, 0.0]),
        };
        let p = t.matrix().transform_point3(DVec3::X);
        assert!((p - DVec3::new(1.0, 2.0, 0.0)).length() < 1e-12, "{p}");
    }
}
