//! The one integration-test binary: a module per area.

mod common;

mod calib;
mod synth;

mod alarm;
mod modbus;
