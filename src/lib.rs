//! icesight: stereo measurement of ice on overhead power lines, served to SCADA over Modbus.
//!
//! The folders follow one measurement: `capture` → `stereo` → `pipeline` → `measure` → `alarm`
//! → `modbus`, driven by `device` (the loop) and fed on the host by `synth` (the scene generator).
#![warn(missing_docs)]
// No unwrap/expect/panic! outside the tests (STYLE.md 6): input, a file, a camera or a Modbus peer
// must get an error, not a panic. Test modules are not compiled into the library, so they keep
// theirs; the one deliberate panic (a worker lane's panic carried over) is allowed where it is.
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

pub mod alarm;
pub mod board;
pub mod calib;
pub mod capture;
pub mod cli;
pub mod device;
pub mod eval;
pub mod image;
pub mod measure;
pub mod modbus;
pub mod pipeline;
pub mod settings;
pub mod stereo;
pub mod synth;
