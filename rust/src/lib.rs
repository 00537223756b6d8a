//! twbrs Rust core: time integration of the reduced-order aeroelastic state space.
//!
//! The Python package sets up the physics and hands plain dense arrays to the core; the time loop runs here
//! without the GIL and never calls back into Python except to poll for Ctrl-C. Without the `python` feature
//! the crate is plain Rust (`cargo test`, `cargo bench`).

#![deny(unsafe_op_in_unsafe_fn)]
#![deny(clippy::undocumented_unsafe_blocks)]
#![warn(missing_docs)]

pub mod error;
pub mod integrate;
pub mod kernels;
pub mod lyapunov;
pub mod matrix;
pub mod nonlinear;
pub mod rational;
pub mod system;
pub mod tangent;
pub mod tiny;

#[cfg(feature = "python")]
mod python;
