//! Mesh readers: round trips through every format and every malformed case
//! the foundation issue names. Files are written to a per-test temp folder.

use grid::glam::DVec3;
use grid::io::{load_mesh, to_ascii_stl, to_binary_stl};
use grid::{Location, Mesh, MeshError};
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("grid-io-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A closed mesh that is not a box: a unit cube with one corner cut off
/// (7 faces, some not axis-aligned, including a pentagon for PLY/OBJ).
fn part() -> Mesh {
    let c = Mesh::cuboid(DVec3::new(-1.0, -0.5, 0.25), DVec3::new(1.5, 0.5, 2.0));
    c.validate("part").unwrap().0
}

fn same_solid(a: &Mesh, b: &Mesh) {
    let (a, _) = a.clone().validate("a").unwrap();
    let (b, _) = b.clone().validate("b").unwrap();
    assert_eq!(a.triangles.len(), b.triangles.len());
    assert!((a.signed_volume() - b.signed_volume()).abs() < 1e-6);
    assert!((a.bounds().min - b.bounds().min).length() < 1e-6);
    assert!((a.bounds().max - b.bounds().max).length() < 1e-6);
}

fn ply_ascii(m: &Mesh) -> String {
    let mut s = format!(
        "ply\nformat ascii 1.0\ncomment test\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        m.positions.len(),
        m.triangles.len()
    );
    for p in &m.positions {
        s += &format!("{:?} {:?} {:?} 7\n", p.x, p.y, p.z);
    }
    for t in &m.triangles {
        s += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
    }
    s
}

fn ply_binary(m: &Mesh, be: bool) -> Vec<u8> {
    let fmt = if be {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let mut out = format!(
        "ply\nformat {fmt} 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        m.positions.len(),
        m.triangles.len()
    )
    .into_bytes();
    let w4 = |o: &mut Vec<u8>, b: [u8; 4]| {
        let mut b = b;
        if be {
            b.reverse();
        }
        o.extend_from_slice(&b);
    };
    for p in &m.positions {
        for x in p.to_array() {
            w4(&mut out, (x as f32).to_le_bytes());
        }
    }
    for t in &m.triangles {
        out.push(3);
        for i in t {
            w4(&mut out, i.to_le_bytes());
        }
    }
    out
}

fn write(dir: &Path, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn parse_err(r: Result<Mesh, MeshError>) -> (Location, String) {
    match r {
        Err(MeshError::Parse { at, message, .. }) => (at, message),
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn stl_binary_and_ascii_round_trip_and_weld() {
    let d = tmp("stl");
    let m = part();
    for (name, bytes) in [
        ("b.stl", to_binary_stl(&m)),
        ("a.stl", to_ascii_stl(&m).into_bytes()),
    ] {
        let back = load_mesh(&write(&d, name, bytes)).unwrap();
        assert_eq!(back.positions.len(), 36, "a soup before validation");
        let (v, r) = back.clone().validate(name).unwrap();
        assert_eq!(v.positions.len(), 8);
        assert_eq!(r.vertices_welded, 28);
        same_solid(&back, &m);
    }
}

#[test]
fn binary_stl_that_starts_with_solid_is_read_as_binary() {
    let d = tmp("stl-solid");
    let mut b = to_binary_stl(&part());
    b[..5].copy_from_slice(b"solid");
    same_solid(&load_mesh(&write(&d, "s.stl", b)).unwrap(), &part());
}

#[test]
fn malformed_stl_cases() {
    let d = tmp("stl-bad");
    let good = to_binary_stl(&part());
    // Truncated header.
    let (at, msg) = parse_err(load_mesh(&write(&d, "t.stl", &good[..40])));
    assert_eq!(at, Location::Byte(40));
    assert!(msg.contains("truncated"), "{msg}");
    // Truncated body: count disagrees with size.
    let (at, msg) = parse_err(load_mesh(&write(&d, "u.stl", &good[..84 + 50 * 5 + 7])));
    assert_eq!(at, Location::Byte(84 + 250));
    assert!(msg.contains("declares 12"), "{msg}");
    // A huge declared count must not allocate: it is just a size mismatch.
    let mut huge = good.clone();
    huge[80..84].copy_from_slice(&u32::MAX.to_le_bytes());
    parse_err(load_mesh(&write(&d, "h.stl", huge)));
    // ASCII: bad number with its line.
    let text = to_ascii_stl(&part()).replacen("vertex ", "vertex 1.0x ", 1);
    let (at, msg) = parse_err(load_mesh(&write(&d, "n.stl", text)));
    assert_eq!(at, Location::Line(4));
    assert!(msg.contains("1.0x"), "{msg}");
    // ASCII: facet with two vertices.
    let text = "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\nendsolid\n";
    let (at, _) = parse_err(load_mesh(&write(&d, "f.stl", text)));
    assert_eq!(at, Location::Line(7));
}

#[test]
fn ply_ascii_and_binary_round_trip() {
    let d = tmp("ply");
    let m = part();
    same_solid(&load_mesh(&write(&d, "a.ply", ply_ascii(&m))).unwrap(), &m);
    same_solid(
        &load_mesh(&write(&d, "le.ply", ply_binary(&m, false))).unwrap(),
        &m,
    );
    same_solid(
        &load_mesh(&write(&d, "be.ply", ply_binary(&m, true))).unwrap(),
        &m,
    );
}

#[test]
fn ply_polygons_are_triangulated() {
    let d = tmp("ply-poly");
    // A cube with quad faces.
    let text = "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\nelement face 6\nproperty list uchar int vertex_index\nend_header\n\
0 0 0\n1 0 0\n0 1 0\n1 1 0\n0 0 1\n1 0 1\n0 1 1\n1 1 1\n\
4 0 4 6 2\n4 1 3 7 5\n4 0 1 5 4\n4 2 6 7 3\n4 0 2 3 1\n4 4 5 7 6\n";
    let m = load_mesh(&write(&d, "q.ply", text)).unwrap();
    assert_eq!(m.triangles.len(), 12);
    let (v, _) = m.validate("q").unwrap();
    assert!((v.signed_volume() - 1.0).abs() < 1e-12);
}

#[test]
fn malformed_ply_cases() {
    let d = tmp("ply-bad");
    let m = part();
    // Unsupported property type.
    let text = ply_ascii(&m).replace("property uchar red", "property half red");
    let (at, msg) = parse_err(load_mesh(&write(&d, "p.ply", text)));
    assert_eq!(at, Location::Line(8));
    assert!(msg.contains("unsupported property"), "{msg}");
    // Bad number in the body, with its line.
    let text = ply_ascii(&m).replacen(" 7\n", " 7\nzz ", 1);
    let (at, msg) = parse_err(load_mesh(&write(&d, "n.ply", text)));
    assert_eq!(at, Location::Line(13));
    assert!(msg.contains("zz"), "{msg}");
    // Binary: truncated body, with a byte offset.
    let b = ply_binary(&m, false);
    let (at, _) = parse_err(load_mesh(&write(&d, "t.ply", &b[..b.len() - 3])));
    assert!(matches!(at, Location::Byte(_)));
    // A count larger than the file cannot allocate.
    let b = String::from_utf8_lossy(&ply_binary(&m, false))
        .replace("element vertex 8", "element vertex 4000000000")
        .into_bytes();
    let (_, msg) = parse_err(load_mesh(&write(&d, "c.ply", b)));
    assert!(msg.contains("declares"), "{msg}");
    // Index past the vertices.
    let text = ply_ascii(&m).replacen("3 0 ", "3 99 ", 1);
    let (_, msg) = parse_err(load_mesh(&write(&d, "i.ply", text)));
    assert!(msg.contains("indexes past"), "{msg}");
    // Not a PLY file.
    parse_err(load_mesh(&write(&d, "x.ply", "hello\n")));
}

#[test]
fn obj_round_trip_and_bad_number() {
    let d = tmp("obj");
    let m = part();
    let mut s = String::from("# part\no part\n");
    for p in &m.positions {
        s += &format!("v {:?} {:?} {:?}\n", p.x, p.y, p.z);
    }
    for t in &m.triangles {
        s += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    same_solid(&load_mesh(&write(&d, "p.obj", &s)).unwrap(), &m);
    let bad = s.replacen("v ", "v 1.2.3 ", 1);
    let (at, msg) = parse_err(load_mesh(&write(&d, "b.obj", bad)));
    assert_eq!(at, Location::Line(3));
    assert!(msg.contains("OBJ"), "{msg}");
}

fn b64(data: &[u8]) -> String {
    const A: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in data.chunks(3) {
        let n = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// A glTF document for mesh `m` with its buffer given by `uri` (or the GLB
/// chunk when `None`), one node translated by (10, 0, 0).
fn gltf_json(m: &Mesh, uri: Option<&str>, len: usize) -> String {
    let nv = m.positions.len();
    let ni = m.triangles.len() * 3;
    let bmin = m.bounds().min.to_array().map(|x| x as f32);
    let bmax = m.bounds().max.to_array().map(|x| x as f32);
    let buffer = match uri {
        Some(u) => format!("{{\"byteLength\":{len},\"uri\":\"{u}\"}}"),
        None => format!("{{\"byteLength\":{len}}}"),
    };
    format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
"nodes":[{{"mesh":0,"translation":[10,0,0]}}],
"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],
"buffers":[{buffer}],
"bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":{pv}}},{{"buffer":0,"byteOffset":{pv},"byteLength":{iv}}}],
"accessors":[{{"bufferView":0,"componentType":5126,"count":{nv},"type":"VEC3","min":{bmin:?},"max":{bmax:?}}},
{{"bufferView":1,"componentType":5125,"count":{ni},"type":"SCALAR"}}]}}"#,
        pv = nv * 12,
        iv = ni * 4
    )
}

fn gltf_bin(m: &Mesh) -> Vec<u8> {
    let mut b = Vec::new();
    for p in &m.positions {
        for x in p.to_array() {
            b.extend_from_slice(&(x as f32).to_le_bytes());
        }
    }
    for t in &m.triangles {
        for i in t {
            b.extend_from_slice(&i.to_le_bytes());
        }
    }
    b
}

#[test]
fn gltf_data_uri_external_and_glb_with_node_transform() {
    let d = tmp("gltf");
    let m = part();
    let bin = gltf_bin(&m);
    let moved = m.clone().transformed(|p| p + DVec3::new(10.0, 0.0, 0.0));
    // Data URI.
    let uri = format!("data:application/octet-stream;base64,{}", b64(&bin));
    let j = gltf_json(&m, Some(&uri), bin.len());
    same_solid(&load_mesh(&write(&d, "a.gltf", j)).unwrap(), &moved);
    // External buffer.
    write(&d, "part.bin", &bin);
    let j = gltf_json(&m, Some("part.bin"), bin.len());
    same_solid(&load_mesh(&write(&d, "b.gltf", j)).unwrap(), &moved);
    // GLB.
    let mut json = gltf_json(&m, None, bin.len()).into_bytes();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut glb = Vec::new();
    glb.extend_from_slice(b"glTF");
    glb.extend_from_slice(&2u32.to_le_bytes());
    glb.extend_from_slice(&(total as u32).to_le_bytes());
    glb.extend_from_slice(&(json.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"JSON");
    glb.extend_from_slice(&json);
    glb.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"BIN\0");
    glb.extend_from_slice(&bin);
    same_solid(&load_mesh(&write(&d, "c.glb", glb)).unwrap(), &moved);
}

#[test]
fn gltf_missing_or_short_buffers_are_errors() {
    let d = tmp("gltf-bad");
    let m = part();
    let bin = gltf_bin(&m);
    let j = gltf_json(&m, Some("missing.bin"), bin.len());
    let (_, msg) = parse_err(load_mesh(&write(&d, "m.gltf", j)));
    assert!(msg.contains("missing.bin"), "{msg}");
    write(&d, "short.bin", &bin[..bin.len() / 2]);
    let j = gltf_json(&m, Some("short.bin"), bin.len());
    let (_, msg) = parse_err(load_mesh(&write(&d, "s.gltf", j)));
    assert!(msg.contains("fewer than the declared"), "{msg}");
    // Declared length matches but an accessor reaches past it.
    write(&d, "short2.bin", &bin[..bin.len() / 2]);
    let j = gltf_json(&m, Some("short2.bin"), bin.len() / 2);
    let (_, msg) = parse_err(load_mesh(&write(&d, "r.gltf", j)));
    assert!(msg.contains("past its buffer"), "{msg}");
    parse_err(load_mesh(&write(&d, "x.gltf", "{not json")));
}

#[test]
fn unknown_extension_and_missing_file() {
    let d = tmp("misc");
    assert!(matches!(
        load_mesh(&write(&d, "a.dxf", "x")),
        Err(MeshError::UnknownFormat { .. })
    ));
    assert!(matches!(
        load_mesh(&d.join("nope.stl")),
        Err(MeshError::Io { .. })
    ));
}

#[test]
fn open_mesh_from_file_names_the_file_and_edge() {
    let d = tmp("open");
    let mut m = part();
    m.triangles.pop();
    let p = write(&d, "open.stl", to_binary_stl(&m));
    let name = p.display().to_string();
    let err = load_mesh(&p).unwrap().validate(&name).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("open.stl") && msg.contains("not closed"),
        "{msg}"
    );
}

#[test]
fn example_scene_file_loads() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/example.toml");
    let calls = std::cell::Cell::new(0);
    let s = grid::io::load_scene_file(&p, &|_, _| calls.set(calls.get() + 1)).unwrap();
    assert_eq!(s.name, "example-block");
    assert_eq!(s.structure_count(), 4);
    assert_eq!(calls.get(), 4);
    assert_eq!(s.camera.unwrap().width, 800);
    assert_eq!(s.resolution, None);
}

