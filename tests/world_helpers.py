"""A world without physics for the tests of an episode or a trial job: the job's planner and models
are stand-ins too, so only what the job does with the world's start, frames and profile is tested."""

from __future__ import annotations

from test_view import make_frames

from planner.state import State

START = State.from_parts([0.4, 0.0, 0.25, 0.0], [0.5, 0.12, 0.0115, 0.3], [0.3, 0.15, 0.0115, -0.2], 0.07)


class StandInWorld:
    """Starts every episode at `start` (START unless told), records make_frames' frames when asked
    to, and keeps whether it records and the resets it was asked for (a stand-in planner looks at both)."""

    def __init__(self, record: bool, start: State = START) -> None:
        self.record, self.start = record, start
        self.start_frames = make_frames("rod-in-box") if record else []
        self.resets: list[tuple[str, int]] = []

    def __enter__(self) -> StandInWorld:
        return self

    def __exit__(self, *exc) -> None:
        pass

    def reset(self, task, seed: int) -> State:
        self.resets.append((task.name, seed))
        return self.start

    def true_state(self) -> State:
        return self.start

    def profile_dict(self) -> dict:
        return {"name": "stand-in"}
