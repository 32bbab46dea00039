//! Board file parser: any text is a typed error or a validated board, never a panic. `inherit`
//! resolves to nothing (the parser's reader only knows this one text).
#![no_main]

use std::path::Path;

use icesight::board::Board;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(board) = Board::parse(text, Path::new("/nonexistent/fuzz/board.toml")) {
        assert!(board.validate().is_ok());
        let _ = board.image_buffer_bytes();
        let _ = board.opencv_threads();
    }
});