#[test]
fn scene_file_globs_transforms_and_errors() {
    let d = tmp("scene");
    std::fs::create_dir_all(d.join("tools")).unwrap();
    let tool = Mesh::cuboid(DVec3::splat(-0.1), DVec3::splat(0.1));
    for n in ["t2.stl", "t1.stl", "t10.stl", "skip.ply"] {
        write(&d.join("tools"), n, to_binary_stl(&tool));
    }
    write(
        &d,
        "stock.stl",
        to_ascii_stl(&Mesh::cuboid(DVec3::splat(-1.0), DVec3::ONE)),
    );
    let scene = write(
        &d,
        "s.toml",
        "[stock]\nfile = \"stock.stl\"\n[[subtract]]\nfiles = [\"tools/t*.stl\"]\ntransform = { translate = [0.5, 0, 0] }\n[grid]\nresolution = [4, 5, 6]\n",
    );
    let s = grid::io::load_scene_file(&scene, &|_, _| {}).unwrap();
    let names: Vec<_> = s.structures()[1..]
        .iter()
        .map(|x| x.name.rsplit('/').next().unwrap().to_string())
        .collect();
    assert_eq!(names, ["t1.stl", "t10.stl", "t2.stl"]);
    assert!((s.structures()[1].bounds.center() - DVec3::new(0.5, 0.0, 0.0)).length() < 1e-6);
    assert_eq!(s.resolution, Some([4, 5, 6]));
    for (text, needle) in [
        (
            "[stock]\nfile = \"stock.stl\"\n[[subtract]]\nfiles = [\"none/*.stl\"]\n",
            "none",
        ),
        (
            "[stock]\nfile = \"stock.stl\"\n[[subtract]]\nfiles = [\"tools/q*.stl\"]\n",
            "matches no file",
        ),
        (
            "[stock]\nfile = \"stock.stl\"\nbox = { min = [0,0,0], max = [1,1,1] }\n",
            "exactly one of",
        ),
        (
            "[stock]\nbox = { min = [0,0,0], max = [1,-1,1] }\n",
            "below max",
        ),
        ("[stock]\nfile = \"nope.stl\"\n", "nope.stl"),
        (
            "[stock]\nfile = \"stock.stl\"\n[grid]\nresolution = \"fine\"\n",
            "auto",
        ),
        ("[stock\n", "bad.toml: TOML parse error at line 1"),
        (
            "[stock]\nfile = \"stock.stl\"\n[[subtract]]\nfiles = []\n",
            "`files = []` names no mesh",
        ),
    ] {
        let p = write(&d, "bad.toml", text);
        let e = grid::io::load_scene_file(&p, &|_, _| {})
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "{text:?}: {e}");
    }
}

