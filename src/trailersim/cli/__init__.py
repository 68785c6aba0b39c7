"""The ``trailersim`` command line: the group, and one module per command (``cli.paper``,
``cli.robustness``, ``cli.bench``, ``cli.study`` — run and sweep —, ``cli.view`` — animate and
report —, ``cli.export``, ``cli.compare``, ``cli.tune``, ``cli.plan``, ``cli.studio``).

Bad input is reported in one line, ``trailersim: error: …``, without a traceback, with exit
status 2, before any work (the output folder included: it is created and proved writable first);
Ctrl-C is one line and exit status 130 (see docs/robustness.md).
"""

from __future__ import annotations

import click

from trailersim._version import __version__
from trailersim.cli.types import OneLineGroup

__all__ = ["main"]


@click.group(name="trailersim", cls=OneLineGroup,
             context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="trailersim")
def main() -> None:
    """Trajectory planning, MPC/SMC tracking control and simulation of active- and
    passive-articulated tractor-trailer vehicles (Liu et al., European Journal of Control, 2020)."""


def _register_commands() -> None:
    from trailersim.cli.bench import bench
    from trailersim.cli.compare import compare
    from trailersim.cli.export import export
    from trailersim.cli.paper import paper
    from trailersim.cli.plan import plan
    from trailersim.cli.robustness import robustness
    from trailersim.cli.studio import studio
    from trailersim.cli.study import run, sweep
    from trailersim.cli.tune import tune
    from trailersim.cli.view import animate, report

    main.add_command(paper)
    main.add_command(robustness)
    main.add_command(bench)
    main.add_command(run)
    main.add_command(sweep)
    main.add_command(animate)
    main.add_command(report)
    main.add_command(export)
    main.add_command(compare)
    main.add_command(tune)
    main.add_command(plan)
    main.add_command(studio)


_register_commands()
