"""Table 2's data: mean ± std over seeds per agent x task at each budget, and the published numbers
beside them (which, read where), without any text; ``table_render`` writes it as Markdown and CSV."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from shiftnorm.paper import PAPER_AGENTS
from shiftnorm.pipeline.grid import Profile
from shiftnorm.report.budgets import BUDGETS, FINAL, Budget, Lookup, final_value, value_at
from shiftnorm.report.published import (
    DRQV2_ACTION_REPEAT,
    Published,
    Settings,
    drqv2_curve_at,
    drqv2_settings,
    paper_action_repeat,
    paper_settings,
    paper_table2,
)
from shiftnorm.report.runs import MISSING, Run
from shiftnorm.report.stats import mean_std

BUDGET_KEYS = (*(b.key for b in BUDGETS), FINAL)
PAPER, CURVE = "paper", "drqv2_published"  # the sources of the published numbers (table2.csv `source`)


@dataclass(frozen=True)
class Cell:
    """One agent x task x budget: the seeds counted, their values, and the seeds that are not."""

    agent: str
    task: str
    budget: str  # a Budget.key or FINAL
    seeds: tuple[int, ...]
    values: tuple[float, ...]
    eval_frames: tuple[int, ...]  # the evaluation each value comes from
    exact: tuple[bool, ...]
    budget_frames: tuple[int, ...]  # the budget in frames under the counted runs' action repeats
    missing: tuple[tuple[int, str], ...]  # (seed, reason)
    n_planned: int

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def mean(self) -> float | None:
        return mean_std(self.values)[0]

    @property
    def std(self) -> float | None:
        return mean_std(self.values)[1]


def _cell(agent: str, task: str, key: str, runs: Sequence[Run], budget: Budget | None) -> Cell:
    counted: list[tuple[Run, Lookup]] = []
    missing: list[tuple[int, str]] = []
    for run in runs:
        found = value_at(run, budget) if budget is not None else final_value(run)
        if found.value is None:
            missing.append((run.seed, found.reason))
        else:
            counted.append((run, found))
    targets = sorted({budget.frames(r.action_repeat) for r, _ in counted}) if budget else []
    return Cell(
        agent,
        task,
        key,
        tuple(r.seed for r, _ in counted),
        tuple(f.value for _, f in counted),
        tuple(f.frame for _, f in counted),
        tuple(f.exact for _, f in counted),
        tuple(targets),
        tuple(missing),
        len(runs),
    )


def build_cells(profile: Profile, runs: Sequence[Run]) -> dict[tuple[str, str, str], Cell]:
    """(agent, task, budget key) -> Cell, for every agent x task of the profile and every budget."""
    budgets: dict[str, Budget | None] = {b.key: b for b in BUDGETS} | {FINAL: None}
    cells = {}
    for agent in profile.agents:
        for task in profile.tasks:
            group = [r for r in runs if r.agent == agent and r.task == task]
            for key, budget in budgets.items():
                cells[agent, task, key] = _cell(agent, task, key, group, budget)
    return cells


def budget_for(key: str) -> Budget | None:
    """The Budget of a budget key; None for FINAL."""
    return next((b for b in BUDGETS if b.key == key), None)


def paper_value(agent: str, task: str, budget: Budget) -> Published | None:
    """The paper's Table 2 number; it exists for steps budgets only (the paper says "100K/500K steps")."""
    return paper_table2().get((agent, task, budget.amount)) if budget.unit == "steps" else None


def curve_frames(task: str, budget: Budget) -> int:
    """Where DrQ-v2's curve is read for ``budget``: steps x the *paper's* action repeat, so the curve
    stands beside the paper's numbers at the paper's frames."""
    return budget.amount * paper_action_repeat(task) if budget.unit == "steps" else budget.amount


def task_action_repeats(profile: Profile, runs: Sequence[Run], task: str) -> tuple[int, ...]:
    """Our runs' action repeats on ``task``; the configured one where no run says (all missing)."""
    ars = sorted({r.action_repeat for r in runs if r.task == task and r.state != MISSING})
    if ars:
        return tuple(ars)
    configured = profile.task_action_repeat(task)
    return (configured,) if configured else ()


