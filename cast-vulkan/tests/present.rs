//! The viewer's presentation without a window (lavapipe in CI, validation
//! on): the device-shaded image is the host shading of the same cast, the
//! text overlay lands where it was put, and an overlay mesh is drawn
//! exactly where it lies in front of the cast surface (the depth contract).

mod common;

use cast_vulkan::{Gpu, Presenter, Settings};
use grid::glam::DVec3;
use grid::{Camera, Mesh, Precision};

fn settings() -> Settings {
    common::validated()
}

fn camera() -> Camera {
    common::sized(96, 72)
}

/// The gray channel of an RGBA view.
fn red(view: &[u8]) -> Vec<u8> {
    view.chunks_exact(4).map(|p| p[0]).collect()
}

/// Colours by structure tint the device's shading as the host paints
/// them (gray × colour, 8 bits a channel): within one level, the stock
/// and white structures gray; `None` makes it gray again.
#[test]
fn colours_by_structure_tint_the_shading_as_the_host_paints_them() {
    let (scene, f32g, _) = common::classified_flats("menger:2");
    let mut g = Gpu::new(&settings()).unwrap();
    g.upload_scene(&f32g).unwrap();
    let cam = camera();
    let mut p = Presenter::headless(&mut g, cam.width, cam.height).unwrap();
    p.set_scene(&mut g, &scene).unwrap();
    // A colour a structure, white (untinted) for the stock and every
    // third volume.
    let colors: Vec<[f32; 3]> = (0..scene.structure_count())
        .map(|s| match s % 3 {
            0 => [1.0; 3],
            1 => [1.0, 0.4, 0.2],
            _ => [0.2, 0.6, 1.0],
        })
        .collect();
    p.set_colors(&mut g, &scene, Some(&colors)).unwrap();
    let frame = g.cast("vk-single", Precision::F32, &cam).unwrap();
    p.present(&mut g, &cam).unwrap();
    let view = p.read_view(&mut g).unwrap();
    let gray = frame.hits.shade(&scene, &cam);
    let mut tinted = 0;
    for (i, px) in view.chunks_exact(4).enumerate() {
        let s = frame.hits.structure[i];
        let c = colors.get(s as usize).copied().unwrap_or([1.0; 3]);
        let want = c.map(|x| {
            let q = (x * 255.0).round() / 255.0;
            (f32::from(gray[i]) * q).round() as u8
        });
        for k in 0..3 {
            assert!(
                want[k].abs_diff(px[k]) <= 1,
                "pixel {i} (structure {s}): {want:?} on the host, {px:?} presented"
            );
        }
        tinted += usize::from(px[0] != px[2]);
    }
    assert!(tinted > 100, "{tinted} tinted pixels");
    p.set_colors(&mut g, &scene, None).unwrap();
    p.present(&mut g, &cam).unwrap();
    let view = p.read_view(&mut g).unwrap();
    assert!(view.chunks_exact(4).all(|q| q[0] == q[1] && q[1] == q[2]));
    assert_eq!(g.validation_messages(), Vec::<String>::new());
}

#[test]
fn the_device_shading_is_the_host_shading_of_the_cast() {
    let (scene, f32g, f64g) = common::classified_flats("menger:2");
    let mut g = Gpu::new(&settings()).unwrap();
    g.upload_scene(&f32g).unwrap();
    g.upload_scene(&f64g).unwrap();
    let cam = camera();
    let mut p = Presenter::headless(&mut g, cam.width, cam.height).unwrap();
    p.set_scene(&mut g, &scene).unwrap();
    for precision in [Precision::F32, Precision::F64] {
        let frame = g.cast("vk-single", precision, &cam).unwrap();
        assert!(matches!(
            p.present(&mut g, &cam).unwrap(),
            cast_vulkan::Presented::Shown { .. }
        ));
        let view = p.read_view(&mut g).unwrap();
        assert_eq!(view.len(), (cam.width * cam.height * 4) as usize);
        let want = frame.hits.shade(&scene, &cam);
        let got = red(&view);
        // f32 normals and directions on the device: at most one level off.
        let worst = want
            .iter()
            .zip(&got)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(worst <= 1, "{precision}: a pixel differs by {worst}");
        assert!(frame.hits.hit_count() > 1000);
        // Gray: every channel equal, alpha opaque.
        assert!(view
            .chunks_exact(4)
            .all(|q| q[0] == q[1] && q[1] == q[2] && q[3] == 255));
    }
    assert_eq!(g.validation_messages(), Vec::<String>::new());
    drop(p);
}

