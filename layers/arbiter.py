"""The vital layer's arbiter (thesis §6.2.4.2): enables and inhibits behaviours, fuses their vectors, and
turns the direction into the world's actuator command (`drive` for Ackermann, `wheels` for differential).

Fusion rules: Wander + AvoidObstacles -> W + avoid_weight * DR (the avoidance weighs more);
AvoidObstacles + GoToTarget -> A + DR; each normalized. Reverse inhibits every other behaviour; Stop
inhibits every one but Reverse. The speed is lowered near obstacles ahead, and the robot stops when one
is within stop_m in front of it; then, unless the rear is blocked too, it backs off in a curve that
swings its nose toward the fused direction until backoff_m is clear ahead (a K-turn: an Ackermann robot
cannot turn on the spot, and the Trinity corridors are too narrow for its U-turn).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from bus import detmath
from bus.r250 import R250
from layers.behaviours import (ZERO, Pose, Reverse, SensorRing, Vector, Wander, angle_of, avoid_obstacles,
                               go_to_target, stop, unit)

BEHAVIOURS = ("stop", "wander", "avoid", "goto", "reverse")


@dataclass(frozen=True)
class ArbiterParams:
    """The robot's actuators and the arbiter's tuning (lengths m, speeds m/s, angles rad).

    kind: "ackermann" or "differential"; wheelbase_m, max_steer_rad (Ackermann), axle_m (differential);
    cruise_speed_mps: the speed in the open; min_speed_frac: the least fraction of it while moving;
    slow_down_m: clearance ahead below which the speed falls linearly to that fraction at stop_m, where
    the robot stops; front_rad: half-angle of the sensors that measure the clearance ahead;
    influence_m, repulsion_gain, avoid_sector_rad: AvoidObstacles' field; avoid_weight: its weight
    against Wander; steer_gain: steering angle per radian of heading error (Ackermann);
    turn_gain_per_s, max_turn_rate_rad_s: turn rate per radian of heading error and its limit
    (differential); arrive_m: a final target this close stops the robot; backoff_m: the clearance ahead
    that ends a back-off, rear_clearance_m: the clearance behind that ends it (or forbids it),
    backoff_speed_mps: its speed.
    """

    kind: str
    wheelbase_m: float
    max_steer_rad: float
    axle_m: float
    cruise_speed_mps: float
    min_speed_frac: float
    slow_down_m: float
    stop_m: float
    front_rad: float
    influence_m: float
    repulsion_gain: float
    avoid_sector_rad: float
    avoid_weight: float
    steer_gain: float
    turn_gain_per_s: float
    max_turn_rate_rad_s: float
    arrive_m: float
    backoff_m: float
    rear_clearance_m: float
    backoff_speed_mps: float


@dataclass(frozen=True)
class Target:
    """The functional layer's current target: position (m) and whether it is the last one of the plan."""

    x_m: float
    y_m: float
    final: bool


@dataclass(frozen=True)
class Decision:
    """One tick of the arbiter: the behaviours that acted, their vectors and the fused one (robot frame),
    the traction speed (m/s, negative backwards), the world command, and whether an obstacle stopped it."""

    active: tuple[str, ...]
    vectors: dict[str, Vector]
    fused: Vector
    speed_mps: float
    command: dict[str, Any]
    blocked: bool = False


def fuse(vectors: dict[str, Vector], avoid_weight: float) -> Vector:
    """The arbiter's fusion rules over the enabled direction behaviours ({name: vector}, robot frame).

    avoid alone: DR; wander + avoid: W + avoid_weight * DR; avoid + goto: A + DR; any other set: the sum;
    always normalized.
    """
    weight = {"wander": 1.0, "goto": 1.0, "avoid": avoid_weight if "wander" in vectors else 1.0}
    x = math.fsum(weight[name] * v[0] for name, v in sorted(vectors.items()))
    y = math.fsum(weight[name] * v[1] for name, v in sorted(vectors.items()))
    return unit(x, y)