/// `part()` as glTF with an external buffer, `edit` applied to the JSON.
fn gltf_edited(d: &Path, name: &str, edit: impl Fn(String) -> String) -> Result<Mesh, MeshError> {
    let m = part();
    let bin = gltf_bin(&m);
    write(d, "part.bin", &bin);
    let j = edit(gltf_json(&m, Some("part.bin"), bin.len()));
    load_mesh(&write(d, name, j))
}

#[test]
fn gltf_indices_of_byte_short_or_float_type_are_errors_not_panics() {
    let d = tmp("gltf-index-types");
    for (ty, name) in [(5120, "I8"), (5122, "I16"), (5126, "F32")] {
        let r = gltf_edited(&d, "i.gltf", |j| {
            j.replace("\"componentType\":5125", &format!("\"componentType\":{ty}"))
        });
        let (_, msg) = parse_err(r);
        assert!(
            msg.contains("index accessor 1") && msg.contains(name),
            "{msg}"
        );
    }
}

#[test]
fn gltf_positions_that_are_not_float_vec3_are_errors_not_misread() {
    let d = tmp("gltf-position-types");
    let cases = [
        ("\"componentType\":5120,", "I8"),
        ("\"componentType\":5122,", "I16"),
        ("\"componentType\":5125,", "U32"),
        ("\"componentType\":5126,\"normalized\":true,", "normalized"),
    ];
    for (ty, name) in cases {
        let r = gltf_edited(&d, "p.gltf", |j| {
            j.replacen("\"componentType\":5126,", ty, 1)
        });
        let (_, msg) = parse_err(r);
        assert!(
            msg.contains("POSITION accessor 0") && msg.contains(name),
            "{msg}"
        );
    }
    let r = gltf_edited(&d, "v2.gltf", |j| {
        j.replacen("\"type\":\"VEC3\"", "\"type\":\"VEC2\"", 1)
    });
    let (_, msg) = parse_err(r);
    assert!(msg.contains("Vec2"), "{msg}");
}

