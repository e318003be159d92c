//! The scene on the device: a flattened grid uploaded whole or split into
//! out-of-core parts (with the joined walk's part table), and what it
//! holds.

use super::*;

impl Gpu {
    /// Uploads a flattened grid in its precision (replacing an earlier one
    /// in that precision) through staging buffers.
    pub fn upload_scene<S: Real + Pod>(&mut self, flat: &FlatGrid<S>) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        self.dev.check()?;
        self.need(S::PRECISION)?;
        // Out-of-core: parts that fit the budget and the device's binding
        // limit (one part, the whole grid, when it fits).
        let budget = Budget {
            part_bytes: self.settings.memory_budget.unwrap_or(u64::MAX),
            binding_bytes: self.binding_limit(),
        };
        // A packed grid that fits is uploaded as it is: splitting it would
        // copy every reference into a single part first (most of a
        // `menger:5` upload on a GPU's host).
        if flat.pool.is_none() && flat.fits(&budget) {
            let whole = vec![([0; 3], flat.meta.dims)];
            return self.install(flat, &[flat], whole, SplitTree::Leaf(0));
        }
        let (parts, tree) = flat
            .split(&budget)
            .map_err(|e| VkError::Memory(e.to_string()))?;
        let flats: Vec<&FlatGrid<S>> = parts.iter().map(|p| &p.flat).collect();
        let boxes: Vec<CellBox> = parts.iter().map(|p| (p.lo, p.hi)).collect();
        self.install(flat, &flats, boxes, tree)
    }

    /// Uploads `parts` (with their BSP) as the scene of `whole`'s
    /// precision, replacing the earlier one.
    pub(super) fn install<S: Real + Pod>(
        &mut self,
        whole: &FlatGrid<S>,
        parts: &[&FlatGrid<S>],
        boxes: Vec<CellBox>,
        tree: SplitTree,
    ) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        let mut uploaded: Vec<[Buffer; SCENE_BUFFERS]> = Vec::new();
        for f in parts {
            let bufs: [(&'static str, &[u8]); SCENE_BUFFERS] = [
                ("meta", bytemuck::bytes_of(&f.meta)),
                ("cells", bytes_of::<CellRecord>(&f.cells)),
                ("ref_tris", bytes_of(&f.ref_tris)),
                ("ref_points", bytes_of(&f.ref_points)),
                ("triangles", bytes_of(&f.triangles)),
                ("occupancy", bytes_of(&f.occupancy.bits)),
            ];
            let mut done: Vec<Buffer> = Vec::new();
            for (what, b) in &bufs {
                match self.dev.upload(what, b) {
                    Ok(buf) => done.push(buf),
                    Err(e) => {
                        for b in done.into_iter().chain(uploaded.into_iter().flatten()) {
                            drop(b);
                        }
                        return Err(e);
                    }
                }
            }
            match done.try_into() {
                Ok(b) => uploaded.push(b),
                Err(_) => unreachable!("one buffer each"),
            }
        }
        self.install_buffers(whole, uploaded, boxes, tree);
        Ok(())
    }

    /// Uploads the parts `ids` of a split scene (sort-last: this driver's
    /// share), walked in the global front-to-back order of `tree`.
    pub(crate) fn upload_parts<S: Real + Pod>(
        &mut self,
        whole: &FlatGrid<S>,
        parts: &[grid::split::Part<S>],
        ids: &[usize],
        tree: &SplitTree,
    ) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        self.dev.check()?;
        self.need(S::PRECISION)?;
        let local = tree
            .restrict(ids)
            .ok_or_else(|| VkError::Setting("a driver without parts".into()))?;
        let flats: Vec<&FlatGrid<S>> = ids.iter().map(|&i| &parts[i].flat).collect();
        let boxes: Vec<CellBox> = ids.iter().map(|&i| (parts[i].lo, parts[i].hi)).collect();
        self.install(whole, &flats, boxes, local)?;
        if let Some(s) = self.state.scenes[S::PRECISION.slot()].as_mut() {
            s.global_ids = ids.iter().map(|&i| i as u32).collect();
            s.share = true;
        }
        Ok(())
    }

    /// Installs uploaded part buffers as the scene of `whole`'s precision.
    pub(crate) fn install_buffers<S: Real>(
        &mut self,
        whole: &FlatGrid<S>,
        parts: Vec<[Buffer; SCENE_BUFFERS]>,
        boxes: Vec<CellBox>,
        tree: SplitTree,
    ) {
        let precision = S::PRECISION;
        if let Some(old) = self.state.scenes[precision.slot()].take() {
            for b in old.parts.into_iter().flatten() {
                drop(b);
            }
        }
        self.state.live[precision.slot()] = None;
        // A prepared update of the scene replaced is void.
        if self
            .state
            .pending_update
            .as_ref()
            .is_some_and(|p| p.precision == precision)
        {
            self.state.pending_update = None;
        }
        let bytes = parts.iter().flatten().map(|b| b.size).sum();
        let m = &whole.meta;
        let f32_resolves = m.f32_resolves();
        let global_ids = (0..parts.len() as u32).collect();
        let addresses = if self.dev.joined {
            parts
                .iter()
                .map(|p| TABLE_BUFFERS.map(|k| self.dev.address(&p[k])))
                .collect()
        } else {
            Vec::new()
        };
        self.state.scenes[precision.slot()] = Some(SceneBufs {
            parts,
            boxes,
            global_ids,
            share: false,
            addresses,
            tree,
            origin: m.origin.map(|x| x.to_f64()),
            inv_cell: m.inv_cell_size.map(|x| x.to_f64()),
            structures: whole.triangles.iter().map(|t| t.structure).collect(),
            bytes,
            f32_resolves,
            shape: [
                m.dims[0],
                m.dims[1],
                m.dims[2],
                m.n_cells,
                m.n_refs,
                m.n_triangles,
                m.n_structures,
            ],
        });
    }

    /// How many out-of-core parts the scene in `precision` was split into
    /// (0: none uploaded).
    pub fn scene_parts(&self, precision: Precision) -> usize {
        self.state.scenes[precision.slot()]
            .as_ref()
            .map_or(0, |s| s.parts.len())
    }

    /// Bytes of the scene uploaded in `precision` (0: none).
    pub fn scene_bytes(&self, precision: Precision) -> u64 {
        self.state.scenes[precision.slot()]
            .as_ref()
            .map_or(0, |s| s.bytes)
    }
}
