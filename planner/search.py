"""Planning with multiple transition models: multi-queue search (paper appendix §7.4, Algorithms 1-3).

Models are ordered slowest (index 0, the simulator, the "anchor" model) to fastest. Queue 0 (the
anchor) fully expands a node: every action gets the fastest model whose precondition holds. Queue
i > 0 partially expands it with model i only and defers the other actions to the node's `A_inc`,
which the anchor (or another cheap queue) expands later.

States are opaque to the planner except for one requirement: each is a 1-D `np.ndarray`, because
models are called on batches built with `np.stack`/`np.repeat` of state vectors, shape (N, D).

Choices beyond the pseudocode, each for a stated reason:
- Duplicates are detected on `domain.state_key(state)`, not on the original's (buggy) similarity
  test. The first state generated for a key is the key's representative: its heuristic, its
  children and its plan step all come from it, so a node never changes under its own heap entries.
- A better path to a known key reconnects the node (parent, action, model, g) and re-pushes it into
  the queues where it is not closed. Closed nodes are not reopened (as in weighted A*); costs must
  be >= 0, which with strict improvement keeps the parent links acyclic.
- A node reached again keeps its deferred actions (Algorithm 1 resets `A_inc` for every successor;
  doing so for an existing node would silently drop actions the anchor still owes).
- The goal test happens at pop; the timeout and expansion limit are checked after it, so a goal at
  the top of a queue is still returned when a limit is reached.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable, Hashable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Literal, Protocol

import numpy as np

from planner.constants import EPSILON, PLANNER_MAX_EXPANSIONS, PLANNER_TIMEOUT_S, QUEUE_WEIGHTS
from planner.methods import MethodSpec, method_spec
from planner.records import PlanStep

ANCHOR = "anchor"  # name of queue 0 in the statistics
StopReason = Literal["goal", "exhausted", "timeout", "max-expansions"]


@dataclass(frozen=True, eq=False)
class Action:
    """A skill with its parameters. `params` is stored as a read-only float64 copy, so the action
    can be hashed and compared by value."""

    skill: str
    params: np.ndarray

    def __post_init__(self) -> None:
        p = np.array(self.params, dtype=np.float64).reshape(-1)
        p.setflags(write=False)
        object.__setattr__(self, "params", p)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Action):
            return NotImplemented
        return self.skill == other.skill and np.array_equal(self.params, other.params)

    def __hash__(self) -> int:
        return hash((self.skill, self.params.tobytes()))


class Domain(Protocol):
    def is_goal(self, state: np.ndarray) -> bool: ...

    def heuristic(self, state: np.ndarray) -> float: ...  # metres

    def actions(self, state: np.ndarray, rng: np.random.Generator) -> list[Action]:
        """Generated actions; each already satisfies its skill's own precondition."""
        ...

    def state_key(self, state: np.ndarray) -> Hashable:
        """A hashable, discretised key: states with equal keys are the same search node."""
        ...

    def cost(self, state: np.ndarray, action: Action, next_state: np.ndarray) -> float: ...


