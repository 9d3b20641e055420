#!/usr/bin/env python3
"""A MacNet JSON-RPC server for interoperability tests, standard library only.

Written from the description of Maccor's MacNet interface (the "Remote
Control - MacNet" chapter of Maccor's help), not from hilstand's codec, so that
the two do not share a misreading. It answers the way some servers in the field
do, which a client must take:
  * replies pretty-printed over several lines (json.dumps(indent=2)), ending
    with "\\r\\n" only after the whole reply;
  * one fixed id on every reply, whatever the request's (--fixed-id);
  * keys in another order than a client writes them, and extra keys (with
    braces and quotes inside their strings);
  * integers where a value could be a float (0 for 0.0 A) and floats where an
    integer is meant (Stat 2.0, Result 0.0, the echoed FClass 4.0);
  * an idle connection closed after --idle-close seconds.

It plays test channels crudely: each channel's string is --packs packs of a
constant open-circuit voltage and a series resistance (pack voltage = OCV - R *
battery current), read on the aux inputs as each pack's voltage and then the
battery current (discharge positive). A relay board on a second port (4-byte
commands A0 channel state checksum, no answer) switches resistors across
channel 0's string (--relay CHANNEL:OHM).

Functions: (1,1) (1,2) (4,1) (4,4) (4,7) (6,3) (6,4) (6,5) (6,7) (6,8) (6,9)
(6,10), and the direct-mode watchdog and 100 ms (10-tick) command rule.

Prints "macnet tcp://HOST:PORT relays tcp://HOST:PORT" once listening, then a
line per connection event, flushed, for the test to wait on.
"""

import argparse
import datetime
import json
import socket
import socketserver
import sys
import threading
import time

PARSE_ERROR = -32700
INVALID_REQUEST = -32600
METHOD_NOT_FOUND = -32601
INVALID_PARAMS = -32602

# Stat, RF1 and RF2 codes (Maccor's status codes).
STAT_AVAILABLE, STAT_ACTIVE, STAT_SUSPENDED = 0, 2, 3
RF1_AVAILABLE, RF1_CHARGE, RF1_DISCHARGE, RF1_REST, RF1_SUSPENDED = 0, 1, 2, 4, 30
RF2_NONE, RF2_OPERATOR, RF2_TIMEOUT, RF2_VOLTAGE_SAFETY = 128, 192, 194, 197


def log(text):
    print(text, flush=True)


def num(value):
    """A float written as an integer when it is one: 0 for 0.0, 20 for 20.0."""
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return int(value)
    return value


class RpcError(Exception):
    def __init__(self, code, message):
        super().__init__(message)
        self.code = code
        self.message = message


class Channel:
    def __init__(self, index, packs, ocv_v, r_pack_ohm, watchdog_s):
        self.index = index
        self.packs = packs
        self.ocv_v = ocv_v
        self.r_pack_ohm = r_pack_ohm
        self.watchdog_s = watchdog_s
        self.stat, self.rf1, self.rf2 = STAT_AVAILABLE, RF1_AVAILABLE, RF2_NONE
        self.current_a = 0.0  # set point, discharge positive
        self.mode = "R"
        self.test_start = None
        self.step_start = None
        self.capacity_ah = 0.0
        self.energy_wh = 0.0
        self.records = 0
        self.last_update = time.monotonic()
        self.last_command = None  # time of the last (6,7) or (6,8) taken
        self.parallel_ohm = None  # resistors the relays put across the string
        self.limits = {}

    def output_a(self):
        if self.stat != STAT_ACTIVE or self.mode == "R":
            return 0.0
        return self.current_a if self.mode == "D" else -self.current_a

    def string_v(self):
        # V = n*OCV - n*r*(I + V/R): the relays' resistors draw from the same string.
        n, r = self.packs, self.r_pack_ohm
        i = self.output_a()
        if self.parallel_ohm:
            return (n * self.ocv_v - n * r * i) / (1.0 + n * r / self.parallel_ohm)
        return n * self.ocv_v - n * r * i

    def battery_a(self):
        v = self.string_v()
        return self.output_a() + (v / self.parallel_ohm if self.parallel_ohm else 0.0)

    def update(self, now):
        dt = now - self.last_update
        self.last_update = now
        if self.stat != STAT_ACTIVE:
            return
        i = self.output_a()
        self.capacity_ah += abs(i) * dt / 3600.0
        self.energy_wh += abs(i * self.string_v()) * dt / 3600.0
        if self.watchdog_s > 0 and self.last_command is not None and now - self.last_command > self.watchdog_s:
            self.suspend(RF2_TIMEOUT)
        elif self.limits.get("VSafeMin", 0) > 0 and self.string_v() < self.limits["VSafeMin"]:
            self.suspend(RF2_VOLTAGE_SAFETY)

    def suspend(self, rf2):
        self.stat, self.rf1, self.rf2 = STAT_SUSPENDED, RF1_SUSPENDED, rf2

    def too_soon(self, now):
        # At least 10 ticks of 10 ms between commands, counted as the tester counts them.
        return self.last_command is not None and int(now * 100) - int(self.last_command * 100) < 10


