//! The interpreter on programs in the styles real post-processors and
//! people write (Fusion 360 / Haas, grbl, LinuxCNC, Mastercam / Fanuc, by
//! hand in inches), and the swept job against an independent height map
//! of the tools' lower envelope.

use gcode_job::envelope::move_envelope as envelope;
use gcode_job::{Job, JobError, Merge, MoveKind, Program, ToolTable};
use grid::glam::DVec3;
use grid::Aabb;

fn tools() -> ToolTable {
    ToolTable::from_toml(
        "tools.toml",
        r#"
[[tool]]
number = 1
shape = "flat"
diameter = 6
length = 30
[[tool]]
number = 2
shape = "ball"
diameter = 4
length = 25
[[tool]]
number = 3
shape = "vee"
diameter = 6
length = 20
angle = 90
"#,
    )
    .unwrap()
}

fn read(text: &str) -> Program {
    gcode_job::program::read("job.nc", text, &tools(), 0.01).unwrap_or_else(|e| panic!("{e}"))
}

fn err(text: &str) -> String {
    gcode_job::program::read("job.nc", text, &tools(), 0.01)
        .unwrap_err()
        .to_string()
}

fn close(a: DVec3, b: DVec3) -> bool {
    (a - b).abs().max_element() < 1e-9
}

#[test]
fn fusion_haas_style_with_program_number_offsets_and_tool_length() {
    let p = read(
        "%
O01001 (POCKET TEST)
(T1  D=6. CR=0. - ZMIN=-3. - FLAT END MILL)
N10 G90 G94 G17
N15 G21
N20 G53 G0 Z0.
(2D POCKET1)
N30 T1 M6
N35 S10000 M3
N40 G54
N45 G0 X10. Y5.
N50 G43 Z15. H1
N55 G0 Z5.
N60 G1 Z-3. F300.
N65 X20.
N70 G3 X25. Y10. I0. J5.
N75 G0 Z15.
N80 G53 G0 Z0.
N85 M30
%
",
    );
    let k: Vec<(usize, MoveKind)> = p.moves.iter().map(|m| (m.line, m.kind)).collect();
    // Z unknown after G53 until N50 (G43 Z15): the XY rapid of N45 is not
    // simulated; N50 is not either (Z was unknown), N55 is the first.
    assert_eq!(k[0], (13, MoveKind::Rapid));
    assert!(close(p.moves[0].from, DVec3::new(10.0, 5.0, 15.0)));
    assert_eq!(k[1], (14, MoveKind::Feed));
    assert_eq!(p.moves[1].feed, 300.0);
    assert!(close(p.moves[2].to, DVec3::new(20.0, 5.0, -3.0)));
    let arc: Vec<_> = p.moves.iter().filter(|m| m.kind == MoveKind::Arc).collect();
    assert!(arc.len() > 5);
    assert!(close(arc.last().unwrap().to, DVec3::new(25.0, 10.0, -3.0)));
    // Every chord's points on the circle around (20, 10), radius 5.
    for m in &arc {
        let r = (m.to - DVec3::new(20.0, 10.0, -3.0)).length();
        assert!((r - 5.0).abs() < 1e-9);
        // Counter-clockwise from (20, 5) to (25, 10): x grows.
        assert!(m.to.x >= m.from.x - 1e-12);
    }
    // The program's name and the comments alone on their lines.
    assert_eq!(
        p.operations,
        [
            "POCKET TEST",
            "T1  D=6. CR=0. - ZMIN=-3. - FLAT END MILL",
            "2D POCKET1"
        ]
    );
    assert_eq!(p.moves[1].operation, Some(2));
    assert!(p.moves.iter().all(|m| m.tool == 1));
    assert!(
        p.warnings.iter().any(|w| w.contains("G53")),
        "{:?}",
        p.warnings
    );
}

