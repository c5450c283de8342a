"""The virtual robot's per-sample loop, compiled: sensors, signal chain, controller, plant.

:func:`handson_lab.robot.simulate` prepares a run (the time grid, the inputs, the plant's exact
zero-order-hold matrices, the controller's matrices) and hands it to :func:`run`, which steps
every trial of the batch through every 0.1 ms sample in compiled code (numba ``@njit``). One
sample ``k`` of one trial, in the order the board runs it:

1. encoder: the rotor angle in counts, ``floor`` of it with the encoder quantization;
2. Hall sensor: the deflection reading in sensor steps (the noise and the sensor's raw offset
   already added), rounded with the force quantization, auto-zeroed (the mean of the first
   ``auto_zero`` samples subtracted from then on; with the gate, forced to 0 until then);
3. the 1 kHz task, every ``hold`` samples: the force filter's output through the dead zone,
   held; with the slow task's delay the controller gets the hold before; the telemetry's copy
   lags a sample; with the force loop gated, the controller reads 0 until the enable;
4. the capture unit: at each encoder edge (timed by interpolation between samples), the
   counts over the time of the last ``capture_counts`` edges;
5. controller: the fused linear controller over the measurements (and, for the one-sided
   wall, its spring and damper law in front of it); or, on the slower path, a Python
   function called once a sample with every trial's measurements;
6. amplifier: the enable, the voltage clipped to +-v_max; applied a sample later with the
   computation delay;
7. plant: ``x[k+1] = Ad x + b_V V + b_f tau_f + B_env env`` with the creep-band friction
   ``tau_f`` from the rotor speed at ``k``, then the sensors' filters (velocity estimate,
   force filter) step.

The working vector of a trial (one row of ``v``) holds the quantities where
:class:`~handson_lab.robot.layout._Layout` says; the trace's measurements are linear in it.

Compiled code is cached on disk (``cache=True``): next to this file in ``__pycache__``, or,
where the installation is read-only, in numba's user-wide cache (``NUMBA_CACHE_DIR`` chooses
another folder; :func:`cache_folder` says which). The engine compiles (or loads) everything
when it is first imported, with a one-line message when it has to compile.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
from collections import namedtuple
from pathlib import Path

import numpy as np


def _writable(folder: Path) -> bool:
    """True if files can be made in ``folder`` (made if missing), as numba's cache tries it."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def cache_folder() -> Path:
    """Where the compiled loop is cached: ``NUMBA_CACHE_DIR`` if set; else ``__pycache__`` next
    to this file if it can be written (an editable or a user's own installation); else, for a
    read-only installation, ``$XDG_CACHE_HOME/handson_lab`` (``~/.cache/handson_lab``), or a
    folder of the temporary directory if not even that can be written."""
    chosen = os.environ.get("NUMBA_CACHE_DIR")
    if chosen:
        return Path(chosen)
    here = Path(__file__).resolve().parent / "__pycache__"
    if _writable(here):
        return here
    user = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "handson_lab"
    if _writable(user):
        return user
    return Path(tempfile.gettempdir()) / f"handson_lab-numba-{os.getuid()}"


def _use_cache_folder() -> None:
    """Point numba at :func:`cache_folder` if it is not the in-tree one (before the
    ``@njit(cache=True)`` decorators below read numba's configuration)."""
    folder = cache_folder()
    if folder.name == "__pycache__" and folder.parent == Path(__file__).resolve().parent:
        return
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    if "numba" in sys.modules:                      # imported already: its config is read
        from numba.core import config
        config.CACHE_DIR = str(folder)


_use_cache_folder()
from numba import njit  # noqa: E402  (after the cache folder is chosen)

# the loop's entry points (Loop, run, sense_all, advance_all, cached) are the engine's; the
# cache's folder is what a user may want to know
__all__ = ["cache_folder"]

