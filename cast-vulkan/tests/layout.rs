//! Host and shader structs are defined once on each side and must agree:
//! this test reads the compiled SPIR-V (naga) and checks every member
//! offset, every struct size and every array stride of the shared records
//! against the Rust definitions, in both precisions. (`vk-selftest` checks
//! the same against the device.)

use cast_vulkan::abi::layout::{Params, PixelOut};
use cast_vulkan::shaders::variant;
use grid::flat::{CellRecord, GridMeta, TriRecord};
use grid::Precision;
use naga::{Module, TypeInner};
use std::mem::{offset_of, size_of};

fn module(name: &str, precision: Precision) -> Module {
    let v = variant(name, precision).unwrap();
    naga::front::spv::parse_u8_slice(v.spirv, &naga::front::spv::Options::default())
        .unwrap_or_else(|e| panic!("naga cannot read {name} ({precision}): {e}"))
}

/// Member offsets of struct `name`, by member name.
fn members(m: &Module, name: &str) -> Vec<(String, u32)> {
    let (_, ty) = m
        .types
        .iter()
        .find(|(_, t)| {
            t.name.as_deref() == Some(name) && matches!(t.inner, TypeInner::Struct { .. })
        })
        .unwrap_or_else(|| panic!("no struct {name} in the SPIR-V"));
    let TypeInner::Struct { members, .. } = &ty.inner else {
        unreachable!()
    };
    members
        .iter()
        .map(|mb| (mb.name.clone().unwrap_or_default(), mb.offset))
        .collect()
}

/// The strides of the runtime arrays whose element type satisfies `elem`.
fn strides(m: &Module, elem: &dyn Fn(&naga::Type) -> bool) -> Vec<u32> {
    m.types
        .iter()
        .filter_map(|(_, t)| match t.inner {
            TypeInner::Array {
                base,
                size: naga::ArraySize::Dynamic,
                stride,
            } if elem(&m.types[base]) => Some(stride),
            _ => None,
        })
        .collect()
}

fn check(m: &Module, name: &str, want: &[(&str, usize)], size: usize) {
    let got = members(m, name);
    let want: Vec<(String, u32)> = want
        .iter()
        .map(|(n, o)| (n.to_string(), *o as u32))
        .collect();
    assert_eq!(got, want, "{name}: member names and offsets");
    let s = strides(m, &|t| t.name.as_deref() == Some(name));
    assert!(
        s.iter().all(|&x| x as usize == size),
        "{name}: array strides {s:?}, host size {size}"
    );
}

macro_rules! layout_of {
    ($t:ty: $($shader:literal = $field:ident),* $(,)?) => {
        &[$(($shader, offset_of!($t, $field))),*]
    };
}

fn check_precision<S>()
where
    S: grid::Real,
{
    let m = module("layout", S::PRECISION);
    check(
        &m,
        "Meta",
        layout_of!(GridMeta<S>: "origin" = origin, "max_corner" = max, "cell_size" = cell_size,
            "inv_cell_size" = inv_cell_size, "dims" = dims, "n_cells" = n_cells, "n_refs" = n_refs,
            "n_triangles" = n_triangles, "n_structures" = n_structures, "occ_shift" = occ_shift),
        size_of::<GridMeta<S>>(),
    );
    check(
        &m,
        "Cell",
        layout_of!(CellRecord: "first" = first, "count" = count),
        size_of::<CellRecord>(),
    );
    let mut tri = layout_of!(TriRecord<S>: "v0" = v0, "normal" = normal, "structure" = structure,
            "flags" = flags, "v1" = v1, "v2" = v2, "opposite" = opposite, "id" = id)
    .to_vec();
    if S::PRECISION == Precision::F64 {
        // The explicit padding that ends the f64 record.
        tri.push(("pad", offset_of!(TriRecord<S>, _pad)));
    }
    check(&m, "Tri", &tri, size_of::<TriRecord<S>>());
    assert_eq!(
        strides(&m, &|t| matches!(
            t.inner,
            TypeInner::Vector {
                size: naga::VectorSize::Tri,
                ..
            }
        )),
        vec![3 * size_of::<S>() as u32],
        "ref_points stride"
    );
    check(
        &m,
        "Params",
        layout_of!(Params<S>: "eye" = eye, "f" = f, "r" = r, "v" = v, "th" = th, "aspect" = aspect,
            "near_clip" = near, "far_clip" = far, "width" = width, "height" = height,
            "flags" = flags, "list_count" = list_count, "workgroup" = workgroup,
            "loop_budget" = loop_budget, "restart_offset" = restart_offset, "part_lo" = part_lo, "part_hi" = part_hi,
            "list_spread" = list_spread, "list_base" = list_base),
        size_of::<Params<S>>(),
    );
    check(
        &m,
        "PixelOut",
        layout_of!(PixelOut: "t" = t, "u" = u, "v" = v, "tri" = tri, "flags" = flags, "restart" = restart),
        size_of::<PixelOut>(),
    );
}

