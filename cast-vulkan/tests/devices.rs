//! Device listing and selection, on whatever Vulkan the machine has (CI:
//! Mesa's lavapipe, installed by `.ci/run`).

use cast_vulkan::{DeviceKind, VkError, Vulkan};
use std::path::Path;

#[test]
fn lists_devices_with_their_facts_and_lavapipe_last() {
    let vk =
        Vulkan::new().expect("a Vulkan loader and driver (Debian: libvulkan1 mesa-vulkan-drivers)");
    let devs = vk.devices();
    assert!(!devs.is_empty(), "no Vulkan device");
    for (i, d) in devs.iter().enumerate() {
        assert_eq!(d.index, i);
        assert!(!d.name.is_empty());
        assert!(d.api_version.0 >= 1);
        assert!(d.subgroup_size >= 1, "{d:?}");
        assert!(d.max_storage_buffer_range >= 1 << 20, "{d:?}");
    }
    // Discrete GPUs first, CPU implementations last.
    assert!(devs.windows(2).all(|w| w[0].kind <= w[1].kind));
    if let Some(lvp) = devs.iter().find(|d| d.name.contains("llvmpipe")) {
        assert_eq!(lvp.kind, DeviceKind::Cpu);
        assert!(lvp.float64, "lavapipe offers shaderFloat64");
    }
}

#[test]
fn selects_by_index_or_name_and_explains_a_miss() {
    let vk = Vulkan::new().expect("Vulkan");
    let first = vk.select(None).unwrap();
    assert_eq!(first.index, 0);
    assert_eq!(vk.select(Some("0")).unwrap().name, first.name);
    let part = first.name[..first.name.len().min(5)].to_uppercase();
    assert_eq!(vk.select(Some(&part)).unwrap().index, 0);
    for bad in ["99", "no-such-gpu"] {
        let e = vk.select(Some(bad)).unwrap_err().to_string();
        assert!(e.contains(bad) && e.contains(&first.name), "{e}");
    }
}

#[test]
fn a_missing_loader_is_a_clear_error() {
    match Vulkan::with_loader(Path::new("/nonexistent/libvulkan.so.1")) {
        Err(VkError::NoLoader(m)) => assert!(m.contains("/nonexistent")),
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("loaded a loader that does not exist"),
    }
    let msg = VkError::NoLoader("x".into()).to_string();
    assert!(msg.contains("install a Vulkan driver"));
}
