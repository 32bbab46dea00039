//! Non-interlaced PNG decoding into buffers kept across files ([`Scratch`]): the chunk walk, zlib
//! through `miniz_oxide`'s low-level inflater (reset per file, never reallocated, into a fixed
//! 64 KiB window), unfiltering one row at a time, and each row converted straight into the output.
//! Why not the png crate here: its decoder cannot be kept across files (`StreamingDecoder::reset`
//! allocates a new inflater, and forgets to allow a new IDAT sequence), so it made 16–17 heap
//! allocations per file; this path makes none once the buffers have the file's row size.
#![forbid(unsafe_code)]

use super::{convert, Samples};
use crate::{check_size, ImageError, Mode, Raster};
use miniz_oxide::inflate::core::inflate_flags::{TINFL_FLAG_HAS_MORE_INPUT, TINFL_FLAG_PARSE_ZLIB_HEADER};
use miniz_oxide::inflate::core::{decompress, DecompressorOxide};
use miniz_oxide::inflate::TINFLStatus;
use png::ColorType;

/// The inflater's output window (bytes): a power of two (the wrapping mode needs one) holding at
/// least deflate's 32 KiB look-back.
const WINDOW_BYTES: usize = 1 << 16;

/// Most bytes the chunk walk accepts in one chunk (PNG's own limit, 2^31 − 1).
const MAX_CHUNK_BYTES: u32 = 0x7fff_ffff;

fn corrupt(message: String) -> ImageError {
    ImageError::Corrupt { format: "PNG", message }
}

/// What PNG decoding keeps between files (about 90 kB plus four rows' worth).
pub(crate) struct Scratch {
    inflate: Inflate,
    /// A row as 8-bit samples, for files whose samples are not (palette, 1/2/4 or 16 bits).
    expanded: Vec<u8>,
}

impl Default for Scratch {
    fn default() -> Self {
        let inflate = Inflate { inflater: Box::default(), window: vec![0; WINDOW_BYTES], at: 0, row: Vec::new(), prev: Vec::new(), filled: 0, rows: 0, height: 0, bpp: 1, ended: false };
        Scratch { inflate, expanded: Vec::new() }
    }
}

/// The IHDR fields.
#[derive(Debug, Clone, Copy)]
pub(super) struct Header {
    pub width: u32,
    pub height: u32,
    pub depth: u8,
    pub colour: ColorType,
    pub interlaced: bool,
}

impl Header {
    fn bits_per_pixel(&self) -> usize {
        usize::from(self.depth) * self.colour.samples()
    }
    /// Bytes of one row's samples (without the filter byte); width ≤ 2^15 and ≤ 64 bits a pixel.
    fn row_bytes(&self) -> usize {
        (self.width as usize * self.bits_per_pixel()).div_ceil(8)
    }
}

/// One chunk of the file.
struct Chunk<'a> {
    kind: [u8; 4],
    data: &'a [u8],
    crc_ok: bool,
}

/// The chunk at `*at`, moving `*at` past it.
fn next_chunk<'a>(bytes: &'a [u8], at: &mut usize) -> Result<Chunk<'a>, ImageError> {
    let short = || corrupt("the file ends inside a chunk (no IEND)".into());
    let head = bytes.get(*at..*at + 8).ok_or_else(short)?;
    let len = u32::from_be_bytes([head[0], head[1], head[2], head[3]]);
    let kind = [head[4], head[5], head[6], head[7]];
    if len > MAX_CHUNK_BYTES || !kind.iter().all(u8::is_ascii_alphabetic) {
        return Err(corrupt(format!("invalid chunk (type {kind:?}, {len} bytes)")));
    }
    let start = *at + 8;
    let end = start.checked_add(len as usize).ok_or_else(short)?;
    let data = bytes.get(start..end).ok_or_else(short)?;
    let crc = bytes.get(end..end + 4).ok_or_else(short)?;
    let mut h = crc32fast::Hasher::new();
    h.update(&kind);
    h.update(data);
    *at = end + 4;
    Ok(Chunk { kind, data, crc_ok: h.finalize().to_be_bytes() == crc })
}

