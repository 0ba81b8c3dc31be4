"""Drives `fulcrum teleop` through a pseudo-terminal, as a person at a keyboard would.

Usage: teleop_pty.py FULCRUM SCENE OUT [tab]

Waits for the screen, holds `d` (+x) for one second (a held key repeats every 30 ms),
waits half a second, types two live changes at the `:` prompt (the lump's radius to 6 mm,
then to 6 kg, which must be refused), presses `q`, and reads the screen until the program
exits. Prints one JSON object: the exit code, whether each expected piece of screen text
was seen, and the last frame.

With `tab` (a scene whose [input] drives two tools): holds `d` for one second (the first
tool), presses Tab, waits for the screen to show the second tool selected, holds `w` for
one second (the second tool), presses `q`.
"""

import json
import os
import pty
import select
import sys
import time

fulcrum, scene, out = sys.argv[1:4]
tab = len(sys.argv) > 4 and sys.argv[4] == "tab"
pid, fd = pty.fork()
if pid == 0:
    os.execv(fulcrum, [fulcrum, "teleop", scene, "--out", out, "--no-plots", "--duration", "30s"])

screen = b""


def read_for(seconds, until=None):
    global screen
    end = time.time() + seconds
    while time.time() < end:
        r, _, _ = select.select([fd], [], [], 0.05)
        if r:
            try:
                chunk = os.read(fd, 65536)
            except OSError:
                return False
            if not chunk:
                return False
            screen += chunk
            if until is not None and until in screen:
                return True
    return until is None


started = read_for(15, b"state ENABLED")


def hold(key, seconds):
    t0 = time.time()
    while time.time() - t0 < seconds:
        os.write(fd, key)
        read_for(0.03)


hold(b"d", 1.0)
read_for(0.5)

if tab:
    saw_first = b"tool: [" in screen
    os.write(fd, b"\t")
    switched = read_for(3, b"(Tab: next tool)") and read_for(3, b" [slu_r]")
    hold(b"w", 1.0)
    read_for(0.5)
    os.write(fd, b"q")
    read_for(15)
    _, status = os.waitpid(pid, 0)
    print(json.dumps({
        "exit": os.WEXITSTATUS(status) if os.WIFEXITED(status) else -os.WTERMSIG(status),
        "started": started,
        "saw_first_selected": saw_first,
        "switched": switched,
        "last_frame": screen.decode("utf-8", "replace").split("\x1b[H\x1b[2J")[-1][-3000:],
    }))
    sys.exit(0)


def type_line(text):
    # A person types: one key at a time.
    for ch in text:
        os.write(fd, ch.encode())
        read_for(0.01)


type_line(":lump.radius = 6 m")
saw_prompt = read_for(2, b"change> lump.radius = 6 m_")
type_line("m\r")
applied = read_for(3, b"applied, 0.006 m")
type_line(":lump.radius = 6 kg\r")
refused = read_for(3, b"REFUSED: task `lump`")
os.write(fd, b"q")
read_for(15)
_, status = os.waitpid(pid, 0)
text = screen.decode("utf-8", "replace")
frames = text.split("\x1b[H\x1b[2J")
print(json.dumps({
    "exit": os.WEXITSTATUS(status) if os.WIFEXITED(status) else -os.WTERMSIG(status),
    "started": started,
    "saw_active": "input active" in text,
    "saw_bars": "#" in text and "theta_l" in text,
    "saw_keys_line": "q stop" in text,
    "saw_prompt": saw_prompt,
    "saw_applied": applied,
    "saw_refused": refused,
    "last_frame": frames[-1][-3000:] if frames else "",
}))
