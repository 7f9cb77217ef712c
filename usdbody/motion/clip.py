"""Motion clips: parent-local joint matrices over time on their own skeleton, and a clip retargeted to a rig."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError


@dataclass(frozen=True, eq=False)
class Motion:
    """A clip of joint-local matrices on the motion's own skeleton.

    names : tuple of str, (n,)  joint names (leaf names; unique)
    parents : (n,) int64, -1 for roots; parents precede children
    local : (n_frames, n, 4, 4) float64  parent-local matrices, metres, +Y up
    times : (n_frames,) float64  time codes
    time_codes_per_second : float
    rest_local : (n, 4, 4) float64 or None  the pose the movement is measured from (None: unknown)
    """

    names: tuple
    parents: np.ndarray
    local: np.ndarray
    times: np.ndarray
    time_codes_per_second: float = 24.0
    rest_local: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))
        object.__setattr__(self, "parents", np.asarray(self.parents, dtype=np.int64))
        object.__setattr__(self, "local", np.asarray(self.local, dtype=np.float64))
        object.__setattr__(self, "times", np.asarray(self.times, dtype=np.float64))
        n = len(self.names)
        if self.local.ndim != 4 or self.local.shape[1:] != (n, 4, 4) or len(self.times) != len(self.local):
            raise ParameterError(f"motion: local transforms {self.local.shape} do not fit {n} joints and "
                                 f"{len(self.times)} times")
        if len(set(self.names)) != n:
            dup = sorted({x for x in self.names if self.names.count(x) > 1})
            raise ParameterError(f"motion: repeated joint names {dup[:5]}")
        if self.rest_local is not None:
            object.__setattr__(self, "rest_local", np.asarray(self.rest_local, dtype=np.float64))

    @property
    def n_frames(self) -> int:
        return len(self.times)


@dataclass(frozen=True, eq=False)
class Retargeted:
    """A motion on a target rig.

    local : (n_frames, n_joints, 4, 4) float64  the rig's parent-local matrices
    times : (n_frames,) float64  time codes at ``time_codes_per_second``
    matched : tuple of str  target joint names driven by a source joint
    root_scale : float  factor applied to root-motion offsets
    """

    local: np.ndarray
    times: np.ndarray
    time_codes_per_second: float
    matched: tuple
    root_scale: float