class Stand:
    def __init__(self, args):
        self.lock = threading.Lock()
        self.channels = [
            Channel(c, args.packs, args.ocv, args.pack_resistance, args.watchdog) for c in range(args.channels)
        ]
        self.relays = {}  # board channel -> (ohm, closed)
        for spec in args.relay:
            relay, ohm = spec.split(":")
            self.relays[int(relay)] = (float(ohm), False)
        self.fixed_id = args.fixed_id
        self.commands = 0

    def switch_relay(self, relay, closed):
        with self.lock:
            if relay not in self.relays:
                return False
            self.channels[0].update(time.monotonic())
            self.relays[relay] = (self.relays[relay][0], closed)
            conductance = sum(1.0 / ohm for ohm, on in self.relays.values() if on)
            self.channels[0].parallel_ohm = 1.0 / conductance if conductance > 0 else None
            return True

    def channel(self, params):
        if "Chan" not in params:
            raise RpcError(INVALID_PARAMS, "Missing key Chan")
        chan = params["Chan"]
        if not isinstance(chan, int) or not 0 <= chan < len(self.channels):
            raise RpcError(INVALID_PARAMS, "Invalid Chan %r" % (chan,))
        return self.channels[chan]

    def call(self, params):
        for key in ("FClass", "FNum"):
            if key not in params:
                raise RpcError(INVALID_PARAMS, "Missing key %s" % key)
        fclass, fnum = params["FClass"], params["FNum"]
        now = time.monotonic()
        with self.lock:
            for ch in self.channels:
                ch.update(now)
            handler = {
                (1, 1): self.version, (1, 2): self.system_info, (4, 1): self.statuses, (4, 4): self.aux,
                (4, 7): self.readings, (6, 3): self.suspend, (6, 4): self.resume, (6, 5): self.reset,
                (6, 7): self.start_direct, (6, 8): self.set_direct, (6, 9): self.set_var, (6, 10): self.safety,
            }.get((fclass, fnum))
            if handler is None:
                raise RpcError(INVALID_PARAMS, "Invalid FClass" if fclass not in (1, 4, 6) else "Invalid FNum")
            fields = handler(params, now)
        # The function's own fields first, then extra keys, and the echo last:
        # not the order a client writes them.
        result = dict(fields)
        result["Server"] = "interop MacNet server (Python)"
        result["Note"] = "braces } { and a \"quote\" inside a string"
        result["Units"] = {"Current": "A", "Voltage": "V", "Capacity": "Ah"}
        result["Reserved"] = [1, [2.5, {"x": None}]]
        if "Chan" in params:
            result["Chan"] = params["Chan"]
        result["FNum"] = float(fnum)
        result["FClass"] = float(fclass)
        return result

    def version(self, params, now):
        return {"Version": "interop 1.0"}

    def system_info(self, params, now):
        return {"SystemID": "INTEROP-PY", "SystemType": 0, "ControllerBoards": 1,
                "TestChannels": len(self.channels), "AuxBoards": 1,
                "AuxChannels": sum(ch.packs + 1 for ch in self.channels)}

    def statuses(self, params, now):
        first = params.get("Chan", 0)
        count = params.get("Len", len(self.channels) - first)
        status = []
        for ch in self.channels[first:first + count]:
            status.append({"Stat": float(ch.stat), "RF2": ch.rf2, "RF1": ch.rf1, "Chan": ch.index})
        return {"Status": status, "Len": len(status)}

    def aux(self, params, now):
        ch = self.channel(params)
        i = ch.battery_a()
        values = [num(ch.ocv_v - ch.r_pack_ohm * i) for _ in range(ch.packs)] + [num(i)]
        return {"AuxValues": values, "Len": len(values)}

    def readings(self, params, now):
        ch = self.channel(params)
        test_s = now - ch.test_start if ch.test_start is not None else 0.0
        step_s = now - ch.step_start if ch.step_start is not None else 0.0
        tester = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3]
        return {"Voltage": num(round(ch.string_v(), 4)), "Current": num(-ch.output_a()),  # discharge negative
                "TesterTime": tester, "Energy": num(round(ch.energy_wh, 6)),
                "Capacity": num(round(ch.capacity_ah, 6)), "StepTime": num(round(step_s, 2)),
                "TestTime": num(round(test_s, 2)), "Step": 1.0, "Cycle": 0, "LastRecNum": ch.records,
                "Stat": float(ch.stat), "RF2": float(ch.rf2), "RF1": ch.rf1}

    def suspend(self, params, now):
        ch = self.channel(params)
        if ch.stat != STAT_ACTIVE:
            return {"Result": 2.0}
        ch.suspend(RF2_OPERATOR)
        return {"Result": 0.0}

    def resume(self, params, now):
        ch = self.channel(params)
        if ch.stat != STAT_SUSPENDED:
            return {"Result": 2.0}
        ch.stat, ch.rf2 = STAT_ACTIVE, RF2_NONE
        ch.rf1 = {"D": RF1_DISCHARGE, "C": RF1_CHARGE}.get(ch.mode, RF1_REST)
        ch.last_command = now
        return {"Result": 0.0}

    def reset(self, params, now):
        ch = self.channel(params)
        ch.stat, ch.rf1, ch.rf2 = STAT_AVAILABLE, RF1_AVAILABLE, RF2_NONE
        ch.current_a, ch.mode, ch.last_command = 0.0, "R", None
        return {"Result": 0.0}

    @staticmethod
    def set_point(params):
        mode = params.get("ChMode")
        if mode not in ("C", "D", "R"):
            raise RpcError(INVALID_PARAMS, "Invalid ChMode %r" % (mode,))
        current = params.get("Current", 0)
        if not isinstance(current, (int, float)) or isinstance(current, bool):
            raise RpcError(INVALID_PARAMS, "Invalid Current")
        return mode, abs(float(current))

    def start_direct(self, params, now):
        ch = self.channel(params)
        name = params.get("TestName")
        if not isinstance(name, str):
            raise RpcError(INVALID_PARAMS, "Missing key TestName")
        mode, current = self.set_point(params)
        if ch.stat != STAT_AVAILABLE:
            return {"Result": 2}
        if not 1 <= len(name) <= 25 or not name.isascii():
            return {"Result": 3}
        ch.stat, ch.rf2 = STAT_ACTIVE, RF2_NONE
        ch.rf1 = {"D": RF1_DISCHARGE, "C": RF1_CHARGE}.get(mode, RF1_REST)
        ch.mode, ch.current_a = mode, current
        ch.test_start = ch.step_start = now
        ch.capacity_ah = ch.energy_wh = 0.0
        ch.last_command = now
        return {"Result": 0}

    def set_direct(self, params, now):
        ch = self.channel(params)
        mode, current = self.set_point(params)
        if ch.stat != STAT_ACTIVE:
            return {"Result": 2}
        if ch.too_soon(now):
            return {"Result": 3}
        ch.mode, ch.current_a = mode, current
        ch.rf1 = {"D": RF1_DISCHARGE, "C": RF1_CHARGE}.get(mode, RF1_REST)
        ch.last_command = now
        ch.records += 1
        self.commands += 1
        return {"Result": 0.0}

    def set_var(self, params, now):
        self.channel(params)
        return {"Result": 0 if 1 <= params.get("VarNum", 0) <= 15 else 2}

    def safety(self, params, now):
        ch = self.channel(params)
        keys = ("VSafeMax", "VSafeMin", "ISafeChg", "ISafeDis", "PBatSafeChg", "PBatSafeDis")
        for key in keys:
            if key in params:
                ch.limits[key] = float(params[key])
        # The echo: the values taken, in reverse order, integers where they are whole.
        return {key: num(ch.limits.get(key, 0.0)) for key in reversed(keys)}

    def answer(self, text):
        """The reply to one framed request: a dict, pretty-printed by the caller."""
        request_id = None
        try:
            try:
                request = json.loads(text)
            except ValueError:
                raise RpcError(PARSE_ERROR, "Parse error")
            if not isinstance(request, dict):
                raise RpcError(INVALID_REQUEST, "Invalid Request")
            request_id = request.get("id")
            if request.get("jsonrpc") != "2.0" or not isinstance(request.get("method"), str):
                raise RpcError(INVALID_REQUEST, "Invalid Request")
            if request["method"] != "MacNet":
                raise RpcError(METHOD_NOT_FOUND, "Method not found")
            params = request.get("params")
            if not isinstance(params, dict):
                raise RpcError(INVALID_PARAMS, "Invalid params")
            reply = {"id": self.fixed_id, "result": self.call(params)}
        except RpcError as e:
            # An error echoes the id when it could be read (a client matches errors by id).
            reply = {"id": request_id, "error": {"message": e.message, "code": e.code}}
        reply["jsonrpc"] = "2.0"
        return reply


