//! Calibration reader, compact (postcard + CRC) form. The first byte picks the mode: even = the
//! bytes as they are (CRC usually wrong), odd = the rest with a correct CRC appended, so the
//! fuzzer reaches the postcard decoder and the checks behind the CRC.
#![no_main]

use icesight::calib::{decode_compact, encode_compact};
use libfuzzer_sys::fuzz_target;

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else { return };
    let bytes = if mode & 1 == 0 {
        rest.to_vec()
    } else {
        let mut b = rest.to_vec();
        b.extend_from_slice(&CRC.checksum(rest).to_le_bytes());
        b
    };
    let Ok(calib) = decode_compact(&bytes) else { return };
    let encoded = encode_compact(&calib).expect("a decoded calibration encodes");
    let again = decode_compact(&encoded).expect("our own encoding decodes");
    assert_eq!(encode_compact(&again).expect("encodes"), encoded, "compact round trip changed the calibration");
});
