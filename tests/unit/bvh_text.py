"""BVH text of a joint tree, for tests that write a rig in some convention and read it back."""

from __future__ import annotations

import numpy as np


def bvh_text(names: list[str], parents: list[int], offsets: list[np.ndarray],
             angles: list[np.ndarray], root_pos: np.ndarray, fps: float, *, rotation: str,
             root_channels: str, end_site: str, decimals: int) -> str:
    """The BVH file of joints 0… (0 the root, parents[i] < 0 for it): offsets[i] (3,) and
    root_pos (T, 3) in the file's axes and units, angles[i] (T, 3) in degrees in the order of
    `rotation` (e.g. "Zrotation Yrotation Xrotation"); `root_channels` are the root's
    ("6 Xposition Yposition Zposition"), `end_site` the offset text of each leaf's end site."""
    kids = {i: [c for c in range(len(names)) if parents[c] == i] for i in range(len(names))}
    lines, cols = ["HIERARCHY"], []

    def emit(i: int, depth: int) -> None:
        pad = "\t" * depth
        off = offsets[i]
        lines.append(f"{pad}{'ROOT' if i == 0 else 'JOINT'} {names[i]}\n{pad}{{")
        lines.append(f"{pad}\tOFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        lines.append(f"{pad}\tCHANNELS {root_channels if i == 0 else '3'} {rotation}")
        cols.append(angles[i])
        for c in kids[i]:
            emit(c, depth + 1)
        if not kids[i]:
            lines.append(f"{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET {end_site}\n{pad}\t}}")
        lines.append(f"{pad}}}")

    emit(0, 0)
    values = np.concatenate([root_pos, *cols], axis=1)
    lines += ["MOTION", f"Frames: {len(root_pos)}", f"Frame Time: {1.0 / fps:.8f}"]
    lines += [" ".join(f"{v:.{decimals}f}" for v in row) for row in values]
    return "\n".join(lines) + "\n"