#[test]
fn gltf_strips_and_fans_are_triangles_and_lines_are_named() {
    let d = tmp("gltf-modes");
    let mode = |m: u32| {
        move |j: String| j.replace("\"indices\":1}", &format!("\"indices\":1,\"mode\":{m}}}"))
    };
    let list = gltf_edited(&d, "list.gltf", |j| j).unwrap();
    let idx: Vec<u32> = part().triangles.iter().flatten().copied().collect();
    let n = idx.len();
    // Strip: triangle i is (i, i+1, i+2), every odd one reversed.
    let strip = gltf_edited(&d, "strip.gltf", mode(5)).unwrap();
    assert_eq!(strip.triangles.len(), n - 2);
    assert_eq!(strip.triangles[0], [idx[0], idx[1], idx[2]]);
    assert_eq!(strip.triangles[1], [idx[1], idx[3], idx[2]]);
    // Fan: triangle i is (i+1, i+2, 0).
    let fan = gltf_edited(&d, "fan.gltf", mode(6)).unwrap();
    assert_eq!(fan.triangles.len(), n - 2);
    assert_eq!(fan.triangles[2], [idx[3], idx[4], idx[0]]);
    assert_eq!(list.positions, strip.positions);
    let (_, msg) = parse_err(gltf_edited(&d, "lines.gltf", mode(1)));
    assert!(
        msg.contains("Lines") && msg.contains("mesh 0 primitive 0"),
        "{msg}"
    );
}

