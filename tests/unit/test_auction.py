"""AuctionRobot: eqs. 13-18 by hand, auctions, tie-break, depot, release, sensed, range."""
import math

import numpy as np
import pytest

from planner_core.auction import AuctionRobot
from planner_core.auction_messages import AuctionMessage
from planner_core.errors import AuctionError, PlannerConfigError
from planner_core.tasks import ClusterTask, TaskTrajectory


def _traj(j, pts, observe=None, targets=None):
    return TaskTrajectory.build(j, np.array(pts, float), observe, targets)


@pytest.fixture
def tasks():
    """Three hand-made clusters in the plane.

    c0: entries (10,0) and (10,4); xi from (10,0): (10,0)->(14,0)->(14,4), L = 8, end (14,4);
        from (10,4): (10,4)->(14,4)->(14,0), L = 8, end (14,0).
    c1: entry (0,20), xi (0,20)->(0,24), L = 4.
    c2: entry (30,0), xi (30,0)->(33,0), L = 3.
    """
    c0 = ClusterTask.build(0, [
        _traj(0, [[10, 0], [14, 0], [14, 4]], [False, True, True], [-1, 7, 7]),
        _traj(1, [[10, 4], [14, 4], [14, 0]], [False, True, True], [-1, 7, 7])], [7])
    c1 = ClusterTask.build(1, [_traj(0, [[0, 20], [0, 24]], [True, True], [8, 8])], [8])
    c2 = ClusterTask.build(2, [_traj(0, [[30, 0], [33, 0]], [True, True], [9, 9])], [9])
    return [c0, c1, c2]


def robot(tasks, rid=0, start=(0.0, 0.0), **kw):
    args = dict(comm_range=100.0, step_length=1.0, release_timeout=10.0, start_rounds=2)
    args.update(kw)
    return AuctionRobot(rid, tasks, start, **args)


def claim_msg(sender, now, pos, claims, sensed=()):
    """A teammate's message; claims = [(cluster, owner, bid, busy, stamp)]."""
    cl = list(claims)
    return AuctionMessage(sender=sender, stamp=now, position=pos,
                          claim_clusters=[c[0] for c in cl], claim_owners=[c[1] for c in cl],
                          claim_bids=[c[2] for c in cl], claim_busy=[c[3] for c in cl],
                          claim_stamps=[c[4] for c in cl], sensed=list(sensed))


def run_alone(r, t0=0.0, until=lambda r: False, max_steps=500):
    """Alternate communicate/step with the robot following its commands exactly."""
    t, pos, arc, cmds = t0, r.position, None, []
    for _ in range(max_steps):
        r.communicate(t)
        if until(r):
            return t, cmds
        cmd = r.step(t, pos, arc)
        cmds.append(cmd)
        pos, arc = cmd.target, cmd.arc_length
        t += 1.0
        if until(r):
            return t, cmds
    raise AssertionError("condition never reached")


# ---------------------------------------------------------------- eqs. 15, 17, 18 (transit)
def test_transit_selection_eq17_and_bid_eq18(tasks):
    r = robot(tasks)
    out = r.communicate(0.0)
    # d_trans: c0 min(10, sqrt(116)) = 10, c1 20, c2 30 -> c0, bid 1/11
    assert r.next_cluster == 0
    assert r.bid == pytest.approx(1.0 / 11.0, rel=1e-15)
    assert r.phase == "transit"
    (m,) = out
    assert m.next_cluster == 0 and m.bid == pytest.approx(1 / 11)
    assert m.claim_clusters.tolist() == [0] and m.claim_owners.tolist() == [0]
    assert m.claim_stamps.tolist() == [0.0] and not m.claim_busy[0]
    ev = r.pop_events()
    assert [e.kind for e in ev] == ["selected"] and ev[0].bid == pytest.approx(1 / 11)


def test_selection_from_other_start_picks_closest_entry(tasks):
    r = robot(tasks, start=(28.0, 1.0))
    r.communicate(0.0)
    # c2 entry (30,0): sqrt(5); c0 (10,0): sqrt(325) -> c2
    assert r.next_cluster == 2
    assert r.bid == pytest.approx(1.0 / (1.0 + math.sqrt(5.0)))


