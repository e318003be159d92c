//! Lists the Vulkan devices in the order the casters choose them.
//!
//! ```text
//! cargo run -p cast-vulkan --example list_devices
//! ```

fn main() {
    match cast_vulkan::devices() {
        Ok(devs) => {
            for d in devs {
                println!("{d}");
            }
        }
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
}
