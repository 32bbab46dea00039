#!/usr/bin/env python3
"""Watch an icesight event replay over Modbus TCP with a real third-party client (pymodbus >= 3.10),
as SCADA would: poll the input registers until the server goes away, and print one JSON line per
new measurement seen: {"count", "alarm_level", "ice_level", "fault_code", "loop_stale", "filtered_mm",
"answer_use"} (loop_stale: bit 9 of the status register, equal to discrete input 9, read in the same request).

Usage: event_watch.py HOST PORT [SECONDS]
Exit status 0 after the server went away, 1 when nothing could be read, 77 when pymodbus is missing.
"""

import json
import struct
import sys
import time

try:
    from pymodbus.client import ModbusTcpClient
except ImportError as e:  # the Rust test turns this into a SKIP
    print(f"SKIP: pymodbus not importable: {e}")
    sys.exit(77)

INPUT_LEN = 52  # src/modbus/points.rs


def main():
    host, port = sys.argv[1], int(sys.argv[2])
    deadline = time.monotonic() + (float(sys.argv[3]) if len(sys.argv) > 3 else 120.0)
    client = ModbusTcpClient(host, port=port, timeout=2, retries=0)
    seen, last = 0, None
    while time.monotonic() < deadline:
        if not client.connected and not client.connect():
            if seen:
                break  # the replay ended and the server stopped
            time.sleep(0.02)
            continue
        try:
            rr = client.read_input_registers(0, count=INPUT_LEN, device_id=1)
        except Exception:  # connection closed by the server at shutdown
            break
        if rr.isError():
            break
        r = rr.registers
        count = (r[16] << 16) | r[17]
        if count != last and count > 0:
            filtered = struct.unpack(">f", struct.pack(">HH", r[50], r[51]))[0]
            print(json.dumps({"count": count, "alarm_level": r[1], "ice_level": r[2], "fault_code": r[3],
                              "loop_stale": bool(r[0] >> 9 & 1), "filtered_mm": None if filtered != filtered else round(filtered, 3), "answer_use": r[49]}), flush=True)
            last = count
            seen += 1
        time.sleep(0.01)
    client.close()
    return 0 if seen else 1


if __name__ == "__main__":
    sys.exit(main())