# ---------------------------------------------------------------- eq. 14 transit motion
def test_transit_motion_eq14_straight_line_then_wait(tasks):
    r = robot(tasks, start=(0.0, 1.0), step_length=2.5)
    r.communicate(0.0)
    # closest entry of c0 to (0,1): (10,0) (sqrt(101)) vs (10,4) (sqrt(109))
    cmd = r.step(0.0, (0.0, 1.0))
    u = np.array([10.0, -1.0]) / math.sqrt(101.0)
    assert np.allclose(cmd.target, np.array([0.0, 1.0]) + 2.5 * u, atol=1e-12)
    assert cmd.mode == "transit" and cmd.cluster == 0 and cmd.distance == pytest.approx(2.5)
    pos = cmd.target
    for k in range(1, 10):
        cmd = r.step(float(k), pos)
        pos = cmd.target
        if np.allclose(pos, [10.0, 0.0], atol=0):
            break
    assert pos.tolist() == [10.0, 0.0]          # last step snaps exactly onto the entry
    cmd = r.step(20.0, pos)
    assert r.phase == "wait" and cmd.entry_index == 0
    assert [e.kind for e in cmd.events] == ["arrived"]


def test_start_handshake_waits_start_rounds(tasks):
    r = robot(tasks, start=(10.0, 0.0), start_rounds=3)
    r.communicate(0.0)
    r.step(0.0, (10.0, 0.0))
    assert r.phase == "wait"
    r.communicate(1.0)
    r.communicate(2.0)
    assert r.phase == "wait"
    r.communicate(3.0)
    assert r.phase == "busy" and r.current_cluster == 0
    kinds = [e.kind for e in r.pop_events()]
    assert "started" in kinds


# ---------------------------------------------------------------- eq. 13 busy motion, eq. 16
def test_busy_motion_eq13_follows_xi_by_step_length(tasks):
    r = robot(tasks, start=(10.0, 0.0), step_length=3.0)
    t, _ = run_alone(r, until=lambda r: r.phase == "busy")
    cmd = r.step(t, r.position)
    assert cmd.mode == "busy" and cmd.cluster == 0 and cmd.entry_index == 0
    assert cmd.arc_length == pytest.approx(3.0) and cmd.target.tolist() == [13.0, 0.0]
    assert cmd.observations == ()                 # waypoint 0 does not observe
    cmd = r.step(t + 1, cmd.target, cmd.arc_length)
    # l = 6: past the corner (14,0) at l = 4 -> (14, 2); corner reported as via point
    assert cmd.target.tolist() == [14.0, 2.0] and cmd.arc_length == pytest.approx(6.0)
    assert cmd.via.tolist() == [[14.0, 0.0]]
    assert cmd.observations == ((1, 7),)
    assert cmd.distance == pytest.approx(3.0)     # arc length, not the chord
    cmd = r.step(t + 2, cmd.target, cmd.arc_length)
    assert cmd.target.tolist() == [14.0, 4.0] and cmd.arc_length == pytest.approx(8.0)
    assert cmd.observations == ((2, 7),)


def test_busy_next_selection_eq16_and_reselection_after_loss(tasks):
    r = robot(tasks, start=(10.0, 0.0))
    t, _ = run_alone(r, until=lambda r: r.phase == "busy")
    # selected at the start round with l = 0 from end (14,4):
    # c1: 8 + |(14,4)-(0,20)| = 8 + sqrt(452); c2: 8 + sqrt(272) -> c2
    assert r.next_cluster == 2
    assert r.bid == pytest.approx(1.0 / (1.0 + 8.0 + math.sqrt(272.0)), rel=1e-12)
    pos, arc = r.position, None
    for k in range(3):                            # advance to l = 3
        cmd = r.step(t + k, pos, arc)
        pos, arc = cmd.target, cmd.arc_length
    assert arc == pytest.approx(3.0)
    # a teammate within range claims c2 with a higher bid -> lost, re-select with l = 3
    r.communicate(t + 3, [claim_msg(1, t + 3, (20.0, 0.0), [(2, 1, 0.9, False, t + 3)])])
    assert r.next_cluster == 1
    assert r.bid == pytest.approx(1.0 / (1.0 + 5.0 + math.sqrt(452.0)), rel=1e-12)
    assert r.stats["conflicts"] == 1
    lost = [e for e in r.pop_events() if e.kind == "lost"]
    assert lost and lost[0].other == 1 and lost[0].detail == "outbid" and lost[0].cluster == 2


