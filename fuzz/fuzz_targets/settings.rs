//! Settings file decoder. The first byte picks the mode as in `calib_compact`: even = raw bytes,
//! odd = the rest with a correct CRC-32 appended (reaches the postcard decoder and the range
//! checks). A decoded value is valid and round-trips exactly.
#![no_main]

use icesight::settings::Settings;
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
    let Ok(s) = Settings::decode(&bytes) else { return };
    assert!(s.validate().is_ok(), "decode returned invalid settings {s:?}");
    let encoded = s.encode().expect("valid settings encode");
    assert_eq!(Settings::decode(&encoded).expect("own encoding decodes"), s);
});
