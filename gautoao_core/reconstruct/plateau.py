"""Stopping the fit when its loss stops falling (``reconstruct.fit.plateau``)."""

from __future__ import annotations

from collections import deque


class PlateauStop:
    """Fed the loss of each step, says when the loss has gone flat: the mean over the last ``window``
    steps is less than ``min_gain`` (a fraction) below the mean over the ``window`` steps before.

    Each step fits one view, so single losses swing with the view; a window that covers every view
    at least once compares like with like.
    """

    def __init__(self, window: int, min_gain: float) -> None:
        if window < 1:
            raise ValueError(f"window must be at least 1 step, got {window}")
        self.window, self.min_gain = int(window), float(min_gain)
        self._losses: deque[float] = deque(maxlen=2 * self.window)

    def update(self, loss: float) -> bool:
        """Add one step's loss; True when the last two windows show the plateau."""
        self._losses.append(float(loss))
        if len(self._losses) < 2 * self.window:
            return False
        values = list(self._losses)
        before = sum(values[:self.window]) / self.window
        last = sum(values[self.window:]) / self.window
        return before - last < self.min_gain * abs(before)
