//! Every caster the command line knows, CPU and Vulkan, with what it can
//! do: one list derived from the two crates' registries, which `render`,
//! `stress`, `bench` and the viewer read instead of lists of names.

pub use cast_cpu::GridNeed;

/// A caster and its capabilities.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Caster {
    /// Registry name.
    pub name: &'static str,
    /// One line for `--list-casters`.
    pub summary: &'static str,
    /// Runs on a Vulkan device (else on the CPU).
    pub device: bool,
    /// Counts entries and exits (exact for subtractions).
    pub counting: bool,
    /// Has the adaptive precision.
    pub adaptive: bool,
    /// What it casts on: a Vulkan caster that reads the scene, the
    /// classified grid; a test caster, nothing.
    pub grid: GridNeed,
}

/// Every caster: the CPU registry's, then the Vulkan registry's.
pub fn all() -> impl Iterator<Item = Caster> {
    let cpu = cast_cpu::registry().iter().map(|c| Caster {
        name: c.name,
        summary: c.summary,
        device: false,
        counting: c.counting,
        adaptive: c.adaptive,
        grid: c.grid,
    });
    let vk = cast_vulkan::registry().iter().map(|c| Caster {
        name: c.name,
        summary: c.summary,
        device: true,
        counting: c.counting,
        adaptive: c.adaptive,
        grid: if c.needs_scene {
            GridNeed::Classified
        } else {
            GridNeed::None
        },
    });
    cpu.chain(vk)
}

impl Caster {
    /// What it can do, in words for `--list-casters` (`counting,
    /// adaptive`).
    pub fn abilities(&self) -> String {
        let mut v = Vec::new();
        if self.counting {
            v.push("counting");
        }
        if self.adaptive {
            v.push("adaptive");
        }
        v.join(", ")
    }
}

/// The caster called `name`.
pub fn find(name: &str) -> Option<Caster> {
    all().find(|c| c.name == name)
}

/// The names of the casters `keep` accepts, as a list in words
/// (`a, b or c`).
pub fn names(keep: impl Fn(&Caster) -> bool) -> String {
    let v: Vec<&str> = all().filter(keep).map(|c| c.name).collect();
    match v.split_last() {
        None => String::new(),
        Some((last, [])) => last.to_string(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The capabilities the casters' own entry points act on: a caster
    /// with the adaptive precision counts, a device caster is a Vulkan
    /// one, and the CPU casters with adaptive are the ones
    /// `cast_cpu::cast_adaptive` takes.
    #[test]
    fn capabilities_agree_with_the_casters() {
        let scene = grid::generate::generate("menger:1").unwrap();
        let g = grid::GridBuilder::new(&scene).build().unwrap();
        let f32g = grid::flat::FlatGrid::<f32>::new(&scene, &g);
        let f64g = grid::flat::FlatGrid::<f64>::new(&scene, &g);
        let camera = grid::Camera {
            width: 8,
            height: 6,
            ..grid::Camera::default()
        };
        let mut seen = 0;
        for c in all() {
            assert!(!c.adaptive || c.counting, "{}", c.name);
            assert_eq!(c.device, c.name.starts_with("vk-"), "{}", c.name);
            if !c.device {
                let opts = cast_cpu::CastOptions::default();
                let r = cast_cpu::cast_adaptive(c.name, &scene, &f32g, &f64g, &camera, 1, &opts);
                assert_eq!(r.is_ok(), c.adaptive, "{}", c.name);
                seen += 1;
            }
        }
        assert!(seen >= 5);
        assert_eq!(
            names(|c| c.adaptive),
            "cpu-single, cpu-cell, cpu-boolean, vk-cell, vk-single or vk-packet"
        );
    }
}