# ---------------------------------------------------------------- auctions
def test_conflict_higher_bid_wins_loser_reselects(tasks):
    a = robot(tasks, rid=0, start=(0.0, 0.0))     # c0 at 10 -> bid 1/11
    b = robot(tasks, rid=1, start=(6.0, 0.0))     # c0 at 4 -> bid 1/5
    ma, mb = a.communicate(0.0), b.communicate(0.0)
    assert a.next_cluster == b.next_cluster == 0
    a.communicate(1.0, mb)
    b.communicate(1.0, ma)
    assert b.next_cluster == 0 and b.stats["conflicts"] == 0
    assert a.next_cluster == 1                      # next closest free: c1 at 20
    assert a.bid == pytest.approx(1 / 21) and a.stats["conflicts"] == 1
    assert a.taken[0][0] == 1 and b.taken[0][0] == 1       # both agree: robot 1 holds c0


def test_equal_bids_tie_break_smaller_id(tasks):
    a = robot(tasks, rid=3, start=(10.0, -5.0))
    b = robot(tasks, rid=5, start=(10.0, -5.0))
    ma, mb = a.communicate(0.0), b.communicate(0.0)
    assert a.bid == b.bid
    a.communicate(1.0, mb)
    b.communicate(1.0, ma)
    assert a.next_cluster == 0 and a.stats["conflicts"] == 0
    assert b.next_cluster != 0 and b.stats["conflicts"] == 1
    # both views agree on the winner
    assert a.taken[0][0] == 3 and b.taken[0][0] == 3


def test_busy_claim_beats_higher_non_busy_bid_and_higher_busy_aborts(tasks):
    r = robot(tasks, rid=4, start=(10.0, 0.0))
    t, _ = run_alone(r, until=lambda r: r.phase == "busy")
    bid = r.taken[0][1]
    r.communicate(t + 1, [claim_msg(1, t + 1, (12.0, 0.0), [(0, 1, 1.0, False, t + 1)])])
    assert r.phase == "busy" and r.current_cluster == 0        # not preempted
    r.communicate(t + 2, [claim_msg(1, t + 2, (12.0, 0.0), [(0, 1, min(1.0, bid * 2), True, t + 2)])])
    assert r.phase == "transit" and r.current_cluster is None
    ab = [e for e in r.pop_events() if e.kind == "aborted"]
    assert ab and ab[0].detail == "outbid" and ab[0].other == 1
    assert r.stats["aborts"] == 1


# ---------------------------------------------------------------- depot
def test_depot_when_nothing_free_then_done(tasks):
    r = robot(tasks, start=(5.0, 5.0))
    others = [(c, 9, 0.5, False, 0.0) for c in (0, 1, 2)]
    r.communicate(0.0, [claim_msg(9, 0.0, (5.0, 6.0), others)])
    assert r.next_cluster is None and r.phase == "depot" and r.free == frozenset()
    cmd = r.step(0.0, (5.0, 5.0))
    assert r.phase == "done" and cmd.mode == "done"
    assert not r.finished                          # clusters are claimed, not sensed
    # everything sensed -> finished
    r.communicate(1.0, [claim_msg(9, 1.0, (5.0, 6.0), [], sensed=[0, 1, 2])])
    assert r.finished and r.phase == "done"


def test_depot_return_path_after_last_cluster(tasks):
    r = robot(tasks, start=(10.0, -3.0), step_length=1.0)
    # c1, c2 are taken by a robot that keeps refreshing its claim
    t, pos, arc = 0.0, r.position, None
    for _ in range(100):
        r.communicate(t, [claim_msg(9, t, (10.0, -2.0), [(1, 9, 0.5, True, t), (2, 9, 0.5, False, t)])])
        cmd = r.step(t, pos, arc)
        pos, arc = cmd.target, cmd.arc_length
        t += 1
        if r.phase == "done":
            break
    assert r.phase == "done" and np.allclose(r.position, [10.0, -3.0])
    assert r.completed == (0,)
    assert 0 in r.sensed


