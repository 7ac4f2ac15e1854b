"""The executed skills of a recording: start/end events paired into spans, or the mapping's inline list.

Span times are seconds since the recording's time origin (`BagData.start_ns`).
"""

from __future__ import annotations

from pydantic import ValidationError

from pipeline.bags.mapping import Mapping, SkillSpan, check_spans
from pipeline.bags.reader import STRING, BagData, BagError, RawEvent, SkillEvent, parse_json_event
from planner.errors import UserError
from planner.schema import refusal


def _span(path, topic: str, skill: str, params, t0: float, t1: float) -> SkillSpan:
    try:
        return SkillSpan(skill=str(skill), params=tuple(float(x) for x in params), t_start=t0, t_end=t1)
    except ValidationError as e:  # a field's refusal names it; the span's own check names the skill
        raise BagError(f"{path}: topic {topic}: {skill} at t={t0:.3f} s: {refusal(e)}") from None


def _from_json_events(data: BagData, events: list[RawEvent]) -> list[SkillSpan]:
    path, topic = data.path, data.skills_label
    spans: list[SkillSpan] = []
    open_: tuple[SkillEvent, float] | None = None
    for ev in sorted(events, key=lambda e: e.t_ns):
        t = (ev.t_ns - data.start_ns) * 1e-9
        e = parse_json_event(path, topic, ev, t)
        if e.event == "start":
            if open_ is not None:
                raise BagError(f"{path}: topic {topic}: {e.skill} starts at t={t:.3f} s while {open_[0].skill} "
                               f"(started at t={open_[1]:.3f} s) has no end event")
            open_ = (e, t)
            continue
        if open_ is None:
            raise BagError(f"{path}: topic {topic}: end of {e.skill} at t={t:.3f} s without a start event")
        start, t0 = open_
        if e.skill is not None and start.skill is not None and e.skill != start.skill:
            raise BagError(f"{path}: topic {topic}: end of {e.skill} at t={t:.3f} s, but {start.skill} "
                           f"started at t={t0:.3f} s")
        params = start.params if start.params is not None else e.params
        if params is None:
            raise BagError(f"{path}: topic {topic}: {start.skill} at t={t0:.3f} s has no params list")
        spans.append(_span(path, topic, start.skill if start.skill is not None else e.skill, params, t0, t))
        open_ = None
    if open_ is not None:
        raise BagError(f"{path}: topic {topic}: {open_[0].skill} starts at t={open_[1]:.3f} s "
                       "but has no end event")
    return spans


CLOCK_TICK_S = 1e-9  # a log time counts whole nanoseconds


def _from_transitions(data: BagData, events: list[RawEvent]) -> list[SkillSpan]:
    """This project's /mde/transition messages: stamped at the skill's end, with its duration."""
    spans: list[SkillSpan] = []
    for ev in sorted(events, key=lambda e: e.t_ns):
        msg = ev.payload
        t1 = (ev.t_ns - data.start_ns) * 1e-9
        t0 = t1 - (float(msg.t_end) - float(msg.t_start))
        # the end's stamp is rounded to the nanosecond, the duration is not: a skill that started at the
        # recording's origin, or as the one before it ended, lands up to a tick before that instant
        floor = spans[-1].t_end if spans else 0.0
        if floor - CLOCK_TICK_S < t0 < floor:
            t0 = floor
        spans.append(_span(data.path, data.skills_label, msg.skill, msg.params, t0, t1))
    return spans


def skill_spans(data: BagData, mapping: Mapping) -> list[SkillSpan]:
    """The skills executed in the recording, checked against the task, in time order."""
    if mapping.skills_topic is None:
        spans = list(mapping.skills)
        where = f"{data.path} (skills of {mapping.source or 'the mapping'})"
    else:
        is_json = all(e.msgtype == STRING for e in data.events)
        spans = _from_json_events(data, data.events) if is_json else _from_transitions(data, data.events)
        where = f"{data.path}: topic {mapping.skills_topic}"
    if not spans:
        raise BagError(f"{where}: no executed skills found")
    try:
        check_spans(mapping.task, spans, where)
    except BagError:
        raise
    except UserError as e:
        raise BagError(str(e)) from None
    return spans
