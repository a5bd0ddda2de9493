"""The synthetic world: the embedded default flight that needs no data.

``render_flight(seed=0, preset="default")`` returns a lazy :class:`SyntheticFlight`: a
procedural farmland world (fields of varied and of genuinely smooth texture, a road network
with crossroads, buildings with shadows, trees, ponds), a reference orthophoto of it from
another date at 0.5 m/px, and nadir UAV frames rendered on access with ground truth, priors and
land-cover labels.
"""

from mlauvv.datasets.synthetic.camera import CameraEffects, FrameRenderer, frame_to_raster_matrix
from mlauvv.datasets.synthetic.flight import FlightTruth, SyntheticFlight, render_flight
from mlauvv.datasets.synthetic.paint import LABEL_CODES, paint_labels, paint_world
from mlauvv.datasets.synthetic.presets import PRESETS, SyntheticConfig, make_config
from mlauvv.datasets.synthetic.reference import (
    ReferenceStyle,
    draw_misregistration,
    render_reference,
)
from mlauvv.datasets.synthetic.scene import Scene, WorldConfig, generate_scene
from mlauvv.datasets.synthetic.trajectory import Trajectory, lawnmower, straight
from mlauvv.datasets.synthetic.world import World, WorldRaster, label_from_fractions

__all__ = [
    "LABEL_CODES",
    "PRESETS",
    "CameraEffects",
    "FlightTruth",
    "FrameRenderer",
    "ReferenceStyle",
    "Scene",
    "SyntheticConfig",
    "SyntheticFlight",
    "Trajectory",
    "World",
    "WorldConfig",
    "WorldRaster",
    "draw_misregistration",
    "frame_to_raster_matrix",
    "generate_scene",
    "label_from_fractions",
    "lawnmower",
    "make_config",
    "paint_labels",
    "paint_world",
    "render_flight",
    "render_reference",
    "straight",
]
