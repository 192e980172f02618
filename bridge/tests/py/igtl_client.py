"""An independent OpenIGTLink client for bridge/tests/igtl.rs: pyigtl (PyPI) parses every
message; its own CRC-64 (crcmod, ECMA-182) checks every body.

    igtl_client.py check PORT HTTP_URL RATE_HZ SECONDS OUT.json
    igtl_client.py cost PORT HTTP_URL PID CLIENTS SECONDS

`check`: reads everything for SECONDS with one client while another client never reads;
checks names, CRCs, rotations and the rate of every TRANSFORM stream, TDATA on request
(STT_TDATA / RTS_TDATA / STP_TDATA), STATUS; that pyigtl's own OpenIGTLinkClient gets the
transforms; and that the stuck client was dropped. Writes the TRANSFORMs to OUT.json for
the Rust side to compare with /ws/poses. Exits non-zero with a message on any failure.

`cost`: the bridge's CPU time (from /proc/PID/stat) over SECONDS with no client, then with
CLIENTS reading clients; prints one JSON line.
"""

import json
import os
import socket
import struct
import sys
import threading
import time
import urllib.request

import numpy as np
import pyigtl
from pyigtl.messages import CRC64, MessageBase

INSTRUMENTS = ["Left", "Right"]
NAMES = [f"{i}{part}ToPivot" for i in INSTRUMENTS for part in ["Tip", "Shaft"]]


def fail(message):
    print(f"FAIL: {message}", file=sys.stderr)
    sys.exit(1)


class Query(MessageBase):
    """A query (STT_TDATA, STP_TDATA, GET_STATUS) packed by pyigtl's own packer."""

    def __init__(self, message_type, content=b"", device_name=""):
        MessageBase.__init__(self, device_name=device_name)
        self._message_type = message_type
        self._content = content
        self._valid_message = True

    def _pack_content(self):
        return self._content


def read_exact(sock, n):
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionError("the server closed the connection")
        data += chunk
    return data


def read_message(sock):
    """(header fields, body, crc ok, arrival time)."""
    header = read_exact(sock, MessageBase.IGTL_HEADER_SIZE)
    fields = MessageBase.parse_header(header)
    crc = struct.unpack("> Q", header[50:58])[0]
    body = read_exact(sock, fields["body_size"])
    return fields, body, CRC64(body) == crc, time.time()


def content_of(fields, body):
    """The content between pyigtl's view of the extended header and the metadata."""
    if fields["header_version"] < 2:
        return body
    ext, meta_header, meta = struct.unpack("> H H I", body[:8])
    return body[ext: len(body) - meta_header - meta]


def check_rotation(m, what):
    r = np.asarray(m, dtype=np.float64)[:3, :3]
    ortho = np.abs(r.T @ r - np.eye(3)).max()
    det = np.linalg.det(r)
    if ortho > 1e-5 or abs(det - 1.0) > 1e-5:
        fail(f"{what}: not a proper rotation (|RᵀR − I| = {ortho}, det = {det})")


def parse_tdata(content):
    elements = []
    for i in range(0, len(content), 70):
        name = content[i: i + 20].rstrip(b"\0").decode()
        kind = content[i + 20]
        floats = struct.unpack("> 12f", content[i + 22: i + 70])
        elements.append((name, kind, floats))
    return elements


def http_json(url):
    with urllib.request.urlopen(url, timeout=5) as r:
        return json.load(r)


