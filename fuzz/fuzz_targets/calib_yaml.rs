//! Calibration reader, FileStorage YAML form: any text is an error or a valid calibration, never
//! a panic; what we read, we write back and read again unchanged.
#![no_main]

use icesight::calib::{parse_filestorage, to_filestorage, StereoCalib};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(nodes) = parse_filestorage(text) else { return };
    let Ok(calib) = StereoCalib::from_nodes(&nodes) else { return };
    let written = to_filestorage(&calib);
    let again = parse_filestorage(&written).expect("our own FileStorage text parses");
    let again = StereoCalib::from_nodes(&again).expect("our own FileStorage text validates");
    assert_eq!(to_filestorage(&again), written, "FileStorage round trip changed the calibration");
});
