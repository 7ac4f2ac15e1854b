"""The settings a file records against those a command is given: which one differs first, by name."""

from __future__ import annotations


def flat(settings: dict, at: str = "") -> dict[str, object]:
    """Nested settings under dotted names: {"collect": {"episodes": 4}} -> {"collect.episodes": 4}."""
    out: dict[str, object] = {}
    for k, v in settings.items():
        out.update(flat(v, f"{at}{k}.") if isinstance(v, dict) else {f"{at}{k}": v})
    return out


def first_difference(have: dict, want: dict) -> str | None:
    """The first setting, in sorted order of names, whose value in `have` (recorded) is not the one in
    `want` (asked for); None when they agree. Both flat (`flat`). A setting one of them lacks counts as
    None there: a setting added later with the default None (the behaviour before it) matches a file
    written before it, any other value differs."""
    return next((k for k in sorted(set(have) | set(want)) if have.get(k) != want.get(k)), None)
