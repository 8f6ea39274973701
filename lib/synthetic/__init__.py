"""Synthetic thermal-infrared UAV benchmark in the Anti-UAV410 layout (see docs/synthetic.md).

- :func:`simulate_sequence` -- labels, events and attributes of one sequence, no pixels (milliseconds).
- :class:`SequenceRenderer` -- frames of a simulation, (512, 640, 3) uint8.
- :func:`iter_sequence` -- ``(frame, exist, gt_rect)`` per frame in memory.
- :func:`generate_dataset` -- write ``<out>/<split>/<seq>/...`` with resume.
- :func:`read_dataset`, :func:`compute_statistics`, :func:`format_table` -- calibration statistics.
"""
from lib.synthetic.plan import FrameRange
from lib.synthetic.render import SequenceRenderer
from lib.synthetic.simulate import Simulation, sequence_name, simulate_sequence
from lib.synthetic.stats import compute_statistics, format_table, read_dataset
from lib.synthetic.writer import generate_dataset, iter_sequence, parse_frames, parse_splits

__all__ = ["FrameRange", "SequenceRenderer", "Simulation", "sequence_name", "simulate_sequence",
           "compute_statistics", "format_table", "read_dataset", "generate_dataset", "iter_sequence",
           "parse_frames", "parse_splits"]
