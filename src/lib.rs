//! icesight: stereo measurement of ice on overhead power lines, served to SCADA over Modbus.
//!
//! The folders follow one measurement: `capture` → `stereo` → `pipeline` → `measure` → `alarm`
//! → `modbus`, driven by `device` (the loop) and fed on the host by `synth` (the scene generator).
#![warn(missing_docs)]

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