#[test]
fn obj_faces_of_two_vertices_are_errors_naming_the_line() {
    let d = tmp("obj-short");
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2\n";
    let (at, msg) = parse_err(load_mesh(&write(&d, "two.obj", text)));
    assert_eq!(at, Location::Line(5));
    assert!(msg.contains("has 2"), "{msg}");
    let (at, _) = parse_err(load_mesh(&write(&d, "one.obj", "v 0 0 0\nf 1 # one\n")));
    assert_eq!(at, Location::Line(2));
}

#[test]
fn an_overflowing_box_says_its_coordinates_are_too_large_not_zero_volume() {
    let m = Mesh::cuboid(DVec3::splat(-1e200), DVec3::splat(1e200));
    let e = m.validate("huge").unwrap_err();
    assert!(matches!(e, MeshError::VolumeOverflow { .. }), "{e:?}");
    assert!(e.to_string().contains("too large"), "{e}");
}

/// A PNG given as an EXR said "file identifier missing"; a tiny EXR
/// claiming a 100000 x 100000 data window made the reader allocate 40 GB.
#[test]
fn exr_reader_names_other_files_and_refuses_a_huge_data_window() {
    let d = tmp("exr-bad");
    let png = d.join("a.png");
    grid::io::write_png(&png, 2, 2, &[0, 64, 128, 255]).unwrap();
    let e = grid::io::read_exr(&png).unwrap_err().to_string();
    assert!(e.contains("not an OpenEXR file (it is a PNG image)"), "{e}");
    let exr = d.join("small.exr");
    grid::io::write_exr(&exr, &grid::HitBuffer::new(3, 2)).unwrap();
    assert_eq!(grid::io::read_exr(&exr).unwrap().width, 3);
    // The data window: box2i, xmin ymin xmax ymax.
    let mut bytes = std::fs::read(&exr).unwrap();
    let key = b"dataWindow\0box2i\0";
    let at = bytes.windows(key.len()).position(|w| w == key).unwrap() + key.len() + 4;
    bytes[at + 8..at + 16]
        .copy_from_slice(&[&99_999i32.to_le_bytes()[..], &99_999i32.to_le_bytes()[..]].concat());
    let huge = write(&d, "huge.exr", &bytes);
    let e = grid::io::read_exr(&huge).unwrap_err().to_string();
    assert!(e.contains("100000 x 100000"), "{e}");
    // Within the pixel limit, but more than the file can hold.
    bytes[at + 8..at + 16]
        .copy_from_slice(&[&7_999i32.to_le_bytes()[..], &7_999i32.to_le_bytes()[..]].concat());
    let big = write(&d, "big.exr", &bytes);
    let e = grid::io::read_exr(&big).unwrap_err().to_string();
    assert!(e.contains("8000 x 8000 pixels cannot be in a file"), "{e}");
}

