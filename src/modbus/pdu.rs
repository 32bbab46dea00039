//! PDU decoding and encoding for the hand-written Modbus TCP front end: every malformed PDU becomes an exception, never a closed connection.
//!
//! tokio-modbus keeps its codec private and drops the connection on a PDU it cannot decode (and
//! multiplies an unchecked u16 quantity for FC 16), so the TCP side decodes here into
//! tokio-modbus's own `Request` type and encodes its `Response`; the service is shared with RTU.

use std::borrow::Cow;

use tokio_modbus::prelude::{ExceptionCode, ReadCode, Request, Response};

use super::service::{MAX_READ_BITS, MAX_READ_REGISTERS, MAX_WRITE_BITS, MAX_WRITE_REGISTERS};

/// MEI type of Read Device Identification (FC 43 / 14).
const MEI_READ_DEVICE_ID: u8 = 0x0E;

/// Largest PDU (function code + data) in either direction (Modbus application protocol §4.1).
pub const MAX_PDU_LEN: usize = 253;

fn be(b: &[u8], i: usize) -> Result<u16, ExceptionCode> {
    match (b.get(i), b.get(i + 1)) {
        (Some(&h), Some(&l)) => Ok(u16::from_be_bytes([h, l])),
        _ => Err(ExceptionCode::IllegalDataValue),
    }
}

fn exact(pdu: &[u8], len: usize) -> Result<(), ExceptionCode> {
    if pdu.len() == len {
        Ok(())
    } else {
        Err(ExceptionCode::IllegalDataValue)
    }
}

/// Decode a request PDU (`pdu[0]` is the function code). Unknown functions give 01, malformed
/// data (wrong length, byte count not matching the quantity, bad coil value) gives 03.
pub fn decode_request(pdu: &[u8]) -> Result<Request<'static>, ExceptionCode> {
    let Some(&fc) = pdu.first() else {
        return Err(ExceptionCode::IllegalFunction);
    };
    let (a, q) = (be(pdu, 1), be(pdu, 3));
    match fc {
        0x01..=0x04 | 0x06 => {
            exact(pdu, 5)?;
            let (a, q) = (a?, q?);
            Ok(match fc {
                0x01 => Request::ReadCoils(a, q),
                0x02 => Request::ReadDiscreteInputs(a, q),
                0x03 => Request::ReadHoldingRegisters(a, q),
                0x04 => Request::ReadInputRegisters(a, q),
                _ => Request::WriteSingleRegister(a, q),
            })
        }
        0x05 => {
            exact(pdu, 5)?;
            match q? {
                0xFF00 => Ok(Request::WriteSingleCoil(a?, true)),
                0x0000 => Ok(Request::WriteSingleCoil(a?, false)),
                _ => Err(ExceptionCode::IllegalDataValue),
            }
        }
        0x0F => {
            let (a, q) = (a?, q?);
            let n = *pdu.get(5).ok_or(ExceptionCode::IllegalDataValue)?;
            if q == 0 || q > MAX_WRITE_BITS || usize::from(n) != usize::from(q).div_ceil(8) {
                return Err(ExceptionCode::IllegalDataValue);
            }
            exact(pdu, 6 + usize::from(n))?;
            let bits = (0..usize::from(q)).map(|i| pdu[6 + i / 8] & (1 << (i % 8)) != 0).collect();
            Ok(Request::WriteMultipleCoils(a, Cow::Owned(bits)))
        }
        0x10 => {
            let (a, q) = (a?, q?);
            let n = *pdu.get(5).ok_or(ExceptionCode::IllegalDataValue)?;
            if q == 0 || q > MAX_WRITE_REGISTERS || usize::from(n) != 2 * usize::from(q) {
                return Err(ExceptionCode::IllegalDataValue);
            }
            exact(pdu, 6 + usize::from(n))?;
            let words = (0..usize::from(q)).map(|i| u16::from_be_bytes([pdu[6 + 2 * i], pdu[7 + 2 * i]])).collect();
            Ok(Request::WriteMultipleRegisters(a, Cow::Owned(words)))
        }
        0x2B => {
            if pdu.get(1) != Some(&MEI_READ_DEVICE_ID) {
                return Err(ExceptionCode::IllegalFunction);
            }
            exact(pdu, 4)?;
            let code = ReadCode::try_from_value(pdu[2]).ok_or(ExceptionCode::IllegalDataValue)?;
            Ok(Request::ReadDeviceIdentification(code, pdu[3]))
        }
        _ => Err(ExceptionCode::IllegalFunction),
    }
}

fn pack_bits(out: &mut Vec<u8>, bits: &[bool]) {
    let n = bits.len().div_ceil(8);
    out.push(n as u8);
    for chunk in bits.chunks(8) {
        out.push(chunk.iter().enumerate().fold(0u8, |acc, (i, &b)| acc | (u8::from(b) << i)));
    }
}

