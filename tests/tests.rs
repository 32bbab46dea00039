//! The one integration-test binary: a module per area.

mod common;

mod calib;
mod measure;
mod synth;

mod alarm;
mod modbus;

mod board;
mod cross;
