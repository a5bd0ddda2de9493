"""Loading a flight whose frames stream from a ROS bag (``[frames] bag``; see :mod:`.rosbag_import`).

The poses CSV of such a flight has an ``index`` column and ``name`` = each frame's log time in
nanoseconds, which is how :class:`.rosbag.BagFrames` finds the frame in the bag again.
"""

from __future__ import annotations

from mlauvv.datasets import rosbag as rb
from mlauvv.datasets.manifest import Manifest
from mlauvv.datasets.poses import PoseRow, read_poses_csv
from mlauvv.errors import DataError


def bag_records(m: Manifest) -> tuple[list[PoseRow], list[str], rb.BagFrames]:
    """Pose rows (in index order), record sources and the image loader of a bag manifest."""
    assert m.frames_bag is not None and m.frames_topic is not None  # manifest: together
    topic = m.frames_topic
    bag = m.resolve(m.frames_bag)
    if rb.bag_kind(bag) is None:
        raise DataError(f"manifest {m.path}: [frames] bag {bag} is not a ROS bag", path=bag)
    csv_path = m.resolve(m.poses_csv)
    rows = read_poses_csv(csv_path)
    if any(r.index is None for r in rows):
        raise DataError(
            f"poses CSV {csv_path}: a bag flight's poses need an index column", path=csv_path
        )
    rows = sorted(rows, key=lambda r: r.index or 0)  # all set: checked above
    if [r.index for r in rows] != list(range(len(rows))):
        raise DataError(
            f"poses CSV {csv_path}: indices must be 0..{len(rows) - 1}, each once", path=csv_path
        )
    sources = []
    for r in rows:
        if r.name is None or not r.name.isdigit():
            raise DataError(
                f"poses CSV {csv_path.name} line {r.line}: a bag frame's name must be its log time "
                f"in ns, got {r.name!r}",
                path=csv_path,
            )
        sources.append(rb.frame_source(bag, topic, int(r.name)))
    return rows, sources, rb.BagFrames(bag, topic, gray=m.gray)
