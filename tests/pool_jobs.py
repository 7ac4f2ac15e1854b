"""Jobs for process-pool tests: top-level and light, so spawned workers import them quickly."""

import time


def finish_or_interrupt(spec: tuple[str, float]) -> str:
    """Sleep, then return the name, or raise KeyboardInterrupt as a Ctrl-C inside the job would."""
    name, delay = spec
    time.sleep(delay)
    if name == "interrupt":
        raise KeyboardInterrupt
    return name
