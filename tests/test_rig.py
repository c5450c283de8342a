"""The original serial protocol over real pseudo-terminals: the virtual board and the pyserial
host talk through os.openpty, nothing of the serial layer is mocked.

The expected values are computed here from the protocol (serial-protocol.md: Appendix A's
bytes, the float32 time stamps of §1.5, the floor of §1.3, the latch of §1.6), or from the
virtual robot run directly, not from the rig's own encoder."""

import math
import os
import struct
import subprocess
import sys
import time
import tty

import numpy as np
import pytest
import scipy.io

from handson_lab.experiments.sweep import force_bandwidth_sweep
from handson_lab.matlog import read_bode_log
from handson_lab.measure import SweepResult
from handson_lab.rig import (SETUPS, FrameParser, VirtualBoard, connect, encode_frame,
                             field_value, lab_run, setup, virtual)
from handson_lab.rig.firmware import RECEIVE_PERIOD

FAST = math.inf


def f32_stamp(tick):
    """serial-protocol.md §1.5: floor(f32(f32(tick)*f32(1e-4))*f32(1000))."""
    t = np.float32(np.asarray(tick, dtype=np.float32) * np.float32(1e-4))
    return np.floor(t * np.float32(1000)).astype(np.int64)


def run_board(module, name=None, read=1.0, **options):
    """A board run on a pty, read by the host for ``read`` s: (board, trace)."""
    board = VirtualBoard(module, name, speed=FAST, **options)
    with board, connect(board.port, module, name, timeout=60) as rig:
        board.start()
        trace = rig.read(read)
        board.stop()
    return board, trace


# -- Appendix A ------------------------------------------------------------------------------

APPENDIX_A = {
    "m6": "53 78 00 00 00 e8 ff ff ff 45",
    "m2_host": "53 dc 05 00 00 fa 00 00 00 45",
    "m1_host": "53 02 00 00 00 06 00 00 00 45",
    "m4": "53 54 f2 ff ff 00 c4 09 00 45",
    "m5": "53 2e fb ff ff b4 fb ff ff 45",
}


def test_appendix_a_frames():
    m4 = setup(4)
    m5 = setup(5, "mass_spring")
    assert encode_frame(120, -24).hex(" ") == APPENDIX_A["m6"]
    assert encode_frame(*setup(2).gain_fields(1.5, 0.25)).hex(" ") == APPENDIX_A["m2_host"]
    assert encode_frame(*setup(1, "calibration").gain_fields(2, 6)).hex(" ") == \
        APPENDIX_A["m1_host"]
    h, n = field_value(-3.5, m4.fields[0].k), field_value(640, m4.fields[1].k)
    assert encode_frame(int(h), int(n)).hex(" ") == APPENDIX_A["m4"]
    n, nb = field_value(-1234, m5.fields[0].k), field_value(-1100, m5.fields[1].k)
    assert encode_frame(int(n), int(nb)).hex(" ") == APPENDIX_A["m5"]
    assert struct.unpack("<h", bytes.fromhex("45 53"))[0] == 21317
    assert setup(6).fields[1].decode(-24) == pytest.approx(-2.04, abs=1e-12)


def test_appendix_a_module6_frame_on_the_pty():
    """The Module 6 board's frame at t = 0.12 s is 53 78 00 00 00 ... 45 (field 2 is whatever
    force the robot has then), read as raw bytes by pyserial."""
    import serial
    board = VirtualBoard(6, speed=FAST, frequencies=(2.0,), trial_time=0.2)
    with board, serial.Serial(board.port, 115200, timeout=5) as port:
        board.start()
        data = port.read(10 * 8)
    frame = data[60:70]                           # the 7th frame: tick 1200
    assert frame[:5].hex(" ") == APPENDIX_A["m6"][:14]
    assert frame[9] == 0x45
    assert struct.unpack("<i", frame[5:9])[0] == board.frames()[6, 1]