#[test]
fn grbl_style_without_tool_change_or_spaces() {
    // A table of one tool loads it without M6.
    let one = ToolTable::from_toml(
        "one.toml",
        "[[tool]]\nnumber = 7\nshape = \"flat\"\ndiameter = 3\nlength = 10\n",
    )
    .unwrap();
    let p = gcode_job::program::read(
        "grbl.nc",
        "G21G90G94\nM3S10000\nG0Z5.000\nG0X0Y0\nG1Z-1.000F100\nG1X10.000\nG2X20.000Y0.000R5.000\nG0Z5\nM5\nM2\nG0 X100\n",
        &one,
        0.01,
    )
    .unwrap();
    assert!(p.moves.iter().all(|m| m.tool == 7));
    assert_eq!(p.moves[0].line, 5);
    // The clockwise R arc from (10,0) to (20,0) of radius 5 bulges to +y
    // (centre (15, 0)): clockwise seen from +Z goes over the top.
    let top = p
        .moves
        .iter()
        .filter(|m| m.kind == MoveKind::Arc)
        .map(|m| m.to.y)
        .fold(f64::MIN, f64::max);
    assert!((top - 5.0).abs() < 0.02, "{top}");
    // Nothing after M2.
    assert!(p.moves.iter().all(|m| m.to.x <= 20.0 + 1e-9));
    assert_eq!(p.lines, 10);
}

#[test]
fn linuxcnc_offsets_incremental_and_drilling_cycles() {
    let p = read(
        "G21 G17 G90 G40 G49 G80
G10 L2 P2 X100 Y50 Z0
T1 M6
G55
G0 X0 Y0 Z10
G98 G81 X1 Y1 Z-5 R2 F100
X3
G80
G91 G0 X1
G90 G99 G83 X10 Y0 Z-4 R1 Q1
G80
G0 Z20
",
    );
    let holes: Vec<_> = p
        .moves
        .iter()
        .filter(|m| m.kind == MoveKind::Feed)
        .map(|m| (m.to, m.from))
        .collect();
    assert_eq!(holes.len(), 3);
    assert!(close(holes[0].0, DVec3::new(101.0, 51.0, -5.0)));
    assert!(close(holes[0].1, DVec3::new(101.0, 51.0, 2.0)));
    assert!(close(holes[1].0, DVec3::new(103.0, 51.0, -5.0)));
    assert!(close(holes[2].0, DVec3::new(110.0, 50.0, -4.0)));
    // G98 returned to the initial Z 10, G99 to R.
    let after_first = p.moves.iter().find(|m| m.from == holes[0].0).unwrap();
    assert_eq!(after_first.to.z, 10.0);
    let after_last = p.moves.iter().find(|m| m.from == holes[2].0).unwrap();
    assert_eq!(after_last.to.z, 1.0);
    // The incremental rapid between: from (103, 51, 10) one to the right.
    assert!(p
        .moves
        .iter()
        .any(|m| close(m.from, DVec3::new(103.0, 51.0, 10.0))
            && close(m.to, DVec3::new(104.0, 51.0, 10.0))));
}

#[test]
fn inches_tool_length_offsets_and_helical_arcs_in_three_planes() {
    let p = read("G20 G90 G17\nT2 M6\nG43 H2\nG0 X0 Y0 Z0.1\nG1 Z0 F10\nG2 X0 Y0 I0.5 J0 Z-0.1\n");
    let last = p.moves.last().unwrap();
    assert!(close(last.to, DVec3::new(0.0, 0.0, -2.54)));
    assert_eq!(p.moves[1].feed, 254.0);
    // A full helical circle around (12.7, 0): z falls evenly.
    let arc: Vec<_> = p.moves.iter().filter(|m| m.kind == MoveKind::Arc).collect();
    for w in arc.windows(2) {
        assert!(w[1].to.z < w[0].to.z);
    }
    let far = arc.iter().map(|m| m.to.x).fold(f64::MIN, f64::max);
    assert!((far - 25.4).abs() < 0.02);
    // G18: arcs in ZX, centre offsets I (X) and K (Z); G19: J (Y), K (Z).
    for (plane, arc, centre_axis) in [("G18", "G2 X10 Z0 I5 K0", 2), ("G19", "G3 Y10 Z0 J5 K0", 2)]
    {
        let p = read(&format!("G21 {plane}\nT1 M6\nG0 X0 Y0 Z0\n{arc}\n"));
        let arc: Vec<_> = p.moves.iter().filter(|m| m.kind == MoveKind::Arc).collect();
        let lowest = arc
            .iter()
            .map(|m| m.to[centre_axis])
            .fold(f64::MAX, f64::min);
        let highest = arc
            .iter()
            .map(|m| m.to[centre_axis])
            .fold(f64::MIN, f64::max);
        // One half circle in the plane: it goes only up or only down in Z.
        assert!(
            (lowest > -1e-9 && (highest - 5.0).abs() < 0.02)
                || (highest < 1e-9 && (lowest + 5.0).abs() < 0.02),
            "{plane}: {lowest} {highest}"
        );
    }
    // G18 G2 from (0,0,0) to (10,0,0) about (5,0,0), clockwise seen from
    // +Y, where Z points right and X up: from the bottom through -Z.
    let p = read("G21 G18\nT1 M6\nG0 X0 Y0 Z0\nG2 X10 Z0 I5 K0\n");
    let z = p.moves.iter().map(|m| m.to.z).fold(f64::MAX, f64::min);
    assert!((z + 5.0).abs() < 0.02, "{z}");
    let z = p.moves.iter().map(|m| m.to.z).fold(f64::MIN, f64::max);
    assert!(z < 1e-9, "{z}");
}