#: The loop's fixed numbers: where each quantity sits in a trial's working vector (see
#: ``_Layout``), which switches are on, and the chain's durations in samples.
Loop = namedtuple("Loop", [
    # layout of the working vector
    "nx", "counts_prev", "velocity", "c0", "nxc", "applied_prev", "deflection", "hall_filter",
    "reading", "capture", "edge_time", "angle_prev", "angle", "angle_step", "late", "logged",
    "steps", "fric_sign", "applied", "counts", "command", "reference", "noise_next",
    "disturbance", "env0", "n_env", "n_state", "i_angle", "i_speed",
    # switches
    "delay", "quant_e", "quant_f", "sat", "fric", "filt", "plain", "slow_delay", "tel_lag",
    "gate_force", "capture_on", "zero_gate", "wall", "wall_filtered",
    # durations in samples, log and check periods
    "n_hold", "n_en", "n_gate", "n_cal", "window", "log_every", "check_every",
    # numbers
    "q", "ts", "fa", "fb", "clip", "omega_s", "step", "dz", "wall_a", "wall_b",
])


# Every function here runs without numba's reference counting (_nrt=False): the loop allocates
# nothing, and the counting of the array views passed between these functions cost about 700 ns
# a sample, fifteen times the sample's own arithmetic (measured on the Module 6 chain).
@njit(cache=True, inline="always", _nrt=False)
def _dead_zone(x, width):
    """Simulink's Dead Zone: 0 inside +-width, ``x -+ width`` outside (-0.0 made 0.0)."""
    return math.copysign(max(abs(x) - width, 0.0), x) + 0.0


@njit(cache=True, inline="always", _nrt=False)
def _sense(k, b, L, row, inputs, zero_sum, zero, ring, phase):
    """Steps 1 to 4 of sample ``k`` for trial ``b`` (working vector ``row``), in place;
    ``phase`` is ``k % n_hold`` (kept by the caller as a counter: a division costs more than
    the rest of a sample)."""
    row[L.counts] = math.floor(row[L.angle]) if L.quant_e else row[L.angle]
    s = row[L.steps]
    if L.quant_f:
        s = np.rint(s)
    if L.n_cal > 0:                                 # auto-zero: the mean of the first n_cal
        if k < L.n_cal:                             # samples, held from n_cal on
            zero_sum[b] += s
            if k == L.n_cal - 1:
                zero[b] = zero_sum[b] / L.n_cal
            if L.zero_gate:                         # the reading forced to 0 until then
                s = 0.0
        else:
            s -= zero[b]
    row[L.steps] = s
    ref, noise, dist, env = inputs                  # as given: (samples or 1, trials or 1)
    row[L.reference] = ref[k, b if ref.shape[1] > 1 else 0]
    row[L.noise_next] = noise[k + 1, b if noise.shape[1] > 1 else 0] \
        if k + 1 < noise.shape[0] else 0.0         # the next sample's, in sensor steps
    row[L.disturbance] = dist[k if dist.shape[0] > 1 else 0, b if dist.shape[1] > 1 else 0]
    for i in range(L.n_env):
        row[L.env0 + i] = env[k, i]
    if L.tel_lag and phase < 2:                     # the telemetry's copy: one sample old
        row[L.logged] = row[L.reading]
    if not L.plain and phase == 0:                  # the 1 kHz task: filtered, dead zone, held
        if L.slow_delay:                            # its last hold, now
            row[L.late] = row[L.reading]
        src = row[L.hall_filter] if L.filt else row[L.steps]
        row[L.reading] = _dead_zone(src, L.dz) if L.dz != 0.0 else src
        if not L.slow_delay:
            row[L.late] = row[L.reading]
    if L.gate_force and k < L.n_gate:
        row[L.late] = 0.0
    if L.capture_on:                                # the capture unit
        counts = row[L.counts]
        dcnt = counts - row[L.counts_prev]
        if not L.quant_e:                           # no counts, no edges: the exact difference
            row[L.capture] = dcnt
        elif dcnt != 0.0:
            # the last count boundary crossed (the new count going up, the one above it going
            # down) and its time after sample k - 1, in samples, by linear interpolation
            level = counts + (1.0 if dcnt < 0.0 else 0.0) - row[L.angle_prev]
            frac = level / row[L.angle_step]
            W = L.window
            if W == 1:
                row[L.capture] = dcnt / (frac - row[L.edge_time])
                row[L.edge_time] = frac
            else:                                   # ring[b, j] = (time, count) j edges back
                t_edge = frac + (k - 1)
                row[L.capture] = (counts - ring[b, W - 1, 1]) / (t_edge - ring[b, W - 1, 0])
                for j in range(W - 1, 0, -1):
                    ring[b, j, 0] = ring[b, j - 1, 0]
                    ring[b, j, 1] = ring[b, j - 1, 1]
                ring[b, 0, 0] = t_edge
                ring[b, 0, 1] = counts