def check(port, http_url, rate_hz, seconds, out_path):
    # A client that connects and never reads: it must be dropped, and must not slow us.
    stuck = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    stuck.connect(("127.0.0.1", port))

    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    transforms = []  # (name, timestamp, matrix, arrival)
    statuses = []
    tdata = []  # (arrival, elements)
    rts = []
    bad_crc = []
    others = []
    started = None
    phase = "transforms"
    deadline = time.time() + 60
    while True:
        fields, body, crc_ok, arrival = read_message(sock)
        kind = fields["message_type"]
        if not crc_ok:
            bad_crc.append(kind)
        if kind == "TRANSFORM":
            msg = pyigtl.messages.TransformMessage()
            msg.unpack(fields, body)
            transforms.append((msg.device_name, msg.timestamp, msg.matrix.tolist(), arrival))
            if started is None:
                started = arrival
        elif kind == "STATUS":
            content = content_of(fields, body)
            code = struct.unpack("> H", content[:2])[0]
            text = content[30:].split(b"\0")[0].decode()
            statuses.append((fields["device_name"], code, text))
        elif kind == "TDATA":
            tdata.append((arrival, parse_tdata(content_of(fields, body))))
        elif kind == "RTS_TDATA":
            rts.append(content_of(fields, body))
        else:
            others.append(kind)
        now = time.time()
        if started is None:
            if now > deadline:
                fail("no TRANSFORM within 60 s of connecting")
            continue
        elapsed = now - started
        # Then TDATA every 100 ms for 2 s, then stopped for the rest.
        if phase == "transforms" and elapsed > seconds - 4:
            sock.sendall(Query("STT_TDATA", struct.pack("> i 32s", 100, b"Pivot")).pack())
            sock.sendall(Query("GET_STATUS").pack())
            phase = "tdata"
            tdata_started = now
        elif phase == "tdata" and now - tdata_started > 2:
            sock.sendall(Query("STP_TDATA").pack())
            phase = "stopped"
            stopped_at = now
        if elapsed > seconds:
            break
    sock.close()

    if bad_crc:
        fail(f"CRC-64 mismatch on {len(bad_crc)} messages: {bad_crc[:5]}")
    if others:
        fail(f"unexpected message types: {sorted(set(others))}")
    names = sorted({t[0] for t in transforms})
    if names != sorted(NAMES):
        fail(f"TRANSFORM device names {names}, expected {sorted(NAMES)}")
    # The rate, per transform, over the steady part (from each stream's first message).
    rates = {}
    for name in NAMES:
        arrivals = [t[3] for t in transforms if t[0] == name]
        span = arrivals[-1] - arrivals[0]
        rates[name] = (len(arrivals) - 1) / span
        if abs(rates[name] - rate_hz) > 0.1 * rate_hz:
            fail(f"{name}: {rates[name]:.1f} messages/s, expected {rate_hz} ± 10 %")
    for name, _, m, _ in transforms:
        check_rotation(m, name)
    # Tip and shaft of one pose share their rotation and their timestamp.
    for inst in INSTRUMENTS:
        tips = {t[1]: t[2] for t in transforms if t[0] == f"{inst}TipToPivot"}
        shafts = {t[1]: t[2] for t in transforms if t[0] == f"{inst}ShaftToPivot"}
        common = set(tips) & set(shafts)
        if len(common) < 0.9 * len(tips):
            fail(f"{inst}: tip and shaft timestamps differ")
        for ts in common:
            tip, shaft = np.asarray(tips[ts]), np.asarray(shafts[ts])
            if np.abs(tip[:3, :3] - shaft[:3, :3]).max() > 1e-6:
                fail(f"{inst}: tip and shaft rotations differ")
            length = np.linalg.norm(tip[:3, 3] - shaft[:3, 3])
            if abs(length - 400.0) > 20.0:
                fail(f"{inst}: sensor to tip {length:.1f} mm, expected 400 ± 20 (it is the shaft)")
    if not statuses or statuses[0][0] != "LapTrace" or statuses[0][1] != 1:
        fail(f"first STATUS should be the server's OK, got {statuses[:1]}")
    if len(rts) < 2 or any(r != b"\x00" for r in rts):
        fail(f"RTS_TDATA answers {rts}, expected two (start, stop) with status 0")
    during = [t for t in tdata if t[0] < stopped_at]
    after = [t for t in tdata if t[0] > stopped_at + 0.5]
    if not 10 <= len(during) <= 22:
        fail(f"{len(during)} TDATA in ~2 s at a 100 ms resolution")
    if after:
        fail(f"{len(after)} TDATA after STP_TDATA")
    for _, elements in during:
        if sorted(e[0] for e in elements) != sorted(NAMES) or any(e[1] != 2 for e in elements):
            fail(f"TDATA elements {[(e[0], e[1]) for e in elements]}")
        for name, _, floats in elements:
            m = np.eye(4)
            m[:3, :3] = np.asarray(floats[:9]).reshape(3, 3).T
            check_rotation(m, f"TDATA {name}")

    # pyigtl's own client, as a user would run it.
    client = pyigtl.OpenIGTLinkClient(host="127.0.0.1", port=port)
    for name in NAMES:
        msg = client.wait_for_message(name, timeout=5)
        if msg is None:
            fail(f"pyigtl.OpenIGTLinkClient got no {name} within 5 s")
        check_rotation(msg.matrix, f"OpenIGTLinkClient {name}")
    client.stop()

    # The stuck client was dropped.
    deadline = time.time() + 10
    while True:
        igtl = http_json(f"{http_url}api/tracking")["igtl"]
        if igtl["dropped_slow"] >= 1:
            break
        if time.time() > deadline:
            fail(f"the client that never reads was not dropped: {igtl}")
        time.sleep(0.2)
    stuck.close()

    with open(out_path, "w") as f:
        json.dump({
            "transforms": [{"name": t[0], "timestamp": t[1], "matrix": t[2]} for t in transforms],
            "rates": rates,
            "statuses": statuses,
            "tdata": len(during),
            "igtl": igtl,
        }, f)
    print(json.dumps({"rates": rates, "transforms": len(transforms), "tdata": len(during),
                      "statuses": statuses[:3]}))


