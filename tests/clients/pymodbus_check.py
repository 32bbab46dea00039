#!/usr/bin/env python3
"""Check the icesight Modbus TCP server with a real third-party client (pymodbus >= 3.10).

Usage: pymodbus_check.py HOST PORT
Reads every block, expects exception 02 past the map, 03 for a count of 126 and for an
invalid threshold, reads the device identification, and prints one JSON line with what it
read. Exit status 0 when every check passed, 1 otherwise, 77 when pymodbus is missing.
"""

import json
import struct
import sys

try:
    import pymodbus
    from pymodbus.client import ModbusTcpClient
    from pymodbus.pdu import register_message
except ImportError as e:  # the Rust test turns this into a SKIP
    print(f"SKIP: pymodbus not importable: {e}")
    sys.exit(77)

INPUT_LEN, HOLDING_LEN, COIL_LEN, DISCRETE_LEN = 52, 9, 3, 10

failures = []


def check(cond, what):
    if not cond:
        failures.append(what)


def exception_code(rr):
    return getattr(rr, "exception_code", None) if rr.isError() else None


def f32(hi, lo):
    return struct.unpack(">f", struct.pack(">HH", hi, lo))[0]


def main():
    host, port = sys.argv[1], int(sys.argv[2])
    client = ModbusTcpClient(host, port=port, timeout=3, retries=0)
    if not client.connect():
        print("cannot connect")
        return 1
    out = {"pymodbus": pymodbus.__version__}

    rr = client.read_input_registers(0, count=INPUT_LEN, device_id=1)
    check(not rr.isError(), f"read input: {rr}")
    regs = [] if rr.isError() else rr.registers
    check(len(regs) == INPUT_LEN, "input length")
    out["input"] = regs
    if len(regs) == INPUT_LEN:
        out["radial_thickness_mm_f32"] = f32(regs[24], regs[25])
        out["diameter_mm_f32"] = f32(regs[20], regs[21])

    rr = client.read_holding_registers(0, count=HOLDING_LEN, device_id=1)
    check(not rr.isError(), f"read holding: {rr}")
    out["holding"] = [] if rr.isError() else rr.registers

    rr = client.read_coils(0, count=COIL_LEN, device_id=1)
    check(not rr.isError(), f"read coils: {rr}")
    out["coils"] = [] if rr.isError() else [bool(b) for b in rr.bits[:COIL_LEN]]

    rr = client.read_discrete_inputs(0, count=DISCRETE_LEN, device_id=1)
    check(not rr.isError(), f"read discrete: {rr}")
    out["discrete"] = [] if rr.isError() else [bool(b) for b in rr.bits[:DISCRETE_LEN]]

    # Past the map: 02.
    rr = client.read_input_registers(INPUT_LEN, count=1, device_id=1)
    check(exception_code(rr) == 2, f"past input map: {rr}")
    rr = client.read_holding_registers(HOLDING_LEN - 1, count=2, device_id=1)
    check(exception_code(rr) == 2, f"past holding map: {rr}")
    out["past_map"] = exception_code(rr)

    # Count 126: pymodbus refuses to encode it, so lift its own limit for this one request.
    register_message.ReadInputRegistersRequest.MAX_COUNT = 126
    rr = client.read_input_registers(0, count=126, device_id=1)
    register_message.ReadInputRegistersRequest.MAX_COUNT = 125
    check(exception_code(rr) == 3, f"count 126: {rr}")
    out["count_126"] = exception_code(rr)

    # Invalid threshold (warning 20.0 mm above the alarm threshold): 03, once unlocked.
    rr = client.write_coil(2, True, device_id=1)
    check(not rr.isError(), f"unlock: {rr}")
    rr = client.write_register(0, 200, device_id=1)
    check(exception_code(rr) == 3, f"invalid threshold: {rr}")
    out["invalid_threshold"] = exception_code(rr)
    rr = client.write_registers(0, [50, 90], device_id=1)  # 5.0 mm / 9.0 mm: valid
    check(not rr.isError(), f"valid thresholds: {rr}")
    rr = client.read_holding_registers(0, count=2, device_id=1)
    check(not rr.isError() and rr.registers == [50, 90], f"thresholds read back: {rr}")

    rr = client.read_device_information(read_code=1, object_id=0, device_id=1)
    check(not rr.isError(), f"device id: {rr}")
    info = {} if rr.isError() else {k: v.decode() for k, v in rr.information.items()}
    out["device_id"] = info
    check(info.get(0) == "icesight", f"vendor: {info}")

    client.close()
    out["failures"] = failures
    print(json.dumps(out))
    return 0 if not failures else 1


if __name__ == "__main__":
    sys.exit(main())
