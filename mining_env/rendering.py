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


class FrameDrawer:
    """Draws frames of one layout. The map, axes and legend are drawn once; each frame restores them and draws
    only the ores, agents and title on top (matplotlib blitting), about ten times faster than a full draw."""

    def __init__(self, layout: Layout, config: MiningConfig, size_px: int = 640):
        dpi = 100
        self.layout, self.config = layout, config
        self.fig = Figure(figsize=(size_px * 1.3 / dpi, size_px / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.fig.add_axes((0.04, 0.05, 0.68, 0.86))
        ax.set_xlim(0, config.map_size)
        ax.set_ylim(0, config.map_size)
        ax.set_aspect("equal")
        ax.set_facecolor("#f4efe6")
        ax.tick_params(labelsize=7)
        self.fig.legend(handles=_legend_handles(), loc="center left", bbox_to_anchor=(0.74, 0.5), fontsize=8,
                        frameon=False)
        self.ores = [ax.add_patch(Circle((x, y), radius, edgecolor=ORE_COLOURS[ore_type], linewidth=1.2,
                                         animated=True))
                     for (x, y), ore_type, radius in zip(layout.ore_positions, layout.ore_types, layout.ore_radii)]
        self.agents = [ax.scatter([], [], c=colour, marker=marker, s=36, edgecolors="black", linewidths=0.5,
                                  zorder=3, animated=True) for colour, marker in CLASS_STYLES]
        self.title = ax.set_title("", fontsize=9, animated=True)
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)

    def draw(self, state: dict) -> np.ndarray:
        """One ``(H, W, 3)`` uint8 frame of ``state`` (the env's snapshot dict)."""
        for ore, ore_type, stage in zip(self.ores, self.layout.ore_types, state["stages"]):
            ore.set_facecolor((*_rgb(ORE_COLOURS[ore_type]), STAGE_ALPHA[stage]))
            ore.set_linestyle("--" if stage == 0 else "-")
        for cls, agents in enumerate(self.agents):
            agents.set_offsets(state["positions"][self.layout.agent_classes == cls])
        phi = state["team_fitness"]
        refined = int((state["stages"] == REFINED).sum())
        self.title.set_text(f"t = {state['t']} / {self.config.max_steps}    Phi = ({phi[0]:.2f}, {phi[1]:.2f})"
                            f"    refined {refined} / {self.layout.n_ores}")
        self.canvas.restore_region(self.background)
        for artist in (*self.ores, *self.agents, self.title):
            self.fig.draw_artist(artist)
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()



def _rgb(hex_colour: str) -> tuple[float, float, float]:
    return tuple(int(hex_colour[i:i + 2], 16) / 255 for i in (1, 3, 5))


class Renderer:
    """Draws frames for an env; with ``human=True`` shows them in a pygame window instead of returning them."""

    def __init__(self, config: MiningConfig, human: bool = False, fps: int = 10):
        self.config, self.human, self.fps = config, human, fps
        self._drawer: FrameDrawer | None = None
        self._window = None
        self._clock = None

    def render(self, layout: Layout, state: dict) -> np.ndarray | None:
        if self._drawer is None or self._drawer.layout is not layout:  # a new layout at each randomized reset
            self._drawer = FrameDrawer(layout, self.config)
        frame = self._drawer.draw(state)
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