#[test]
fn mastercam_fanuc_style_with_long_r_arcs() {
    let p = read(
        "%\nO0000(PROGRAM NAME - T)\n(DATE=DD-MM-YY - 23-12-26)\nN100 G21\nN102 G0 G17 G40 G49 G80 G90\nN104 T1 M6\nN106 G0 G90 G54 X0. Y0. S5000 M3\nN108 G43 H1 Z5.\nN110 G1 Z-1. F250.\nN112 G3 X10. Y0. R-6.\nN114 M5\nN116 G91 G28 Z0.\nN118 G28 X0. Y0.\nN120 M30\n%\n",
    );
    let arc: Vec<_> = p.moves.iter().filter(|m| m.kind == MoveKind::Arc).collect();
    // R -6: the long way (248°) around the centre (5, -3.317), down to
    // y = -9.317; R 6 would take the short way, down to -2.683.
    let lowest = arc.iter().map(|m| m.to.y).fold(f64::MAX, f64::min);
    let highest = arc.iter().map(|m| m.to.y).fold(f64::MIN, f64::max);
    assert!(
        (lowest + 9.3166).abs() < 0.02 && highest < 1e-9,
        "{lowest} {highest}"
    );
    let short = read("G21\nT1 M6\nG0 X0 Y0 Z0\nG3 X10 Y0 R6\n");
    let lowest = short.moves.iter().map(|m| m.to.y).fold(f64::MAX, f64::min);
    assert!((lowest + 2.6834).abs() < 0.02, "{lowest}");
    // G91 G28 Z0: home through the current point (a move of length 0),
    // Z unknown after: the G28 X0 Y0 after it is not simulated.
    let after: Vec<_> = p.moves.iter().filter(|m| m.line >= 12).collect();
    assert_eq!(after.len(), 1);
    assert_eq!((after[0].line, after[0].from), (12, after[0].to));
}

