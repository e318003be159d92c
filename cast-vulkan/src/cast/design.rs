//! The colouring by deviation on the device: a design's tree uploaded
//! once, then for a frame's points the slot of the design triangle
//! nearest each (`design.comp`). The tree and its slots are the host's
//! (`cast_cpu::design::Design::device_tree`), which also turns the slots
//! into signed distances: this file moves bytes and runs the query.

use super::*;
use crate::abi::layout::DesignPush;
use crate::vk::LIVE_USAGE;

impl Gpu {
    /// Uploads a design's tree for [`Gpu::design_slots`]: its nodes (the
    /// root, then each inner node's children side by side, 32 bytes each:
    /// `cast_cpu::design::Node`'s words), and per triangle slot its
    /// corners and plane normal in f64. Replaces the design uploaded
    /// before; needs f64 on the device.
    pub fn upload_design(
        &mut self,
        nodes: &[[u32; 8]],
        corners: &[[f64; 9]],
        planes: &[[f64; 3]],
    ) -> Result<(), VkError> {
        self.dev.check()?;
        self.dev.need_f64(true)?;
        if corners.len() != planes.len() || nodes.is_empty() {
            return Err(VkError::Setting(format!(
                "a design of {} nodes, {} corner triples and {} planes",
                nodes.len(),
                corners.len(),
                planes.len()
            )));
        }
        let limit = self.binding_limit();
        let parts: [(&str, &[u8]); 3] = [
            ("design nodes", bytemuck::cast_slice(nodes)),
            ("design corners", bytemuck::cast_slice(corners)),
            ("design planes", bytemuck::cast_slice(planes)),
        ];
        for (what, b) in &parts {
            if b.len() as u64 > limit {
                return Err(VkError::TooLarge {
                    what,
                    bytes: b.len() as u64,
                    limit,
                });
            }
        }
        self.state.design = None;
        let nodes = self.dev.upload(parts[0].0, parts[0].1)?;
        let corners = self.dev.upload(parts[1].0, parts[1].1)?;
        let planes = self.dev.upload(parts[2].0, parts[2].1)?;
        self.state.design = Some(DesignBufs {
            nodes,
            corners,
            planes,
            slots: parts[2].1.len() as u32 / 24,
            io: None,
            room: 0,
        });
        Ok(())
    }

    /// For each of `points`, the slot of the uploaded design's triangle
    /// nearest it: `u32::MAX` for none (no triangles), and
    /// [`crate::abi::layout::DESIGN_SLOT_HOST`] where the query left the
    /// point to the host (a tree deeper than its stack).
    pub fn design_slots(&mut self, points: &[[f64; 3]]) -> Result<DesignQuery, VkError> {
        self.dev.check()?;
        let Some(design) = &self.state.design else {
            return Err(VkError::Setting(
                "no design uploaded (upload_design)".into(),
            ));
        };
        if design.slots == 0 || points.is_empty() {
            return Ok(DesignQuery {
                slots: vec![u32::MAX; points.len()],
                gpu_ms: None,
            });
        }
        let n = points.len() as u64;
        let limit = self.binding_limit();
        if n * 24 > limit {
            return Err(VkError::TooLarge {
                what: "design points",
                bytes: n * 24,
                limit,
            });
        }
        let pipe = self.pipes.design()?;
        if self.state.design.as_ref().is_some_and(|d| d.room < n) {
            // Room for this many points and a half again (the next frame's
            // may be a few more).
            let room = (n + n / 2).min(limit / 24);
            let d = self.state.design.as_mut().expect("checked above");
            d.io = None;
            let points =
                self.dev
                    .buffer("design points", room * 24, LIVE_USAGE, Memory::GpuOnly)?;
            let out = self
                .dev
                .buffer("design slots", room * 4, LIVE_USAGE, Memory::GpuOnly)?;
            let back = self.dev.buffer(
                "design slots read-back",
                room * 4,
                vk::BufferUsageFlags::TRANSFER_DST,
                Memory::Readback,
            )?;
            let d = self.state.design.as_mut().expect("checked above");
            d.io = Some((points, out, back));
            d.room = room;
        }
        let design = self.state.design.as_ref().expect("checked above");
        let (points_buf, out, back) = design.io.as_ref().expect("made above");
        let raw = [
            (design.nodes.raw, 0, vk::WHOLE_SIZE),
            (design.corners.raw, 0, vk::WHOLE_SIZE),
            (design.planes.raw, 0, vk::WHOLE_SIZE),
            (points_buf.raw, 0, vk::WHOLE_SIZE),
            (out.raw, 0, vk::WHOLE_SIZE),
        ];
        let (points_raw, src, dst) = (points_buf.raw, out.raw, back.raw);
        // SAFETY: the set is not in use (every submission is waited for);
        // the buffers are live storage buffers of this device.
        unsafe { crate::vk::commands::write_storage_set(self.dev.device(), pipe.set, &raw) };
        let bytes: &[u8] = bytemuck::cast_slice(points);
        self.dev
            .copy_into(bytes, &[(points_raw, 0, 0, bytes.len() as u64)])?;
        let push = DesignPush {
            points: points.len() as u32,
        };
        let groups = (points.len() as u32).div_ceil(64);
        let queries = self.dev.queries;
        self.dev.submit(|d, cmd| {
            // SAFETY: recording into the begun command buffer with live
            // objects of this device.
            unsafe {
                if let Some(q) = queries {
                    d.cmd_reset_query_pool(cmd, q, 0, 2);
                    d.cmd_write_timestamp(cmd, vk::PipelineStageFlags::TOP_OF_PIPE, q, 0);
                }
                d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, pipe.pipeline);
                d.cmd_bind_descriptor_sets(
                    cmd,
                    vk::PipelineBindPoint::COMPUTE,
                    pipe.layout,
                    0,
                    &[pipe.set],
                    &[],
                );
                d.cmd_push_constants(
                    cmd,
                    pipe.layout,
                    vk::ShaderStageFlags::COMPUTE,
                    0,
                    bytemuck::bytes_of(&push),
                );
                // A dispatch is at most 65 535 groups in x: rows of them.
                let (x, y) = (groups.min(65_535), groups.div_ceil(65_535));
                d.cmd_dispatch(cmd, x, y, 1);
                if let Some(q) = queries {
                    d.cmd_write_timestamp(cmd, vk::PipelineStageFlags::BOTTOM_OF_PIPE, q, 1);
                }
                copy_written_for_host(d, cmd, src, dst, n * 4);
            }
        })?;
        let gpu_ms = self.dev.timestamps_ms();
        let back = &self.state.design.as_ref().expect("checked above").io;
        let bytes = back
            .as_ref()
            .and_then(|(_, _, b)| b.mapped())
            .ok_or_else(|| VkError::Memory("read-back buffer not mapped".into()))?;
        let slots = bytes[..points.len() * 4]
            .chunks_exact(4)
            .map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]]))
            .collect();
        Ok(DesignQuery { slots, gpu_ms })
    }
}
