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
* insoles: vGRF · (1 + gain) + white, gain ~ N(0, grf_gain) per foot, clipped at >= 0; CoP
  white noise cop_white_m on frames in contact; contact is passed through exactly (no flicker).
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from services.body import rotations as rot
from services.sensors.synth import GRAVITY, SENSOR_KEYS, second_difference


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
    grf_gain: float = Field(0.03, ge=0, description="per-foot force gain error, fraction")
    grf_white_n: float = Field(5.0, ge=0, description="force white noise, N")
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

        mis = rot.axis_angle_to_quat(rng.normal(0.0, self.misalign_deg * deg, (S, 3)))
        steps = rng.normal(0.0, 1.0, (T, S, 3)) * np.sqrt(dt) * deg
        steps[..., :2] *= self.drift_tilt_deg_rt_s
        steps[..., 2] *= self.drift_yaw_deg_rt_s
        steps[0] = 0.0
        drift = rot.axis_angle_to_quat(np.cumsum(steps, axis=0))
        ori_noisy = rot.quat_normalize(rot.quat_mul(rot.quat_mul(drift, ori), mis[None]))

        offset = rng.normal(0.0, self.mount_offset_m, (S, 3)) + _walk(
            rng, self.mount_rw_m_rt_s, dt, (T, S, 3)
        )
        acc_noisy = acc + second_difference(rot.quat_apply(ori, offset), fps)
        g = np.array([0.0, 0.0, GRAVITY])
        acc_noisy = rot.quat_apply(drift, acc_noisy + g) - g
        sensor_err = _walk(rng, self.acc_bias_rw, dt, (T, S, 3)) + rng.normal(
            0.0, self.acc_white, (T, S, 3)
        )
        acc_noisy = acc_noisy + rot.quat_apply(ori_noisy, sensor_err)

        gain = 1.0 + rng.normal(0.0, self.grf_gain, (grf.shape[1],))
        grf_noisy = np.maximum(grf * gain + rng.normal(0.0, self.grf_white_n, grf.shape), 0.0)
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
