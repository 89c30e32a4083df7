"""Sensor noise for synthetic sessions, after GlobalPose's recipe (DESIGN §6).

Applied to the clean arrays of `synth.clean_signals`, per sequence:

* orientation: imu_ori = D_t ⊗ R_segment ⊗ M. M is the residual sensor-to-segment rotation left
  after calibration (constant; each axis-angle component ~ N(0, misalign_deg)). D_t is the
  heading/tilt drift of the device's orientation filter: world-axis angles that random-walk
  from zero (the calibration instant) with drift_yaw_deg_rt_s about z and drift_tilt_deg_rt_s
  about x and y.
* acceleration: the device computes free acceleration with its drifted orientation, so
  gravity leaks in, a = D_t (a_true + g ẑ) − g ẑ; the sensor also sits off the modelled point
  by a mounting offset (constant ~ N(0, mount_offset_m) per axis in the segment frame, plus a
  random walk mount_rw_m_rt_s), whose motion is differenced like the point's; accelerometer
  white noise acc_white and a bias random walk acc_bias_rw (from zero) act in the sensor frame.
  Watches and foot pods sit further off the modelled point than that: wrist_mount_m and
  foot_mount_m add a constant offset per axis (a watch a few cm up the forearm and on its
  back, a foot IMU on the instep or laces), wrist_misalign_deg a strap rotation and
  foot_misalign_deg a pod's rotation on the shoe (its yaw turns the feet's mean forward axis,
  the network's heading frame, off the walking direction, as an asymmetric foot progression
  angle does).
* skin motion: the sensor sits on soft tissue that moves against the bone, a damped spring
  (SKIN_HZ, SKIN_DAMPING) driven by the segment's acceleration whose static sag is |N(0,
  skin_m_per_g)| per g, per sensor and axis; the sensor point moves by that displacement and
  tilts by it over SKIN_LEVER_M about a random horizontal axis.
* insoles: vGRF · (1 + gain(t)) + drift(t) + white, gain(t) = N(0, grf_gain) per foot plus a
  random walk grf_gain_drift_rt_s, drift(t) an offset random walk grf_drift_n_rt_s (sensor
  creep and temperature); with probability grf_saturation_prob a foot's cells saturate at
  U(SATURATION_RANGE) × that foot's peak (a hard ceiling); clipped at >= 0. CoP white noise
  cop_white_m on frames in contact; contact is passed through exactly (no flicker).
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy import signal

from services.body import rotations as rot
from services.sensors.synth import SENSOR_KEYS
from services.signals import GRAVITY, second_difference

WRISTS, FEET = (0, 1), (2, 3)  # sensor indices in SENSOR_NAMES order
SKIN_HZ = 12.0  # soft-tissue resonance of a strapped sensor
SKIN_DAMPING = 0.4
SKIN_LEVER_M = 0.05  # tilt of the sensor per skin displacement: displacement / lever (rad)
SATURATION_RANGE = (0.75, 0.95)  # saturated cells' ceiling, fraction of the foot's peak vGRF


class NoiseModel(BaseModel):
    """Noise parameters; every field is a standard deviation (0 switches that term off)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    misalign_deg: float = Field(2.0, ge=0, description="residual sensor-to-segment, per axis")
    drift_yaw_deg_rt_s: float = Field(0.3, ge=0, description="heading random walk, deg/√s")
    drift_tilt_deg_rt_s: float = Field(0.03, ge=0, description="tilt random walk, deg/√s")
    acc_white: float = Field(0.05, ge=0, description="accelerometer white noise, m/s²")
    acc_bias_rw: float = Field(0.005, ge=0, description="accelerometer bias walk, m/s²/√s")
    mount_offset_m: float = Field(0.005, ge=0, description="constant mounting offset, m")
    mount_rw_m_rt_s: float = Field(0.001, ge=0, description="mounting offset walk, m/√s")
    wrist_mount_m: float = Field(0.015, ge=0, description="watch offset, m per axis")
    foot_mount_m: float = Field(0.02, ge=0, description="foot IMU offset, m per axis")
    wrist_misalign_deg: float = Field(4.0, ge=0, description="watch strap rotation, per axis")
    foot_misalign_deg: float = Field(6.0, ge=0, description="foot pod rotation, per axis")
    skin_m_per_g: float = Field(0.002, ge=0, description="soft-tissue sag per g of acceleration")
    grf_gain: float = Field(0.03, ge=0, description="per-foot force gain error, fraction")
    grf_white_n: float = Field(5.0, ge=0, description="force white noise, N")
    grf_gain_drift_rt_s: float = Field(0.003, ge=0, description="force gain walk, 1/√s")
    grf_drift_n_rt_s: float = Field(1.0, ge=0, description="force offset walk, N/√s")
    grf_saturation_prob: float = Field(0.3, ge=0, le=1, description="P(a foot saturates)")
    cop_white_m: float = Field(0.003, ge=0, description="CoP white noise, m")

    def apply(
        self, arrays: dict[str, np.ndarray], rng: np.random.Generator
    ) -> dict[str, np.ndarray]:
        """A noisy copy of clean session arrays (keys synth.SENSOR_KEYS); the input is kept."""
        time, ori, acc, grf, cop, contact = _checked(arrays)
        T = len(time)
        dt = float(np.median(np.diff(time))) if T > 1 else 1.0
        fps = 1.0 / dt
        S = ori.shape[1]
        deg = np.pi / 180.0

        mis_aa = rng.normal(0.0, self.misalign_deg * deg, (S, 3))
        mis_aa[list(WRISTS)] += rng.normal(0.0, self.wrist_misalign_deg * deg, (2, 3))
        mis_aa[list(FEET)] += rng.normal(0.0, self.foot_misalign_deg * deg, (2, 3))
        mis = rot.axis_angle_to_quat(mis_aa)
        steps = rng.normal(0.0, 1.0, (T, S, 3)) * np.sqrt(dt) * deg
        steps[..., :2] *= self.drift_tilt_deg_rt_s
        steps[..., 2] *= self.drift_yaw_deg_rt_s
        steps[0] = 0.0
        drift = rot.axis_angle_to_quat(np.cumsum(steps, axis=0))
        ori_noisy = rot.quat_normalize(rot.quat_mul(rot.quat_mul(drift, ori), mis[None]))

        mount = rng.normal(0.0, self.mount_offset_m, (S, 3))
        mount[list(WRISTS)] += rng.normal(0.0, self.wrist_mount_m, (2, 3))
        mount[list(FEET)] += rng.normal(0.0, self.foot_mount_m, (2, 3))
        skin = _skin_displacement(acc, self.skin_m_per_g, fps, rng)
        wobble = rot.axis_angle_to_quat(np.cross(_horizontal_axes(rng, S), skin) / SKIN_LEVER_M)
        ori_noisy = rot.quat_normalize(rot.quat_mul(wobble, ori_noisy))
        offset = mount + _walk(rng, self.mount_rw_m_rt_s, dt, (T, S, 3))
        acc_noisy = acc + second_difference(rot.quat_apply(ori, offset) + skin, fps)
        g = np.array([0.0, 0.0, GRAVITY])
        acc_noisy = rot.quat_apply(drift, acc_noisy + g) - g
        sensor_err = _walk(rng, self.acc_bias_rw, dt, (T, S, 3)) + rng.normal(
            0.0, self.acc_white, (T, S, 3)
        )
        acc_noisy = acc_noisy + rot.quat_apply(ori_noisy, sensor_err)

        gain = 1.0 + rng.normal(0.0, self.grf_gain, (grf.shape[1],))
        gain = gain + _walk(rng, self.grf_gain_drift_rt_s, dt, grf.shape)
        sat = np.where(rng.random(grf.shape[1]) < self.grf_saturation_prob,
                       rng.uniform(*SATURATION_RANGE, grf.shape[1]) * grf.max(axis=0), np.inf)
        grf_noisy = np.minimum(grf, sat) * gain + _walk(rng, self.grf_drift_n_rt_s, dt, grf.shape)
        grf_noisy = np.maximum(grf_noisy + rng.normal(0.0, self.grf_white_n, grf.shape), 0.0)
        on = (contact > 0.5)[..., None]
        cop_noisy = cop + np.where(on, rng.normal(0.0, self.cop_white_m, cop.shape), 0.0)

        return {
            "time": time.copy(),
            "imu_ori": ori_noisy,
            "imu_acc": acc_noisy,
            "insole_grf": grf_noisy,
            "insole_cop": cop_noisy,
            "insole_contact": contact.copy(),
        }


