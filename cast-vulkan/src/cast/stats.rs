//! Measuring: steady-state dispatch times, the instrumented build's
//! counters, the driver's pipeline statistics.

use super::*;

impl Gpu {
    /// Steady-state GPU time of caster `name`'s main pass: `n` dispatches
    /// back to back in one submission (at most 64),
    /// each timed by timestamps, so the clocks stay up between them (a
    /// frame with its read-back leaves the GPU idle long enough to slow
    /// down). List passes (adaptive, overflow) are not included; a scene in
    /// several parts times its first part only.
    pub fn time_dispatches(
        &mut self,
        name: &str,
        precision: Precision,
        camera: &Camera,
        n: u32,
    ) -> Result<Vec<f64>, VkError> {
        self.dev.check()?;
        let info = *find(name).ok_or_else(|| VkError::UnknownCaster(name.into()))?;
        self.need(precision)?;
        if self.dev.queries.is_none() {
            return Err(VkError::Setting(format!(
                "{} has no timestamps on its compute queue",
                self.info().name
            )));
        }
        let n = n.clamp(1, crate::vk::MAX_REPEAT);
        self.main_pass(name, &info, info.variant, precision, camera, 0, n, |_| {
            Ok(())
        })?;
        self.dev
            .timestamps_each(n)
            .ok_or_else(|| VkError::Setting("timestamps unavailable".into()))
    }

    /// The instrumented build of `vk-single`: one main pass over the frame
    /// (the first out-of-core part) counting the work of its rays, in the
    /// order of `cast_cpu::count::RayStats` — rays entering the grid,
    /// cells walked, surface cells, references read, primary tests,
    /// crossings, structures decided by secondary rays and their
    /// references — then, where the device has the subgroup clock
    /// (`VK_KHR_shader_clock`), the clock's ticks (in 16s) of whole rays,
    /// of the walk between occupied cells and of changes of part. The
    /// inputs of the performance model (bench/PERF.md), counted on the
    /// device.
    pub fn cast_stats(
        &mut self,
        precision: Precision,
        camera: &Camera,
    ) -> Result<[u64; STAT_COUNTERS], VkError> {
        self.dev.check()?;
        let info = *find("vk-single").expect("registered");
        self.need(precision)?;
        // A scene in parts: counted by the joined walk where it applies,
        // else in the first part only.
        let stats = if self.dev.clock {
            Stats::Clock
        } else {
            Stats::Counters
        };
        let v = Variant::of(Program::Single).stats(stats);
        let (variant, part) = if self.plan(&info, precision.into(), false).joined {
            (v.joined(), JOINED)
        } else {
            (v, 0)
        };
        self.main_pass(
            "cast_stats",
            &info,
            variant,
            precision,
            camera,
            part,
            1,
            |gpu| {
                gpu.dev.write(
                    gpu.state.frame.get_mut(Slot::Stats),
                    &[0u8; 4 * STAT_COUNTERS],
                )
            },
        )?;
        let m = self
            .state
            .frame
            .get(Slot::Stats)
            .mapped()
            .ok_or_else(|| VkError::Memory("stats not mapped".into()))?;
        let words: Vec<u32> = collect(&m[..4 * STAT_COUNTERS]);
        let mut out = [0u64; STAT_COUNTERS];
        for (o, w) in out.iter_mut().zip(words) {
            *o = w as u64;
        }
        Ok(out)
    }

    /// The driver's statistics of the main pass's pipeline of caster
    /// `name` in `precision` (`adaptive`: the adaptive frame's, which is
    /// the adaptive build where the uploaded scenes allow it; the joined
    /// walk's twin over out-of-core parts) as the next cast would build it: `(name, value)` pairs as the driver reports
    /// them, such as registers and spills. An error where the device does
    /// not report them (`VK_KHR_pipeline_executable_properties`).
    pub fn pipeline_statistics(
        &mut self,
        name: &str,
        mode: impl Into<PrecisionMode>,
    ) -> Result<Vec<(String, String)>, VkError> {
        self.dev.check()?;
        let info = *find(name).ok_or_else(|| VkError::UnknownCaster(name.into()))?;
        let mode = mode.into();
        for &p in mode.needs() {
            self.need(p)?;
        }
        let plan = self.plan(&info, mode, false);
        let (info, precision) = (plan.caster, plan.first);
        let key = self.key_of(&info, info.variant, precision);
        self.pipes.statistics_of(&self.dev, key)
    }
}