@dataclass(frozen=True)
class Reference:
    """A published number beside ours: a cell of the paper's Table 2 or a point of DrQ-v2's curve."""

    source: str  # PAPER or CURVE
    agent: str
    task: str
    budget: Budget
    value: Published
    budget_frames: int  # the curve point's own frame, else where the budget is read
    settings: Settings  # what it was trained with


@dataclass(frozen=True)
class ActionRepeatNote:
    """A profile task whose action repeat differs between the paper and DrQ-v2's curves, so the steps
    tables put the DrQ-v2 column at the paper's frames but at a different number of DrQ-v2 steps."""

    task: str
    paper_ar: int
    ours: tuple[int, ...]  # our runs' action repeats (task_action_repeats)
    curve_ar: int
    steps: tuple[int, ...]  # the steps budgets
    curve_frames: tuple[int, ...]  # where the steps tables read DrQ-v2's curve, one per steps budget
    no_curve_point: tuple[int, ...]  # those of curve_frames without a curve point near enough
    frames: tuple[int, ...]  # the frames budgets


@dataclass(frozen=True)
class Table2:
    """Everything Table 2 shows, as values: our cells, the published references, the notes' numbers."""

    profile: str
    agents: tuple[str, ...]
    tasks: tuple[str, ...]
    paper_agents: tuple[str, ...]  # the profile's agents that the paper's Table 2 has, in profile order
    cells: dict[tuple[str, str, str], Cell]  # (agent, task, budget key), agents x tasks x BUDGET_KEYS
    action_repeats: dict[str, tuple[int, ...]]  # task -> task_action_repeats
    # per profile task and budget: the paper's PAPER_AGENTS (all four), then DrQ-v2's curve; absent
    # where there is no published number
    references: tuple[Reference, ...]
    action_repeat_notes: tuple[ActionRepeatNote, ...]

    def reference(self, source: str, agent: str, task: str, budget: Budget) -> Published | None:
        return next(
            (
                r.value
                for r in self.references
                if (r.source, r.agent, r.task, r.budget) == (source, agent, task, budget)
            ),
            None,
        )


def _references(tasks: Sequence[str]) -> tuple[Reference, ...]:
    refs = []
    for task in tasks:
        for budget in BUDGETS:
            published = [(PAPER, a, paper_value(a, task, budget), paper_settings(task)) for a in PAPER_AGENTS]
            curve = drqv2_curve_at(task, curve_frames(task, budget))
            published.append((CURVE, "drqv2", curve, drqv2_settings(task)))
            for source, agent, p, settings in published:
                if p is None:
                    continue
                frames = p.frames if p.frames is not None else curve_frames(task, budget)
                refs.append(Reference(source, agent, task, budget, p, frames, settings))
    return tuple(refs)


def _action_repeat_notes(
    tasks: Sequence[str], action_repeats: dict[str, tuple[int, ...]]
) -> tuple[ActionRepeatNote, ...]:
    steps_budgets = [b for b in BUDGETS if b.unit == "steps"]
    frames = tuple(b.amount for b in BUDGETS if b.unit == "frames")
    notes = []
    for task in tasks:
        paper_ar = paper_action_repeat(task)
        if paper_ar == DRQV2_ACTION_REPEAT:
            continue
        at = tuple(curve_frames(task, b) for b in steps_budgets)
        notes.append(
            ActionRepeatNote(
                task=task,
                paper_ar=paper_ar,
                ours=action_repeats[task],
                curve_ar=DRQV2_ACTION_REPEAT,
                steps=tuple(b.amount for b in steps_budgets),
                curve_frames=at,
                no_curve_point=tuple(f for f in at if drqv2_curve_at(task, f) is None),
                frames=frames,
            )
        )
    return tuple(notes)


def compute_table2(profile: Profile, runs: Sequence[Run], cells: dict[tuple[str, str, str], Cell]) -> Table2:
    """Table 2 of ``profile`` from its runs and ``build_cells``' cells."""
    action_repeats = {task: task_action_repeats(profile, runs, task) for task in profile.tasks}
    return Table2(
        profile=profile.name,
        agents=profile.agents,
        tasks=profile.tasks,
        paper_agents=tuple(a for a in profile.agents if a in PAPER_AGENTS),
        cells=cells,
        action_repeats=action_repeats,
        references=_references(profile.tasks),
        action_repeat_notes=_action_repeat_notes(profile.tasks, action_repeats),
    )