def speed_for(p: ArbiterParams, front_m: float, fused: Vector, goal_m: float | None) -> float:
    """The forward speed (m/s): cruise, lowered near obstacles ahead, in sharp turns (fused: the unit
    direction, robot frame; its x is the cosine of the heading error) and near a final target (goal_m:
    its distance, None when there is none); 0 when something is within stop_m ahead."""
    if front_m < p.stop_m:
        return 0.0
    span = p.slow_down_m - p.stop_m
    near = 1.0 if front_m >= p.slow_down_m else (front_m - p.stop_m) / span
    factor = min(near, max(fused[0], 0.0))
    if goal_m is not None:
        factor = min(factor, goal_m / p.slow_down_m)
    return p.cruise_speed_mps * max(p.min_speed_frac, min(1.0, factor))


def command_for(p: ArbiterParams, speed_mps: float, fused: Vector) -> dict[str, Any]:
    """A unit direction (robot frame) and a speed -> the world's command."""
    heading_error_rad = angle_of(fused)
    if p.kind == "ackermann":
        steer = max(-p.max_steer_rad, min(p.max_steer_rad, p.steer_gain * heading_error_rad))
        return {"op": "drive", "speed_mps": speed_mps, "steer_rad": steer}
    turn = max(-p.max_turn_rate_rad_s, min(p.max_turn_rate_rad_s, p.turn_gain_per_s * heading_error_rad))
    forward = speed_mps * max(0.0, fused[0])            # cos of the error: turns on the spot when behind
    half = turn * p.axle_m / 2
    return {"op": "wheels", "left_mps": forward - half, "right_mps": forward + half}


def yaw_rate_of(p: ArbiterParams, command: dict[str, Any]) -> float:
    """The yaw rate (rad/s) a command asks for: what the arbiter dead-reckons Wander's heading with."""
    if command["op"] == "drive":
        steer = command["steer_rad"]
        s, c = detmath.sincos(steer)
        return command["speed_mps"] * float(s) / (float(c) * p.wheelbase_m)
    if command["op"] == "wheels":
        return (command["right_mps"] - command["left_mps"]) / p.axle_m
    return 0.0


STOP_COMMAND = {"op": "stop"}


