//! Checking casters: the exact references ([`reference`]), wrong and
//! grazing pixels against them ([`accuracy`]), a scene run through casters
//! ([`tester`]) and the numerical stress cases shared with the Vulkan suite
//! ([`stress`]).

pub mod accuracy;
pub mod reference;
pub mod stress;
pub mod tester;