#[test]
fn unsupported_and_malformed_programs_name_the_line_and_word() {
    for (text, says) in [
        (
            "G21\nT1 M6\nG41 D1 X0 Y0 Z0\n",
            "job.nc:3: `G41`: cutter compensation",
        ),
        ("G21\nT1 M6\nG0 X0 Y0 Z0 A90\n", "job.nc:3: `A90`: rotary"),
        ("G21\nG0 X#1\n", "job.nc:2: `X#`"),
        ("G21\nT9 M6\n", "job.nc:2: tool T9"),
        ("G21\nG0 X0 Y0 Z0\nG1 X1\n", "job.nc:3: a move with no tool"),
        ("G21\nT1 M6\nG0 G1 X1\n", "job.nc:3: `G1`: two G codes"),
        (
            "G21\nT1 M6\nG5 X1\n",
            "job.nc:3: `G5`: this G code is not supported",
        ),
        (
            "G21\nT1 M6\nG0 X0 Y0 Z0\nG2 X10 Y0 R4\n",
            "job.nc:4: `R4`: radius 4 mm is less than half",
        ),
        (
            "G21\nT1 M6\nG0 X0 Y0 Z0\nG2 X10 Y0 I3\n",
            "job.nc:4: `X10`: the end is",
        ),
        (
            "G21\nT1 M6\nG2 X10 Y0 I3\n",
            "job.nc:3: `X10`: an arc from a position",
        ),
        (
            "G21\nT1 M6\nG91 G0 X1\n",
            "job.nc:3: `X1`: an incremental move",
        ),
        (
            "G21\nT1 M6\nG0 X0 Y0 Z5\nG81 X1 Y1 Z-1\n",
            "job.nc:4: `G81`: a drilling cycle needs R",
        ),
        (
            "G21\nT1 M6\nG80 X1\n",
            "job.nc:3: `X1`: axis words with no motion mode",
        ),
        ("G21\nM98 P100\n", "job.nc:2: `M98`: subprograms"),
        ("G21\nG10 L1 P1 Z3\n", "job.nc:2: `G10`: only G10 L2"),
        ("G21\nT1 M6\nG0 X1 X2\n", "job.nc:3: `X2`: X twice"),
        (
            "G21\nT1 M6\nG0 X0 Y0 Z0\nG2 X0 Y0 I1 P100000000\n",
            "job.nc:4: `X0`: an arc of radius 1 mm over",
        ),
        (
            "G21\nT1 M6\nG0 X0 Y0 Z0\nG2 X2000000000000 Y0 R1000000000000\n",
            "job.nc:4: `X2000000000000`: an arc of radius 1000000000000 mm",
        ),
    ] {
        let e = err(text);
        assert!(e.starts_with(says), "{text:?}: {e}");
    }
    // Tolerance and no default stock.
    let e = gcode_job::program::read("job.nc", "G21", &tools(), 0.0).unwrap_err();
    assert!(matches!(e, JobError::Sweep(_)));
    let e = Job::new(
        "job.nc",
        "G21\nT1 M6\nG0 X0 Y0 Z5\nG1 X5\n",
        &tools(),
        0.01,
        None,
    )
    .unwrap_err();
    assert!(e.to_string().contains("no move goes below Z 0"), "{e}");
}

#[test]
fn unknown_m_codes_and_missing_units_are_warnings_not_cuts() {
    let p = read("T1 M6\nM7\nM101\nG0 X0 Y0 Z1\nG1 Z-1\n");
    assert_eq!(p.moves.len(), 1);
    assert!(
        p.warnings
            .iter()
            .any(|w| w.contains("job.nc:3: `M101` ignored")),
        "{:?}",
        p.warnings
    );
    assert!(
        p.warnings.iter().any(|w| w.contains("no G20/G21")),
        "{:?}",
        p.warnings
    );
}

// --- The swept job against an independent height map -------------------

/// Where a vertical ray down through (x, y) leaves the material of the
/// swept job: the stock's top lowered through every volume whose span
/// over (x, y) reaches the current height.
fn machined_height(job: &Job, x: f64, y: f64) -> f64 {
    let spans: Vec<(f64, f64)> = job
        .volumes
        .iter()
        .filter_map(|v| {
            let mut lo = f64::INFINITY;
            let mut hi = f64::NEG_INFINITY;
            let p = &v.mesh.positions;
            for t in &v.mesh.triangles {
                let [a, b, c] = t.map(|i| p[i as usize]);
                // Where the vertical line meets the triangle (barycentric in
                // XY), its z.
                let det = (b.x - a.x) * (c.y - a.y) - (c.x - a.x) * (b.y - a.y);
                if det == 0.0 {
                    continue;
                }
                let u = ((x - a.x) * (c.y - a.y) - (c.x - a.x) * (y - a.y)) / det;
                let w = ((b.x - a.x) * (y - a.y) - (x - a.x) * (b.y - a.y)) / det;
                if u >= -1e-12 && w >= -1e-12 && u + w <= 1.0 + 1e-12 {
                    let z = a.z + u * (b.z - a.z) + w * (c.z - a.z);
                    lo = lo.min(z);
                    hi = hi.max(z);
                }
            }
            (lo <= hi).then_some((lo, hi))
        })
        .collect();
    let mut h = job.stock.max.z;
    loop {
        let next = spans
            .iter()
            .filter(|s| s.0 < h && s.1 >= h)
            .map(|s| s.0)
            .fold(h, f64::min);
        if next == h {
            return h.max(job.stock.min.z);
        }
        h = next;
    }
}