def test_gain_frames_round_and_refuse():
    assert setup(2).gain_fields(1.001, 0.0) == (1001, 0)       # rounded, not floored (§9)
    assert setup(2).gain_fields(-0.0025, 2.5) == (-3, 2500)    # ties away from zero, as int32()
    with pytest.raises(ValueError, match="whole numbers"):
        setup(1, "calibration").gain_fields(2.5, 6)
    with pytest.raises(ValueError, match="no receiver"):
        setup(6).gain_fields(1, 1)
    with pytest.raises(ValueError, match="Kp must be a finite"):
        setup(2).gain_fields(float("nan"), 1)


# -- the parser and the host against damaged streams -------------------------------------------

def test_parser_slides_one_byte():
    good = [encode_frame(20 * k, k) for k in range(3)]
    p = FrameParser()
    # a 0x53 whose tenth byte is not 0x45 must not cost the frame that starts inside it
    frames = p.feed(b"\x53\x01\x02" + good[0] + good[1][:4])
    assert frames == [(0, 0)] and p.dropped == 3
    assert p.feed(good[1][4:] + good[2]) == [(20, 1), (40, 2)]
    assert p.dropped == 3 and p.frames == 3 and p.pending == 0


def test_host_survives_garbage_a_dropped_byte_and_a_truncated_frame():
    """Over a real pty: the host reads what a damaged line delivers, keeps every whole frame,
    counts the bytes it dropped and the frames the time stamps say are missing, and drops a
    frame that a stray 53 ... 45 made up (its time stamp does not fit)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    frames = [encode_frame(20 * k, 1000 + k) for k in range(13)]
    garbage = b"\x00\x45\xff\x12"
    fake = b"\x53" + struct.pack("<ii", 7, 7) + b"\x45"     # a frame with an impossible stamp
    stream = (frames[0] + frames[1] + garbage + frames[2] + frames[3][:5] + frames[3][6:]
              + frames[4] + frames[5][:6] + frames[6] + fake + frames[7] + frames[8]
              + frames[9] + frames[10] + frames[11] + frames[12])
    try:
        with connect(os.ttyname(slave), module=6, timeout=5) as rig:
            os.write(master, stream)
            trace = rig.read(0.24)
    finally:
        os.close(master)
        os.close(slave)
    kept = [0, 1, 2, 4, 6, 7, 8, 9, 10, 11]
    assert trace.raw[:, 0].tolist() == [20 * k for k in kept]
    assert trace.raw[:, 1].tolist() == [1000 + k for k in kept]
    assert trace.dropped_bytes == len(garbage) + 9 + 6
    assert trace.missing_frames == 2                  # frames 3 and 5
    assert trace.bad_stamps == 1                      # the made-up frame
    np.testing.assert_allclose(trace.t, np.array(kept) * 0.02)


# -- every board's frames decode to what the virtual robot produced ----------------------------

def _check_time(trace, board):
    ticks = board.values()["tick"][:len(trace)]
    np.testing.assert_array_equal(trace.raw[:, 0], f32_stamp(ticks))
    assert np.all(np.diff(ticks) == round(board.setup.period / 1e-4))


def _check_floor(decoded, x, step):
    """decoded = floor(x/step)*step: within one step below the signal, never above."""
    assert np.all(decoded <= x + 1e-9 * max(1.0, abs(step)))
    assert np.all(decoded > x - abs(step) - 1e-9)


def test_module6_frames_are_the_robot_s_force():
    board, trace = run_board(6, read=1.0, frequencies=(2.0,), trial_time=1.0)
    _check_time(trace, board)
    n = len(trace)
    force = board.run.trace.force_meas[0, :n]        # the robot's force at each frame
    _check_floor(trace.force_meas, force, 85.0 / 1000)
    assert trace.raw[:, 1].tolist() == np.floor(force / 85.0 * 1000 + 1e-9).astype(int).tolist()


def test_module1_bode_frames_are_the_robot_s_velocity():
    board, trace = run_board(1, read=1.0, frequencies=(2.0,), trial_time=1.0)
    _check_time(trace, board)
    v = board.run.trace.velocity_meas[0, :len(trace)]
    assert np.ptp(v) > 1.0                             # the sweep moves it
    _check_floor(trace.velocity_meas, v, 1e-3)


def test_module1_bode_test_through_the_board():
    """v_bode.m's recording through a virtual rig: a SweepResult whose log is the board's
    velocity at 0.02 ... 4 s, tracking the 15 rad/s sine at 1 Hz."""
    with virtual(1) as rig:
        sweep = rig.velocity_bode_test(frequencies=(1.0,))
        sent = rig.board.values()
    assert sweep.t_all[0] == pytest.approx(0.02, abs=1e-3) and sweep.t_all.size == 200
    v = sent["velocity_meas"][1:201]
    np.testing.assert_allclose(sweep.y_all, np.floor(v * 1000 + 1e-9) / 1000, atol=1e-12)
    assert 0.8 < sweep.gains[0] < 1.2


@pytest.mark.parametrize("name", ["module4_backdrivable", "module4_pulse", "module5_wall"])
def test_module4_5_frames_are_counts(name):
    s = SETUPS[name]
    pulse = name == "module4_pulse"                   # the first pulse comes at 3 s
    board, trace = run_board(s.module, name, read=3.2 if pulse else 0.9,
                             duration=3.3 if pulse else 1.0)
    assert not trace.timed and trace.dropped_bytes == 0
    n = len(trace)
    tr = board.run.trace
    every = round(s.period / tr.ts)
    hall = -tr.force_meas[0, :n] * 4096 / 85         # Modules 4-6: F = -85/4096 N a count
    counts = tr.theta_a_meas[0, :n] / (2 * math.pi / 64)
    assert every == round(s.period / 1e-4)
    if pulse:
        # 100 V x1000 while the 50 ms pulse lasts (1 % of 5 s, from 3 s): 4 frames at 0.015 s
        t = np.arange(n) * 0.015
        np.testing.assert_array_equal(trace.raw[:, 0],
                                      np.where((t >= 3.0 - 1e-9) & (t < 3.05 - 1e-9), 100000, 0))
        _check_floor(trace.hall, hall, 1e-3)
    else:
        _check_floor(trace.hall, hall, 1e-3)
        k = s.fields[1].k
        _check_floor(trace.encoder, counts, 1 / k)
        np.testing.assert_allclose(trace.signal("theta_a_meas"), tr.theta_a_meas[0, :n],
                                   atol=2 * math.pi / 64 / k + 1e-12)
    assert np.ptp(counts) > 10                        # the hand moves the handle


def test_module5_mass_spring_frames():
    board, trace = run_board(5, "mass_spring", read=0.9, duration=1.0)
    n = len(trace)
    tr = board.run.trace
    idx = np.arange(n) * 100                          # logged at every sample, sent every 0.01 s
    counts = tr.theta_a_meas[0, idx] / (2 * math.pi / 64)
    assert trace.raw[:, 0].tolist() == np.floor(counts + 1e-9).astype(int).tolist()
    block = board.values()["block"][:n]
    assert trace.raw[:, 1].tolist() == np.floor(block).astype(int).tolist()
    assert np.ptp(block) > 1                          # the block follows the handle


@pytest.mark.parametrize("module, name, signal", [(2, None, "force_meas"),
                                                   (1, "calibration", "velocity_meas")])
def test_live_boards_frames_are_the_robot_s(module, name, signal):
    """The two boards with a receiver simulate while they stream: their frames are the
    signals of the run's own Trace (read once the run has ended)."""
    board = VirtualBoard(module, name, speed=FAST, duration=1.0)
    with board, connect(board.port, module, name, timeout=60) as rig:
        board.start()
        trace = rig.read(0.9)
        board.wait()
    n = len(trace)
    x = board.trace.signal(signal)[0, :n]            # logged at the frames' rate
    assert trace.raw.tolist() == board.frames()[:n].tolist()
    _check_floor(trace.signal(signal), x, 1e-3)
    if trace.timed:
        _check_time(trace, board)
    else:                                             # the square wave of 1 to 11 rad/s
        np.testing.assert_array_equal(trace.reference, np.where(np.arange(n) * 0.02 < 2, 11, 1))