/// Append the response PDU for `fc` (the request's function code) to `out`. A response that
/// would not fit a PDU becomes exception 04 (cannot happen with the quantity checks).
pub fn encode_response(fc: u8, res: &Result<Response, ExceptionCode>, out: &mut Vec<u8>) {
    let start = out.len();
    match res {
        Ok(r) => encode_ok(r, out),
        Err(e) => {
            out.push(fc | 0x80);
            out.push(u8::from(*e));
        }
    }
    if out.len() - start > MAX_PDU_LEN {
        out.truncate(start);
        out.push(fc | 0x80);
        out.push(u8::from(ExceptionCode::ServerDeviceFailure));
    }
}

fn encode_ok(r: &Response, out: &mut Vec<u8>) {
    match r {
        Response::ReadCoils(bits) | Response::ReadDiscreteInputs(bits) => {
            out.push(if matches!(r, Response::ReadCoils(_)) { 0x01 } else { 0x02 });
            pack_bits(out, &bits[..bits.len().min(usize::from(MAX_READ_BITS))]);
        }
        Response::ReadHoldingRegisters(w) | Response::ReadInputRegisters(w) => {
            out.push(if matches!(r, Response::ReadHoldingRegisters(_)) { 0x03 } else { 0x04 });
            let w = &w[..w.len().min(usize::from(MAX_READ_REGISTERS))];
            out.push((2 * w.len()) as u8);
            w.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes()));
        }
        Response::WriteSingleCoil(a, v) => {
            out.push(0x05);
            out.extend_from_slice(&a.to_be_bytes());
            out.extend_from_slice(if *v { &[0xFF, 0x00] } else { &[0x00, 0x00] });
        }
        Response::WriteSingleRegister(a, v)
        | Response::WriteMultipleCoils(a, v)
        | Response::WriteMultipleRegisters(a, v) => {
            out.push(match r {
                Response::WriteSingleRegister(..) => 0x06,
                Response::WriteMultipleCoils(..) => 0x0F,
                _ => 0x10,
            });
            out.extend_from_slice(&a.to_be_bytes());
            out.extend_from_slice(&v.to_be_bytes());
        }
        Response::ReadDeviceIdentification(d) => {
            out.extend_from_slice(&[0x2B, MEI_READ_DEVICE_ID, d.read_code.value(), d.conformity_level.value()]);
            out.push(if d.more_follows { 0xFF } else { 0x00 });
            out.push(d.next_object_id);
            out.push(d.device_id_objects.len() as u8);
            for o in &d.device_id_objects {
                out.push(o.id);
                out.push(o.value.len().min(255) as u8);
                out.extend_from_slice(&o.value[..o.value.len().min(255)]);
            }
        }
        other => {
            // Never produced by the service; answer "device failure" rather than panic.
            out.push(other.function_code().value() | 0x80);
            out.push(u8::from(ExceptionCode::ServerDeviceFailure));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_and_rejects() {
        assert_eq!(decode_request(&[4, 0, 1, 0, 2]), Ok(Request::ReadInputRegisters(1, 2)));
        assert_eq!(decode_request(&[4, 0, 1, 0]), Err(ExceptionCode::IllegalDataValue));
        assert_eq!(decode_request(&[0x41]), Err(ExceptionCode::IllegalFunction));
        assert_eq!(decode_request(&[]), Err(ExceptionCode::IllegalFunction));
        assert_eq!(decode_request(&[5, 0, 0, 0x12, 0x34]), Err(ExceptionCode::IllegalDataValue));
        // FC 16 with quantity 0x8000 and byte count 0: the multiplication tokio-modbus overflows.
        assert_eq!(decode_request(&[0x10, 0, 0, 0x80, 0, 0]), Err(ExceptionCode::IllegalDataValue));
        assert_eq!(
            decode_request(&[0x10, 0, 1, 0, 1, 2, 0, 7]),
            Ok(Request::WriteMultipleRegisters(1, Cow::Owned(vec![7])))
        );
        assert_eq!(
            decode_request(&[0x0F, 0, 0, 0, 3, 1, 0b101]),
            Ok(Request::WriteMultipleCoils(0, Cow::Owned(vec![true, false, true])))
        );
        assert_eq!(decode_request(&[0x2B, 0x0D, 1, 0]), Err(ExceptionCode::IllegalFunction));
    }

    #[test]
    fn encodes() {
        let mut out = Vec::new();
        encode_response(4, &Ok(Response::ReadInputRegisters(vec![0x1234, 5])), &mut out);
        assert_eq!(out, [4, 4, 0x12, 0x34, 0, 5]);
        out.clear();
        encode_response(1, &Ok(Response::ReadCoils(vec![true, false, true])), &mut out);
        assert_eq!(out, [1, 1, 0b101]);
        out.clear();
        encode_response(3, &Err(ExceptionCode::IllegalDataAddress), &mut out);
        assert_eq!(out, [0x83, 2]);
    }
}