# ---------------------------------------------------------------- release
def test_release_after_timeout_and_not_before(tasks):
    r = robot(tasks, start=(0.0, 0.0), release_timeout=10.0)
    msg = claim_msg(7, 0.0, (1.0, 0.0), [(0, 7, 0.99, False, 0.0)])
    r.communicate(0.0, [msg])
    assert r.next_cluster == 1 and r.taken[0][0] == 7
    r.communicate(10.0)                  # 10 - 0 <= timeout: still held
    assert 0 in r.taken and r.stats["releases"] == 0
    r.communicate(10.5)                  # silent for > 10: released
    assert 0 not in r.taken and 0 in r.free
    rel = [e for e in r.pop_events() if e.kind == "released"]
    assert rel and rel[0].cluster == 0 and rel[0].other == 7


def test_relayed_stamp_keeps_claim_but_stale_relay_does_not(tasks):
    r = robot(tasks, start=(0.0, 0.0), release_timeout=10.0)
    r.communicate(0.0, [claim_msg(7, 0.0, (50.0, 0.0), [(0, 7, 0.99, False, 0.0)])])
    # robot 8 relays 7's claim with 7's fresh stamp (7 itself out of range of r)
    r.communicate(9.0, [claim_msg(8, 9.0, (1.0, 1.0), [(0, 7, 0.99, False, 8.0)])])
    r.communicate(17.0)
    assert r.taken[0][0] == 7 and r.taken[0][3] == 8.0
    # relays that only repeat an old stamp do not refresh it
    r.communicate(18.5, [claim_msg(8, 18.5, (1.0, 1.0), [(0, 7, 0.99, False, 8.0)])])
    assert 0 not in r.taken


def test_released_cluster_reactivates_done_robot(tasks):
    r = robot(tasks, start=(5.0, 5.0), release_timeout=3.0)
    r.communicate(0.0, [claim_msg(9, 0.0, (5.0, 6.0), [(c, 9, 0.5, False, 0.0) for c in (0, 1, 2)])])
    r.step(0.0, (5.0, 5.0))
    assert r.phase == "done"
    r.communicate(4.0)                   # robot 9 silent for 4 > 3: all released
    assert r.phase == "transit" and r.next_cluster == 0
    assert "reactivated" in [e.kind for e in r.pop_events()]


# ---------------------------------------------------------------- sensed
def test_sensed_never_selected_and_monotone(tasks):
    r = robot(tasks, start=(0.0, 0.0))
    r.communicate(0.0, [claim_msg(9, 0.0, (1.0, 0.0), [], sensed=[0])])
    assert r.next_cluster == 1 and r.sensed == frozenset({0})
    r.communicate(1.0, [claim_msg(9, 1.0, (1.0, 0.0), [(0, 9, 0.9, True, 1.0)], sensed=[])])
    assert r.sensed == frozenset({0}) and 0 not in r.taken and r.next_cluster == 1


def test_busy_robot_aborts_cluster_sensed_by_another(tasks):
    r = robot(tasks, start=(10.0, 0.0))
    t, _ = run_alone(r, until=lambda r: r.phase == "busy")
    r.communicate(t + 1, [claim_msg(9, t + 1, (11.0, 0.0), [], sensed=[0])])
    assert r.current_cluster is None and r.phase == "transit" and r.completed == ()
    ab = [e for e in r.pop_events() if e.kind == "aborted"]
    assert ab and ab[0].detail == "sensed"


def test_completion_declared_once_and_broadcast(tasks):
    r = robot(tasks, start=(10.0, 0.0), step_length=2.0)
    t, cmds = run_alone(r, until=lambda r: 0 in r.sensed)
    assert r.completed == (0,)
    out = r.communicate(t + 1)
    assert 0 in out[0].sensed.tolist() and 0 not in out[0].claim_clusters.tolist()
    t2, _ = run_alone(r, t0=t + 2, until=lambda r: r.phase == "done")
    assert sorted(r.completed) == [0, 1, 2] and len(set(r.completed)) == 3


# ---------------------------------------------------------------- range
def test_messages_from_beyond_range_are_ignored(tasks):
    r = robot(tasks, start=(0.0, 0.0), comm_range=20.0)
    far = claim_msg(1, 0.0, (20.0, 0.0), [(0, 1, 0.99, False, 0.0)], sensed=[1])   # exactly Δ
    r.communicate(0.0, [far])
    assert r.next_cluster == 0 and r.sensed == frozenset()
    assert r.stats["ignored_out_of_range"] == 1 and r.stats["messages_in"] == 0
    near = claim_msg(1, 1.0, (19.99, 0.0), [(0, 1, 0.99, False, 1.0)])
    r.communicate(1.0, [near])
    assert r.next_cluster == 1 and r.stats["messages_in"] == 1