def split_requests(buffer):
    """Complete JSON objects at the front of buffer (bytes), found by matching
    braces outside strings, as requests carry no delimiter. Returns (frames,
    rest); bytes before a '{' are dropped as garbage (frames get None for them)."""
    frames = []
    start = 0
    while True:
        while start < len(buffer) and buffer[start] in b" \t\r\n":
            start += 1
        if start == len(buffer):
            return frames, b""
        if buffer[start] != ord("{"):
            brace = buffer.find(b"{", start)
            frames.append(None)
            if brace < 0:
                return frames, b""
            start = brace
        depth, in_string, escape = 0, False, False
        end = None
        for k in range(start, len(buffer)):
            c = buffer[k]
            if in_string:
                if escape:
                    escape = False
                elif c == ord("\\"):
                    escape = True
                elif c == ord('"'):
                    in_string = False
            elif c == ord('"'):
                in_string = True
            elif c == ord("{"):
                depth += 1
            elif c == ord("}"):
                depth -= 1
                if depth == 0:
                    end = k + 1
                    break
        if end is None:
            return frames, buffer[start:]
        frames.append(buffer[start:end])
        start = end


class MacNetHandler(socketserver.BaseRequestHandler):
    def handle(self):
        stand = self.server.stand
        idle_s = self.server.idle_close_s
        peer = "%s:%d" % self.client_address
        log("connection from %s" % peer)
        self.request.settimeout(idle_s if idle_s > 0 else None)
        buffer = b""
        while True:
            try:
                data = self.request.recv(65536)
            except socket.timeout:
                log("closed idle connection from %s after %.2f s" % (peer, idle_s))
                return
            except OSError:
                return
            if not data:
                log("connection from %s closed by the client" % peer)
                return
            frames, buffer = split_requests(buffer + data)
            out = b""
            for frame in frames:
                if frame is None:
                    reply = {"id": None, "error": {"message": "Parse error", "code": PARSE_ERROR}, "jsonrpc": "2.0"}
                else:
                    reply = stand.answer(frame.decode("utf-8", "replace"))
                out += (json.dumps(reply, indent=2) + "\r\n").encode("utf-8")
            if out:
                try:
                    self.request.sendall(out)
                except OSError:
                    return


