"""Writing a `BvhFile` back to disk (the synthetic corpus and test fixtures use it).

The text round-trips through `parse_bvh`: same hierarchy, channels and frame time, values to
`decimals` places. The HIERARCHY is written depth first (each joint's children in the order the
joints are given), and the MOTION columns follow that order, each joint's values taken from its own
`first_channel`: joints given in another order (a skeleton listing its legs after its arms, where a
depth-first file has them after the head) still parse back with each joint's own motion. Writes go
to a temporary file first and are renamed into place, so a crash never leaves half a take behind.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from gesture_robot.atomic_file import atomic_output
from gesture_robot.motion.bvh import BvhFile, BvhJoint


def _children(joints: tuple[BvhJoint, ...], index: int) -> list[int]:
    return [k for k, j in enumerate(joints) if j.parent_index == index]


def _format_offset(offset: tuple[float, float, float]) -> str:
    return " ".join(f"{v:.6f}" for v in offset)


def _depth_first(joints: tuple[BvhJoint, ...], index: int) -> list[int]:
    """The joints under `index` (itself first) in the order the HIERARCHY writes them."""
    order = [index]
    for child in _children(joints, index):
        order.extend(_depth_first(joints, child))
    return order


def _motion_columns(bvh: BvhFile, order: list[int]) -> np.ndarray:
    """`bvh.frames` with its columns in the file's channel order: each joint's, in `order`."""
    columns = [j.first_channel + k for j in (bvh.joints[i] for i in order) for k in range(len(j.channels))]
    if sorted(columns) != list(range(bvh.n_channels)):
        raise ValueError(
            f"the joints' channels do not name each of the frames' {bvh.n_channels} columns once: "
            "give each joint its own columns (first_channel, then one per channel)"
        )
    return bvh.frames[:, columns]


def _hierarchy_lines(joints: tuple[BvhJoint, ...], index: int, depth: int) -> list[str]:
    joint = joints[index]
    pad = "\t" * depth
    if joint.is_end_site:
        return [f"{pad}End Site", f"{pad}{{", f"{pad}\tOFFSET {_format_offset(joint.offset)}", f"{pad}}}"]
    keyword = "ROOT" if joint.parent_index < 0 else "JOINT"
    lines = [
        f"{pad}{keyword} {joint.name}",
        f"{pad}{{",
        f"{pad}\tOFFSET {_format_offset(joint.offset)}",
        f"{pad}\tCHANNELS {len(joint.channels)} {' '.join(joint.channels)}".rstrip(),
    ]
    for child in _children(joints, index):
        lines.extend(_hierarchy_lines(joints, child, depth + 1))
    lines.append(f"{pad}}}")
    return lines


def bvh_text(bvh: BvhFile, decimals: int = 4) -> str:
    """The file contents. Joints may be listed in any order; each joint's `first_channel` says where
    its values are in `bvh.frames` (parse_bvh lists them depth first, the order written here)."""
    roots = [k for k, j in enumerate(bvh.joints) if j.parent_index < 0]
    if len(roots) != 1:
        raise ValueError(f"a BVH file has exactly one root joint, this one has {len(roots)}")
    order = _depth_first(bvh.joints, roots[0])
    if len(order) != len(bvh.joints):
        unreached = len(bvh.joints) - len(order)
        raise ValueError(f"{unreached} of the joints are not under the root {bvh.joints[roots[0]].name}")
    frames = _motion_columns(bvh, order)
    out = io.StringIO()
    out.write("HIERARCHY\n")
    out.write("\n".join(_hierarchy_lines(bvh.joints, roots[0], 0)))
    out.write(f"\nMOTION\nFrames: {bvh.n_frames}\nFrame Time: {bvh.frame_time_s:.8f}\n")
    np.savetxt(out, frames, fmt=f"%.{decimals}f", delimiter=" ")
    return out.getvalue()


def write_bvh(path: str | Path, bvh: BvhFile, decimals: int = 4) -> Path:
    """Write atomically (temporary file, then rename). Returns the path written."""
    path = Path(path)
    with atomic_output(path) as stream:
        stream.write(bvh_text(bvh, decimals).encode("utf-8"))
    return path
