"""Tools: benchmarks, log replay and the paper's experiments.

The folder is ``tools/`` in the repository and installs as the package ``coopnav_tools``
(pyproject.toml maps it), so nothing generic lands in site-packages: import it as
``coopnav_tools`` and run it as ``python -m coopnav_tools.bench`` or through ``coopnav
experiment ...``.  The flight path (``coopnav_mav``) imports it only when such a tool
subcommand is invoked (``coopnav_mav.cli.TOOL_COMMANDS``)."""
