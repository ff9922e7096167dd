"""The active World of the PettingZoo environment (``env.world``): the World that steps holds the window's bodies
that exist at the current frame or start within the next ``REBASE_STEPS`` + 1 decisions, plus every simulated
body; it is rebuilt every ``REBASE_STEPS`` decisions (``World.subset`` of the window's World, state carried over),
so a step costs the bodies on the road (≈ 55 on the built-in highD recording), not every body of the window
(≈ 100 in 20 s).

``ActiveWorld`` is a base class of ``SimCARSParallelEnv``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .world import INT, BodyMode, World

if TYPE_CHECKING:
    from .background import Background
    from .env_data import EpisodeFrames

__all__ = ["REBASE_STEPS", "ActiveWorld"]

#: Every REBASE_STEPS decisions the active World is rebuilt with the bodies that exist then or soon (``_rebase``).
REBASE_STEPS = 10

_MODE = INT["mode"]


class ActiveWorld:
    """The active-World methods of ``SimCARSParallelEnv`` (see the module docstring)."""

    # The attributes of the environment (``SimCARSParallelEnv._setup``) used here.
    frames: EpisodeFrames
    world: World
    _master: World
    _master_lives: np.ndarray
    _agent_master: np.ndarray
    _active: np.ndarray
    _columns: np.ndarray
    _gone: np.ndarray
    _lookahead: int
    _background: Background

    def _rebase(self, old: World | None) -> None:
        """Make the active World: the bodies of the window that exist now or start within the look-ahead
        (``REBASE_STEPS`` + 1 decisions), plus every body still simulated; bodies whose log has ended (and that
        are not simulated) or that were removed are dropped. The active World is a ``World.subset`` of the
        window's World (constants, and recorded states from the current frame − 1 on); kept bodies carry their state
        over, new ones start from the window's initial state (they are not recorded yet, so they are absent).
        ``old`` None: reset."""
        master = self._master
        if old is None:
            frame = self.frames.first
            self._gone = np.zeros(master.num_bodies, dtype=bool)
        else:
            frame = old.frame
            mode = old.state.ints[_MODE, 0]
            self._gone[self._active[mode == BodyMode.REMOVED]] = True
            simulated = self._active[mode == BodyMode.CONTROLLED]
        first, last = self._master_lives.T
        wanted = (first <= frame + self._lookahead) & (last >= frame) & ~self._gone
        if old is not None:
            wanted[simulated] = True
        active = np.nonzero(wanted)[0]
        master.state.frame = frame            # never stepped: its frame tells subset to keep records from frame − 1
        world = master.subset(master.body_ids[active])
        state = world.state
        if old is not None:
            position = np.full(master.num_bodies, -1, dtype=np.int64)
            position[self._active] = np.arange(len(self._active))
            kept = position[active] >= 0
            source = position[active][kept]
            target = np.nonzero(kept)[0]
            state.real[:, :, target] = old.state.real[:, :, source]
            state.ints[:, :, target] = old.state.ints[:, :, source]
            state.lanes[:, target] = old.state.lanes[:, source]
            joined = master.body_ids[active[~kept]]
        else:
            joined = master.body_ids[active]
        self._set_world(world, active)
        self._background.rebase(world, joined)

    def _set_world(self, world: World, active: np.ndarray) -> None:
        self.world = world
        self._active = active
        column = np.full(self._master.num_bodies, -1, dtype=np.int64)
        column[active] = np.arange(len(active))
        self._columns = column[self._agent_master]