class Model(Protocol):
    name: str

    def predict(self, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Batched next states: (N, D), (N, P) -> (N, D). A slow model may loop inside."""
        ...

    def precondition(self, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Batched: bool (N,), True where the model can be trusted."""
        ...


def task_search_params(task: str) -> dict[str, object]:
    """The appendix's queue weights and epsilon for a task, as keyword arguments of `plan`."""
    return {"weights": QUEUE_WEIGHTS[task], "epsilon": EPSILON[task]}


# --- results -----------------------------------------------------------------------------------


@dataclass
class SearchStats:
    expansions: dict[str, int]  # per queue: "anchor" for queue 0, else the queue's model name
    model_evals: dict[str, dict[str, int]]  # [skill][model] -> actions predicted by that model
    precondition_calls: int = 0  # batched calls
    precondition_evals: int = 0  # actions passed to those calls
    fallbacks: int = 0  # actions no faster model's precondition accepted, given to the slowest
    deferred: int = 0  # actions put into some node's A_inc
    time_in_model_s: dict[str, float] = field(default_factory=dict)
    time_in_precondition_s: float = 0.0
    planning_time_s: float = 0.0
    nodes_generated: int = 0  # distinct state keys, the start included
    duplicates: int = 0  # successors whose key already existed
    reconnections: int = 0  # of those, the ones that improved g


@dataclass
class SearchResult:
    method: str
    plan_found: bool
    stop_reason: StopReason
    steps: list[PlanStep]  # from the start to the goal; empty without a plan
    cost: float | None  # g of the goal node
    stats: SearchStats

    def to_dict(self) -> dict:
        """A JSON-serialisable view."""
        return {
            "method": self.method,
            "plan_found": self.plan_found,
            "stop_reason": self.stop_reason,
            "cost": self.cost,
            "steps": [
                {"skill": s.skill, "params": s.params.tolist(), "model": s.model, "predicted": s.predicted.tolist()}
                for s in self.steps
            ],
            "stats": asdict(self.stats),
        }


# --- search --------------------------------------------------------------------------------------


@dataclass(eq=False)
class _Node:
    index: int
    state: np.ndarray
    h: float
    g: float
    closed: list[bool]  # CLOSED_q membership, per queue
    parent: _Node | None = None
    action: Action | None = None
    model: str | None = None  # model that predicted `state` from the parent's
    deferred: list[Action] = field(default_factory=list)  # A_inc


def _frozen(state: np.ndarray) -> np.ndarray:
    s = np.array(state)
    s.setflags(write=False)
    return s


class _Search:
    def __init__(
        self,
        domain: Domain,
        models: Sequence[Model],
        spec: MethodSpec,
        weights: Sequence[float],
        epsilon: float,
        seed: int,
        clock: Callable[[], float],
        on_expand: Callable[[str, np.ndarray], None] | None,
    ) -> None:
        if not models:
            raise ValueError("need at least one model")
        if len(weights) != len(models):
            raise ValueError(f"{len(weights)} weights for {len(models)} models")
        names = [m.name for m in models]
        if len(set(names)) != len(names):
            raise ValueError(f"model names must be unique: {names}")
        self.domain, self.spec, self.clock, self.on_expand = domain, spec, clock, on_expand
        self.models = spec.select(models)
        self.weights, self.epsilon = [float(w) for w in weights], float(epsilon)
        self.n_queues = len(self.models) if spec.multi_queue else 1
        self.queue_names = [ANCHOR] + [m.name for m in self.models[1 : self.n_queues]]
        action_ss, choice_ss = np.random.SeedSequence(seed).spawn(2)
        self.action_rng = np.random.default_rng(action_ss)
        self.choice_rng = np.random.default_rng(choice_ss)  # random-model only
        self.nodes: dict[Hashable, _Node] = {}
        self.heaps: list[list[tuple[float, int, int, float]]] = [[] for _ in range(self.n_queues)]
        self.by_index: list[_Node] = []
        self.seq = 0  # FIFO tie-break among equal keys
        self.all_names = names  # stats cover every given model, used or not
        self.stats = SearchStats(
            expansions={q: 0 for q in self.queue_names},
            model_evals={},
            time_in_model_s={n: 0.0 for n in names},
        )

    # queues ------------------------------------------------------------------------------------

    def _key(self, node: _Node, q: int) -> float:
        # The original's keys (astar_mr.py), not the pseudocode's w_i*(g + eps*h) for every queue:
        # the appendix's weights and epsilon were tuned with these. The anchor, w0*eps*h + g, is far
        # greedier on h than the cheap queues, w_i*(eps*h + g), so it rarely wins the argmin and
        # mainly expands the actions the cheap queues deferred.
        eh = self.epsilon * node.h
        return self.weights[0] * eh + node.g if q == 0 else self.weights[q] * (eh + node.g)

    def _push(self, node: _Node) -> None:
        for q in range(self.n_queues):
            if not node.closed[q]:
                heapq.heappush(self.heaps[q], (self._key(node, q), self.seq, node.index, node.g))
                self.seq += 1

    def _top(self, q: int) -> float:
        """Min key of queue q after dropping stale entries (lazy deletion), inf if empty."""
        heap = self.heaps[q]
        while heap:
            _, _, index, g = heap[0]
            node = self.by_index[index]
            if not node.closed[q] and g == node.g:
                return heap[0][0]
            heapq.heappop(heap)
        return math.inf

    def _select(self) -> int | None:
        """The queue with the smallest min key, None when all are empty. The anchor loses ties (it
        is chosen only when strictly smaller); among cheap queues the lower index wins."""
        tops = [self._top(q) for q in range(self.n_queues)]
        q = min(range(self.n_queues), key=lambda i: (tops[i], i == 0))
        return None if tops[q] == math.inf else q

    # nodes -------------------------------------------------------------------------------------

    def _new_node(self, state: np.ndarray, g: float) -> _Node:
        node = _Node(len(self.by_index), state, float(self.domain.heuristic(state)), g, [False] * self.n_queues)
        self.by_index.append(node)
        self.stats.nodes_generated += 1
        return node

    def _add_successor(self, parent: _Node, action: Action, model: str, state: np.ndarray) -> None:
        cost = float(self.domain.cost(parent.state, action, state))
        if not cost >= 0.0:
            raise ValueError(f"action costs must be >= 0, got {cost} for {action.skill}")
        g = parent.g + cost
        key = self.domain.state_key(state)
        node = self.nodes.get(key)
        if node is None:
            node = self.nodes[key] = self._new_node(_frozen(state), g)
        else:
            self.stats.duplicates += 1
            if g >= node.g:
                return
            self.stats.reconnections += 1
            node.g = g
        node.parent, node.action, node.model = parent, action, model
        self._push(node)

    # models ------------------------------------------------------------------------------------

    def _precondition(self, m: int, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        if not self.spec.use_preconditions:
            return np.ones(len(states), dtype=bool)
        t = self.clock()
        ok = np.asarray(self.models[m].precondition(skill, states, params), dtype=bool)
        self.stats.time_in_precondition_s += self.clock() - t
        self.stats.precondition_calls += 1
        self.stats.precondition_evals += len(states)
        if ok.shape != (len(states),):
            name = self.models[m].name
            raise ValueError(f"{name}.precondition returned shape {ok.shape} for {len(states)} actions")
        return ok

    def _predict(self, m: int, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        model = self.models[m]
        t = self.clock()
        out = np.asarray(model.predict(skill, states, params))
        self.stats.time_in_model_s[model.name] += self.clock() - t
        if out.shape != states.shape:
            raise ValueError(f"{model.name}.predict returned shape {out.shape}, expected {states.shape}")
        evals = self.stats.model_evals.setdefault(skill, {n: 0 for n in self.all_names})
        evals[model.name] += len(states)
        return out

    def _choose_full(self, skill: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Model index per action under full expansion: the fastest whose precondition holds, and the
        slowest (model 0, the simulator) where none holds.

        Algorithm 2 computes every successor "using the highest i such that (s, a) is in pre(M_i)",
        which makes M_0 the model of last resort; the original code dropped such actions instead.
        Measured on the paper recipe with data-chosen dmax: dropping them left 20 of 67 RodInDrawer
        starts without a plan, every Pick refused by all three models' MDEs."""
        n = len(states)
        if self.spec.choice == "random":
            return self.choice_rng.integers(0, len(self.models), size=n)
        chosen = np.full(n, -1)
        remaining = np.arange(n)
        # Fastest first; each slower model only sees the actions no faster model accepted, and the
        # slowest takes what is left without being asked.
        for m in reversed(range(1, len(self.models))):
            if not len(remaining):
                break
            ok = self._precondition(m, skill, states[remaining], params[remaining])
            chosen[remaining[ok]] = m
            remaining = remaining[~ok]
        chosen[remaining] = 0
        self.stats.fallbacks += len(remaining)
        return chosen

    # expansion ---------------------------------------------------------------------------------

    def _expand(self, node: _Node, q: int) -> None:
        """Full expansion (q = 0) or partial expansion with model q (Algorithms 2 and 3)."""
        actions = node.deferred or self.domain.actions(node.state, self.action_rng)
        node.deferred = []
        by_skill: dict[str, list[Action]] = {}
        for a in actions:
            by_skill.setdefault(a.skill, []).append(a)
        successors: list[tuple[Action, str, np.ndarray]] = []
        for skill, group in by_skill.items():
            states = np.repeat(node.state[None], len(group), axis=0)
            params = np.stack([a.params for a in group])
            if q == 0:
                chosen = self._choose_full(skill, states, params)
            else:
                chosen = np.where(self._precondition(q, skill, states, params), q, -1)
                node.deferred += [group[k] for k in np.flatnonzero(chosen < 0)]
            predicted: dict[int, np.ndarray] = {}
            for m in np.unique(chosen[chosen >= 0]):
                idx = np.flatnonzero(chosen == m)
                for k, s in zip(idx, self._predict(int(m), skill, states[idx], params[idx])):
                    predicted[int(k)] = s
            successors += [(group[k], self.models[chosen[k]].name, predicted[k]) for k in sorted(predicted)]
        self.stats.deferred += len(node.deferred)
        if q == 0 or not node.deferred:
            node.closed = [True] * self.n_queues
        else:
            node.closed[q] = True  # still open for the anchor and the other cheap queues
        for action, model, state in successors:
            self._add_successor(node, action, model, state)

    def run(self, start_state: np.ndarray, timeout_s: float, max_expansions: int) -> SearchResult:
        if not isinstance(start_state, np.ndarray) or start_state.ndim != 1:
            raise TypeError("states must be 1-D numpy arrays")
        t0 = self.clock()
        start = self._new_node(_frozen(start_state), 0.0)
        self.nodes[self.domain.state_key(start.state)] = start
        self._push(start)
        goal: _Node | None = None
        while True:
            q = self._select()
            if q is None:
                reason: StopReason = "exhausted"
                break
            node = self.by_index[heapq.heappop(self.heaps[q])[2]]
            if self.domain.is_goal(node.state):
                goal, reason = node, "goal"
                break
            if self.clock() - t0 >= timeout_s:
                reason = "timeout"
                break
            if sum(self.stats.expansions.values()) >= max_expansions:
                reason = "max-expansions"
                break
            if self.on_expand is not None:
                self.on_expand(self.queue_names[q], node.state)
            self._expand(node, q)
            self.stats.expansions[self.queue_names[q]] += 1
        self.stats.planning_time_s = self.clock() - t0
        cost = goal.g if goal is not None else None
        return SearchResult(self.spec.name, goal is not None, reason, _steps(goal), cost, self.stats)


def _steps(goal: _Node | None) -> list[PlanStep]:
    steps: list[PlanStep] = []
    node = goal
    while node is not None and node.parent is not None:
        assert node.action is not None and node.model is not None
        steps.append(PlanStep(node.action.skill, node.action.params, node.model, node.state))
        node = node.parent
    return steps[::-1]


def plan(
    domain: Domain,
    models: Sequence[Model],
    start_state: np.ndarray,
    method: str,
    *,
    weights: Sequence[float],
    epsilon: float,
    timeout_s: float = PLANNER_TIMEOUT_S,
    max_expansions: int = PLANNER_MAX_EXPANSIONS,
    seed: int = 0,
    clock: Callable[[], float] = time.perf_counter,
    on_expand: Callable[[str, np.ndarray], None] | None = None,
) -> SearchResult:
    """Search from `start_state` with `models` ordered slowest (the simulator) to fastest.

    `weights` has one entry per model (only w0 is used by the single-queue methods). `clock`
    (seconds) drives the timeout and every recorded time; `on_expand(queue, state)` is called
    before each expansion, with the queue's name ("anchor" or a model name).
    """
    search = _Search(domain, models, method_spec(method), weights, epsilon, seed, clock, on_expand)
    return search.run(start_state, timeout_s, max_expansions)