def test_own_echo_and_own_ghost_claims_are_ignored(tasks):
    r = robot(tasks, rid=2, start=(0.0, 0.0))
    (m,) = r.communicate(0.0)
    r.communicate(1.0, [m])                       # own echo
    assert r.stats["messages_in"] == 0
    ghost = claim_msg(5, 2.0, (1.0, 0.0), [(1, 2, 0.99, False, 2.0)])   # "2 holds c1"
    r.communicate(2.0, [ghost])
    assert 1 not in r.taken and r.next_cluster == 0


# ---------------------------------------------------------------- bad input
def test_bad_inputs_rejected_with_typed_errors(tasks, caplog):
    r = robot(tasks)
    r.communicate(0.0, ["garbage", None, claim_msg(1, 0.0, (1.0, 0.0, 0.0), []),
                        claim_msg(1, 0.0, (1.0, 0.0), [(99, 1, 0.5, False, 0.0)])])
    assert r.stats["rejected"] == 4 and r.next_cluster == 0
    assert "rejected" in caplog.text
    with pytest.raises(AuctionError, match="backwards"):
        r.communicate(-1.0)
    with pytest.raises(AuctionError):
        r.communicate(float("nan"))
    with pytest.raises(AuctionError):
        r.step(1.0, (float("nan"), 0.0))
    with pytest.raises(AuctionError):
        r.step(1.0, (0.0, 0.0, 0.0))
    with pytest.raises(AuctionError):
        r.step(1.0, "xy")


def test_bad_arc_length_rejected(tasks):
    r = robot(tasks, start=(10.0, 0.0))
    t, _ = run_alone(r, until=lambda r: r.phase == "busy")
    with pytest.raises(AuctionError):
        r.step(t, r.position, 9.0)               # L = 8
    with pytest.raises(AuctionError):
        r.step(t, r.position, float("inf"))
    with pytest.raises(AuctionError):
        r.step(t, r.position, "half")


def test_unknown_cluster_ids_with_gaps_rejected():
    t5 = ClusterTask.build(5, [_traj(0, [[0, 0], [1, 0]])])
    t9 = ClusterTask.build(9, [_traj(0, [[5, 0], [6, 0]])])
    r = AuctionRobot(0, [t9, t5], (0.0, 0.0), 10.0, 1.0, 5.0)
    r.communicate(0.0, [claim_msg(1, 0.0, (1.0, 0.0), [(7, 1, 0.5, False, 0.0)])])
    assert r.stats["rejected"] == 1 and r.next_cluster == 5


@pytest.mark.parametrize("kw, field", [
    (dict(comm_range=0.0), "comm_range"), (dict(comm_range=float("nan")), "comm_range"),
    (dict(step_length=-1.0), "step_length"), (dict(release_timeout="x"), "release_timeout"),
    (dict(start_rounds=0), "start_rounds"), (dict(arrival_tolerance=-1.0), "arrival_tolerance"),
])
def test_bad_parameters(tasks, kw, field):
    with pytest.raises(PlannerConfigError) as err:
        robot(tasks, **kw)
    assert err.value.field == field


def test_bad_constructor_arguments(tasks):
    with pytest.raises(PlannerConfigError):
        AuctionRobot(-1, tasks, (0, 0), 10, 1, 5)
    with pytest.raises(PlannerConfigError):
        AuctionRobot(0, tasks, (0, 0, 0), 10, 1, 5)
    with pytest.raises(PlannerConfigError):
        AuctionRobot(0, [], (0, 0), 10, 1, 5)
    with pytest.raises(PlannerConfigError):
        AuctionRobot(0, tasks + [tasks[0]], (0, 0), 10, 1, 5)


