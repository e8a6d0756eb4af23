//! Helpers shared by the parity tests that replay Python reference traces.
// Each test crate uses a part of these.
#![allow(dead_code)]

use qsd::env::Step;
use serde_json::Value;

/// Reads a JSON reference file under `tests/data/`.
pub fn reference(file: &str) -> Value {
    let path = format!("{}/tests/data/{file}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(&path).expect(&path)).expect("reference JSON")
}

/// A JSON array of numbers.
pub fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

/// The step's `terminated` / `truncated` flags equal the reference step's.
pub fn assert_flags(step: &Step, want: &Value, what: &str) {
    assert_eq!(
        step.terminated,
        want["terminated"].as_bool().expect("terminated"),
        "{what}: terminated"
    );
    assert_eq!(
        step.truncated,
        want["truncated"].as_bool().expect("truncated"),
        "{what}: truncated"
    );
}
