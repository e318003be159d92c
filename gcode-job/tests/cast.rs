//! A swept job through the casters: every hit away from walls lies on the
//! independent height map (the tools' lower envelope) within twice the
//! tolerance normal to the surface — cpu-single and cpu-packet, f32 and
//! f64, on the classified grid, in a steep pinhole view and an orthographic
//! top view.

use classify::ClassifiedGrid;
use gcode_job::{Job, ToolTable};
use grid::glam::DVec3;
use grid::{Aabb, Camera, GridBuilder, Precision, Scene};

const JOB: &str = "G21 G90 G17
(FLAT POCKET, TWO FLOORS)
T1 M6
G0 X2 Y2 Z5
G1 Z-2 F200
X18
Y10
X2
Y2
G1 Z-3
X10
G0 Z5
(BALL SLOT, RAMPED)
T2 M6
G0 X24 Y4
G1 Z-1
G1 X32 Y12 Z-2.5
G3 X32 Y20 I0 J4 Z-2
G0 Z5
(V CARVE)
T3 M6
G0 X4 Y22
G1 Z-1.2
G1 X20 Y26
G0 Z5
";

fn tools() -> ToolTable {
    ToolTable::from_toml(
        "tools.toml",
        "[[tool]]\nnumber = 1\nshape = \"flat\"\ndiameter = 4\nlength = 20\n\
         [[tool]]\nnumber = 2\nshape = \"ball\"\ndiameter = 3\nlength = 20\n\
         [[tool]]\nnumber = 3\nshape = \"vee\"\ndiameter = 4\nlength = 10\nangle = 90\n",
    )
    .unwrap()
}

#[test]
fn casters_hit_the_tools_lower_envelope() {
    let tol = 0.01;
    let table = tools();
    let stock = Aabb::new(DVec3::new(-2.0, -2.0, -6.0), DVec3::new(40.0, 30.0, 0.0));
    let job = Job::new("job.nc", JOB, &table, tol, Some(stock)).unwrap();
    let mut scene = Scene::new("job", grid::Mesh::cuboid(stock.min, stock.max), "stock").unwrap();
    for v in &job.volumes {
        scene.add_volume(v.mesh.clone(), "move").unwrap();
    }
    // Looking down steeply from the front, Z up; and the orthographic top
    // view a machinist checks depths with.
    let steep = Camera {
        eye: DVec3::new(19.0, -14.0, 55.0),
        target: DVec3::new(19.0, 14.0, -2.0),
        up: DVec3::Z,
        width: 160,
        height: 120,
        near: 1.0,
        far: 200.0,
        ..Camera::default()
    };
    let top = Camera {
        eye: DVec3::new(19.0, 14.0, 20.0),
        target: DVec3::new(19.0, 14.0, -10.0),
        up: DVec3::Y,
        ortho: Some(33.0),
        ..steep
    };
    let envelope = gcode_job::Envelope::new(&job, &table);
    let mut cg = ClassifiedGrid::new(&scene, GridBuilder::new(&scene).shape().unwrap());
    cg.add_volumes(&scene, 1..scene.structure_count() as u32, 2);
    for (camera, precision) in [steep, top]
        .into_iter()
        .flat_map(|c| [(c, Precision::F32), (c, Precision::F64)])
    {
        let flat = cast_cpu::Flat::new(&scene, &cg, precision);
        let view = if camera.ortho.is_some() {
            "top"
        } else {
            "steep"
        };
        for caster in ["cpu-single", "cpu-packet"] {
            let hits = cast_cpu::cast(caster, &scene, Some(&flat), precision, &camera, 2).unwrap();
            let (mut compared, mut wrong) = (0, 0);
            for j in 0..camera.height {
                for i in 0..camera.width {
                    let k = (j * camera.width + i) as usize;
                    let t = hits.t[k] as f64;
                    if !t.is_finite() {
                        continue;
                    }
                    let ray = camera.ray(i, j);
                    let p = ray.o + ray.d * t;
                    // The top view's surface only: inside the stock's
                    // footprint, away from walls.
                    let inside = p.x > stock.min.x + 0.1
                        && p.x < stock.max.x - 0.1
                        && p.y > stock.min.y + 0.1
                        && p.y < stock.max.y - 0.1;
                    let s = envelope.slope(p.x, p.y, 0.05);
                    if !inside || s > 1.0 {
                        continue;
                    }
                    compared += 1;
                    let want = envelope.height(p.x, p.y);
                    let bound = 2.0 * tol * (1.0 + s * s).sqrt() + 1e-4;
                    if p.z < want - bound || p.z > want + bound {
                        wrong += 1;
                        eprintln!(
                            "{view} {caster} {precision:?} ({i}, {j}) at {p}: {} against {want}",
                            p.z
                        );
                    }
                }
            }
            assert!(compared > 4000, "{view} {caster} {precision:?}: {compared}");
            assert_eq!(wrong, 0, "{view} {caster} {precision:?} of {compared}");
        }
    }
}
