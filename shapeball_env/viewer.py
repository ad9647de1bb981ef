"""The window of ``render_mode="human"``: each frame of the top view (``render.py``) shown with pygame.

pygame comes with the ``viewer`` extra (``pip install 'shapeball[viewer]'``); without it an env asked
for ``"human"`` fails at construction, naming the extra. The window opens at the first frame (and
again after ``close()``), takes the frame's size in pixels and is paced to the frames per second
``show`` is given (the envs give their control rate, so the balls roll in real time). Closing it by hand stops the
frames until the env is closed. pygame has one window per process. Headless machines (CI) run it
with ``SDL_VIDEODRIVER=dummy``.
"""

from __future__ import annotations

import os

import numpy as np
from gymnasium.error import DependencyNotInstalled

RENDER_MODES = ["human", "rgb_array"]
INSTALL_HINT = "render_mode='human' opens a window with pygame: pip install 'shapeball[viewer]'"


def _pygame():
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError as e:
        raise DependencyNotInstalled(INSTALL_HINT) from e
    return pygame


def check_render_mode(render_mode: str | None) -> None:
    """ValueError unless ``render_mode`` is None or one of ``RENDER_MODES``."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")


class Viewer:
    """A pygame window titled ``title`` showing RGB frames (uint8, (height, width, 3))."""

    def __init__(self, title: str):
        _pygame()  # fail here, at the env's construction, rather than at the first frame
        self.title = title
        self._window = None
        self._clock = None
        self._dismissed = False

    def show(self, frame: np.ndarray, fps: float) -> None:
        """Draw ``frame``, then wait until 1 / ``fps`` s has passed since the last one."""
        pygame = _pygame()
        if self._dismissed:
            return
        height, width = frame.shape[:2]
        if self._window is None or self._window.get_size() != (width, height):
            pygame.display.init()
            pygame.display.set_caption(self.title)
            self._window = pygame.display.set_mode((width, height))
            self._clock = pygame.time.Clock()
        if any(event.type == pygame.QUIT for event in pygame.event.get()):
            self.close()
            self._dismissed = True
            return
        pygame.surfarray.blit_array(self._window, np.ascontiguousarray(np.transpose(frame, (1, 0, 2))))
        pygame.display.flip()
        assert self._clock is not None  # made with the window
        self._clock.tick(fps)

    @property
    def is_open(self) -> bool:
        return self._window is not None

    def close(self) -> None:
        """Close the window (a later frame opens it again)."""
        if self._window is not None:
            _pygame().display.quit()
            self._window = self._clock = None
        self._dismissed = False

    def __getstate__(self) -> dict:
        """A copy shows its frames in a window of its own."""
        return {"title": self.title}

    def __setstate__(self, state: dict) -> None:
        Viewer.__init__(self, state["title"])


def make_viewer(render_mode: str | None, title: str) -> Viewer | None:
    """The window for ``render_mode="human"`` (None for the other modes), after checking the mode."""
    check_render_mode(render_mode)
    return Viewer(title) if render_mode == "human" else None