def test_module3_board_is_silent_and_the_host_says_why():
    import serial
    with pytest.raises(ValueError, match="no serial link|nothing to connect to"):
        connect("/dev/null", module=3)
    board = VirtualBoard(3, speed=FAST, duration=0.5)
    with board, serial.Serial(board.port, 115200, timeout=0.3) as port:
        board.start()
        assert port.read(10) == b""
    with pytest.raises(ValueError, match="Module 3"):
        lab_run(3)


def test_what_a_board_cannot_do():
    board = VirtualBoard(4, speed=FAST, duration=0.5)
    with board, connect(board.port, module=4) as rig:
        with pytest.raises(ValueError, match="runs on the module6 board"):
            rig.force_bandwidth_sweep(1.0)
        with pytest.raises(ValueError, match="no receiver"):
            rig.set_gains(1.0, 1.0)
    with pytest.raises(ValueError, match="module 4 has no set-up 'wall'"):
        connect("/dev/null", module=4, setup="wall")
    with pytest.raises(ValueError, match="cannot open the serial port"):
        connect("/nonexistent/tty", module=6)


# -- Module 2: a gain change latched as the protocol says -------------------------------------

def test_module2_gains_latch_on_the_status_edge_and_apply_a_step_later():
    from handson_lab.controllers import PI
    from handson_lab.presets import preset
    from handson_lab.robot import simulate

    kp, ki = 1.5, 12.0
    board = VirtualBoard(2, speed=FAST, duration=2.0)
    with board, connect(board.port, module=2, timeout=60) as rig:
        board.start()
        before = rig.read(0.5)
        rig.set_gains(kp, ki)
        after = rig.read(1.2)
        board.stop()
    assert len(board.latches) == 1
    latch = board.latches[0]
    assert (latch.kp, latch.ki) == (kp, ki)           # 1500 and 12000 x 1e-3
    assert latch.applied_at == pytest.approx(latch.latched_at + 0.05)
    # the burst arrived after the host had read 0.5 s; a step that saw it, then one that did not
    assert latch.latched_at >= before.t[-1]
    # the direct run: the same PI, zero until applied_at (integrator from 0), as the preset
    robot = preset("module2_force", kp=kp, ki=ki).robot()
    robot = robot.replace(chain=robot.chain.replace(enable_at=latch.applied_at))
    direct = simulate(robot, PI(kp, ki, "force"), 1.0, 2.0, log_every=200, seed=0)
    t = np.concatenate([before.t, after.t])
    raw = np.concatenate([before.raw[:, 1], after.raw[:, 1]])
    j = np.rint(t / 0.02).astype(int)
    expected = np.floor(direct.force_meas[0, j] * 1000 + 1e-9).astype(int)
    assert j.tolist() == list(range(j.size))          # every frame, from the reset on
    np.testing.assert_array_equal(raw, expected)
    np.testing.assert_allclose(board.values()["force_meas"][:j.size], direct.force_meas[0, j],
                               rtol=0, atol=1e-9)
    moving = t >= latch.applied_at                    # the zero gains held the force until then
    zero = simulate(preset("module2_force", kp=0.0, ki=0.0).robot(), PI(0.0, 0.0, "force"), 1.0,
                    2.0, log_every=200, seed=0)
    np.testing.assert_array_equal(raw[~moving],
                                  np.floor(zero.force_meas[0, j[~moving]] * 1000 + 1e-9))
    assert np.any(raw[moving] != np.floor(zero.force_meas[0, j[moving]] * 1000 + 1e-9))
    # it tracks F_ref = 1 N: at these low gains a slow, lightly damped loop, which swings
    # 0.1-0.3 N about it for seconds, so where it stands at the end depends on the latch's time
    assert abs(np.mean(after.force_meas[-10:]) - 1.0) < 0.35
    ax = after.plot("after the gains")
    assert ax.get_ylabel() == "force_meas (N)" and ax.get_legend().texts[0].get_text() == \
        "after the gains"