/// The header (IHDR, which must come first), checked against PNG's valid combinations and the
/// decoder's size limits before anything is allocated.
pub(super) fn header(bytes: &[u8]) -> Result<Header, ImageError> {
    let mut at = 8;
    let c = next_chunk(bytes, &mut at)?;
    if &c.kind != b"IHDR" || c.data.len() != 13 || !c.crc_ok {
        return Err(corrupt("the first chunk is not a 13-byte IHDR with its CRC".into()));
    }
    let d = c.data;
    let (width, height) = (u32::from_be_bytes([d[0], d[1], d[2], d[3]]), u32::from_be_bytes([d[4], d[5], d[6], d[7]]));
    let (depth, colour_type, compression, filter, interlace) = (d[8], d[9], d[10], d[11], d[12]);
    let colour = match (colour_type, depth) {
        (0, 1 | 2 | 4 | 8 | 16) => ColorType::Grayscale,
        (2, 8 | 16) => ColorType::Rgb,
        (3, 1 | 2 | 4 | 8) => ColorType::Indexed,
        (4, 8 | 16) => ColorType::GrayscaleAlpha,
        (6, 8 | 16) => ColorType::Rgba,
        _ => return Err(corrupt(format!("invalid colour type {colour_type} with bit depth {depth}"))),
    };
    if compression != 0 || filter != 0 || interlace > 1 {
        return Err(corrupt(format!("invalid IHDR methods: compression {compression}, filter {filter}, interlace {interlace}")));
    }
    check_size(u64::from(width), u64::from(height))?;
    Ok(Header { width, height, depth, colour, interlaced: interlace == 1 })
}

/// Decodes the non-interlaced file `bytes` (whose `head`er was read) into `out`, as `mode` asks.
/// The chunks before the image data are walked first, so that a bad palette is refused before
/// the output is made.
pub(super) fn decode(s: &mut Scratch, bytes: &[u8], head: &Header, mode: Mode, out: &mut impl Raster) -> Result<(), ImageError> {
    let mut at = 33;
    let (mut palette, mut trns_entries): (Option<&[u8]>, usize) = (None, 0);
    let first_idat = loop {
        let here = at;
        let c = next_chunk(bytes, &mut at)?;
        check_crc(&c)?;
        match &c.kind {
            b"IDAT" => break here,
            b"IEND" => return Err(corrupt("no image data (IDAT)".into())),
            b"IHDR" => return Err(corrupt("a second IHDR".into())),
            b"PLTE" if palette.is_some() => return Err(corrupt("a second PLTE".into())),
            b"PLTE" => palette = Some(c.data),
            b"tRNS" if c.crc_ok => trns_entries = c.data.len(),
            _ => unknown(&c)?,
        }
    };
    check_palette(head, palette, trns_entries)?;
    let pixels = out.pixels_for(head.width, head.height, mode.channels())?;
    let row_len = head.width as usize * mode.channels();
    let (expanded, plte) = (&mut s.expanded, palette.unwrap_or(&[]));
    let mut to_output = |y: usize, raw: &[u8]| {
        if let Some(dst) = pixels.get_mut(y * row_len..(y + 1) * row_len) {
            emit(head, plte, mode, raw, expanded, dst);
        }
    };
    s.inflate.start(head);
    at = first_idat;
    let mut inside = true;
    loop {
        let c = next_chunk(bytes, &mut at)?;
        check_crc(&c)?;
        if inside && &c.kind != b"IDAT" {
            s.inflate.finish()?;
            inside = false;
        }
        match &c.kind {
            b"IDAT" if inside => s.inflate.feed(c.data, &mut to_output)?,
            b"IDAT" => return Err(corrupt("IDAT chunks are not consecutive".into())),
            b"IEND" => return Ok(()),
            b"IHDR" | b"PLTE" => return Err(corrupt(format!("{} after the image data", String::from_utf8_lossy(&c.kind)))),
            _ => unknown(&c)?,
        }
    }
}

/// Critical chunks (upper-case first letter) must be intact, as libpng requires; damaged
/// ancillary ones are skipped, as libpng and the png crate skip them.
fn check_crc(c: &Chunk) -> Result<(), ImageError> {
    if c.kind[0].is_ascii_uppercase() && !c.crc_ok {
        return Err(corrupt(format!("CRC error in {}", String::from_utf8_lossy(&c.kind))));
    }
    Ok(())
}

/// A chunk this decoder does not read: an error if critical, skipped if ancillary.
fn unknown(c: &Chunk) -> Result<(), ImageError> {
    if c.kind[0].is_ascii_uppercase() {
        return Err(corrupt(format!("unknown critical chunk {}", String::from_utf8_lossy(&c.kind))));
    }
    Ok(())
}