/// Found by the fuzz test: the glTF crate's validation indexed the
/// accessors of a primitive's POSITION without a bound and panicked.
#[test]
fn gltf_a_primitive_naming_a_missing_accessor_is_an_error_not_a_panic() {
    let d = tmp("gltf-missing-accessor");
    let r = gltf_edited(&d, "a.gltf", |j| {
        j.replace("\"accessors\"", "\"accessor3\"")
    });
    let (_, msg) = parse_err(r);
    assert!(msg.contains("names accessor 0, but there are 0"), "{msg}");
    let r = gltf_edited(&d, "b.gltf", |j| {
        j.replace("\"indices\":1", "\"indices\":7")
    });
    let (_, msg) = parse_err(r);
    assert!(msg.contains("names accessor 7"), "{msg}");
}

/// Found by the fuzz test: a GLB header whose length is under 12 bytes
/// overflowed a subtraction inside the glTF crate.
#[test]
fn glb_with_a_header_length_under_twelve_is_an_error_not_an_overflow() {
    let d = tmp("glb-short");
    let mut glb = b"glTF".to_vec();
    glb.extend_from_slice(&2u32.to_le_bytes());
    glb.extend_from_slice(&5u32.to_le_bytes());
    glb.extend_from_slice(&[0; 20]);
    let (_, msg) = parse_err(load_mesh(&write(&d, "a.glb", &glb)));
    assert!(msg.contains("GLB header: length Some(5)"), "{msg}");
    let (_, msg) = parse_err(load_mesh(&write(&d, "b.glb", b"glTF\x02\0\0")));
    assert!(msg.contains("length None"), "{msg}");
}

/// Found by the fuzz test: an accessor's count near 2^64 / stride
/// overflowed the bounds check (a panic in debug builds, a wrong check in
/// release ones).
#[test]
fn gltf_an_accessor_count_that_overflows_is_an_error() {
    let d = tmp("gltf-count");
    let r = gltf_edited(&d, "a.gltf", |j| {
        j.replacen("\"count\":", "\"count\":1537228672809129301", 1)
    });
    let (_, msg) = parse_err(r);
    assert!(msg.contains("reaches past its buffer"), "{msg}");
}