def test_module2_gains_sent_at_every_step_are_latched_when_they_stop():
    """A host that delivers a frame at (nearly) every 0.05 s step gives the status a rising
    edge only where a step went without one (serial-protocol.md §1.6): the board latches at
    exactly those steps, and the gains are latched when the host stops. The host's and the
    board's steps are not in lock-step (a loaded machine makes the host miss steps), so the
    edges are read off what the board received at each step."""
    board = VirtualBoard(2, speed=FAST, duration=1.0, gains=(0.0, 0.0))
    with board, connect(board.port, module=2, timeout=60) as rig:
        board.start()
        for _ in range(10):                            # one frame per 0.05 s of board time
            rig.set_gains(2.0, 0.0, repeats=1)
            rig.read(0.04)
        rig.read(0.3)
        board.stop()
    status = [1] + [0 if n else 1 for n in board.frames_per_step]   # 1 before the first step
    edges = [k for k in range(len(board.frames_per_step)) if status[k] == 0 and status[k + 1]]
    assert [round(x.latched_at / RECEIVE_PERIOD) for x in board.latches] == edges
    assert sum(board.frames_per_step) == board.received_frames >= 10
    assert board.latches and board.latches[-1].kp == 2.0


# -- Module 6: the sweep through the board is the direct sweep --------------------------------

