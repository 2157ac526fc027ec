"""The dashboard on a terminal: a ``rich.live.Live`` redrawn from its own thread.

The producer (the companion's loop) calls :meth:`LiveDashboard.update` with a new
:class:`~coopnav_mav.ui.view.DashboardView`; that only stores a reference (one attribute
assignment, atomic under the GIL), so it never waits for the terminal and never renders.
The render thread wakes every ``1 / max_hz`` seconds and redraws only when the view it
finds is not the one it drew last: at most ``max_hz`` frames a second however fast the
producer goes, and none when nothing changed.

Used as a context manager it stops the thread and restores the terminal (cursor, the
alternate screen) however the block ends, an exception in the producer included::

    with LiveDashboard(Console()) as dash:
        for view in views():
            dash.update(view)
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from types import TracebackType

from rich.console import Console, RenderableType
from rich.live import Live
from rich.text import Text

from coopnav_mav.ui.dashboard import render
from coopnav_mav.ui.view import DashboardView

MAX_HZ = 10.0


class LiveDashboard:
    """A live dashboard on ``console`` (a new ``Console()`` when None).

    ``max_hz`` bounds the redraw rate; ``render_fn`` turns a view into a renderable (the
    pure :func:`coopnav_mav.ui.dashboard.render`); ``screen`` uses the alternate screen;
    ``redirect_output`` lets ``print`` and logging to stdout/stderr appear above the
    dashboard (through the console's lock, so a producer that prints can then wait for a
    frame being written: off by default).  ``frames`` counts the renders done."""

    def __init__(
        self,
        console: Console | None = None,
        *,
        max_hz: float = MAX_HZ,
        render_fn: Callable[[DashboardView], RenderableType] = render,
        screen: bool = False,
        redirect_output: bool = False,
    ):
        if not max_hz > 0:
            raise ValueError(f"max_hz must be > 0, got {max_hz}")
        self.console = console if console is not None else Console()
        self.period_s = 1.0 / max_hz
        self.frames = 0
        self.last_error: str | None = None
        self._render_fn = render_fn
        self._screen = screen
        self._redirect = redirect_output
        self._view = DashboardView()
        self._drawn: DashboardView | None = None
        self._live: Live | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._state_lock = threading.Lock()  # start/stop only, never taken by update()

    @property
    def view(self) -> DashboardView:
        """The latest view given to :meth:`update`."""
        return self._view

    @property
    def running(self) -> bool:
        return self._thread is not None

    def update(self, view: DashboardView) -> None:
        """Hand over the newest view: O(1), no lock, no rendering in the caller's thread."""
        self._view = view

    def start(self) -> None:
        """Show the dashboard and start the render thread (a no-op when running)."""
        with self._state_lock:
            if self._thread is not None:
                return
            self._stop.clear()
            self._drawn = None
            self._live = Live(
                console=self.console,
                auto_refresh=False,  # our thread paces the frames
                screen=self._screen,
                redirect_stdout=self._redirect,
                redirect_stderr=self._redirect,
                transient=False,
            )
            self._live.start(refresh=False)
            self._thread = threading.Thread(target=self._run, name="coopnav-dashboard", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """Stop the thread, draw the latest view once more if it is new, and restore the
        terminal (a no-op when not running)."""
        with self._state_lock:
            thread, live = self._thread, self._live
            if thread is None or live is None:
                return
            self._stop.set()
            thread.join()
            try:
                self._draw(live)
            finally:
                live.stop()
                self._thread = self._live = None

    def _run(self) -> None:
        live = self._live
        assert live is not None
        while not self._stop.wait(self.period_s):
            self._draw(live)

    def _draw(self, live: Live) -> None:
        view = self._view  # one read: the producer may swap it meanwhile
        if view is self._drawn:
            return
        self._drawn = view
        self.frames += 1
        try:
            # rich lays the renderable out in refresh(), so both steps can meet a bug
            live.update(self._render_fn(view), refresh=True)
        except Exception as exc:  # a rendering bug must not kill the thread or the app
            self.last_error = f"{type(exc).__name__}: {exc}"
            try:
                live.update(Text(f"dashboard: cannot render this view ({self.last_error})"))
                live.refresh()
            except Exception:  # the terminal itself is gone: last_error says why
                pass

    def __enter__(self) -> LiveDashboard:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
