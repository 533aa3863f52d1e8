"""The vehicle behind the DBW emulator, behind a small interface (`Plant`).

`EstopPlant` is estop's own simulator (`estop.Plant`, the dynamic bicycle model of eq. 1-4 with
Fiala tyres, load transfer and the 70/30 brake split) with the drive-by-wire actuators of
`estop.PlantSettings.dbw()`: steering 0.05 s lag + 0.02 s delay at the vehicle's rate limit,
brake torque 0.1 s lag + 0.02 s delay. It is the car the path-tracking test stops.

`KinematicPlant` is a kinematic single-track model with first-order brake and steering
actuators: enough to check the gateway's behaviour (it stops, it stays straight), not its
tracking accuracy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import estop


@dataclass(frozen=True)
class Actuation:
    """What the DBW modules apply (SI units)."""

    brake_torque: float  # N·m, >= 0 (0 when the brake module is disabled)
    throttle: float  # 0-1
    steering_wheel_angle: float | None  # rad; None: the module is disabled (wheel held)


@dataclass(frozen=True)
class VehicleState:
    """What the sensors report (world frame, SI units)."""

    x: float
    y: float
    heading: float
    speed: float
    yaw_rate: float
    steering_wheel_angle: float
    brake_torque: float


class Plant(Protocol):
    """A vehicle model the DBW emulator drives."""

    def step(self, dt: float, actuation: Actuation) -> None: ...

    def state(self) -> VehicleState: ...


@dataclass
class KinematicPlant:
    """Kinematic bicycle with actuator lags. MKZ values: mass 1857 kg, wheelbase 2.85 m,
    wheel radius 0.334 m, steering ratio 14.8, brake efficiency 0.85."""

    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0
    speed: float = 13.4
    steering_wheel_angle: float = 0.0
    brake_torque: float = 0.0
    mass: float = 1857.0
    wheelbase: float = 2.85
    wheel_radius: float = 0.334
    steering_ratio: float = 14.8
    brake_efficiency: float = 0.85
    brake_time_constant: float = 0.1
    max_throttle_accel: float = 2.0
    max_steering_wheel_rate: float = math.radians(500.0)
    _yaw_rate: float = 0.0

    def step(self, dt: float, actuation: Actuation) -> None:
        # Brake torque follows the request with a first-order lag.
        alpha = min(1.0, dt / self.brake_time_constant)
        self.brake_torque += alpha * (actuation.brake_torque - self.brake_torque)
        if actuation.steering_wheel_angle is not None:
            step = self.max_steering_wheel_rate * dt
            delta = actuation.steering_wheel_angle - self.steering_wheel_angle
            self.steering_wheel_angle += max(-step, min(step, delta))
        decel = self.brake_torque * self.brake_efficiency / (self.mass * self.wheel_radius)
        accel = actuation.throttle * self.max_throttle_accel - decel
        self.speed = max(0.0, self.speed + accel * dt)
        road_wheel = self.steering_wheel_angle / self.steering_ratio
        self._yaw_rate = self.speed * math.tan(road_wheel) / self.wheelbase
        self.heading += self._yaw_rate * dt
        self.x += self.speed * math.cos(self.heading) * dt
        self.y += self.speed * math.sin(self.heading) * dt

    def state(self) -> VehicleState:
        return VehicleState(
            x=self.x,
            y=self.y,
            heading=self.heading,
            speed=self.speed,
            yaw_rate=self._yaw_rate,
            steering_wheel_angle=self.steering_wheel_angle,
            brake_torque=self.brake_torque,
        )


@dataclass
class EstopPlant:
    """estop's plant with DBW-like actuators (see the module documentation).

    The brake torque the DBW applies is the total wheel torque, reaching the road scaled by
    `brake_efficiency`; the throttle gives up to `max_throttle_torque` at the front axle. A
    disabled steering module (`steering_wheel_angle` None) keeps the last commanded angle.
    `step` takes any `dt` (the emulator steps to the frames' timestamps); the plant sub-steps
    at most 2 ms.
    """

    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0
    speed: float = 13.4
    brake_efficiency: float = 0.85
    max_throttle_torque: float = 1240.0  # N·m: 2 m/s² for the MKZ
    tire: str = "fiala"
    mu: float = 1.0
    _plant: estop.Plant | None = None
    _steering: float = 0.0  # road-wheel angle commanded, rad

    def __post_init__(self) -> None:
        settings = estop.PlantSettings.dbw(brake_efficiency=self.brake_efficiency, tire=self.tire)
        tau_s, rate_s, delay_s = settings.steering
        tau_t, rate_t, delay_t = settings.torque
        self._plant = estop.Plant(
            speed=self.speed,
            position=[self.x, self.y],
            heading=self.heading,
            mu=self.mu,
            brake_efficiency=self.brake_efficiency,
            tire=self.tire,
            steering_time_constant=tau_s,
            steering_rate_limit=rate_s,
            steering_delay=delay_s,
            torque_time_constant=tau_t,
            torque_rate_limit=rate_t,
            torque_delay=delay_t,
            max_substep=settings.max_substep,
        )
        self.vehicle = self._plant.vehicle

    @property
    def plant(self) -> estop.Plant:
        assert self._plant is not None
        return self._plant

    def step(self, dt: float, actuation: Actuation) -> None:
        if dt <= 0.0:
            return
        if actuation.steering_wheel_angle is not None:
            self._steering = actuation.steering_wheel_angle / self.vehicle.steering_ratio
        torque = actuation.throttle * self.max_throttle_torque - actuation.brake_torque
        self.plant.step(dt, self._steering, torque)

    def state(self) -> VehicleState:
        s = self.plant.state
        x, y = s.position
        return VehicleState(
            x=x,
            y=y,
            heading=s.heading,
            speed=max(0.0, s.vx),
            yaw_rate=s.yaw_rate,
            steering_wheel_angle=s.steering_angle * self.vehicle.steering_ratio,
            brake_torque=max(0.0, -s.wheel_torque),
        )