class RelayHandler(socketserver.BaseRequestHandler):
    """An LCUS-type relay board: A0, channel, 0 open / 1 closed, checksum; no answer."""

    def handle(self):
        stand = self.server.stand
        buffer = b""
        while True:
            try:
                data = self.request.recv(4096)
            except OSError:
                return
            if not data:
                return
            buffer += data
            while len(buffer) >= 4:
                if buffer[0] != 0xA0:
                    buffer = buffer[1:]
                    continue
                relay, state, check = buffer[1], buffer[2], buffer[3]
                if state in (0, 1) and relay >= 1 and check == (0xA0 + relay + state) & 0xFF:
                    if not stand.switch_relay(relay, state == 1):
                        log("relay command for unknown relay %d" % relay)
                    buffer = buffer[4:]
                else:
                    buffer = buffer[1:]


class Server(socketserver.ThreadingTCPServer):
    daemon_threads = True
    allow_reuse_address = True


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=0, help="MacNet JSON port (0: a free one)")
    parser.add_argument("--relay-port", type=int, default=0, help="relay board port (0: a free one)")
    parser.add_argument("--channels", type=int, default=2)
    parser.add_argument("--packs", type=int, default=2, help="packs in series on each channel")
    parser.add_argument("--ocv", type=float, default=20.5, help="each pack's open-circuit voltage (V)")
    parser.add_argument("--pack-resistance", type=float, default=0.025, help="each pack's resistance (ohm)")
    parser.add_argument("--watchdog", type=float, default=2.0, help="MacNetDirectModeWD (s); 0: none")
    parser.add_argument("--fixed-id", type=int, default=1987, help="the id of every reply")
    parser.add_argument("--idle-close", type=float, default=1.0, help="close a connection idle this long (s); 0: never")
    parser.add_argument("--relay", action="append", default=[], help="CHANNEL:OHM, a relay across channel 0's string")
    args = parser.parse_args()

    stand = Stand(args)
    macnet = Server((args.host, args.port), MacNetHandler)
    macnet.stand, macnet.idle_close_s = stand, args.idle_close
    relays = Server((args.host, args.relay_port), RelayHandler)
    relays.stand = stand
    for server in (macnet, relays):
        threading.Thread(target=server.serve_forever, daemon=True).start()
    log("macnet tcp://%s:%d relays tcp://%s:%d" % (args.host, macnet.server_address[1], args.host,
                                                  relays.server_address[1]))
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
