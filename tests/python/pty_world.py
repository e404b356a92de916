"""The simulated robot on pseudo-terminals for the end-to-end tests: a running
`tramline devices --pty --link-dir DIR [--speedup N]`, talked to through its stdin and stdout
(docs/devices.md: the commands `where`, `unplug X`, `replug X`, the fault commands, `faults`),
and the robot.toml that points `tramline run --config` at its links."""

import os
import queue
import signal
import subprocess
import threading


class PtyWorld:
    """`tramline devices --pty --link-dir LINK_DIR --seed 1 [--speedup SPEEDUP]`."""

    def __init__(self, binary, link_dir, log, speedup=None):
        self.link_dir = link_dir
        self.log = log
        cmd = [str(binary), "devices", "--pty", "--link-dir", str(link_dir), "--seed", "1"]
        if speedup is not None:
            cmd += ["--speedup", str(speedup)]
        with open(log, "ab") as logf:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         stderr=logf, text=True, bufsize=1)
        self.lines = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()
        # Its first three lines name the devices' ptys: "gps /dev/pts/N", ...
        self.paths = {}
        try:
            for _ in range(3):
                name, path = self.line(20.0).split(" ", 1)
                self.paths[name] = path
        except BaseException:
            self.stop()
            raise

    def _pump(self):
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)

    def line(self, timeout):
        try:
            got = self.lines.get(timeout=timeout)
        except queue.Empty:
            raise AssertionError(f"tramline devices said nothing for {timeout} s") from None
        assert got is not None, f"tramline devices ended; log:\n{self.log.read_text()}"
        return got

    def ask(self, command, timeout=10.0):
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return self.line(timeout)

    def where(self):
        """The simulated robot's true (lat, lon, heading)."""
        word, lat, lon, hdg = self.ask("where").split()
        assert word == "robot"
        return float(lat), float(lon), float(hdg)

    def link(self, name):
        return os.path.join(self.link_dir, name)

    def inject(self, command):
        """A fault command; returns the robot time it was injected at."""
        answer = self.ask(command)
        assert answer.startswith(f"injected {command} at "), (command, answer)
        return float(answer.rsplit(" ", 1)[1])

    def faults(self):
        """The world's fault counts so far."""
        words = self.ask("faults").split()
        assert words[0] == "faults", words
        return {words[i]: int(words[i + 1]) for i in range(1, len(words) - 2, 2)}

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        return self.proc.returncode
