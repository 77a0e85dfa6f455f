//! A request line on the health socket of arbitrary bytes: never panics,
//! always answers one JSON object.
#![no_main]

use libfuzzer_sys::fuzz_target;
use seafuse_core::health::{HealthSnapshot, answer};

fuzz_target!(|data: &[u8]| {
    let reply = answer(data, &HealthSnapshot::default());
    assert!(reply.is_object());
    let _ = serde_json::to_vec(&reply).expect("an answer serialises");
});
