"""A lossy, reordering UDP proxy on loopback for the MAVLink soak (tests/python/test_soak.py).

    ground station --udp--> 127.0.0.1:proxy.port --(loss, reordering)--> 127.0.0.1:target
    ground station <------- (loss, reordering) <---------------------- the vehicle

The ground station sends to `proxy.port`; the proxy forwards each datagram from its own socket
to `target` (the vehicle's `udpin:` link), and each datagram the vehicle sends back to the last
ground-station address heard. In each direction, independently and from one seeded
`random.Random`:

- a datagram is dropped with probability `loss` (0.30 by default);
- of those kept, a fraction `hold` (0.10) is held back and delivered right after the next
  datagram in the same direction (so the two arrive swapped), or after `hold_max_s` if no other
  datagram comes first (a held datagram is never lost by the holding).

Everything runs on one thread with `select` and a short timeout; `stop()` ends it and closes
both sockets. The counts (`stats`) say, each way, what came in, was forwarded, dropped, held
back, and reordered (held and delivered after a later one, rather than at `hold_max_s`).
"""

import random
import select
import socket
import threading
import time


class LossyProxy:
    def __init__(self, target_port, seed=9, loss=0.30, hold=0.10, hold_max_s=0.3):
        if not (0.0 <= loss < 1.0 and 0.0 <= hold < 1.0):
            raise ValueError(f"loss {loss} and hold {hold} must be in [0, 1)")
        self.target = ("127.0.0.1", target_port)
        self.loss, self.hold, self.hold_max_s = loss, hold, hold_max_s
        self.rng = random.Random(seed)
        # The ground station's side: bound to a free loopback port.
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.port = self.front.getsockname()[1]
        # The vehicle's side: its own free port, connected to the vehicle.
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.gcs = None
        # direction -> (datagram, time held) or None
        self.held = {"up": None, "down": None}
        self.stats = {d: {"in": 0, "forwarded": 0, "dropped": 0, "held": 0, "reordered": 0}
                      for d in ("up", "down")}
        self.enabled = True
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lossy-proxy", daemon=True)
        self._thread.start()

    def _send(self, direction, data):
        try:
            if direction == "up":
                self.back.sendto(data, self.target)
            elif self.gcs is not None:
                self.front.sendto(data, self.gcs)
        except OSError:
            # The vehicle is not listening (killed, restarting): lost, as on a radio link.
            pass

    def _on(self, direction, data):
        s = self.stats[direction]
        s["in"] += 1
        if self.enabled and self.rng.random() < self.loss:
            s["dropped"] += 1
            return
        s["forwarded"] += 1
        if self.enabled and self.held[direction] is None and self.rng.random() < self.hold:
            self.held[direction] = (data, time.monotonic())
            s["held"] += 1
            return
        self._send(direction, data)
        if self.held[direction] is not None:
            # The held one goes right after this one: the two arrive swapped.
            self._send(direction, self.held[direction][0])
            self.held[direction] = None
            s["reordered"] += 1

    def _run(self):
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self.front, self.back], [], [], 0.05)
            except (OSError, ValueError):
                return
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if sock is self.front:
                    self.gcs = addr
                    self._on("up", data)
                else:
                    self._on("down", data)
            now = time.monotonic()
            for d, h in self.held.items():
                if h is not None and now - h[1] > self.hold_max_s:
                    self._send(d, h[0])
                    self.held[d] = None

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=5)
        self.front.close()
        self.back.close()

    def summary(self):
        return {d: dict(s) for d, s in self.stats.items()}
