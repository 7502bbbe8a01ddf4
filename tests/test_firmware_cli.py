"""`grip firmware ...`: frame, sim (a real firmware on a pty), flash (against a stand-in
for mpremote that keeps the board's filesystem in a directory and follows mpremote's
command line: connect PORT fs rm|cp|sha256sum ..., reset)."""
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from drivers.rp2040 import parse_frame
from drivers.sim.firmware_sim import FirmwareSim
from runtime.cli import main
from runtime.cli.firmware import ENTRY, SIM_ONLY, board_files
from runtime.paths import FIRMWARE_DIR

pytestmark = pytest.mark.firmware
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

FAKE_MPREMOTE = textwrap.dedent(r'''
    #!%(python)s
    # Stand-in for mpremote: the board's filesystem is the directory $FAKE_BOARD.
    import hashlib, os, shutil, sys
    board = os.environ["FAKE_BOARD"]
    log = open(os.path.join(board, "..", "mpremote.log"), "a")
    args = sys.argv[1:]
    log.write(" ".join(args) + "\n")
    assert args[0] == "connect", args
    port, cmd = args[1], args[2:]
    if not os.path.exists(port):
        sys.stderr.write("mpremote: failed to access %%s\n" %% port); sys.exit(1)
    if cmd == ["reset"]:
        sys.exit(0)
    assert cmd[0] == "fs", cmd
    op, rest = cmd[1], [a for a in cmd[2:] if a != "--force"]
    if op == "rm":
        p = os.path.join(board, rest[0][1:])
        if not os.path.exists(p):
            sys.stderr.write("mpremote: rm: No such file or directory: %%s.\n" %% rest[0])
            sys.exit(1)
        os.unlink(p)
    elif op == "cp":
        dest = rest[-1]
        for src in rest[:-1]:
            if os.environ.get("FAKE_FAIL_ON") == src:
                sys.stderr.write("mpremote: Error with transport: timeout\n"); sys.exit(1)
            name = os.path.basename(src) if dest == ":" else dest[1:]
            shutil.copy(src, os.path.join(board, name))
            print("cp %%s %%s" %% (src, dest))
    elif op == "sha256sum":
        for p in rest:
            print("sha256sum %%s" %% p)
            with open(os.path.join(board, p[1:]), "rb") as fh:
                print(hashlib.sha256(fh.read()).hexdigest())
    else:
        sys.exit(2)
''').lstrip()


@pytest.fixture
def fake_mpremote(tmp_path, monkeypatch):
    exe = tmp_path / "mpremote"
    exe.write_text(FAKE_MPREMOTE % {"python": sys.executable})
    exe.chmod(0o755)
    board = tmp_path / "board"
    board.mkdir()
    (board / "main.py").write_text("# an older firmware\n")
    monkeypatch.setenv("FAKE_BOARD", str(board))
    return str(exe), board, tmp_path / "mpremote.log"


def test_board_files_cover_every_board_module():
    names = board_files(FIRMWARE_DIR)
    assert ENTRY not in names and not set(SIM_ONLY) & set(names)
    on_disk = {n for n in os.listdir(FIRMWARE_DIR) if n.endswith(".py")}
    assert set(names) | {ENTRY} | set(SIM_ONLY) == on_disk
    for mod in ("protocol.py", "dispatcher.py", "controller.py", "hal_rp2.py", "app.py",
                "fwconfig.py", "watchdog.py", "stdio_port.py"):
        assert mod in names


def test_frame_command(capsys):
    assert main(["firmware", "frame", "FWD,1,100"]) == 0
    line = capsys.readouterr().out.strip()
    assert parse_frame(line.encode()) == "FWD,1,100"
    assert main(["firmware", "frame", "$FWD*00"]) == 2
    assert "expected a bare BODY" in capsys.readouterr().err