#[test]
fn a_cpu_cast_uploaded_to_the_device_presents_as_its_host_shading() {
    let (scene, _, f64g) = common::classified_flats("menger:2");
    let cam = camera();
    let hits = cast_cpu::cast(
        "cpu-single",
        &scene,
        Some(&cast_cpu::Flat::F64(f64g)),
        Precision::F64,
        &cam,
        2,
    )
    .unwrap();
    let mut g = Gpu::new(&settings()).unwrap();
    let mut p = Presenter::headless(&mut g, cam.width, cam.height).unwrap();
    p.set_scene(&mut g, &scene).unwrap();
    g.upload_pixels(&hits).unwrap();
    p.present(&mut g, &cam).unwrap();
    let got = red(&p.read_view(&mut g).unwrap());
    let want = hits.shade(&scene, &cam);
    assert!(want.iter().zip(&got).all(|(a, b)| a.abs_diff(*b) <= 1));
    assert!(hits.hit_count() > 1000);
    assert_eq!(g.validation_messages(), Vec::<String>::new());
    drop(p);
}

#[test]
fn the_text_overlay_covers_its_box_only() {
    let (scene, f32g, _) = common::classified_flats("menger:1");
    let mut g = Gpu::new(&settings()).unwrap();
    g.upload_scene(&f32g).unwrap();
    let cam = camera();
    let mut p = Presenter::headless(&mut g, cam.width, cam.height).unwrap();
    p.set_scene(&mut g, &scene).unwrap();
    // A 10×4 box with one lit pixel at (3, 2).
    let mut cov = vec![0u8; 40];
    cov[2 * 10 + 3] = 255;
    p.set_text(&mut g, 10, 4, &cov).unwrap();
    assert!(p.set_text(&mut g, 10, 5, &cov).is_err(), "size mismatch");
    g.cast("vk-single", Precision::F32, &cam).unwrap();
    p.present(&mut g, &cam).unwrap();
    let view = p.read_view(&mut g).unwrap();
    let at = |i: u32, j: u32| &view[((j * cam.width + i) * 4) as usize..][..4];
    assert_eq!(at(3, 2)[..3], [255, 230, 90]);
    // The box's background is darkened; outside it is the plain cast.
    assert_eq!(at(0, 0)[..3], [0, 0, 0]);
    assert!(at(10, 0)[0] == at(10, 0)[1]);
    assert_eq!(g.validation_messages(), Vec::<String>::new());
    drop(p);
}

/// The entry distance of the ray `eye + t·dir` into the box, if any.
fn box_entry(eye: DVec3, dir: DVec3, lo: DVec3, hi: DVec3) -> Option<f64> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        let (a, b) = ((lo[k] - eye[k]) / dir[k], (hi[k] - eye[k]) / dir[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t0 <= t1).then_some(t0)
}

