"""The robot's own per-pair decisions (``landmarks/pair_decisions``), as a replay honours them.

``triangulation_kf`` publishes one ``dhc_interfaces/PairDecision`` for every pair it
received. Two of its decisions depend on when messages arrived, not on what they hold,
so no replay of the recorded inputs can remake them:

- ``inputs_late``: the pose or pan angle stamped at or after the pair did not arrive
  within ``input_wait_s`` (the recorder's receive times are not the node's);
- a pair the node never received (its image subscription lost it, or the node was not
  running), and ``unpaired_image``: the node received only one of its images.

:class:`RobotDecisions` says, for an image pair of the bag, whether the robot made one of
these decisions. A pair without a record counts as never received only when the records
are complete: their sequence numbers run without a gap (a restart of the node starts again
at 0). Records lost by the recorder leave a gap, and then the replay decides every pair
without a record itself, as for a bag without decision records.
"""
import dataclasses

from dhc_triangulation.estimator import stamp_ns

@dataclasses.dataclass(frozen=True)
class Decision:
    """One recorded decision: ``outcome``, ``fused`` landmark ids, ``wait_s`` [s], ``sequence``."""

    outcome: str
    fused: tuple
    wait_s: float
    sequence: int


class RobotDecisions:
    """The recorded ``PairDecision`` messages of one robot.

    Parameters
    ----------
    rows : list
        ``(index, BagMessage)`` of the robot's ``landmarks/pair_decisions`` topic, in bag order.
    decode : callable
        Raw message -> decoded message (or None for a damaged one).

    Attributes
    ----------
    by_stamp : dict
        Image stamp (ns) -> :class:`Decision` (the last one recorded for that stamp).
    gaps : int
        Number of records missing from the sequence (lost by the recorder), plus the
        records that did not decode.
    """

    def __init__(self, rows, decode):
        self.by_stamp = {}
        self.gaps = 0
        previous = None
        for _, raw in rows:
            msg = decode(raw)
            if msg is None:
                self.gaps += 1
                continue
            seq = int(msg.sequence)
            if previous is not None and seq != 0 and seq != previous + 1:
                self.gaps += max(1, seq - previous - 1)
            elif previous is None and seq != 0:
                self.gaps += seq              # the recorder missed the first records
            previous = seq
            self.by_stamp[stamp_ns(msg.header)] = Decision(
                str(msg.outcome), tuple(int(i) for i in msg.fused_landmark_ids), float(msg.wait_s), seq)

    def __bool__(self):
        return bool(self.by_stamp)

    @property
    def complete(self):
        """Whether every record the robot published is in the bag (no sequence gap)."""
        return bool(self.by_stamp) and self.gaps == 0

    def honoured(self, stamp):
        """``(reason, detail)`` when the robot's decision on the pair at ``stamp`` (ns)
        depended on arrival times and the replay must take it as recorded, else None.

        ``reason`` is ``robot_inputs_late``, ``robot_unpaired_image`` or
        ``robot_not_received`` (no record of the pair while the records are complete).
        """
        d = self.by_stamp.get(int(stamp))
        if d is not None:
            if d.outcome == "inputs_late":
                return ("robot_inputs_late", f"inputs_late (recorded by the robot: its pose / pan angle at the "
                                             f"pair's stamp had not arrived {d.wait_s:.2f} s after the pair)")
            if d.outcome == "unpaired_image":
                return ("robot_unpaired_image", "unpaired_image (recorded by the robot: it received only one "
                                                "of the two images)")
            return None
        if self.complete:
            return ("robot_not_received", "not received (the robot's decision records are complete and none is "
                                          "for this pair: its triangulation_kf never received both images)")
        return None

    def outcome(self, stamp):
        """The recorded outcome of the pair at ``stamp`` (ns), or None."""
        d = self.by_stamp.get(int(stamp))
        return None if d is None else d.outcome
