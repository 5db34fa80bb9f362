# SPDX-License-Identifier: GPL-3.0-or-later
"""The ``powderstream`` command line (typer). The Python API mirrors it:

=============================  ==========================================================
``powderstream init [PATH]``   ``powderstream.Case.default().dump(PATH)``
``powderstream check CASE``    ``powderstream.check(powderstream.Case.load(CASE))``
``powderstream schema``        ``powderstream.case.schema.case_schema()``
``powderstream run CASE``      ``powderstream.simulation.run_case(case, output_dir, ...)``
``powderstream bc ...``        ``powderstream.bc`` (the outlet-BC measurement pipeline)
``powderstream stream ...``    ``powderstream.stream`` (stream images, virtual camera, comparison)
``powderstream study ...``     ``powderstream.study`` (sweeps, seed ensembles, Sobol, on Dask)
=============================  ==========================================================

Every :class:`~powderstream.errors.PowderstreamError` (bad input, a failed run) is printed as one
message on stderr and the exit status is 2, without a traceback (DESIGN section 2).
"""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path
from typing import Any, Callable, Optional

import typer

from .errors import CaseError, PowderstreamError

__all__ = ["app", "main"]

app = typer.Typer(
    name="powderstream",
    help="Four-way coupled DEM-CFD simulation of the DED powder stream.",
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,  # help texts carry units in brackets ("[m/s]"), not rich markup
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        from . import __version__
        from .simulation.provenance import source_commit

        src = source_commit()
        extra = f" (source {src['commit'][:12]}{', modified' if src['dirty'] else ''})" if src else ""
        typer.echo(f"powderstream {__version__}{extra}")
        from .simulation.provenance import simd_text

        try:
            typer.echo(simd_text())
        except CaseError as exc:
            typer.echo(f"powderstream: error: {exc}", err=True)
            raise typer.Exit(2) from None
        raise typer.Exit()


@app.callback()
def _main(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="print the version (and the source commit of a git checkout), the SIMD path in use and exit"),
) -> None:
    """Four-way coupled DEM-CFD simulation of the DED powder stream."""