@njit(cache=True, inline="always", _nrt=False)
def _command(b, L, row, cA, cBr, cBv, cC, cDr, cDv, cols, wk, wc, wx, wv, wall_state, xc_next):
    """Step 5 with the compiled controller: the command (V) of trial ``b``; its next states
    into ``xc_next[b]``."""
    bc = b if cDr.shape[0] > 1 else 0
    r = row[L.reference]
    if L.wall:                                      # F_ref = (x <= r)*(k*(r - x) - c*v)
        x = 0.0
        speed = 0.0
        for j in range(cols.shape[0]):
            x += wx[j] * row[cols[j]]
            speed += wv[j] * row[cols[j]]
        if L.wall_filtered:                         # the original filter on the speed
            filtered = L.wall_a * wall_state[b, 0] + L.wall_b * wall_state[b, 1]
            wall_state[b, 1] = speed
            wall_state[b, 0] = filtered
            speed = filtered
        pen = r - x
        stiffness = wk[b if wk.shape[0] > 1 else 0]
        damping = wc[b if wc.shape[0] > 1 else 0]
        r = stiffness * pen - damping * speed if pen >= 0.0 else 0.0
    u = cDr[bc] * r
    for j in range(cols.shape[0]):
        u += cDv[bc, j] * row[cols[j]]
    for i in range(L.nxc):
        u += cC[bc, i] * row[L.c0 + i]
    for i in range(L.nxc):
        acc = cBr[bc, i] * r
        for j in range(L.nxc):
            acc += cA[bc, i, j] * row[L.c0 + j]
        for j in range(cols.shape[0]):
            acc += cBv[bc, i, j] * row[cols[j]]
        xc_next[b, i] = acc
    return u + row[L.disturbance]


@njit(cache=True, inline="always", _nrt=False)
def _advance(k, b, L, u, row, Ad, b_volts, b_fric, b_env, c_defl, xc_next, z, log, j):
    """Steps 6 and 7 of sample ``k`` for trial ``b``, command ``u`` (V), and the log's entry
    ``j`` if this sample is logged (else ``j`` < 0)."""
    off = k < L.n_en and not L.gate_force          # the loop is enabled at enable_at
    if off:
        u = 0.0
    row[L.applied] = min(max(u, -L.clip), L.clip) if L.sat else u
    if L.fric:                                      # the friction's sign, scaled to the clip
        row[L.fric_sign] = min(max(row[L.fric_sign], -L.clip), L.clip)
    if j >= 0:
        row[L.command] = u
        for i in range(row.shape[0]):
            log[b, j, i] = row[i]
    # plant (exact zero-order hold), then the sensors' filters and the chain's memories
    volts = row[L.applied_prev] if L.delay else row[L.applied]
    nx = L.nx
    for i in range(nx):
        acc = b_volts[i] * volts
        for j in range(nx):
            acc += Ad[i, j] * row[j]
        if L.fric:
            acc += b_fric[i] * row[L.fric_sign]
        for j in range(L.n_env):
            acc += b_env[i, j] * row[L.env0 + j]
        z[i] = acc
    deflection = 0.0
    for i in range(nx):
        row[i] = z[i]
        deflection += c_defl[i] * z[i]
    row[L.deflection] = deflection
    row[L.velocity] = L.fa * row[L.velocity] + \
        (L.fb * L.q / L.ts) * (row[L.counts] - row[L.counts_prev])
    row[L.counts_prev] = row[L.counts]
    for i in range(L.nxc):                          # held at zero while the loop is off
        row[L.c0 + i] = 0.0 if off else xc_next[b, i]
    if L.delay:
        row[L.applied_prev] = row[L.applied]
    if L.filt:                                      # b/(z - a) on the zeroed counts of k
        row[L.hall_filter] = L.fa * row[L.hall_filter] + L.fb * row[L.steps]
    row[L.edge_time] -= 1.0                         # one sample further in the past
    angle = row[L.i_angle] / L.q
    row[L.angle_step] = angle - row[L.angle]
    row[L.angle_prev] = row[L.angle]
    row[L.angle] = angle
    row[L.steps] = deflection / L.step + row[L.noise_next]
    row[L.fric_sign] = row[L.i_speed] * (L.clip / L.omega_s)