class Arbiter:
    """Runs the enabled behaviours each tick and decides the command (see the module docstring).

    Keeps Wander's and Reverse's state and the heading dead-reckoned from its own commands (rad, the
    frame of Wander's headings).
    """

    def __init__(self, params: ArbiterParams, ring: SensorRing, wander: Wander, reverse: Reverse, dt_s: float):
        self.params, self.ring, self.wander, self.reverse, self.dt_s = params, ring, wander, reverse, dt_s
        self.heading_rad = 0.0
        self.backoff_side = 0.0          # +1 / -1 while backing off (the side the nose swings to), else 0
        self.front_mask = ring.sector(params.front_rad)
        self.rear_mask = ring.sector(params.front_rad, rear=True)
        self.left_mask = ring.sector(params.avoid_sector_rad) & (ring.sin_yaw > 1e-9)
        self.right_mask = ring.sector(params.avoid_sector_rad) & (ring.sin_yaw < -1e-9)

    def _least(self, clearances_m: np.ndarray, mask: np.ndarray) -> float:
        """The least clearance (m) among the masked sensors; inf when none is masked."""
        return float(np.min(clearances_m[mask])) if bool(mask.any()) else math.inf

    def _stopped(self, vectors: dict[str, Vector] | None = None) -> Decision:
        return Decision(("stop",), {"stop": stop(), **(vectors or {})}, ZERO, 0.0, dict(STOP_COMMAND))

    def step(self, enabled: frozenset[str], clearances_m: np.ndarray | None,
             pose: Pose | None, target: Target | None, rng: R250) -> Decision:
        """One tick. enabled: the behaviours `functional/state` enables (unknown -> stop); clearances_m
        (n_sensors,) from SensorRing.clearances_m, None when there are no valid readings; pose: the
        estimate or None; target: the current target or None."""
        decision = self._decide(enabled, clearances_m, pose, target, rng)
        if "reverse" not in decision.active:
            self.reverse.reset()
        if not decision.blocked:
            self.backoff_side = 0.0
        if "wander" in decision.active:
            self.heading_rad += yaw_rate_of(self.params, decision.command) * self.dt_s
        else:
            self.wander.reset()
        return decision

    def _decide(self, enabled, clearances_m, pose, target, rng) -> Decision:
        p = self.params
        if clearances_m is None or not enabled or ("stop" in enabled and "reverse" not in enabled):
            return self._stopped()
        front = self._least(clearances_m, self.front_mask)
        if "reverse" in enabled:
            return self._reverse(clearances_m, front, pose, target)
        needs_target = "goto" in enabled
        if needs_target and (pose is None or target is None):
            return self._stopped()
        vectors: dict[str, Vector] = {}
        goal_m = None
        if needs_target:
            goal_m = math.sqrt((target.x_m - pose.x_m) ** 2 + (target.y_m - pose.y_m) ** 2)
            if target.final and goal_m <= p.arrive_m:
                return self._stopped()
            vectors["goto"] = go_to_target(pose, (target.x_m, target.y_m))
            goal_m = goal_m if target.final else None
        if "wander" in enabled:
            vectors["wander"] = self.wander.step(rng, self.heading_rad)
        if "avoid" in enabled:
            vectors["avoid"] = avoid_obstacles(self.ring, clearances_m, p.influence_m, p.repulsion_gain,
                                               p.avoid_sector_rad)
        fused = fuse(vectors, p.avoid_weight)
        if fused == ZERO:
            return self._stopped(vectors)
        speed = speed_for(p, front, fused, goal_m)
        rear = self._least(clearances_m, self.rear_mask)
        if self.backoff_side != 0.0 and (front >= p.backoff_m or rear < p.rear_clearance_m):
            self.backoff_side = 0.0
        if speed == 0.0 and self.backoff_side == 0.0 and rear >= p.rear_clearance_m:
            self.backoff_side = self._free_side(clearances_m, fused)
        if self.backoff_side != 0.0:
            return Decision(tuple(sorted(vectors)), vectors, fused, -p.backoff_speed_mps,
                            self._curve(-p.backoff_speed_mps, self.backoff_side), blocked=True)
        if speed == 0.0:
            return Decision(tuple(sorted(vectors)), vectors, fused, 0.0, dict(STOP_COMMAND), blocked=True)
        return Decision(tuple(sorted(vectors)), vectors, fused, speed, command_for(p, speed, fused))

    def _free_side(self, clearances_m: np.ndarray, fused: Vector) -> float:
        """The side to swing the nose to: the fused direction's, or where the sensors see more room."""
        if abs(fused[1]) > 0.1:
            return 1.0 if fused[1] > 0 else -1.0
        capped = np.minimum(clearances_m, self.params.influence_m)
        left = math.fsum(capped[self.left_mask])
        right = math.fsum(capped[self.right_mask])
        return 1.0 if left >= right else -1.0

    def _curve(self, speed_mps: float, yaw_sign: float) -> dict[str, Any]:
        """The command for a full-lock curve at speed_mps (negative: backwards) turning the heading yaw_sign."""
        p = self.params
        if p.kind == "ackermann":
            steer = yaw_sign * p.max_steer_rad * (1.0 if speed_mps > 0 else -1.0)
            return {"op": "drive", "speed_mps": speed_mps, "steer_rad": steer}
        half = yaw_sign * p.max_turn_rate_rad_s * p.axle_m / 2
        return {"op": "wheels", "left_mps": speed_mps - half, "right_mps": speed_mps + half}

    def _reverse(self, clearances_m, front, pose, target) -> Decision:
        if pose is None or target is None:
            return self._stopped()
        bearing = angle_of(go_to_target(pose, (target.x_m, target.y_m)))
        rear = self._least(clearances_m, self.rear_mask)
        move = self.reverse.step(bearing, front, rear)
        if move.done or move.speed_mps == 0.0:
            return Decision(("reverse",), {"reverse": ZERO}, ZERO, 0.0, dict(STOP_COMMAND), blocked=not move.done)
        direction = (1.0, 0.0) if move.speed_mps > 0 else (-1.0, 0.0)
        return Decision(("reverse",), {"reverse": direction}, direction, move.speed_mps,
                        self._curve(move.speed_mps, move.yaw_sign))

    def state(self) -> dict:
        return {"heading_rad": self.heading_rad, "backoff_side": self.backoff_side, "wander": self.wander.state(),
                "reverse": self.reverse.state()}

    def restore(self, state: dict) -> None:
        self.heading_rad = float(state["heading_rad"])
        self.backoff_side = float(state["backoff_side"])
        self.wander.restore(state["wander"])
        self.reverse.restore(state["reverse"])