def user_errors(prog: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """A command decorator: a PowderstreamError becomes one line ``PROG: error: ...`` on stderr and
    its exit status (2 for bad input); Ctrl-C or SIGTERM one line and status 130."""

    def decorate(func: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(func)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            try:
                return func(*args, **kwargs)
            except PowderstreamError as exc:
                typer.echo(f"{prog}: error: {exc}", err=True)
                raise typer.Exit(getattr(exc, "exit_status", 2)) from None
            except KeyboardInterrupt as exc:  # the run has written what it could (its log says what)
                typer.echo(f"{prog}: interrupted{f': {exc}' if str(exc) else ''}", err=True)
                raise typer.Exit(130) from None

        return wrapper

    return decorate


_user_errors = user_errors("powderstream")


@app.command()
@_user_errors
def init(
    path: Path = typer.Argument(Path("case.toml"), help="case file to write"),
    force: bool = typer.Option(False, "--force", help="overwrite an existing file"),
) -> None:
    """Write the built-in default case, every value visible with its unit."""
    from .case import Case
    from .case.io import case_to_toml

    if path.exists() and not force:
        raise CaseError("PATH", str(path), "file exists; use --force to overwrite it")
    if path.exists() and not path.is_file():
        raise CaseError("PATH", str(path), "exists and is not a file")
    case = Case.default()
    try:
        path.write_text(case_to_toml(case, target_dir=path.parent), encoding="utf-8")
    except OSError as exc:
        raise CaseError("PATH", str(path), f"cannot be written: {exc.strerror or exc}") from None
    typer.echo(f"wrote {path} (the generic default case; edit it, then: powderstream check {path})")


@app.command()
@_user_errors
def check(
    case: Optional[Path] = typer.Argument(None, help="case file (TOML); omitted: the built-in default case"),
    as_json: bool = typer.Option(False, "--json", help="print the same as JSON (SI units)"),
    slip: tuple[float, float] = typer.Option(
        (5.0, 20.0), "--slip", help="slip speed range MIN MAX [m/s] for Re_p and St(d/u)"
    ),
    repair: bool = typer.Option(False, "--repair", help="repair an open or inverted mesh body (nozzle.repair = true)"),
) -> None:
    """Validate a case (every rule of the run's set-up); print its summary, the coupling regime,
    the engine list, the writers and a cost estimate."""
    from .preflight import check as _check
    from .preflight import check_text

    if as_json:
        try:
            report = _check(_load_case(case, repair), slip_range=slip)
        except CaseError as exc:  # the error as JSON too (a script reads one format)
            typer.echo(json.dumps({"error": _error_json(exc)}, indent=2, default=str))
            raise typer.Exit(2) from None
        typer.echo(json.dumps(report, indent=2))
        return
    typer.echo(check_text(_load_case(case, repair), slip_range=slip))


def _load_case(path: Optional[Path], repair: bool = False) -> Any:
    """The case of ``path`` (None: the built-in default); a file without a single field says so
    (it is the default case, which is rarely what was meant). ``repair``: nozzle.repair = true."""
    from .case import Case

    c = Case.default() if path is None else Case.load(path)
    if path is not None and not getattr(c, "_raw", None):
        typer.echo(f"powderstream: notice: {path} has no fields: the default case", err=True)
    if repair:
        c.nozzle.repair = True
    return c


def _error_json(exc: CaseError) -> dict:
    """key, value, rule and message of a CaseError (every violation)."""
    return {"key": exc.key, "value": exc.value, "rule": exc.rule, "message": str(exc), "source": exc.source,
            "violations": [{"key": v.key, "value": v.value, "rule": v.rule} for v in exc.violations]}


@app.command()
@_user_errors
def schema() -> None:
    """Print the JSON schema of a case file."""
    from .case.schema import schema_text

    typer.echo(schema_text(), nl=False)


@app.command()
@_user_errors
def run(
    case: Optional[Path] = typer.Argument(None, help="case file (TOML); omitted: the built-in default case"),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="results folder [default: <case>_out, default_out]"),
    end_time: Optional[str] = typer.Option(None, "--end-time", help="override run.end_time, e.g. '20 ms' (plain number: s)"),
    threads: Optional[int] = typer.Option(None, "--threads", help="override run.threads (0 = the cores other processes leave free)"),
    resume: Optional[Path] = typer.Option(None, "--resume", help="resume the run in this results folder from its checkpoint"),
    force: bool = typer.Option(False, "--force", help="overwrite an existing results folder"),
    steady_state: Optional[Path] = typer.Option(
        None, "--steady-state",
        help="start the gas from this saved steady state (the gas_steady.npz of an earlier run of the same "
             "nozzle, domain and grid) instead of computing it"),
    backend: Optional[str] = typer.Option(
        None, "--backend", help="override run.backend: native | yade-openfoam (the paper's stack over MPI)"),
    fluid_ranks: int = typer.Option(1, "--fluid-ranks", help="yade-openfoam: OpenFOAM MPI ranks"),
    dem_ranks: int = typer.Option(1, "--dem-ranks", help="yade-openfoam: YADE MPI ranks (1: serial YADE)"),
    dem_threads: int = typer.Option(1, "--dem-threads", help="yade-openfoam: YADE OpenMP threads"),
    repair: bool = typer.Option(False, "--repair", help="repair an open or inverted mesh body (nozzle.repair = true)"),
) -> None:
    """Run the coupled simulation of a case (with --resume DIR and no case: the case saved in DIR)."""
    from .case import Case
    from .case.units import UnitError, parse_quantity

    if case is None and resume is not None:
        from .simulation.provenance import SAVED_CASE, saved_case

        c = saved_case(resume) if resume.is_dir() else None
        if c is None and resume.is_dir() and (resume / "checkpoint.npz").is_file():
            raise CaseError("--resume", str(resume), f"the folder has no {SAVED_CASE} (written by an older "
                            "version): give its case file too, powderstream run CASE --resume DIR")
    else:
        c = None
    if c is None:
        c = _load_case(case, repair)
    if backend is not None:
        if backend not in ("native", "yade-openfoam"):
            raise CaseError("--backend", backend, "accepted values: 'native', 'yade-openfoam'")
        c.run.backend = backend
    for key, value in (("--fluid-ranks", fluid_ranks), ("--dem-ranks", dem_ranks), ("--dem-threads", dem_threads)):
        if value < 1:
            raise CaseError(key, value, "must be an integer >= 1")
    t_end = None
    if end_time is not None:
        try:
            t_end = parse_quantity(end_time if not _is_number(end_time) else float(end_time), "s")
        except UnitError as exc:
            raise CaseError("--end-time", end_time, f"{exc}; need a time > 0 such as '20 ms'") from None
        if not t_end > 0 or t_end != t_end:
            raise CaseError("--end-time", end_time, "must be > 0 s")
    if threads is not None and threads < 0:
        raise CaseError("--threads", threads, "must be >= 0 (0 = the free cores)")
    if resume is not None and output is not None and resume.resolve() != output.resolve():
        raise CaseError("--resume", str(resume), f"differs from -o {output}; give one folder")
    out = resume or output or Path(f"{case.stem if case is not None else 'default'}_out")
    if case is None and resume is not None and c.source_file is not None:
        typer.echo(f"resuming with the case saved in {out} ({c.source_file.name})", err=True)
    if steady_state is not None and not steady_state.is_file():
        raise CaseError("--steady-state", str(steady_state), "must be an existing file (a gas_steady.npz)")
    from .simulation import run_case

    kw = {"steady_state": steady_state} if steady_state is not None else {}
    if c.run.backend == "yade-openfoam":
        kw.update(fluid_ranks=fluid_ranks, dem_ranks=dem_ranks, dem_threads=dem_threads)
    summary = run_case(c, out, end_time=t_end, threads=threads, resume=resume is not None, force=force, **kw)
    if isinstance(summary, dict):
        for w in summary.get("warnings", []):  # e.g. statistics not converged: said where it is seen
            typer.echo(f"powderstream: warning: {w}", err=True)
        typer.echo(f"results in {out}")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


@app.command(
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True, "help_option_names": []},
    add_help_option=False,
)
@_user_errors
def bc(ctx: typer.Context) -> None:
    """Outlet-BC measurement pipeline (two-camera images -> outlet BC file); see `bc --help`."""
    from .bc.cli import app as bc_app

    # Standalone mode: the bc app prints its own usage errors and exits with its status.
    bc_app(args=list(ctx.args), prog_name="powderstream bc")


@app.command(
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True, "help_option_names": []},
    add_help_option=False,
)
@_user_errors
def stream(ctx: typer.Context) -> None:
    """Stream images: analyse measured frames, render the virtual camera, compare; see `stream --help`."""
    from .stream.cli import app as stream_app

    stream_app(args=list(ctx.args), prog_name="powderstream stream")


@app.command(
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True, "help_option_names": []},
    add_help_option=False,
)
@_user_errors
def study(ctx: typer.Context) -> None:
    """Studies: sweeps, seed ensembles, Sobol sensitivity on Dask (init, check, run); see `study --help`."""
    from .study.cli import app as study_app

    study_app(args=list(ctx.args), prog_name="powderstream study")


def main(argv: list[str] | None = None) -> None:
    """Console entry point (``powderstream``, ``python -m powderstream``)."""
    try:
        app(args=argv, prog_name="powderstream")
    except PowderstreamError as exc:  # outside a command (should not happen; kept as a net)
        print(f"powderstream: error: {exc}", file=sys.stderr)
        sys.exit(2)