def test_lost_messages_can_make_two_busy_then_the_lower_claim_aborts(tasks):
    """Beyond S2 (message loss): B never hears A and starts too; the first message that
    gets through ends the overlap — the lower busy claim aborts, only one declares."""
    a = robot(tasks, rid=0, start=(10.0, 0.0))        # at c0's entry: bid 1/(1+0) = 1
    b = robot(tasks, rid=1, start=(10.0, 4.0))        # at the other entry: bid 1 too
    for r in (a, b):
        r.communicate(0.0)
        r.step(0.0, r.position)
        r.communicate(1.0)
        r.communicate(2.0)                            # every message lost so far
    assert a.phase == b.phase == "busy" and a.current_cluster == b.current_cluster == 0
    (ma,) = a.communicate(3.0)
    (mb,) = b.communicate(3.0)
    b.communicate(4.0, [ma])
    a.communicate(4.0, [mb])
    # equal bids: robot 0's busy claim ranks higher, robot 1 aborts and moves on
    assert a.phase == "busy" and b.phase == "transit" and b.current_cluster is None
    ab = [e for e in b.pop_events() if e.kind == "aborted"]
    assert ab and ab[0].detail == "outbid" and ab[0].other == 0
    assert b.next_cluster in (1, 2) and b.completed == ()


# ---------------------------------------------------------------- navigator's word (path_finished)
def test_zero_length_trajectory_is_done_only_when_the_navigator_says_so():
    """A cluster observed twice from its entry pose has L = 0: arc length alone would call it
    done at the first step, before a single observation (the ROS coordinator passes the
    navigator's 'finished')."""
    only = ClusterTask.build(0, [_traj(0, [[1, 0], [1, 0], [1, 0]], [True, True, True], [5, 5, 5])], [5])
    r = robot([only], start=(1.0, 0.0))
    t, _ = run_alone(r, until=lambda r: r.phase == "busy")
    for k in range(5):                           # navigator still observing: never done
        cmd = r.step(t + k, r.position, 0.0, path_finished=False)
        r.communicate(t + k + 0.5)
        assert r.phase == "busy" and r.completed == () and cmd.mode == "busy"
    r.step(t + 10, r.position, 0.0, path_finished=True)
    r.communicate(t + 10.5)
    assert r.completed == (0,) and r.phase != "busy"


def test_arc_at_the_end_without_the_navigators_word_is_not_done(tasks):
    r = robot(tasks, start=(30.0, 0.0))            # c2: L = 3
    t, _ = run_alone(r, until=lambda r: r.phase == "busy" and r.current_cluster == 2)
    r.step(t, (33.0, 0.0), 3.0, path_finished=False)
    r.communicate(t + 0.5)
    assert r.current_cluster == 2 and 2 not in r.sensed
    r.step(t + 1, (33.0, 0.0), 3.0, path_finished=True)
    r.communicate(t + 1.5)
    assert r.completed == (2,)


def test_transit_arrives_on_the_navigators_word_short_of_the_entry(tasks):
    """The navigator stopped 0.3 m short of c2's entry (a teammate stands on it): without
    its word the robot waits in transit for ever; with it, the auction moves on to busy."""
    r = robot(tasks, start=(20.0, 0.0), arrival_tolerance=0.06)
    t, _ = run_alone(r, until=lambda r: r.phase == "transit" and r.next_cluster == 2)
    short = (29.7, 0.0)
    for k in range(5):
        r.communicate(t + k)
        cmd = r.step(t + k + 0.5, short, at_target=False)
        assert r.phase == "transit" and cmd.mode == "transit"
    r.communicate(t + 10)
    r.step(t + 10.5, short, at_target=True)
    assert r.phase in ("wait", "busy"), r.phase
    for k in range(3):
        r.communicate(t + 11 + k)
        cmd = r.step(t + 11.5 + k, short)
    assert r.phase == "busy" and r.current_cluster == 2 and cmd.mode == "busy"


def test_depot_reached_on_the_navigators_word():
    only = ClusterTask.build(0, [_traj(0, [[5, 0], [6, 0]], [True, True], [3, 3])], [3])
    r = robot([only], start=(0.0, 0.0), arrival_tolerance=0.06)
    t, _ = run_alone(r, until=lambda r: r.phase == "depot")
    near = (0.2, 0.1)                                  # 0.22 m from the depot
    r.step(t, near, at_target=False)
    assert r.phase == "depot"
    r.step(t + 1, near, at_target=True)
    assert r.phase == "done"
