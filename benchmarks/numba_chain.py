"""The original Module 6 force loop, signal chain as built, as one plain numba loop: the
compiled reference that ``benchmarks/bench_engine.py`` times the virtual robot against.

:func:`plain_module6_run` does, per trial and per sample, exactly what the update function of
``benchmarks/control_chain.py`` does (read that file's docstring for the eight steps), written
once more as scalar code under ``@njit``: no working vector, no layout, no switches other than
the robot's own, the capture unit's last ``capture_counts`` edges in a ring. It is what a
compiled loop of this chain costs when written for this one chain, so the virtual robot's
general engine (every preset, every block a switch) can be measured against it. Its force
agrees with python-control's to rounding (the benchmark prints the difference).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import control_chain


@njit(cache=True)
def _loop(ref, noise, Ad, b_volts, b_fric, c_defl, ia, iw, q, pulley_rad_per_count, hall_rad,
          fa, fb, n_hold, n_cal, n_en, width, offset, W, vmax, tau_c, omega_s, kpf, kpv,
          hall_n, sat, delay, quant_e, quant_f, fric, ts, logged):
    K, B = ref.shape
    nx = Ad.shape[0]
    x = np.zeros(nx)
    xn = np.zeros(nx)
    edge_t = np.empty(W)
    edge_c = np.empty(W)
    for b in range(B):
        x[:] = 0.0
        edge_t[:] = -math.inf
        edge_c[:] = 0.0
        v_prev = counts_prev = angle_prev = cap = zsum = zero = filt = reading = 0.0
        vnew = vused = 0.0
        ring = 0
        for k in range(K):
            # 1. encoder
            angle = x[ia] / q
            counts = math.floor(angle) if quant_e else angle
            # 2. Hall reading in counts, auto-zeroed
            d = 0.0
            for i in range(nx):
                d += c_defl[i] * x[i]
            raw = (d + noise[k, b]) / hall_rad + offset
            if quant_f:
                raw = np.rint(raw)
            if k < n_cal:
                zsum += raw
                if k == n_cal - 1:
                    zero = zsum / n_cal
                hall = raw
            else:
                hall = raw - zero
            # 3. the 1 kHz task; the telemetry reads the reading of the sample before
            logged[k, b] = reading * hall_n
            if k % n_hold == 0:
                reading = filt - width if filt > width else (
                    filt + width if filt < -width else 0.0)
                on = 1.0 if k >= n_en else 0.0
                vused = vnew
                vnew = on * kpf * (ref[k, b] - reading * hall_n)
            # 5. capture unit over the last W edges
            step = counts - counts_prev
            if not quant_e:
                cap = step
            elif step != 0.0:
                boundary = counts if step > 0 else counts + 1.0
                t_edge = (k - 1) + (boundary - angle_prev) / (angle - angle_prev)
                oldest = (ring + 1) % W
                cap = (counts - edge_c[oldest]) / (t_edge - edge_t[oldest])
                edge_t[oldest] = t_edge
                edge_c[oldest] = counts
                ring = oldest
            counts_prev = counts
            angle_prev = angle
            command = kpv * (vused - cap * pulley_rad_per_count / ts)
            # 6. amplifier, 7. friction, 8. plant and force filter
            applied = min(max(command, -vmax), vmax) if sat else command
            volts = v_prev if delay else applied
            v_prev = applied
            tau = -tau_c * min(max(x[iw] / omega_s, -1.0), 1.0) if fric else 0.0
            for i in range(nx):
                acc = b_volts[i] * volts + b_fric[i] * tau
                for j in range(nx):
                    acc += Ad[i, j] * x[j]
                xn[i] = acc
            x[:] = xn
            filt = fa * filt + fb * hall


def plain_module6_run(robot, refs: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """The telemetry's force (N) at every sample, shape ``(samples, trials)``, of the Module 6
    loop on ``robot`` (its chain must be ``preset("module6")``'s) under the references ``refs``
    (N) and the sensor noise ``noise`` (rad of deflection), both ``(samples, trials)``."""
    control_chain.discrete_module6_loop(robot)              # validates the robot's chain
    from handson_lab.presets import preset

    chain, ni, p = robot.chain, robot.nonideal, robot.params
    gains = preset("module6").gains
    ts = robot.sample_time
    Ad, Bd = robot.discrete
    plant = robot.plant
    fa, fb = robot.velocity_filter()
    logged = np.zeros(refs.shape)
    _loop(np.ascontiguousarray(refs, dtype=float), np.ascontiguousarray(noise, dtype=float),
          np.ascontiguousarray(Ad), np.ascontiguousarray(Bd[:, 0]),
          np.ascontiguousarray(Bd[:, 1]), np.asarray(plant.c_deflection, dtype=float),
          plant.index("theta_a"), plant.index("omega_a"), robot.encoder_step,
          robot.encoder_step / robot.N, control_chain.HALL_N_PER_COUNT * p.Lh / p.kf, fa, fb,
          max(int(round(chain.hold / ts)), 1), int(round(chain.auto_zero / ts)),
          int(round(chain.enable_at / ts)), float(chain.dead_zone), float(chain.hall_offset),
          int(chain.capture_counts), p.v_max, p.tau_c, p.omega_s,
          float(gains["force_kp"][0]), float(gains["velocity_kp"][0]),
          control_chain.HALL_N_PER_COUNT, ni.voltage_saturation, ni.computation_delay,
          ni.encoder_quantization, ni.force_quantization, ni.friction, ts, logged)
    return logged