#[test]
fn swept_jobs_match_the_tools_lower_envelope() {
    let tol = 0.01;
    let table = tools();
    let text = "G21 G90 G17
(FLAT POCKET)
T1 M6
G0 X0 Y0 Z5
G1 Z-2 F200
X20
Y8
X0
G2 X0 Y20 R10
G0 Z5
(BALL SLOT, RAMPED)
T2 M6
G0 X25 Y0
G1 Z-1
G1 X35 Y10 Z-3
G3 X35 Y22 I0 J6 Z-2
G0 Z5
(V CARVE)
T3 M6
G0 X5 Y30
G1 Z-1.5
G1 X30 Y34
G0 Z5
";
    let stock = Aabb::new(DVec3::new(-10.0, -10.0, -8.0), DVec3::new(45.0, 45.0, 0.0));
    let program = gcode_job::program::read("job.nc", text, &table, tol).unwrap();
    for merge in [Merge::Lines, Merge::Layers] {
        let job = Job::from_program(program.clone(), &table, tol, Some(stock), merge).unwrap();
        matches_the_envelope(&job, &table, tol, stock);
    }
}

fn matches_the_envelope(job: &Job, table: &ToolTable, tol: f64, stock: Aabb) {
    assert!(job.skipped_clear > 0, "the rapids above the stock");
    // The flat end mill's arc at one height is one volume (its chords'
    // union); the ball's ramped arc keeps a volume a chord.
    let chords = |tool: u32| {
        job.program
            .moves
            .iter()
            .filter(|m| m.kind == MoveKind::Arc && m.tool == tool)
            .count()
    };
    assert!(chords(1) > 10 && chords(2) > 10);
    let of_tool = |tool: u32| -> Vec<(usize, usize)> {
        job.volumes
            .iter()
            .filter(|v| v.tool == tool)
            .map(|v| v.lines)
            .collect()
    };
    if job.merged == chords(1) - 1 {
        // By lines.
        let arcs: Vec<_> = job
            .volumes
            .iter()
            .filter(|v| v.kind == MoveKind::Arc)
            .collect();
        assert_eq!(arcs.len(), 1 + chords(2));
        assert_eq!(arcs[0].moves.1 - arcs[0].moves.0 + 1, chords(1));
        assert_eq!(
            of_tool(1),
            [(5, 5), (6, 6), (7, 7), (8, 8), (9, 9), (10, 10)]
        );
    } else {
        // By layers: the flat end mill's moves at Z -2, lines 6 to 9, one
        // volume; the ball's ramp and the V-bit as by lines.
        assert_eq!(job.merged, chords(1) + 2);
        assert_eq!(of_tool(1), [(5, 5), (6, 9), (10, 10)]);
    }
    for v in &job.volumes {
        v.mesh.clone().validate("volume").unwrap();
    }
    let moves = &job.program.moves;
    let truth = |x: f64, y: f64| {
        moves
            .iter()
            .filter_map(|m| envelope(table.get(m.tool).unwrap(), m.from, m.to, x, y))
            .fold(stock.max.z, f64::min)
            .max(stock.min.z)
    };
    let (mut compared, mut wrong) = (0, 0);
    let n = 120;
    for i in 0..n {
        for j in 0..n {
            let x = -5.0 + 45.0 * (i as f64 + 0.5) / n as f64;
            let y = -5.0 + 45.0 * (j as f64 + 0.5) / n as f64;
            let want = truth(x, y);
            // Away from walls (within 0.05 mm the truth changes by more
            // than 0.05 mm); the local slope s turns the 2·tol bound
            // normal to the surface into 2·tol·√(1 + s²) along Z.
            let rise = [(0.05, 0.0), (-0.05, 0.0), (0.0, 0.05), (0.0, -0.05)]
                .iter()
                .map(|(dx, dy)| (truth(x + dx, y + dy) - want).abs())
                .fold(0.0, f64::max);
            if rise > 0.05 {
                continue;
            }
            let slope = rise / 0.05;
            compared += 1;
            let got = machined_height(job, x, y);
            // The tessellated tools lie inside the true ones: never deeper.
            if got < want - 1e-9 || got > want + 2.0 * tol * (1.0 + slope * slope).sqrt() {
                wrong += 1;
                eprintln!("({x:.3}, {y:.3}): {got} against {want}");
            }
        }
    }
    assert!(compared > n * n / 2, "{compared}");
    assert_eq!(wrong, 0, "of {compared}");
}

