//! The one integration-test binary: a module per area.

mod common;
mod alarm;
mod bench;
mod board;
mod calib;
mod calibrate;
mod capture;
mod cli;
mod cross;
mod device;
mod eval;
mod event;
mod fuzz_regressions;
mod image;
mod measure;
mod modbus;
mod pipeline;
mod powerlines;
mod props;
mod random;
mod random_match;
mod soak_faults;
mod stereo;
mod surface;
mod readme;
mod synth;
