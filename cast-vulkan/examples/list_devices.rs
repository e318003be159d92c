//! Lists the Vulkan devices in the order the casters choose them.
//!
//! ```text
//! cargo run -p cast-vulkan --example list_devices
//! ```

fn main() {
    match cast_vulkan::devices() {
        Ok(devs) => {
            for d in devs {
                println!(
                    "{}: {} ({:?}, Vulkan {}.{}.{}, f64 {}, subgroup {}, max storage buffer {} MiB)",
                    d.index,
                    d.name,
                    d.kind,
                    d.api_version.0,
                    d.api_version.1,
                    d.api_version.2,
                    d.float64,
                    d.subgroup_size,
                    d.max_storage_buffer_range >> 20
                );
            }
        }
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
}