def test_flash_missing_port_changes_nothing(fake_mpremote, capsys, tmp_path):
    exe, board, log = fake_mpremote
    rc = main(["firmware", "flash", "--port", str(tmp_path / "ttyACM7"), "--mpremote", exe])
    err = capsys.readouterr().err
    assert rc == 1 and "does not exist" in err and "INCOMPLETE" not in err
    assert (board / "main.py").exists() and not log.exists()


def test_flash_missing_mpremote(capsys, tmp_path):
    rc = main(["firmware", "flash", "--port", "/dev/null", "--mpremote",
               str(tmp_path / "nope")])
    assert rc == 1 and "mpremote" in capsys.readouterr().err


def test_flash_stops_running_firmware_copies_verifies_main_last(fake_mpremote, capsys):
    exe, board, log = fake_mpremote
    sim = FirmwareSim(time_scale=1.0)
    path = sim.start()
    try:
        rc = main(["firmware", "flash", "--port", path, "--mpremote", exe])
        out = capsys.readouterr()
        assert rc == 0, out.err
        assert "left its loop" in out.out and "firmware installed" in out.out
        # The firmware left its loop; the "board" stays there at its prompt.
        assert "left the main loop (REPL requested)" in sim.log_text()
        assert sim.alive
    finally:
        sim.close()
    for name in board_files(FIRMWARE_DIR) + [ENTRY]:
        with open(os.path.join(FIRMWARE_DIR, name), "rb") as a:
            assert (board / name).read_bytes() == a.read(), name
    assert not (board / "hal_sim.py").exists()
    calls = log.read_text().splitlines()
    assert "fs rm :main.py" in calls[0]                       # disarmed first
    cps = [c for c in calls if " fs cp " in c]
    assert cps[-1].endswith("main.py :main.py")               # armed last
    assert calls[-1].endswith(" reset")


def test_flash_failure_mid_way_is_reported_and_board_disarmed(fake_mpremote, capsys,
                                                              monkeypatch):
    exe, board, log = fake_mpremote
    monkeypatch.setenv("FAKE_FAIL_ON", ENTRY)
    master, slave = os.openpty()           # a board with no GRIP firmware running
    try:
        rc = main(["firmware", "flash", "--port", os.ttyname(slave), "--mpremote", exe,
                   "--no-reset"])
    finally:
        os.close(master)
        os.close(slave)
    cap = capsys.readouterr()
    err = cap.err
    assert "no GRIP firmware answered" in cap.out
    assert rc == 1
    assert "INCOMPLETE" in err and "main.py is NOT installed" in err and "protocol.py" in err
    assert not (board / "main.py").exists()        # boots to the REPL, motors off


def test_sim_command_runs_firmware_until_interrupted():
    env = dict(os.environ, PYTHONPATH=ROOT)
    proc = subprocess.Popen([sys.executable, "-m", "runtime", "firmware", "sim",
                             "--time-scale", "2", "--set", "watchdog_ms=400"], cwd=ROOT,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        path = proc.stdout.readline().decode().strip()
        assert path.startswith("/dev/pts/"), proc.stderr.read()
        info = proc.stderr.readline().decode()
        fw_pid = int(info.split("(pid ")[1].split(",")[0])
        os.kill(fw_pid, 0)                      # the firmware process is running
        import serial
        from drivers.rp2040 import frame
        ser = serial.Serial(path, timeout=1.0)
        ser.reset_input_buffer()
        ser.write(frame("HELLO,3,1"))
        assert parse_frame(ser.readline()) == "ACK,3"
        hello = parse_frame(ser.readline())
        assert hello.startswith("HELLO,3,proto=1,") and "wd=400" in hello   # --set applied
        ser.close()
    finally:
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=10)
    assert rc == 0, proc.stderr.read().decode(errors="replace")[-2000:]
    # No firmware left behind: Ctrl-C stopped the firmware process too.
    with pytest.raises(ProcessLookupError):
        os.kill(fw_pid, 0)
