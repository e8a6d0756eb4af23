//! Diversity measures over a population's BD vectors (paper section 2 and
//! appendix C.2), configured by the `diversity:` YAML section, with closed-form
//! gradients for the trainer's eq. 2.
//!
//! ```
//! use qsd::diversity::{parse_str, Matrix};
//! let cfg = parse_str("measure: dpp\nkernel: { kind: laplacian, norm: l1, bandwidth: 2 }\n", "div.yaml").unwrap();
//! let names = vec!["game_time".to_string(), "fire_rate".to_string()];
//! let measure = cfg.build(&names).unwrap();
//! let b = Matrix::from_rows(&[vec![0.1, 0.2], vec![0.5, 0.9], vec![0.3, 0.3]]).unwrap();
//! let (div, grad) = measure.value_and_grad(&b); // grad is 3 x 2: ∂Div/∂B
//! assert!(div > 0.0 && grad.rows() == 3);
//! ```
//!
//! Everything is f64 and needs no autodiff: the measures are small (N ≤ ~16
//! policies) and their gradients have short closed forms.

mod config;
pub mod kernel;
mod linalg;
mod matrix;
mod measure;

/// The diversity config's errors are the shared YAML errors ([`crate::yaml`]).
pub use crate::yaml::{ConfigError, Location, Problem};
pub use config::{
    load_file, parse_str, BuildError, DiversityConfig, KernelConfig, KernelKind, LoadedConfig,
    MeasureName, Positive, Weight,
};
pub use linalg::{det, det_and_cofactors};
pub use matrix::{Matrix, ShapeError};
pub use measure::{Kernel, Measure, MeasureKind, Norm};
