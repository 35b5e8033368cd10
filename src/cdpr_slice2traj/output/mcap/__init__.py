"""MCAP output for Foxglove: the full-rate trajectory plus lower-rate 3D topics.

Topics (all protobuf, one time base; see shared/research/output-formats.md):

==========================  ==========================  =====================================
topic                       schema                      rate
==========================  ==========================  =====================================
``/cdpr/trajectory``        ``cdpr.TrajectorySample``   every sample (``cdpr.proto``)
``/cdpr/end_effector/pose`` ``foxglove.PoseInFrame``    ``viz_rate_hz`` (frame ``world``)
``/tf``                     ``foxglove.FrameTransforms`` world->anchor_i once at the first
                                                        sample, world->end_effector at
                                                        ``viz_rate_hz``
``/cdpr/cables/markers``    ``foxglove.SceneUpdate``    ``marker_rate_hz``: entity ``cables``,
                                                        a LINE_LIST, anchor_k -> effector
                                                        for each of the N cables
``/cdpr/path``              ``foxglove.SceneUpdate``    one entity ``path/<id>`` per
                                                        :class:`PathMarker`, at its start
``/cdpr/events``            ``foxglove.Log``            one per :class:`EventMarker`
==========================  ==========================  =====================================

Sample k is logged at ``start_time_ns + round(k * 1e9 / rate_hz)`` (integer arithmetic,
ties to even) as log time, publish time and every in-message timestamp. The low rates are
decimations: every ``round(rate_hz / viz_rate_hz)``-th sample counted from sample 0.
Frame ``world`` is the robot frame (z down, or z up with ``robot.frame: z_up``; the
pipeline's metadata ``frame`` says which). A metadata record ``cdpr`` carries the caller's
dictionary. ``cable_length`` and ``cable_tension`` hold N values each; with flex
compensation the lengths are the unstretched ones (metadata ``cable_length``).

Speed: ``/cdpr/trajectory`` is the bulk of the file, so its records (MCAP Message records
holding a fixed-length protobuf encoding, every field always present) are built for a whole
block with one numpy structured array, and this package writes the chunks, message indexes
and summary itself, using the record classes of the ``mcap`` package for everything but
the hot path. The periodic 3D messages (effector /tf, pose, cables) are protobuf-serialized
once as templates and stamped per sample by a numba kernel, which also interleaves all
records in time order (the output is byte-identical to the protobuf classes' own, a test
checks); paths, events and the static transforms use the protobuf classes. Chunks are
1 MiB uncompressed, zstd level 3 (as the ``mcap`` writer), compressed on worker threads.
Memory does not depend on the length of the trajectory: blocks are streamed.

Modules, in the order a file is made: :mod:`.schema` (topics, protobuf schemas, the
trajectory record's layout, the time base), :mod:`.messages` (a block's messages and the
periodic templates), :mod:`.records` (a block's records in file order, compiled),
:mod:`.chunks` (chunks, indexes, summary), :mod:`.writer` (:func:`write_mcap`).
"""
from .schema import TOPICS, sample_times_ns, trajectory_message_class
from .writer import write_mcap

__all__ = ["TOPICS", "sample_times_ns", "trajectory_message_class", "write_mcap"]
