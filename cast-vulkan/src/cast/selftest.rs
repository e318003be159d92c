//! `vk-selftest`: the device reads every shared struct and the host
//! compares field by field.

use super::*;

impl Gpu {
    /// `vk-selftest`: writes known, distinct values into every member of
    /// every shared record, lets the shader read them through its struct
    /// definitions and write them back word by word, and compares.
    pub fn selftest<S: Real + Pod>(&mut self) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
        Params<S>: Pod,
    {
        let precision = S::PRECISION;
        self.need(precision)?;
        // Distinct values: member k of the test holds k + 1 (+ 0.5 for a
        // real, so that the fraction is checked too).
        let k = std::cell::Cell::new(0u32);
        let next = || {
            k.set(k.get() + 1);
            k.get()
        };
        let r = || S::from_f64(next() as f64 + 0.5);
        let v3 = || [r(), r(), r()];
        let meta = GridMeta::<S> {
            origin: v3(),
            max: v3(),
            cell_size: v3(),
            inv_cell_size: v3(),
            dims: [next(), next(), next()],
            n_cells: next(),
            n_refs: next(),
            n_triangles: next(),
            n_structures: next(),
            occ_shift: 2,
        };
        let cells = [
            CellRecord {
                first: next(),
                count: next(),
            },
            CellRecord {
                first: next(),
                count: next(),
            },
        ];
        let ref_tris = [next(), next()];
        let rv = || [r(), r(), r()];
        let ref_points = [rv(), rv()];
        let tri = || TriRecord::<S> {
            v0: [r(), r(), r()],
            v1: [r(), r(), r()],
            v2: [r(), r(), r()],
            normal: [r(), r(), r()],
            structure: next(),
            id: next(),
            flags: next(),
            opposite: r(),
            _pad: Default::default(),
        };
        let tris = [tri(), tri()];
        let params = Params::<S> {
            eye: [r(), r(), r()],
            f: [r(), r(), r()],
            r: [r(), r(), r()],
            v: [r(), r(), r()],
            th: r(),
            aspect: r(),
            near: r(),
            far: r(),
            width: next(),
            height: next(),
            flags: next(),
            list_count: next(),
            workgroup: [next(), next()],
            loop_budget: next(),
            restart_offset: next(),
            part_lo: [next(), next(), next()],
            part_hi: [next(), next(), next()],
            list_spread: next(),
            list_base: next(),
        };
        let list = [next(), next()];
        // Expected words, named.
        let mut want: Vec<(String, u32)> = Vec::new();
        let mut put = |name: &str, w: Vec<u32>| {
            for x in w {
                want.push((name.to_string(), x));
            }
        };
        let v3w = |v: [S; 3]| v.iter().flat_map(|&x| words_of(x)).collect::<Vec<u32>>();
        put("Meta.origin", v3w(meta.origin));
        put("Meta.max", v3w(meta.max));
        put("Meta.cell_size", v3w(meta.cell_size));
        put("Meta.inv_cell_size", v3w(meta.inv_cell_size));
        put("Meta.dims", meta.dims.to_vec());
        put("Meta.n_cells", vec![meta.n_cells]);
        put("Meta.n_refs", vec![meta.n_refs]);
        put("Meta.n_triangles", vec![meta.n_triangles]);
        put("Meta.n_structures", vec![meta.n_structures]);
        put("Meta.occ_shift", vec![meta.occ_shift]);
        for i in 0..2 {
            put(&format!("cells[{i}].first"), vec![cells[i].first]);
            put(&format!("cells[{i}].count"), vec![cells[i].count]);
            put(&format!("ref_tris[{i}]"), vec![ref_tris[i]]);
            put(&format!("ref_points[{i}]"), v3w(ref_points[i]));
            let t = &tris[i];
            put(&format!("tris[{i}].v0"), v3w(t.v0));
            put(&format!("tris[{i}].v1"), v3w(t.v1));
            put(&format!("tris[{i}].v2"), v3w(t.v2));
            put(&format!("tris[{i}].normal"), v3w(t.normal));
            put(&format!("tris[{i}].structure"), vec![t.structure]);
            put(&format!("tris[{i}].id"), vec![t.id]);
            put(&format!("tris[{i}].flags"), vec![t.flags]);
            put(&format!("tris[{i}].opposite"), words_of(t.opposite));
        }
        put("Params.eye", v3w(params.eye));
        put("Params.f", v3w(params.f));
        put("Params.r", v3w(params.r));
        put("Params.v", v3w(params.v));
        put("Params.th", words_of(params.th));
        put("Params.aspect", words_of(params.aspect));
        put("Params.near", words_of(params.near));
        put("Params.far", words_of(params.far));
        put("Params.width", vec![params.width]);
        put("Params.height", vec![params.height]);
        put("Params.flags", vec![params.flags]);
        put("Params.list_count", vec![params.list_count]);
        put("Params.workgroup", params.workgroup.to_vec());
        put("Params.loop_budget", vec![params.loop_budget]);
        put("Params.restart_offset", vec![params.restart_offset]);
        put("Params.part_lo", params.part_lo.to_vec());
        put("Params.part_hi", params.part_hi.to_vec());
        put("Params.list_spread", vec![params.list_spread]);
        put("Params.list_base", vec![params.list_base]);
        put("list[0]", vec![list[0]]);
        put("list[1]", vec![list[1]]);
        // The occupancy binding: one word of raw bits (a u64 as its low
        // then high half).
        let occ = [next(), next()];
        put("occ_bits[0]", vec![occ[0]]);
        put("occ_bits[1]", vec![occ[1]]);

        // Upload as a scene of its own, then restore nothing: the test
        // scene replaces the scene of this precision, so run it first.
        let flat = FlatGrid::<S> {
            meta,
            cells: cells.to_vec(),
            ref_tris: ref_tris.to_vec(),
            ref_points: ref_points.to_vec(),
            triangles: tris.to_vec(),
            occupancy: grid::flat::Occupancy {
                shift: meta.occ_shift,
                dims: [1; 3],
                bits: vec![occ[0] as u64 | (occ[1] as u64) << 32],
            },
            pool: None,
        };
        let saved = self.state.scenes[precision.slot()].take();
        let res = (|| {
            self.install(
                &flat,
                &[&flat],
                vec![([0; 3], meta.dims)],
                SplitTree::Leaf(0),
            )?;
            self.frame_buffers(want.len().div_ceil(5) as u64 + 1, 2)?;
            let pipeline = self.pipes.pipeline(
                &self.dev,
                PipelineKey {
                    variant: Variant::of(Program::Selftest),
                    precision,
                    workgroup: self.settings.workgroup,
                },
            )?;
            // The parameters are written raw (not from a camera).
            self.set_params(bytemuck::bytes_of(&params));
            self.write_list(bytes_of(&list))?;
            self.dispatch(
                pipeline,
                precision,
                0,
                [1, 1],
                Tail::ReadBack(want.len() as u64 * 4),
                None,
                1,
            )?;
            let m = self.state.frame.read_back();
            let got: Vec<u32> = collect(&m[..want.len() * 4]);
            Ok::<_, VkError>(got)
        })();
        // The test scene's buffers go with it.
        self.state.scenes[precision.slot()] = saved;
        let got = res?;
        let mut bad = Vec::new();
        for (i, ((name, w), g)) in want.iter().zip(&got).enumerate() {
            let w = *w;
            if w != *g {
                bad.push(format!(
                    "{name} (word {i}): host {w:#x}, shader read {g:#x}"
                ));
            }
        }
        if bad.is_empty() {
            Ok(())
        } else {
            Err(VkError::LayoutMismatch(format!(
                "{} ({}): {}",
                precision,
                self.info().name,
                bad.join("; ")
            )))
        }
    }
}