/// Refuses an indexed image without a PLTE, or whose PLTE is not 1 to 256 whole RGB entries, or
/// whose tRNS has more entries than the palette, as libpng does ("invalid" PLTE / tRNS; the png
/// crate 0.18.1 panicked on the last two: `tests/fuzz_regressions.rs`). Other images' PLTE (a
/// suggested palette) is ignored, as libpng ignores it when expanding.
pub(super) fn check_palette(head: &Header, palette: Option<&[u8]>, trns_entries: usize) -> Result<(), ImageError> {
    if head.colour != ColorType::Indexed {
        return Ok(());
    }
    let plte = palette.ok_or_else(|| corrupt("an indexed image without PLTE".into()))?.len();
    if plte % 3 != 0 || plte == 0 || plte > 3 * 256 {
        return Err(corrupt(format!("invalid PLTE: {plte} bytes is not 1 to 256 whole RGB entries")));
    }
    if trns_entries > plte / 3 {
        return Err(corrupt(format!("invalid tRNS: {trns_entries} entries for a palette of {}", plte / 3)));
    }
    Ok(())
}

/// One unfiltered row `raw` into `dst` as `mode` asks: 8-bit samples converted directly, others
/// through `expanded` first as libpng's expansions make them (palette entries, an index beyond
/// the palette black; 1/2/4-bit grey scaled to 0–255; 16 bits cut to their high byte, except
/// 16-bit colour read as grey, which is weighed on the 16-bit samples).
fn emit(head: &Header, palette: &[u8], mode: Mode, raw: &[u8], expanded: &mut Vec<u8>, dst: &mut [u8]) {
    let width = head.width as usize;
    expanded.clear();
    let samples = match (head.depth, head.colour) {
        (8, ColorType::Indexed) | (1 | 2 | 4, _) => {
            let d = head.depth;
            let mask = ((1u16 << d) - 1) as u8;
            let values = raw.iter().flat_map(|&b| (1..=8 / d).map(move |k| (b >> (8 - d * k)) & mask)).take(width);
            if head.colour == ColorType::Indexed {
                for i in values {
                    let i = usize::from(i) * 3;
                    expanded.extend_from_slice(palette.get(i..i + 3).unwrap_or(&[0, 0, 0]));
                }
                Samples::Narrow(ColorType::Rgb)
            } else {
                let scale = 255 / mask;
                expanded.extend(values.map(|v| v * scale));
                Samples::Narrow(ColorType::Grayscale)
            }
        }
        (16, c @ (ColorType::Rgb | ColorType::Rgba)) if mode == Mode::Grey => return convert(raw, Samples::WideColour(c), mode, dst),
        (16, c) => {
            expanded.extend(raw.iter().step_by(2));
            Samples::Narrow(c)
        }
        (_, c) => return convert(raw, Samples::Narrow(c), mode, dst),
    };
    convert(expanded, samples, mode, dst);
}

/// The zlib stream of the IDAT chunks, inflated into the window and cut into unfiltered rows.
struct Inflate {
    inflater: Box<DecompressorOxide>,
    window: Vec<u8>,
    /// Where the inflater writes next in `window`.
    at: usize,
    /// The row being filled: its filter byte, then its filtered samples.
    row: Vec<u8>,
    /// The previous row, unfiltered (same layout; zero before the first).
    prev: Vec<u8>,
    /// Bytes of `row` filled.
    filled: usize,
    /// Rows complete, and of the image.
    rows: usize,
    height: usize,
    /// Bytes a complete pixel (at least 1): the distance the filters look back.
    bpp: usize,
    /// The zlib stream has ended (with its checksum checked).
    ended: bool,
}

impl Inflate {
    fn start(&mut self, head: &Header) {
        self.inflater.init();
        self.at = 0;
        let len = head.row_bytes() + 1;
        self.row.clear();
        self.row.resize(len, 0);
        self.prev.clear();
        self.prev.resize(len, 0);
        (self.filled, self.rows, self.height) = (0, 0, head.height as usize);
        self.bpp = head.bits_per_pixel().div_ceil(8);
        self.ended = false;
    }

    /// Inflates `input` (one IDAT chunk; more may follow), handing each complete row to `emit`
    /// with its index. Data after the end of the zlib stream is ignored (libpng only warns).
    fn feed(&mut self, mut input: &[u8], emit: &mut dyn FnMut(usize, &[u8])) -> Result<(), ImageError> {
        while !self.ended {
            let (status, used) = self.step(input, TINFL_FLAG_HAS_MORE_INPUT, emit)?;
            input = &input[used..];
            if status == TINFLStatus::NeedsMoreInput {
                break; // this chunk is used up
            }
        }
        Ok(())
    }

