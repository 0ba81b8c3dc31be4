"""Closes the terminal of a running `fulcrum teleop`, as a person closing its window would.

Usage: teleop_hangup.py FULCRUM SCENE OUT

Starts `fulcrum teleop` on a pseudo-terminal, waits for its screen to show the run
ENABLED, lets it run a moment, then closes the terminal (the pty's master side): the
kernel sends SIGHUP to the terminal's foreground process. Prints one JSON object: whether
the screen came up, the exit code (or minus the signal that killed it) and how long the
program took to end after the hang-up.
"""

import json
import os
import pty
import select
import sys
import time

fulcrum, scene, out = sys.argv[1:4]
pid, fd = pty.fork()
if pid == 0:
    os.execv(fulcrum, [fulcrum, "teleop", scene, "--out", out, "--no-plots", "--duration", "60s"])

screen = b""
end = time.time() + 30
started = False
while time.time() < end and not started:
    r, _, _ = select.select([fd], [], [], 0.05)
    if r:
        try:
            chunk = os.read(fd, 65536)
        except OSError:
            break
        if not chunk:
            break
        screen += chunk
        started = b"state ENABLED" in screen
time.sleep(0.3)
os.close(fd)
t0 = time.time()
status = None
while time.time() - t0 < 15:
    done, st = os.waitpid(pid, os.WNOHANG)
    if done:
        status = st
        break
    time.sleep(0.01)
if status is None:
    os.kill(pid, 9)
    _, status = os.waitpid(pid, 0)
print(json.dumps({
    "started": started,
    "exit": os.WEXITSTATUS(status) if os.WIFEXITED(status) else -os.WTERMSIG(status),
    "took_s": time.time() - t0,
    "screen_tail": screen.decode("utf-8", "replace")[-2000:],
}))
