"""Sub-commands of `pipe`; importing this package registers them on the app."""

from pipeline.commands import collect, evaluate, plan, stages, train, world  # noqa: F401