    /// After the last IDAT: drains the inflater and requires every row. A stream that stops
    /// early is fine once every row is in (libpng's "not enough image data" is about rows).
    fn finish(&mut self) -> Result<(), ImageError> {
        while !self.ended && self.rows < self.height {
            if self.step(&[], 0, &mut |_, _| {})?.0 != TINFLStatus::HasMoreOutput {
                break;
            }
        }
        if self.rows < self.height {
            return Err(corrupt(format!("fewer rows than the header says ({} of {})", self.rows, self.height)));
        }
        Ok(())
    }

    /// One call of the inflater: its status and the input bytes it used.
    fn step(&mut self, input: &[u8], more: u32, emit: &mut dyn FnMut(usize, &[u8])) -> Result<(TINFLStatus, usize), ImageError> {
        let (status, used, n) = decompress(&mut self.inflater, input, &mut self.window, self.at, TINFL_FLAG_PARSE_ZLIB_HEADER | more);
        self.take(n, emit)?;
        self.at = (self.at + n) & (WINDOW_BYTES - 1);
        match status {
            TINFLStatus::Done => self.ended = true,
            TINFLStatus::HasMoreOutput | TINFLStatus::NeedsMoreInput | TINFLStatus::FailedCannotMakeProgress => {}
            TINFLStatus::Adler32Mismatch => return Err(corrupt("zlib checksum mismatch in the image data".into())),
            other => return Err(corrupt(format!("damaged image data (zlib: {other:?})"))),
        }
        Ok((status, used))
    }

    /// Cuts the `n` bytes just inflated at `self.at` into rows, unfilters and hands on each.
    fn take(&mut self, n: usize, emit: &mut dyn FnMut(usize, &[u8])) -> Result<(), ImageError> {
        let Inflate { window, at, row, prev, filled, rows, height, bpp, .. } = self;
        let mut new = &window[*at..*at + n];
        while !new.is_empty() && *rows < *height {
            let k = (row.len() - *filled).min(new.len());
            row[*filled..*filled + k].copy_from_slice(&new[..k]);
            (*filled, new) = (*filled + k, &new[k..]);
            if *filled == row.len() {
                unfilter(row[0], *bpp, &prev[1..], &mut row[1..])?;
                emit(*rows, &row[1..]);
                std::mem::swap(row, prev);
                (*filled, *rows) = (0, *rows + 1);
            }
        }
        Ok(())
    }
}

/// Undoes the row filter `kind` (PNG spec §9) of `cur` given the unfiltered previous row.
fn unfilter(kind: u8, bpp: usize, prev: &[u8], cur: &mut [u8]) -> Result<(), ImageError> {
    // The pixel-wise filters over whole pixels of a fixed size, so the inner loop unrolls.
    fn by_pixel<const N: usize>(kind: u8, prev: &[u8], cur: &mut [u8]) {
        let (mut a, mut c) = ([0u8; N], [0u8; N]);
        for (px, up) in cur.chunks_exact_mut(N).zip(prev.chunks_exact(N)) {
            for k in 0..N {
                let b = up[k];
                px[k] = px[k].wrapping_add(match kind {
                    1 => a[k],
                    3 => ((u16::from(a[k]) + u16::from(b)) >> 1) as u8,
                    _ => paeth(a[k], b, c[k]),
                });
                (a[k], c[k]) = (px[k], b);
            }
        }
    }
    match (kind, bpp) {
        (0, _) => {}
        (2, _) => cur.iter_mut().zip(prev).for_each(|(c, p)| *c = c.wrapping_add(*p)),
        (1 | 3 | 4, 1) => by_pixel::<1>(kind, prev, cur),
        (1 | 3 | 4, 2) => by_pixel::<2>(kind, prev, cur),
        (1 | 3 | 4, 3) => by_pixel::<3>(kind, prev, cur),
        (1 | 3 | 4, 4) => by_pixel::<4>(kind, prev, cur),
        (1 | 3 | 4, 6) => by_pixel::<6>(kind, prev, cur),
        (1 | 3 | 4, _) => by_pixel::<8>(kind, prev, cur),
        (k, _) => return Err(corrupt(format!("unknown filter type {k}"))),
    }
    Ok(())
}

/// The Paeth predictor of the left `a`, upper `b` and upper-left `c` bytes (PNG spec §9.4).
fn paeth(a: u8, b: u8, c: u8) -> u8 {
    let (ia, ib, ic) = (i16::from(a), i16::from(b), i16::from(c));
    let (pa, pb, pc) = ((ib - ic).abs(), (ia - ic).abs(), (ia + ib - 2 * ic).abs());
    if pa <= pb && pa <= pc {
        a
    } else if pb <= pc {
        b
    } else {
        c
    }
}
