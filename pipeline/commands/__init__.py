"""Sub-commands of `pipe`; importing this package registers them on the app."""

from pipeline.commands import augment, collect, doctor, evaluate, inspect, plan, reproduce, train, world  # noqa: F401
from pipeline.commands import bags, compare, curve, view  # noqa: F401
