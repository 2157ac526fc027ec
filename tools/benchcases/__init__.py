"""Benchmark cases, discovered by ``coopnav_tools.bench``.

Each module here exposes ``CASES: dict[str, Callable[[], Callable[[], object]]]``: a setup
function per case name that builds the inputs (untimed) and returns the zero-argument
callable that is timed.  Optional ``REPEATS: dict[str, int]`` overrides the repeat count."""