#[test]
fn the_overlay_mesh_shows_exactly_where_it_is_in_front_of_the_cast() {
    let (scene, f32g, _) = common::classified_flats("menger:2");
    let mut g = Gpu::new(&settings()).unwrap();
    g.upload_scene(&f32g).unwrap();
    let cam = camera();
    let mut p = Presenter::headless(&mut g, cam.width, cam.height).unwrap();
    p.set_scene(&mut g, &scene).unwrap();
    // A box through the top face of the stock.
    let (lo, hi) = (DVec3::new(-0.4, 0.2, -0.2), DVec3::new(0.6, 1.3, 0.6));
    let mesh = Mesh::cuboid(lo, hi);
    let tris: Vec<[DVec3; 3]> = mesh
        .triangles
        .iter()
        .map(|t| t.map(|i| mesh.positions[i as usize]))
        .collect();
    p.set_mesh(&mut g, &tris, [1.0, 0.0, 0.0]).unwrap();
    let frame = g.cast("vk-single", Precision::F32, &cam).unwrap();
    p.present(&mut g, &cam).unwrap();
    let view = p.read_view(&mut g).unwrap();
    let fr = cam.frame();
    let (mut shown, mut want_shown, mut wrong, mut hidden) = (0, 0, 0, 0);
    for j in 0..cam.height {
        for i in 0..cam.width {
            let k = (j * cam.width + i) as usize;
            let px = &view[k * 4..][..4];
            let overlay = px[0] != px[1];
            let dir = fr.ray_dir(cam.width, cam.height, i, j);
            let want = box_entry(cam.eye, dir, lo, hi).is_some_and(|t| t < frame.hits.t[k] as f64);
            shown += usize::from(overlay);
            want_shown += usize::from(want);
            hidden += usize::from(!want && box_entry(cam.eye, dir, lo, hi).is_some());
            // Rays grazing the box's silhouette or meeting the cast surface
            // where the box's face lies on it may go either way.
            if overlay != want {
                let t_box = box_entry(cam.eye, dir, lo, hi).unwrap_or(f64::INFINITY);
                let t_cast = frame.hits.t[k] as f64;
                let close = (t_box - t_cast).abs() < 1e-3 * t_cast.min(t_box);
                if !close {
                    wrong += 1;
                }
            }
        }
    }
    assert!(want_shown > 100, "the box is in view ({want_shown} pixels)");
    assert!(hidden > 100, "the stock hides part of it ({hidden} pixels)");
    assert!(
        wrong <= want_shown / 100,
        "{wrong} pixels disagree with the depth test ({shown} shown, {want_shown} expected)"
    );
    // Removing the mesh restores the plain cast.
    p.set_mesh(&mut g, &[], [1.0, 0.0, 0.0]).unwrap();
    p.present(&mut g, &cam).unwrap();
    let view = p.read_view(&mut g).unwrap();
    assert!(view.chunks_exact(4).all(|q| q[0] == q[1]));
    assert_eq!(g.validation_messages(), Vec::<String>::new());
    drop(p);
}

#[test]
fn a_cast_at_a_lower_resolution_fills_blocks_of_the_image() {
    let (scene, f32g, _) = common::classified_flats("menger:2");
    let mut g = Gpu::new(&settings()).unwrap();
    g.upload_scene(&f32g).unwrap();
    let cam = Camera {
        width: 95,
        height: 71,
        ..camera()
    };
    let mut p = Presenter::headless(&mut g, cam.width, cam.height).unwrap();
    p.set_scene(&mut g, &scene).unwrap();
    let small = Camera {
        width: cam.width.div_ceil(3),
        height: cam.height.div_ceil(3),
        ..cam
    };
    let frame = g.cast("vk-single", Precision::F32, &small).unwrap();
    p.present_scaled(&mut g, &cam, 3).unwrap();
    let got = red(&p.read_view(&mut g).unwrap());
    let hits = &frame.hits;
    // Each image pixel shows its block's answer: a miss is black, a hit is
    // lit (the shading uses the image pixel's own direction).
    let mut lit = 0;
    for j in 0..cam.height {
        for i in 0..cam.width {
            let k = ((j / 3) * small.width + i / 3) as usize;
            let g = got[(j * cam.width + i) as usize];
            if hits.triangle[k] == u32::MAX {
                assert_eq!(g, 0, "({i}, {j}) is a miss");
            } else {
                lit += usize::from(g > 0);
            }
        }
    }
    assert!(lit > 1000, "{lit}");
    assert_eq!(g.validation_messages(), Vec::<String>::new());
    drop(p);
}

#[test]
fn present_before_any_cast_is_an_error_not_a_crash() {
    let mut g = Gpu::new(&settings()).unwrap();
    let cam = camera();
    let mut p = Presenter::headless(&mut g, cam.width, cam.height).unwrap();
    let e = p.present(&mut g, &cam).unwrap_err();
    assert!(e.to_string().contains("cast first"), "{e}");
    let small = Camera {
        width: 10,
        height: 10,
        ..Camera::default()
    };
    let e = p.present(&mut g, &small).unwrap_err();
    assert!(e.to_string().contains("presenter"), "{e}");
    drop(p);
}