@njit(cache=True, inline="always", _nrt=False)
def _diverged(row, bounds):
    """True if a state is out of its bounds (or not finite)."""
    for i in range(bounds.shape[0]):
        if not abs(row[i]) <= bounds[i]:            # NaN is out of bounds too
            return True
    return False


@njit(cache=True, _nrt=False)
def run(L, v, inputs, plant, ctrl, wall, state, log, bounds, diverged):
    """Every sample of every trial with the compiled controller, one trial after the other.
    A trial that diverges stops (its log rests at zero from there). Returns the samples run:
    all of them, or where the last trial diverged if all did."""
    Ad, b_volts, b_fric, b_env, c_defl = plant
    cA, cBr, cBv, cC, cDr, cDv, cols = ctrl
    wk, wc, wx, wv = wall
    zero_sum, zero, ring, wall_state, xc_next, z = state
    B, K = v.shape[0], inputs[0].shape[0]
    for b in range(B):
        row = v[b]
        phase = logged = checked = j = 0            # k % n_hold, % log_every, % check_every
        for k in range(K):
            _sense(k, b, L, row, inputs, zero_sum, zero, ring, phase)
            u = _command(b, L, row, cA, cBr, cBv, cC, cDr, cDv, cols, wk, wc, wx, wv,
                         wall_state, xc_next)
            _advance(k, b, L, u, row, Ad, b_volts, b_fric, b_env, c_defl, xc_next, z, log,
                     j if logged == 0 else -1)
            if logged == 0:
                j += 1
            checked += 1
            if (checked == L.check_every or k == K - 1) and _diverged(row, bounds):
                diverged[b] = k + 1
                break
            if checked == L.check_every:
                checked = 0
            phase = 0 if phase == L.n_hold - 1 else phase + 1
            logged = 0 if logged == L.log_every - 1 else logged + 1
    return _samples_run(K, diverged)


@njit(cache=True, _nrt=False)
def _samples_run(K, diverged):
    """K, or the sample where the last trial diverged if every trial did."""
    last = 0
    for b in range(diverged.shape[0]):
        if diverged[b] < 0:
            return K
        last = max(last, diverged[b])
    return last


@njit(cache=True, _nrt=False)
def sense_all(k, L, v, inputs, state, diverged):
    """Steps 1 to 4 of sample ``k`` for every trial alive (the Python controller's path)."""
    zero_sum, zero, ring, wall_state, xc_next, z = state
    phase = k % L.n_hold
    for b in range(v.shape[0]):
        if diverged[b] < 0:
            _sense(k, b, L, v[b], inputs, zero_sum, zero, ring, phase)


@njit(cache=True, _nrt=False)
def advance_all(k, K, L, u, v, plant, state, log, bounds, diverged):
    """Steps 6 and 7 of sample ``k`` of ``K`` for every trial alive, commands ``u`` (V, the
    disturbance added), and the divergence check. Returns how many trials are alive."""
    Ad, b_volts, b_fric, b_env, c_defl = plant
    zero_sum, zero, ring, wall_state, xc_next, z = state
    j = k // L.log_every if k % L.log_every == 0 else -1
    check = (k + 1) % L.check_every == 0 or k == K - 1
    alive = 0
    for b in range(v.shape[0]):
        if diverged[b] < 0:
            row = v[b]
            _advance(k, b, L, u[b], row, Ad, b_volts, b_fric, b_env, c_defl, xc_next, z, log, j)
            if check and _diverged(row, bounds):
                diverged[b] = k + 1
            else:
                alive += 1
    return alive


def cached() -> bool:
    """True if the compiled loops are in the disk cache (the indexes of both paths' entry
    points are there)."""
    folder, tag = Path(run.stats.cache_path), f"py{sys.version_info[0]}{sys.version_info[1]}"
    return all((folder / f"{Path(__file__).stem}.{f.__name__}-"
                         f"{f.py_func.__code__.co_firstlineno}.{tag}.nbi").exists()
               for f in (run, sense_all, advance_all))
