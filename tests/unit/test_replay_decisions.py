"""dhc_replay.decisions: the robot's own per-pair decisions, honoured where they depended on
arrival times.

The bags are recorded by the REAL triangulation_kf node code (test_replay.record_run): a
pair whose pose arrived after the node gave up waiting (inputs_late), a pair the node never
received. Without the node's landmarks/pair_decisions records no replay can remake these
decisions from the recorded inputs; with them it reproduces the robot bit for bit.
"""
import types

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dhc_replay.bag_reader import BagReader
from dhc_replay.decisions import RobotDecisions
from dhc_replay.engine import replay_bag

from test_replay import ROBOT, STATIONS, T0_NS, record_run
from test_replay_recordings import rewrite

DECISIONS = f"/{ROBOT}/landmarks/pair_decisions"
SHORT_WAIT = {"input_wait_s": 0.05}


def _stamp_of(k):
    """Image stamp (ns) of station ``k`` in record_run."""
    return T0_NS + (k + 1) * 1_000_000_000


def _rows(records):
    """(index, raw) rows and a decoder for ``records`` = [(sequence, stamp_ns, outcome)]."""
    rows = []
    for i, (seq, stamp, outcome) in enumerate(records):
        msg = types.SimpleNamespace(sequence=seq, outcome=outcome, fused_landmark_ids=[], wait_s=0.0,
                                    header=types.SimpleNamespace(stamp=types.SimpleNamespace(
                                        sec=stamp // 10 ** 9, nanosec=stamp % 10 ** 9)))
        rows.append((i, msg))
    return rows, (lambda raw: raw)


# ----------------------------------------------------------------------------- RobotDecisions alone
def test_complete_records_honour_late_unpaired_and_unreceived_pairs():
    rows, decode = _rows([(0, 10, "processed"), (1, 20, "inputs_late"), (2, 30, "rig_moving"),
                          (3, 40, "unpaired_image")])
    d = RobotDecisions(rows, decode)
    assert d.complete and d.gaps == 0
    assert d.honoured(10) is None and d.honoured(30) is None          # the replay decides these itself
    assert d.honoured(20)[0] == "robot_inputs_late"
    assert d.honoured(40)[0] == "robot_unpaired_image"
    assert d.honoured(25)[0] == "robot_not_received"
    assert d.outcome(30) == "rig_moving" and d.outcome(25) is None


def test_a_gap_in_the_sequence_makes_pairs_without_a_record_undecided():
    rows, decode = _rows([(0, 10, "processed"), (2, 30, "processed")])
    d = RobotDecisions(rows, decode)
    assert d.gaps == 1 and not d.complete
    assert d.honoured(20) is None                     # maybe its record was lost: not honoured
    assert RobotDecisions(*_rows([(3, 10, "processed")])).gaps == 3     # the first three were lost


def test_a_node_restart_starts_again_at_zero_without_a_gap():
    rows, decode = _rows([(0, 10, "processed"), (1, 20, "processed"), (0, 50, "processed"), (1, 60, "inputs_late")])
    d = RobotDecisions(rows, decode)
    assert d.complete and d.honoured(60)[0] == "robot_inputs_late"


def test_records_that_do_not_decode_count_as_gaps():
    rows, _ = _rows([(0, 10, "processed"), (1, 20, "processed")])
    d = RobotDecisions(rows, lambda raw: None if raw.sequence == 1 else raw)
    assert d.gaps == 1 and not d.complete


def test_no_records_decide_nothing():
    d = RobotDecisions([], lambda raw: raw)
    assert not d and not d.complete and d.honoured(10) is None


@settings(deadline=None)
@given(st.lists(st.integers(2, 6), min_size=1, max_size=5), st.data())
def test_losing_any_record_but_the_last_before_a_restart_is_detected(lengths, data):
    """Node starts of >= 2 records each; removing any record that is not the last of its
    start leaves a gap (the last record before a restart cannot be told lost)."""
    records, t = [], 0
    for n in lengths:
        for seq in range(n):
            t += 10
            records.append((seq, t, "processed"))
    assert RobotDecisions(*_rows(records)).gaps == 0
    lasts = {i for i, (seq, _, _) in enumerate(records) if i + 1 == len(records) or records[i + 1][0] == 0}
    removable = [i for i in range(len(records)) if i not in lasts]
    i = data.draw(st.sampled_from(removable))
    assert RobotDecisions(*_rows(records[:i] + records[i + 1:])).gaps >= 1


# ----------------------------------------------------------------------------- the node's records
def _decisions_in(bag):
    reader = BagReader(bag)
    return [reader.decode(m) for m in reader.messages() if m.topic == DECISIONS]


def test_the_node_records_one_decision_per_pair(tmp_path, ros_domain):
    bag, est, counts = record_run(tmp_path / "run", swing=1)
    recs = _decisions_in(bag)
    assert [int(m.sequence) for m in recs] == list(range(len(STATIONS)))
    assert [m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec for m in recs] == \
        [_stamp_of(k) for k in range(len(STATIONS))]
    assert [str(m.outcome) for m in recs] == ["processed", "rig_moving"] + ["processed"] * (len(STATIONS) - 2)
    fused = sum(len(m.fused_landmark_ids) for m in recs)
    assert fused == counts[f"/{ROBOT}/landmarks/observations"] >= 6
    assert all(0.0 <= float(m.wait_s) < 1.0 for m in recs)


def test_inputs_late_on_the_robot_is_honoured(tmp_path, ros_domain):
    """The robot gave up waiting for station 3's pose (it came 0.06 s late); the recorder
    had it in time, so the inputs in the bag say 'fuse'. The robot's record says inputs_late."""
    bag, est, _ = record_run(tmp_path / "run", params=SHORT_WAIT, late_inputs=3)
    assert [str(m.outcome) for m in _decisions_in(bag)][3] == "inputs_late"
    res = replay_bag(bag)
    assert res.skipped == {"robot_inputs_late": 1} and not res.pair_differences
    assert res.matches_recorded(1e-9), res.differences()
    assert res.decision_records == len(STATIONS) and res.decision_gaps == 0
    # without the records the replay fuses that pair and says it cannot tell why the robot did not
    bare = record_run(tmp_path / "bare", params=SHORT_WAIT, late_inputs=3, decisions=False)[0]
    res = replay_bag(bare)
    assert not res.matches_recorded(1e-9)
    (d,) = res.pair_differences
    assert d["stamp_ns"] == _stamp_of(3) and d["replayed"] and not d["recorded"]


def test_a_pair_the_robot_never_received_is_honoured(tmp_path, ros_domain):
    bag, est, _ = record_run(tmp_path / "run", unreceived=4)
    assert len(_decisions_in(bag)) == len(STATIONS) - 1
    res = replay_bag(bag)
    assert res.skipped == {"robot_not_received": 1} and not res.pair_differences
    assert res.matches_recorded(1e-9), res.differences()
    assert res.pairs == len(STATIONS) - 1


def test_lost_records_leave_the_unreceived_pair_to_the_replay_and_name_it(tmp_path, ros_domain):
    """The recorder lost station 6's record: the records have a gap, so the pair of station 4
    (no record: never received) cannot be told from a lost record; the replay fuses it and
    names it, and station 6 (processed by the robot) still reproduces."""
    bag, est, _ = record_run(tmp_path / "run", unreceived=4)
    target = rewrite(bag, tmp_path / "lost", transform=lambda topic, msgtype, msg, ts: None if (
        topic == DECISIONS and msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec == _stamp_of(6))
        else (msgtype, msg))
    res = replay_bag(target)
    assert res.decision_gaps == 1 and not res.skipped
    assert not res.matches_recorded(1e-9)
    (d,) = res.pair_differences
    assert d["stamp_ns"] == _stamp_of(4) and d["replayed"] and not d["recorded"]
    assert d["reason"]


def test_a_pair_the_robot_rejected_but_the_replay_fused_names_the_robots_outcome(tmp_path, ros_domain):
    """The robot rejected station 1 (rig_moving: the servo still swung); the bag lost the
    servo readings that showed it (they read settled), so the replay fuses the pair. The robot's record names
    its own outcome."""
    bag, est, _ = record_run(tmp_path / "run", swing=1)
    reader = BagReader(bag)
    joints = [reader.decode(m) for m in reader.messages() if m.topic.endswith("joint_states")]
    settled = next(float(m.position[0]) for m in joints
                   if m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec == _stamp_of(1) - 100_000_000)

    def drop_swing(topic, msgtype, msg, ts):
        t = msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec if hasattr(msg, "header") else 0
        if msgtype == "sensor_msgs/msg/JointState" and _stamp_of(1) - 350_000_000 <= t < _stamp_of(1) - 150_000_000:
            msg.position = np.array([settled])   # the -300 / -200 ms readings, 0.05 rad off, as if settled
        return msgtype, msg
    res = replay_bag(rewrite(bag, tmp_path / "no_swing", transform=drop_swing))
    stamps = {d["stamp_ns"]: d for d in res.pair_differences}
    if _stamp_of(1) not in stamps:
        pytest.fail(f"the replay still skipped the swinging pair: {res.skipped}")
    assert "the robot rejected the whole pair (rig_moving) where the replay did not" in stamps[_stamp_of(1)]["reason"]


def test_a_robot_that_recorded_no_observation_gets_every_replayed_pair_named(tmp_path, ros_domain):
    """A robot killed before its first observation reached the recorder: the bag has its
    images and its prior-only estimates, no observation and no decision record. The replay
    fuses the pairs; each is named, none is left unexplained (CI run D, r2 killed 8 s in)."""
    bag, _, _ = record_run(tmp_path / "run")
    first = {}

    def killed(topic, msgtype, msg, ts):
        if topic.endswith("landmarks/observations") or topic == DECISIONS:
            return None
        if topic.endswith("landmarks/estimates"):
            if first:
                return None                      # only the estimates published before any pair
            first[topic] = True
        return msgtype, msg
    res = replay_bag(rewrite(bag, tmp_path / "killed", transform=killed))
    assert res.fused >= 6 and not res.matches_recorded(1e-9)
    # every observation the replay fused lies in a named pair, and each named pair was fused
    assert sum(len(d["replayed"]) for d in res.pair_differences) == res.fused
    assert all(d["replayed"] and not d["recorded"] for d in res.pair_differences)
    assert {d["stamp_ns"] for d in res.pair_differences} <= {_stamp_of(k) for k in range(len(STATIONS))}
    assert all("no landmarks/observations of this robot at all" in d["reason"] for d in res.pair_differences)