def cpu_s(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / ticks


def reader(port, stop, counts, index):
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    while not stop.is_set():
        fields, body, crc_ok, _ = read_message(sock)
        if fields["message_type"] == "TRANSFORM":
            msg = pyigtl.messages.TransformMessage()
            msg.unpack(fields, body)
            counts[index] += 1
    sock.close()


def cost(port, http_url, pid, clients, seconds):
    def tracking_up():
        try:
            return bool(http_json(f"{http_url}api/tracking")["devices"])
        except Exception:
            return False

    deadline = time.time() + 60
    while not tracking_up():
        if time.time() > deadline:
            fail("no tracked pose within 60 s")
        time.sleep(0.2)
    time.sleep(1)
    c0, t0 = cpu_s(pid), time.time()
    time.sleep(seconds)
    idle = (cpu_s(pid) - c0) / (time.time() - t0)
    stop = threading.Event()
    counts = [0] * clients
    threads = [threading.Thread(target=reader, args=(port, stop, counts, i), daemon=True)
               for i in range(clients)]
    for t in threads:
        t.start()
    time.sleep(1)
    c1, t1, n1 = cpu_s(pid), time.time(), sum(counts)
    time.sleep(seconds)
    busy = (cpu_s(pid) - c1) / (time.time() - t1)
    received = (sum(counts) - n1) / (time.time() - t1)
    stop.set()
    tracking = http_json(f"{http_url}api/tracking")
    latency = tracking["igtl"]["latency_us"]
    print(json.dumps({
        "lag_s": [d["lag_s"] for d in tracking["devices"]],
        "cpu_0_clients": idle, "cpu_n_clients": busy, "clients": clients,
        "transforms_per_s_all_clients": received, "latency_us": latency,
    }))


def main():
    mode = sys.argv[1]
    if mode == "check":
        port, url, rate, seconds, out = sys.argv[2:7]
        check(int(port), url, float(rate), float(seconds), out)
    elif mode == "cost":
        port, url, pid, clients, seconds = sys.argv[2:7]
        cost(int(port), url, int(pid), int(clients), float(seconds))
    else:
        fail(f"unknown mode {mode}")


if __name__ == "__main__":
    main()
