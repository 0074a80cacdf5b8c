"""
SegmentToNodes (the paper's Algorithm 2): split one category's LiDAR into object nodes.

Walking the bins in order, a positive reading joins the current segment when it
differs from the segment's last reading by strictly less than ``tau``; otherwise
it starts a new segment. A zero reading closes the current segment.

Addition to Algorithm 2 (documented, off unless ``wrap=True``): on a full-circle
scan the last bin neighbours bin 0, so a segment still open at the last bin joins
the segment that starts at bin 0 when the two readings differ by less than ``tau``.
Without it, one object straddling the scan's seam would become two nodes.

:func:`segment_to_nodes` is the algorithm as written, one ring at a time.
:func:`segment_labels` computes the same segmentation for any number of rings at
once in compiled code (:mod:`reff_reward.graph_kernels`); the tests hold the two
equal.
"""

from dataclasses import dataclass

import numpy as np

from reff_reward.graph_kernels import label_segments, VICINITY_OK

DEFAULT_TAU = 0.1
"""The paper's LiDAR reading difference threshold (Table 1)."""


@dataclass(frozen=True)
class Segment:
    """One node's worth of consecutive readings."""

    bins: tuple[int, ...]
    """Bin indices in the order the segment was walked."""
    readings: tuple[float, ...]
    """The vicinity at each of those bins."""


def check_tau(tau: float) -> float:
    """Return ``tau`` as a float, or raise ValueError unless it is positive and finite."""
    tau = float(tau)
    if not (np.isfinite(tau) and tau > 0.0):
        raise ValueError(f'tau must be a positive finite number, got {tau!r}')
    return tau


def segment_to_nodes(readings: np.ndarray, tau: float = DEFAULT_TAU,
                     wrap: bool = False) -> list[Segment]:
    """Segment one category's vicinities exactly as Algorithm 2 does.

    :param readings: 1-D vicinities in [0, 1].
    :param tau: join threshold; a reading joins when ``|d_i - last| < tau``.
    :param wrap: join a segment open at the last bin to one starting at bin 0.
    """
    tau = check_tau(tau)
    readings = np.asarray(readings, dtype=np.float64)
    if readings.ndim != 1:
        raise ValueError(f'readings must be 1-D, got shape {readings.shape}')
    segments: list[tuple[list[int], list[float]]] = []
    bins: list[int] = []
    values: list[float] = []
    for i, d in enumerate(readings.tolist()):
        if d > 0.0:
            if not values or abs(d - values[-1]) < tau:
                bins.append(i)
                values.append(d)
            else:
                segments.append((bins, values))
                bins, values = [i], [d]
        elif values:
            segments.append((bins, values))
            bins, values = [], []
    if values:
        segments.append((bins, values))
    last = len(readings) - 1
    if (wrap and len(segments) >= 2 and segments[0][0][0] == 0 and segments[-1][0][-1] == last
            and abs(readings[0] - readings[last]) < tau):
        tail_bins, tail_values = segments.pop()
        head_bins, head_values = segments[0]
        segments[0] = (tail_bins + head_bins, tail_values + head_values)
        # The joined segment starts where the tail started; keep scan order by start.
        segments.append(segments.pop(0))
    return [Segment(tuple(b), tuple(v)) for b, v in segments]


def segment_labels(readings: np.ndarray, tau: float = DEFAULT_TAU,
                   wrap: bool = False) -> np.ndarray:
    """Label every bin with its segment index along the last axis, -1 where empty.

    Segments are numbered 0, 1, ... by the bin at which they start, in scan
    order; with ``wrap``, the bins before a ring's first start belong to its
    last segment. Matches :func:`segment_to_nodes` ring by ring, compiled.

    :param readings: vicinities of shape (..., B).
    :returns: int64 labels of the same shape.
    """
    tau = check_tau(tau)
    readings = np.asarray(readings, dtype=np.float64)
    rings = np.ascontiguousarray(readings.reshape(1, -1, readings.shape[-1]))
    labels = np.empty(rings.shape, dtype=np.int64)
    counts = np.empty(rings.shape[:2], dtype=np.int64)
    status, _ = label_segments(rings, tau, wrap, -1, labels, counts)
    if status != VICINITY_OK:
        raise ValueError('readings must be finite vicinities in [0, 1]')
    return labels.reshape(readings.shape)