def _sweep_through_board(tmp_path, amplitude, frequencies):
    sweep = lab_run(6, amplitude=amplitude, frequencies=frequencies, directory=tmp_path)
    direct = force_bandwidth_sweep(amplitude, frequencies=frequencies, mode="sequential")
    assert np.max(np.abs(sweep.gains_db - direct.gains_db)) < 0.01
    np.testing.assert_array_equal(sweep.t_all, direct.t_all)
    path = tmp_path / ("BW_1_-1.5.mat" if amplitude == 1 else f"BW_{amplitude:g}_"
                       f"{-1.5 * amplitude:g}.mat")
    mat = scipy.io.loadmat(path)
    n = len(frequencies) * 200
    assert mat["t_all"].shape == mat["f_all"].shape == (n + 1, 1)     # force_bode.m's zero
    assert mat["f_all"][-1, 0] == 0 and mat["vgain"].shape == (len(frequencies), 1)
    back = SweepResult.from_log(path, frequencies=frequencies)
    np.testing.assert_allclose(back.gains, sweep.gains, rtol=1e-12)
    np.testing.assert_allclose(read_bode_log(path).vgain, sweep.gains, rtol=1e-12)
    return sweep, path


def test_module6_sweep_through_the_board_few_frequencies(tmp_path):
    _, path = _sweep_through_board(tmp_path, 2.0, (9.0,))
    with pytest.raises(ValueError, match="exists"):   # never over an existing log
        lab_run(6, amplitude=2.0, frequencies=(9.0,), directory=tmp_path)
    assert path.exists()


def test_module6_full_sweep_through_the_board(tmp_path):
    """The 24 trials of LAUNCH.m (97.1 s of board time, simulated twice: about 3 min)."""
    sweep, _ = _sweep_through_board(tmp_path, 1.0, tuple(0.5 * k for k in range(1, 25)))
    assert sweep.frequencies.size == 24


def test_a_late_host_is_told():
    """In real time (the default speed), a host that opens the port 0.5 s after the board's
    reset has missed the sweep's start."""
    board = VirtualBoard(6, frequencies=(1.0,), trial_time=1.0)
    with board:
        board.start()
        time.sleep(0.5)
        with connect(board.port, module=6) as rig:     # pyserial flushes what was waiting
            with pytest.raises(ValueError, match="had begun before the host"):
                rig.force_bandwidth_sweep(1.0, frequencies=(1.0,), trial_time=1.0)


# -- the command ------------------------------------------------------------------------------

def test_board_command_serves_a_pty(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "handson_lab.cli", "board", "--module", "2",
                             "--pty", "--fast", "--duration", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/")
        with connect(path, module=2, timeout=60) as rig:
            trace = rig.read(0.3)
        assert len(trace) >= 10 and trace.timed
    finally:
        proc.terminate()
        proc.wait(30)


def test_board_command_errors():
    out = subprocess.run([sys.executable, "-m", "handson_lab.cli", "board", "--module", "4",
                          "--setup", "wall", "--pty"], capture_output=True, text=True)
    assert out.returncode == 2 and "module 4 has no set-up 'wall'" in out.stderr
    assert "Traceback" not in out.stderr
