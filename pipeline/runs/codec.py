"""Records <-> ROS 2 messages of the episode file (planner.records on one side, rosbags types on the other)."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from pipeline.runs import typestore as tsm
from pipeline.runs.format import WORLD_FRAME, dumps
from planner.records import Frame, ModelPrediction, PlanRecord, PlanStep, Transition


def to_ns(t: float) -> int:
    if not math.isfinite(t) or t < 0:
        raise ValueError(f"simulated time must be finite and >= 0, got {t}")
    return int(round(t * 1e9))


def f64(values: Any) -> np.ndarray:
    """rosbags serialises primitive sequences only from numpy arrays (lists fail)."""
    return np.asarray([] if values is None else values, dtype=np.float64).reshape(-1)


def owned(values: Any) -> np.ndarray:
    """A copy: deserialised arrays are views into the raw message buffer."""
    return np.array(values, dtype=np.float64)


def header_msg(t: float, frame_id: str = WORLD_FRAME) -> Any:
    types = tsm.typestore().types
    ns = to_ns(t)
    stamp = types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    return types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def tf_msg(frame: Frame) -> Any:
    types = tsm.typestore().types
    header = header_msg(frame.t)
    transforms = [
        types["geometry_msgs/msg/TransformStamped"](
            header=header,
            child_frame_id=name,
            transform=types["geometry_msgs/msg/Transform"](
                translation=types["geometry_msgs/msg/Vector3"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
                rotation=types["geometry_msgs/msg/Quaternion"](
                    x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
                ),
            ),
        )
        for name, (p, q) in frame.poses.items()
    ]
    return types[tsm.TF_MESSAGE](transforms=transforms)


def joint_state_msg(frame: Frame) -> Any:
    return tsm.typestore().types[tsm.JOINT_STATE](
        header=header_msg(frame.t, frame_id=""),
        name=list(frame.joint_names),
        position=f64(frame.joint_positions),
        velocity=f64(frame.joint_velocities),
        effort=f64([]),
    )


def transition_msg(tr: Transition) -> Any:
    types = tsm.typestore().types
    predictions = [
        types[tsm.MODEL_PREDICTION](
            model=p.model,
            predicted=f64(p.predicted),
            deviation=float(p.deviation),
            compute_time_s=float(p.compute_time_s),
        )
        for p in tr.predictions
    ]
    return types[tsm.TRANSITION](
        header=header_msg(tr.t_end),
        index=int(tr.index),
        skill=tr.skill,
        params=f64(tr.params),
        state_before=f64(tr.state_before),
        state_after=f64(tr.state_after),
        true_before=f64(tr.true_before),
        true_after=f64(tr.true_after),
        terminated=bool(tr.terminated),
        exec_time_s=float(tr.exec_time_s),
        t_start=float(tr.t_start),
        t_end=float(tr.t_end),
        predictions=predictions,
    )


def plan_msg(plan: PlanRecord) -> Any:
    types = tsm.typestore().types
    steps = [
        types[tsm.PLAN_STEP](skill=s.skill, params=f64(s.params), model=s.model, predicted=f64(s.predicted))
        for s in plan.steps
    ]
    return types[tsm.PLAN](
        header=header_msg(0.0),
        method=plan.method,
        plan_found=bool(plan.plan_found),
        steps=steps,
        stats_json=dumps(plan.stats),
    )


def transition_from_msg(msg: Any) -> Transition:
    return Transition(
        index=int(msg.index),
        skill=msg.skill,
        params=owned(msg.params),
        state_before=owned(msg.state_before),
        state_after=owned(msg.state_after),
        terminated=bool(msg.terminated),
        exec_time_s=float(msg.exec_time_s),
        t_start=float(msg.t_start),
        t_end=float(msg.t_end),
        predictions=[
            ModelPrediction(
                model=p.model,
                predicted=owned(p.predicted),
                deviation=float(p.deviation),
                compute_time_s=float(p.compute_time_s),
            )
            for p in msg.predictions
        ],
        true_before=owned(msg.true_before) if len(msg.true_before) else None,
        true_after=owned(msg.true_after) if len(msg.true_after) else None,
    )


def plan_from_msg(msg: Any) -> PlanRecord:
    return PlanRecord(
        method=msg.method,
        plan_found=bool(msg.plan_found),
        steps=[
            PlanStep(skill=s.skill, params=owned(s.params), model=s.model, predicted=owned(s.predicted))
            for s in msg.steps
        ],
        stats=json.loads(msg.stats_json) if msg.stats_json else {},
    )


def frame_from_msgs(tf: Any, joints: Any) -> Frame:
    stamp = tf.transforms[0].header.stamp if tf.transforms else joints.header.stamp
    poses = {
        ts.child_frame_id: (
            (ts.transform.translation.x, ts.transform.translation.y, ts.transform.translation.z),
            (
                ts.transform.rotation.x,
                ts.transform.rotation.y,
                ts.transform.rotation.z,
                ts.transform.rotation.w,
            ),
        )
        for ts in tf.transforms
    }
    return Frame(
        t=stamp.sec + stamp.nanosec * 1e-9,
        poses=poses,
        joint_names=tuple(joints.name),
        joint_positions=tuple(float(x) for x in joints.position),
        joint_velocities=tuple(float(x) for x in joints.velocity),
    )
