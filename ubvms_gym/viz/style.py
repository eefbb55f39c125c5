"""What the figures and the rendered frames share, so a flipper looks the same in both."""

from __future__ import annotations

#: The flippers in action order (front-right, front-left, rear-left, rear-right).
FLIPPER_NAMES: tuple[str, ...] = ("FR", "FL", "RL", "RR")
#: Each flipper's colour (matplotlib's tab10 blue, orange, green, purple), hex.
FLIPPER_COLOURS: tuple[str, ...] = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd")


def rgb(colour: str) -> tuple[int, int, int]:
    """``"#rrggbb"`` as an (r, g, b) tuple of 0-255 integers."""
    return int(colour[1:3], 16), int(colour[3:5], 16), int(colour[5:7], 16)


__all__ = ["FLIPPER_COLOURS", "FLIPPER_NAMES", "rgb"]
