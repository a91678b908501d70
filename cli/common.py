"""What every command shares: the Typer subclass that turns user errors into one line, output helpers, progress."""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from iail_data.errors import IailError

console = Console(highlight=False)
err_console = Console(stderr=True, highlight=False)

JsonFlag = Annotated[bool, typer.Option("--json", help="Print the result as JSON for scripts.")]
# `iail imitate`, `iail eval` and `iail viz rollout`: what the chosen robot executes (`iail_models.imitation.consensus`)
ConsensusOpt = Annotated[
    int,
    typer.Option(
        "--consensus",
        help="Execute the mean of M of the chosen robot's best passing candidates (of its 2M best, the M nearest their "
        "medoid); 1: its best alone (Eq. 10).",
    ),
]

# `iail imitate`, `iail eval` and `iail viz rollout`: how many passing candidates a learner needs to take part
MinPassingOpt = Annotated[
    int,
    typer.Option(
        "--min-passing",
        help="A learner takes part only when at least N of its candidates pass (thresholds and intent check); "
        "1: one will do (the paper's).",
    ),
]

# `iail imitate`, `iail eval` and `iail viz rollout`: how Eq. 11 gives a step to one learner
AllocationOpt = Annotated[
    str,
    typer.Option(
        "--allocation",
        help="best-v: the learner of the best V over every learner's passing candidates (Eq. 11); most-passing: the "
        "learner with the most passing candidates, then its best V.",
    ),
]

IntentCheckOpt = Annotated[
    bool,
    typer.Option(
        "--intent-check/--no-intent-check",
        help="Pass only candidates that read as the demonstration's intent through the labels of the bundle's "
        "calibration data (not the paper's; needs a calibrated bundle).",
    ),
]

ExactFirstOpt = Annotated[
    bool,
    typer.Option(
        "--exact-first/--no-exact-first",
        help="With --intent-check: where a demonstration picks an item, prefer the candidates read as picking that "
        "item itself; its class's take part only where no learner has --min-passing of them.",
    ),
]

ChainCheckOpt = Annotated[
    bool,
    typer.Option(
        "--chain-check/--no-chain-check",
        help="With --intent-check, in a team world: give a demonstrated pick only to a learner that can carry it on "
        "to the delivery the demonstration shows later (itself, or through a handover it shows).",
    ),
]

# `iail imitate`, `iail eval` and `iail viz rollout`: what the chosen robot executes at a pick
PickConsensusOpt = Annotated[
    int | None,
    typer.Option(
        "--pick-consensus",
        help="With --intent-check: where the demonstration reads as a pick, execute the mean of M of the chosen "
        "robot's best passing candidates instead of --consensus (a mean of many blurs where the hand closes).",
    ),
]

# `iail imitate` and `iail viz rollout`: which generator each learner samples its candidates from
GeneratorsOpt = Annotated[
    list[str] | None,
    typer.Option("--generator", help="ROBOT=REF (repeat): this generator for ROBOT, not its production one."),
]


def generator_refs(values: list[str] | None, robots: list[str] | None = None) -> dict[str, str]:
    """`--generator ROBOT=REF` values as {robot: ref}. With `robots`, naming another robot is an error: a misspelt
    robot would otherwise leave the real one on its production generator without a word."""
    refs: dict[str, str] = {}
    for item in values or []:
        robot, sep, ref = item.partition("=")
        if not sep or not robot or not ref:
            raise IailError(f"--generator {item!r}: write ROBOT=REF")
        if robots is not None and robot not in robots:
            raise IailError(f"--generator {item!r}: {robot!r} is not among the robots here ({', '.join(robots)})")
        refs[robot] = ref
    return refs


class IailTyper(typer.Typer):
    """A Typer app whose user errors (`IailError`) end as one line on stderr and the error's exit code."""

    def __init__(self, **kwargs: Any):
        kwargs.setdefault("no_args_is_help", True)
        kwargs.setdefault("add_completion", False)
        kwargs.setdefault("pretty_exceptions_enable", False)
        kwargs.setdefault("rich_markup_mode", "rich")
        super().__init__(**kwargs)

    def command(self, *args: Any, **kwargs: Any) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
        register = super().command(*args, **kwargs)

        def decorator(func: Callable[..., Any]) -> Callable[..., Any]:
            @functools.wraps(func)  # typer reads the signature through __wrapped__
            def guarded(*a: Any, **k: Any) -> Any:
                try:
                    return func(*a, **k)
                except IailError as exc:
                    typer.echo(f"error: {exc}", err=True)
                    raise typer.Exit(exc.exit_code) from None

            register(guarded)
            return func

        return decorator


def to_jsonable(value: Any) -> Any:
    if is_dataclass(value) and not isinstance(value, type):
        return to_jsonable(asdict(value))
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | set):
        return [to_jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "tolist"):
        return value.tolist()
    return value


def print_json(value: Any) -> None:
    """JSON on stdout, bypassing rich so that scripts get exactly `json.loads`-able text."""
    sys.stdout.write(json.dumps(to_jsonable(value), indent=2, sort_keys=True) + "\n")


@contextmanager
def progress_bar(description: str, total: int | None, enabled: bool = True) -> Iterator[Any]:
    """A rich progress bar on stderr; `advance(n)` on the yielded object. Disabled for --json output."""
    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        disable=not enabled,
        transient=False,
    )
    quiet = err_console.quiet
    try:
        with progress:
            task = progress.add_task(description, total=total)

            class _Bar:
                def advance(self, n: int = 1) -> None:
                    progress.advance(task, n)

                def describe(self, text: str) -> None:
                    progress.update(task, description=text)

            try:
                yield _Bar()
            except BaseException:
                # The command ends on an error: its one line is all stderr should hold, so the bar is cleared (on a
                # terminal) or never written (to a file; rich's Progress also ends a file with an empty line).
                progress.live.transient = True
                err_console.quiet = True
                raise
    finally:
        err_console.quiet = quiet


def print_stage_times(result: Any) -> None:
    """The time line of a resumable pipeline's summary (`PipelineResult`: the quickstart's, `iail protocol`'s)."""
    times = result.stage_times()
    if times:
        spent = ", ".join(f"{name} {seconds:.0f} s" for name, seconds in times.items())
        reused = "" if len(times) == len(result.stages) else "; the other stages were reused"
        console.print(f"  time            {spent} ({sum(times.values()):.0f} s{reused})")


def pipeline_hooks(as_json: bool) -> tuple[Callable[[str, int], Any], Callable[[str], None]]:
    """A resumable pipeline's progress bars and message printer (the quickstart's, `iail protocol`'s): no bars with
    --json, and messages on stderr then, so that stdout holds the JSON alone."""

    def stage(description: str, total: int):
        return progress_bar(description, total, enabled=not as_json)

    def log(message: str) -> None:
        (err_console if as_json else console).print(message, soft_wrap=True, markup=False)

    return stage, log