#[test]
fn by_layers_a_flat_end_mills_run_at_one_height_is_one_volume() {
    let text = "G21\nT1 M6\nG0 X0 Y0 Z1\nG1 Z-1 F100\nX5\nX5\nY5\nG2 X10 Y10 R5\n(FINISH)\nG1 X0\nG0 X-5\nY0\nG1 Z-2\nX5\nG0 Z5\n";
    let program = gcode_job::program::read("job.nc", text, &tools(), 0.01).unwrap();
    let by = |merge| {
        let job = Job::from_program(program.clone(), &tools(), 0.01, None, merge).unwrap();
        let lines: Vec<_> = job.volumes.iter().map(|v| v.lines).collect();
        (job, lines)
    };
    // The plunge; lines 5 to 8 at Z -1 (the zero-length line 6 inside);
    // line 10 in the next operation; the rapids of lines 11 and 12 apart
    // from the cuts; the plunge to Z -2, the move there, the retract.
    let (layers, lines) = by(Merge::Layers);
    assert_eq!(
        lines,
        [
            (4, 4),
            (5, 8),
            (10, 10),
            (11, 12),
            (13, 13),
            (14, 14),
            (15, 15)
        ]
    );
    assert_eq!(layers.skipped_zero, 1);
    assert_eq!(layers.volumes[3].kind, MoveKind::Rapid);
    // By lines the arc is one volume and each line another.
    let (_, lines) = by(Merge::Lines);
    assert_eq!(
        lines,
        [
            (4, 4),
            (5, 5),
            (7, 7),
            (8, 8),
            (10, 10),
            (11, 11),
            (12, 12),
            (13, 13),
            (14, 14),
            (15, 15)
        ]
    );
    // A ball end mill's moves at one height stay apart (no prism): by
    // layers as by lines, a volume a chord.
    let ball =
        gcode_job::program::read("job.nc", &text.replace("T1", "T2"), &tools(), 0.01).unwrap();
    let spans = |merge| {
        let job = Job::from_program(ball.clone(), &tools(), 0.01, None, merge).unwrap();
        job.volumes.iter().map(|v| v.lines).collect::<Vec<_>>()
    };
    assert!(spans(Merge::Lines).len() > 20);
    assert_eq!(spans(Merge::Layers), spans(Merge::Lines));
}

#[test]
fn collinear_moves_of_one_tool_merge_into_one_volume() {
    let text = "G21\nT1 M6\nG0 X0 Y0 Z1\nG1 Z-1\nX5\nX10\nX20\nY5\nG0 Z5\n";
    let job = Job::new("job.nc", text, &tools(), 0.01, None).unwrap();
    // Z-1 plunge, X0→20 (three moves merged), Y move; the rapids out of
    // the stock's box above Z 0 are clear.
    assert_eq!(job.merged, 2);
    let lines: Vec<_> = job.volumes.iter().map(|v| v.lines).collect();
    assert_eq!(lines, [(4, 4), (5, 7), (8, 8), (9, 9)]);
    // The default stock: the path below Z 0 grown by the tool's diameter.
    assert_eq!(job.stock.min, DVec3::new(-6.0, -6.0, -1.0));
    assert_eq!(job.stock.max, DVec3::new(26.0, 11.0, 0.0));
}
