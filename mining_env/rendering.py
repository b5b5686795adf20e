"""Frames of a cooperative-mining episode: drawn with matplotlib's Agg canvas (no display needed), shown in a
pygame window for ``render_mode="human"``.

A frame shows the map, every ore as a circle of its work radius (colour: type; fill: stage, from a dashed
empty outline when unmarked to a solid disc when refined), every agent as a marker of its class, a legend, and
the step, the team fitness and the ores refined in the title.
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from mining_env.config import CLASS_NAMES, ORE_TYPES, REFINED, STAGE_NAMES, Layout, MiningConfig

ORE_COLOURS = ("#b5562e", "#2f8fc4")  # iron (rust), calcite (blue)
STAGE_ALPHA = (0.0, 0.2, 0.45, 0.9)  # fill opacity per stage: unmarked, marked, extracted, refined
CLASS_STYLES = (("#2a9d3f", "^"), ("#e08a00", "s"), ("#7a3fb8", "o"))  # rover, excavator, refiner


def _legend_handles() -> list:
    handles = [Patch(facecolor=c, edgecolor=c, label=name) for c, name in zip(ORE_COLOURS, ORE_TYPES)]
    for stage, alpha in enumerate(STAGE_ALPHA):
        handles.append(Patch(facecolor=(0.3, 0.3, 0.3, alpha), edgecolor="0.3", linestyle="--" if stage == 0
                             else "-", label=STAGE_NAMES[stage]))
    handles += [Line2D([], [], color=colour, marker=marker, linestyle="", markersize=7, label=name)
                for (colour, marker), name in zip(CLASS_STYLES, CLASS_NAMES)]
    return handles


def draw_frame(layout: Layout, state: dict, config: MiningConfig, size_px: int = 640) -> np.ndarray:
    """One ``(H, W, 3)`` uint8 frame of ``state`` (the env's snapshot dict) on ``layout``."""
    dpi = 100
    fig = Figure(figsize=(size_px * 1.3 / dpi, size_px / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.04, 0.05, 0.68, 0.86))
    ax.set_xlim(0, config.map_size)
    ax.set_ylim(0, config.map_size)
    ax.set_aspect("equal")
    ax.set_facecolor("#f4efe6")
    ax.tick_params(labelsize=7)

    for (x, y), ore_type, radius, stage in zip(layout.ore_positions, layout.ore_types, layout.ore_radii,
                                               state["stages"]):
        colour = ORE_COLOURS[ore_type]
        ax.add_patch(Circle((x, y), radius, facecolor=(*_rgb(colour), STAGE_ALPHA[stage]), edgecolor=colour,
                            linewidth=1.2, linestyle="--" if stage == 0 else "-"))
    for cls, (colour, marker) in enumerate(CLASS_STYLES):
        pos = state["positions"][layout.agent_classes == cls]
        ax.scatter(pos[:, 0], pos[:, 1], c=colour, marker=marker, s=36, edgecolors="black", linewidths=0.5,
                   zorder=3)

    phi = state["team_fitness"]
    refined = int((state["stages"] == REFINED).sum())
    ax.set_title(f"t = {state['t']} / {config.max_steps}    Phi = ({phi[0]:.2f}, {phi[1]:.2f})    "
                 f"refined {refined} / {layout.n_ores}", fontsize=9)
    fig.legend(handles=_legend_handles(), loc="center left", bbox_to_anchor=(0.74, 0.5), fontsize=8,
               frameon=False)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _rgb(hex_colour: str) -> tuple[float, float, float]:
    return tuple(int(hex_colour[i:i + 2], 16) / 255 for i in (1, 3, 5))


class Renderer:
    """Draws frames for an env; with ``human=True`` shows them in a pygame window instead of returning them."""

    def __init__(self, config: MiningConfig, human: bool = False, fps: int = 10):
        self.config, self.human, self.fps = config, human, fps
        self._window = None
        self._clock = None

    def render(self, layout: Layout, state: dict) -> np.ndarray | None:
        frame = draw_frame(layout, state, self.config)
        if not self.human:
            return frame
        self._show(frame)
        return None

    def _show(self, frame: np.ndarray) -> None:
        try:
            import pygame
        except ImportError as error:
            raise RuntimeError("render_mode='human' needs pygame: pip install 'cooperative-mining[render]' "
                               "(render_mode='rgb_array' needs no display)") from error
        if self._window is None:
            try:
                pygame.display.init()
                self._window = pygame.display.set_mode(frame.shape[1::-1])
            except pygame.error as error:
                raise RuntimeError(f"render_mode='human' could not open a window ({error}); "
                                   "use render_mode='rgb_array' without a display") from error
            pygame.display.set_caption("Cooperative mining")
            self._clock = pygame.time.Clock()
        pygame.event.pump()
        self._window.blit(pygame.surfarray.make_surface(frame.swapaxes(0, 1)), (0, 0))
        pygame.display.flip()
        self._clock.tick(self.fps)

    def close(self) -> None:
        if self._window is not None:
            import pygame

            pygame.display.quit()
            self._window = None