#[test]
fn spirv_layouts_match_the_host_structs_in_f32() {
    check_precision::<f32>();
}

#[test]
fn spirv_layouts_match_the_host_structs_in_f64() {
    check_precision::<f64>();
}

/// The span (size) of struct `name`.
fn span(m: &Module, name: &str) -> u32 {
    m.types
        .iter()
        .find_map(|(_, t)| match &t.inner {
            TypeInner::Struct { span, .. } if t.name.as_deref() == Some(name) => Some(*span),
            _ => None,
        })
        .unwrap_or_else(|| panic!("no struct {name} in the SPIR-V"))
}

#[test]
fn the_presentation_shaders_match_their_host_structs() {
    use cast_vulkan::present::{OverlayParams, PresentParams};
    let m = module("present", Precision::F32);
    check(
        &m,
        "PresentParams",
        layout_of!(PresentParams: "f" = f, "r" = r, "v" = v, "size" = size,
            "text_size" = text_size, "far_plane" = far_plane, "flags" = flags,
            "normal_count" = normal_count, "scale" = scale),
        size_of::<PresentParams>(),
    );
    check(
        &m,
        "PixelOut",
        layout_of!(PixelOut: "t" = t, "u" = u, "v" = v, "tri" = tri, "flags" = flags, "restart" = restart),
        size_of::<PixelOut>(),
    );
    assert_eq!(
        span(&m, "PresentParams") as usize,
        size_of::<PresentParams>()
    );
    for stage in ["overlay-vert", "overlay-frag"] {
        let m = module(stage, Precision::F32);
        check(
            &m,
            "OverlayParams",
            layout_of!(OverlayParams: "clip_from_world" = clip_from_world, "eye" = eye,
                "color" = color, "misc" = misc),
            size_of::<OverlayParams>(),
        );
        assert_eq!(
            span(&m, "OverlayParams") as usize,
            size_of::<OverlayParams>()
        );
    }
}

/// Every shared constant a shader `#define`s has the host's value, and
/// each is defined somewhere (`layout::SHADER_CONSTANTS`).
/// The deviation query's tree node against the host's.
#[test]
fn the_design_query_reads_the_hosts_nodes() {
    use cast_cpu::design::Node;
    let m = module("layout", Precision::F64);
    check(
        &m,
        "Node",
        layout_of!(Node: "lo" = min, "count" = count, "hi" = max, "first" = first),
        size_of::<Node>(),
    );
}

#[test]
fn shader_constants_are_the_hosts() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut seen = std::collections::HashSet::new();
    for e in std::fs::read_dir(&dir).unwrap() {
        let path = e.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        for line in text.lines() {
            let mut w = line.split_whitespace();
            let (Some("#define"), Some(name), Some(value)) = (w.next(), w.next(), w.next()) else {
                continue;
            };
            let Some(&(_, want)) = cast_vulkan::abi::layout::SHADER_CONSTANTS
                .iter()
                .find(|(n, _)| *n == name)
            else {
                continue;
            };
            let v = value.trim_end_matches('u');
            let got = match v.strip_prefix("0x") {
                Some(h) => u64::from_str_radix(h, 16),
                None => v.parse(),
            }
            .unwrap_or_else(|_| panic!("{}: {name} = {value}", path.display()));
            assert_eq!(got, want, "{}: {name}", path.display());
            seen.insert(name.to_string());
        }
    }
    for (name, _) in cast_vulkan::abi::layout::SHADER_CONSTANTS {
        assert!(seen.contains(*name), "no shader defines {name}");
    }
}
