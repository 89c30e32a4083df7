"""A motion clip on the SMPL tree: the common currency of motion sources and virtual sensors."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from services.body.skeleton import NUM_JOINTS, Skeleton


@dataclass
class Motion:
    """Root trajectory and local joint rotations of one subject, sampled at `fps`.

    root_pos (T, 3) m, world z-up; local_quat (T, 24, 4) w,x,y,z relative to each parent
    (the pelvis's is global). `contact` (T, 2) left/right foot contact when the source knows
    it (the procedural generator does); `labels` names what the clip contains.
    """

    fps: float
    root_pos: np.ndarray
    local_quat: np.ndarray
    height_m: float
    mass_kg: float
    contact: np.ndarray | None = None
    labels: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        T = self.root_pos.shape[0]
        if self.root_pos.shape != (T, 3) or self.local_quat.shape != (T, NUM_JOINTS, 4):
            raise ValueError(f"Motion arrays have shapes {self.root_pos.shape} and "
                             f"{self.local_quat.shape}; expected (T, 3) and (T, 24, 4)")
        if self.contact is not None and self.contact.shape != (T, 2):
            raise ValueError(f"contact has shape {self.contact.shape}; expected ({T}, 2)")

    @property
    def num_frames(self) -> int:
        return int(self.root_pos.shape[0])

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps

    @property
    def skeleton(self) -> Skeleton:
        return Skeleton(self.height_m)

    def global_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Global joint positions (T, 24, 3) and rotations (T, 24, 4)."""
        return self.skeleton.fk(self.local_quat, self.root_pos)
