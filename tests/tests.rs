//! The one integration-test binary: a module per area.

mod common;
mod alarm;
mod board;
mod calib;
mod calibrate;
mod cli;
mod cross;
mod measure;
mod modbus;
mod readme;
mod synth;

mod capture;
mod device;
