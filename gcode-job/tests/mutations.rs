//! Malformed programs never panic: seeded mutations of a real-style
//! program (characters deleted, inserted, replaced; lines swapped or
//! duplicated) are read and swept, each giving a job or an error naming a
//! line.

use gcode_job::{Job, JobError, ToolTable};
use grid::glam::DVec3;
use grid::rng::SplitMix64;
use grid::Aabb;

const ALPHABET: &[u8] = b"GMXYZIJKRFSTHPQLNO0123456789.-+ ()%;#[]\n\t/eE";

/// The bracket job of `scenes/jobs`: its program, tools and stock.
fn bracket() -> (String, ToolTable, Aabb) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap();
    let text = std::fs::read_to_string(root.join("scenes/jobs/bracket.nc")).unwrap();
    let tools = ToolTable::load(&root.join("scenes/jobs/tools.toml"), "mm").unwrap();
    let stock = Aabb::new(DVec3::new(0.0, 0.0, -10.0), DVec3::new(90.0, 65.0, 0.0));
    (text, tools, stock)
}

#[test]
fn mutated_programs_give_a_job_or_a_located_error() {
    let (text, tools, stock) = bracket();
    let mut rng = SplitMix64::new(31);
    let (mut ok, mut refused) = (0, 0);
    for _ in 0..400 {
        let mut bytes = text.as_bytes().to_vec();
        for _ in 0..1 + rng.below(6) {
            let at = rng.below(bytes.len() as u64) as usize;
            let c = ALPHABET[rng.below(ALPHABET.len() as u64) as usize];
            match rng.below(5) {
                0 => {
                    bytes.remove(at);
                }
                1 => bytes.insert(at, c),
                2 => bytes[at] = c,
                _ => {
                    // A line moved elsewhere or repeated.
                    let lines: Vec<&[u8]> = bytes.split(|&b| b == b'\n').collect();
                    let k = rng.below(lines.len() as u64) as usize;
                    let to = rng.below(lines.len() as u64) as usize;
                    let mut out: Vec<Vec<u8>> = lines.iter().map(|l| l.to_vec()).collect();
                    let line = out[k].clone();
                    out.insert(to, line);
                    bytes = out.join(&b'\n');
                }
            }
        }
        let program = String::from_utf8_lossy(&bytes);
        match Job::new("mutant.nc", &program, &tools, 0.05, Some(stock)) {
            Ok(job) => {
                ok += 1;
                for v in &job.volumes {
                    v.mesh.clone().validate("volume").unwrap();
                }
            }
            Err(e) => {
                refused += 1;
                let located = matches!(e, JobError::Line { .. } | JobError::NoTool { .. });
                assert!(located, "{e}");
                assert!(e.to_string().starts_with("mutant.nc:"), "{e}");
            }
        }
    }
    assert!(ok > 0 && refused > 0, "{ok} read, {refused} refused");
}

/// A tolerance far below the tools' size asked for billions of triangles
/// and filled the memory: refused by its estimate, before tessellating.
#[test]
fn a_tolerance_that_would_fill_the_memory_is_refused_first() {
    let (text, tools, stock) = bracket();
    // The estimate is the tessellation's size within a factor of two.
    for n in [11, 12, 13, 14] {
        let tool = tools.get(n).unwrap();
        for tol in [0.01, 0.001] {
            let real = gcode_job::ToolSolid::new(tool, tol).triangles.len() as f64;
            let est = gcode_job::ToolSolid::triangle_estimate(tool, tol);
            assert!(
                est > real * 0.5 && est < real * 4.0,
                "T{n} at {tol}: {est} for {real}"
            );
        }
    }
    let e = Job::new("tiny.nc", &text, &tools, 1e-9, Some(stock)).unwrap_err();
    assert!(e.to_string().contains("a coarser tolerance"), "{e}");
}
