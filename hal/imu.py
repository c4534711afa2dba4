"""IMU driver: HIGHRES_IMU (body FRD) -> ImuSample (body FLU).

FRD -> FLU is diag(1, -1, -1) (params/frames.py; written out here). The accelerometer gives specific force: at
rest it reads +g along the body's up axis (FLU z), -g along FRD z. The IMU frame is the root link frame at the
description's flight-controller site (no mounting rotation).
"""
from __future__ import annotations

import math

import numpy as np

from .types import ImuSample, SensorError

HIGHRES_IMU_ACCEL_GYRO = 0b111111  # fields_updated bits: xacc, yacc, zacc, xgyro, ygyro, zgyro


class ImuDriver:
    """Decodes one IMU instance (`imu_id`); values beyond the ranges (rad/s, m/s^2) are garbage, not motion."""

    def __init__(self, imu_id: int = 0, gyro_range: float = 35.0, accel_range: float = 16 * 9.80665):
        if not (gyro_range > 0 and accel_range > 0):
            raise ValueError(f"ImuDriver: ranges must be positive, got gyro {gyro_range}, accel {accel_range}")
        self.imu_id, self.gyro_range, self.accel_range = imu_id, gyro_range, accel_range
        self.reset()

    def reset(self) -> None:
        """Forget the last stamp (a new run of the source)."""
        self.last_t = -math.inf

    def decode(self, msg) -> ImuSample:
        """SensorError (state unchanged) for another instance, missing accel/gyro fields, non-finite or
        out-of-range values, or a stamp not newer than the previous one."""
        return self.decode_fields(msg.time_usec, msg.xacc, msg.yacc, msg.zacc, msg.xgyro, msg.ygyro, msg.zgyro,
                                  msg.fields_updated, msg.id)

    def decode_fields(self, time_usec, xacc, yacc, zacc, xgyro, ygyro, zgyro, fields_updated, imu_id) -> ImuSample:
        """`decode` on the message's fields (the SITL link's fast path passes them straight from the wire)."""
        if imu_id != self.imu_id:
            raise SensorError(f"HIGHRES_IMU: instance id {imu_id}; this driver reads id {self.imu_id}")
        if fields_updated & HIGHRES_IMU_ACCEL_GYRO != HIGHRES_IMU_ACCEL_GYRO:
            raise SensorError(f"HIGHRES_IMU: fields_updated 0x{fields_updated:x} lacks accel and gyro (0x3f)")
        gx, gy, gz = float(xgyro), float(ygyro), float(zgyro)
        ax, ay, az = float(xacc), float(yacc), float(zacc)
        gr, ar = self.gyro_range, self.accel_range
        # plain floats: a few numpy calls would cost more than the whole decode. A NaN fails every
        # comparison, so this one test accepts exactly the finite, in-range samples; `_refuse` says why not.
        if not (-gr <= gx <= gr and -gr <= gy <= gr and -gr <= gz <= gr and -ar <= ax <= ar and -ar <= ay <= ar
                and -ar <= az <= ar):
            self._refuse((gx, gy, gz), (ax, ay, az))
        t = time_usec * 1e-6
        self.accept(t)
        # FRD -> FLU = diag(1, -1, -1) (params.frames.vec_frd_to_flu; the tests compare)
        return ImuSample(t, np.array((gx, -gy, -gz)), np.array((ax, -ay, -az)))

    def accept(self, t: float) -> None:
        """The driver's state for a sample at `t` s that passed the value checks: SensorError (state unchanged)
        unless the stamp is newer than the previous one (the SITL link's frame kernel checks the values,
        hal/sitl_frame.py)."""
        if t <= self.last_t:
            raise SensorError(f"HIGHRES_IMU: stamp {t:.6f} s is not newer than the previous {self.last_t:.6f} s")
        self.last_t = t

    def _refuse(self, g: tuple, a: tuple) -> None:
        """Raise the SensorError for gyro / accel values (FRD) that are non-finite or out of range."""
        if not all(map(math.isfinite, g + a)):
            raise SensorError(f"HIGHRES_IMU: non-finite gyro {list(g)} or accel {list(a)} (FRD)")
        raise SensorError(f"HIGHRES_IMU: gyro {list(g)} or accel {list(a)} (FRD) out of range; allowed: "
                          f"|gyro| <= {self.gyro_range} rad/s, |accel| <= {self.accel_range} m/s^2")