def _walk(rng: np.random.Generator, sigma: float, dt: float, shape: tuple[int, ...]) -> np.ndarray:
    """Gaussian random walk along axis 0 from zero, increments ~ N(0, sigma² dt)."""
    steps = rng.normal(0.0, sigma * np.sqrt(dt), shape)
    steps[0] = 0.0
    return np.cumsum(steps, axis=0)


def _skin_displacement(acc: np.ndarray, sag_per_g: float, fps: float,
                       rng: np.random.Generator) -> np.ndarray:
    """World displacement (T, S, 3) of each sensor on its soft tissue: a damped spring at
    SKIN_HZ driven by the segment's free acceleration, static sag |N(0, sag_per_g)| per g."""
    T, S, _ = acc.shape
    if sag_per_g == 0.0 or T < 2:
        rng.normal(size=(S, 3))  # the same draws whatever the setting
        return np.zeros_like(acc)
    sag = np.abs(rng.normal(0.0, sag_per_g, (S, 3))) / GRAVITY  # m per m/s²
    w = 2.0 * np.pi * SKIN_HZ
    b, a = signal.bilinear([-w * w], [1.0, 2.0 * SKIN_DAMPING * w, w * w], fs=fps)
    a_ref = acc - acc[:1]  # no step at the first frame
    return sag[None] * signal.lfilter(b, a, a_ref, axis=0)


def _horizontal_axes(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random horizontal unit axes (1, n, 3), one per sensor, for the skin tilt."""
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    return np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], axis=-1)[None]


def _checked(arrays: dict[str, np.ndarray]) -> tuple[np.ndarray, ...]:
    """The session arrays in SENSOR_KEYS order, with shapes checked."""
    missing = [k for k in SENSOR_KEYS if k not in arrays]
    if missing:
        raise ValueError(f"noise needs the session arrays {missing}")
    out = [np.asarray(arrays[k], dtype=float) for k in SENSOR_KEYS]
    T = out[0].shape[0]
    expected = {
        "time": (T,),
        "imu_ori": (T, 4, 4),
        "imu_acc": (T, 4, 3),
        "insole_grf": (T, 2),
        "insole_cop": (T, 2, 2),
        "insole_contact": (T, 2),
    }
    for key, arr in zip(SENSOR_KEYS, out, strict=True):
        if arr.shape != expected[key]:
            raise ValueError(f"{key} has shape {arr.shape}; expected {expected[key]}")
    if T > 1 and not np.all(np.diff(out[0]) > 0):
        raise ValueError("time must be strictly increasing")
    return tuple(out)
