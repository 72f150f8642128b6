"""Distributed cluster auction of §V-A, one :class:`AuctionRobot` per robot.

The class is pure and message-driven: no ROS, no clock, no threads. A caller (the team
simulator, or the ROS ``auction_coordinator`` node) feeds it

* ``communicate(now, inbox) -> outbox`` once per communication round ``s`` (the paper's
  coordination block): merge what the neighbours said, resolve auctions, choose and bid;
* ``step(now, position, arc_length=None, path_finished=None, at_target=None) -> NavigationCommand`` once
  per motion step ``k`` (the navigation block): the next position by eq. 13 (busy: ``ξ_{p,j}(ℓ + δℓ)``) or
  eq. 14 (transit: ``δℓ`` straight toward the closest entry point of the next cluster).

Rule (paper + the additions marked *)
-------------------------------------
Each robot keeps, per cluster, the best claim it knows — ``(owner, bid, busy, stamp)`` —
and the set of *sensed* (completed) clusters. 'Taken' = clusters with a claim, 'free' =
neither claimed nor sensed. A round: (1) accept messages from senders within ``Δ``
(``‖z_i - z_j‖ < Δ``); (2) sensed ← union (monotone); claims ← per cluster the maximum of
the own claim and the received ones under the total order *busy first, then higher bid,
then smaller robot id* (:func:`~planner_core.auction_messages.claim_key`); a claim whose
owner has not been heard asserting it (its ``stamp``, set by the owner and relayed
unchanged) for more than ``release_timeout`` is dropped* (the cluster becomes free again);
(3) if the own next cluster is no longer won (outbid, or sensed) the robot lost the auction
and re-selects; a busy robot whose cluster is sensed by another, or held by a higher
*busy* claim, aborts it*; (4) a robot waiting at an entry point starts sensing after
``start_rounds`` consecutive rounds in which it still held the claim* (start hand-shake);
(5) a robot without a next cluster selects ``argmin`` of eq. 16 (busy) / eq. 17
(otherwise) over the free clusters and bids eq. 18, ``b = 1/(1 + d)``, fixed for the life
of the claim; nothing free: 'depot'. A robot at the depot keeps listening and leaves again
if a cluster is released*. Completion is declared in the first round after the end of
``ξ`` is reached and broadcast in the sensed set.

Guarantees (proofs in ``planner_core/docs/auction.md``)
-------------------------------------------------------
S1 (always): the sensed set only grows; a robot never starts, and never keeps sensing, a
cluster it knows sensed; a robot declares a cluster at most once.
S2 (no two busy): if no message between robots within ``Δ`` is lost, every message is
received within ``d >= 1`` rounds, ``start_rounds >= 2d``, ``release_timeout`` exceeds ``d``
rounds (plus clock skew) and ``Δ`` exceeds every cluster's span (largest distance between
two of its entry points / trajectory points), then no two robots are ever busy on the same
cluster at the same time — whatever the topology, releases and failures.
S3 (exactly once): if in addition every live robot hears every other directly each round
(complete graph), every cluster is declared completed by exactly one robot; clusters
abandoned by failed robots are released after ``release_timeout`` and completed by another.
L (liveness): with at least one surviving robot, loss probability < 1 and an eventually
connected team, every cluster is eventually completed and every live robot ends 'done' at
its depot. Beyond S2/S3's assumptions (lossy links, partitions longer than the timeout,
i.e. *false releases* of a slow-but-alive owner) a cluster can be sensed twice; it is never
left unsensed, and a duplicate is aborted as soon as the robots hear of each other.
"""
import logging
import math

import numpy as np

from .auction_messages import (MAX_ROBOT_ID, NONE, AuctionEvent, AuctionMessage,
                               NavigationCommand, claim_key, key_owner)
from .errors import AuctionError, PlannerConfigError
from .tasks import validate_tasks

logger = logging.getLogger(__name__)

__all__ = ["AuctionRobot"]

TRANSIT, WAIT, BUSY, DEPOT, DONE = "transit", "wait", "busy", "depot", "done"
_MODE = {TRANSIT: "transit", WAIT: "transit", BUSY: "busy", DEPOT: "depot", DONE: "done"}
_BIG = np.iinfo(np.int64).max


def _positive(name, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise PlannerConfigError(name, f"must be a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise PlannerConfigError(name, f"must be finite and > 0, got {value!r}")
    return v


class AuctionRobot:
    """Auction state machine of one robot (§V-A).

    Parameters
    ----------
    robot_id : int
        Unique id >= 0; ties between equal bids go to the smaller id.
    tasks : sequence of ClusterTask
        The clusters (same list, same ids, on every robot).
    start_position : array_like, shape ``(d,)``
        Start = depot.
    comm_range : float
        ``Δ``: messages from senders at distance ``>= Δ`` are ignored.
    step_length : float
        ``δℓ``, distance per motion step.
    release_timeout : float
        A claim whose owner was last heard asserting it longer ago than this (``now`` units)
        is released.
    start_rounds : int
        Rounds a robot must hold its claim while waiting at the entry point before it
        starts sensing (``>= 2 d`` for S2, ``d`` = delivery delay in rounds).
    arrival_tolerance : float, optional
        Distance at which an entry point / the depot counts as reached; default
        ``1e-6 δℓ``.

    Raises
    ------
    PlannerConfigError
        If a parameter is invalid (field = parameter name).
    """

    def __init__(self, robot_id, tasks, start_position, comm_range, step_length,
                 release_timeout, start_rounds=2, arrival_tolerance=None):
        if isinstance(robot_id, bool) or not isinstance(robot_id, (int, np.integer)) \
                or not 0 <= robot_id < MAX_ROBOT_ID:
            raise PlannerConfigError("robot_id", f"must be an integer in [0, {MAX_ROBOT_ID}), "
                                     f"got {robot_id!r}")
        self._id = int(robot_id)
        self._tasks = validate_tasks(tasks)
        self._dim = self._tasks[0].dim
        start = np.array(start_position, dtype=float).reshape(-1)
        if start.size != self._dim or not np.all(np.isfinite(start)):
            raise PlannerConfigError("start_position", f"must be {self._dim} finite numbers")
        self._range = _positive("comm_range", comm_range)
        self._dl = _positive("step_length", step_length)
        self._timeout = _positive("release_timeout", release_timeout)
        if isinstance(start_rounds, bool) or not isinstance(start_rounds, (int, np.integer)) \
                or start_rounds < 1:
            raise PlannerConfigError("start_rounds", f"must be an integer >= 1, got {start_rounds!r}")
        self._start_rounds = int(start_rounds)
        tol = 1e-6 * self._dl if arrival_tolerance is None else float(arrival_tolerance)
        if not (math.isfinite(tol) and tol >= 0):
            raise PlannerConfigError("arrival_tolerance", f"must be finite and >= 0, got {tol!r}")
        self._tol = tol
        ids = np.array([t.cluster_id for t in self._tasks], dtype=np.int64)
        self._ids = ids
        self._lut = np.full(int(ids.max()) + 1, -1, np.int64)
        self._lut[ids] = np.arange(ids.size)
        self._P = ids.size
        self._id_gaps = bool((self._lut < 0).any())
        self._entries = np.concatenate([t.entry_points for t in self._tasks])
        counts = [t.n_entries for t in self._tasks]
        self._entry_start = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)
        self._depot = start.copy()
        self._pos = start.copy()
        self._now = -math.inf
        self._phase = TRANSIT
        self._cur, self._traj, self._row, self._ell, self._next_wp = NONE, None, NONE, 0.0, 0
        self._path_done = False
        self._next, self._next_bid, self._waits, self._wait_row = NONE, 0.0, 0, NONE
        P = self._P
        self._owner = np.full(P, NONE, np.int64)
        self._bid = np.zeros(P)
        self._busy = np.zeros(P, bool)
        self._stamp = np.full(P, -np.inf)
        self._sensed = np.zeros(P, bool)
        self._declared = []
        self._events = []
        self._stats = {"conflicts": 0, "lost_sensed": 0, "aborts": 0, "aborts_outbid": 0,
                       "releases": 0,
                       "messages_in": 0, "ignored_out_of_range": 0, "rejected": 0,
                       "rounds": 0, "starts": 0}

    # ------------------------------------------------------------------ properties
    @property
    def robot_id(self):
        return self._id

    @property
    def phase(self):
        """One of ``transit``, ``wait``, ``busy``, ``depot``, ``done``."""
        return self._phase

    @property
    def mode(self):
        """Paper / navigation mode: ``busy``, ``transit``, ``depot`` or ``done``."""
        return _MODE[self._phase]

    @property
    def position(self):
        return self._pos.copy()

    @property
    def depot(self):
        return self._depot.copy()

    @property
    def current_cluster(self):
        """Id of the cluster being sensed, or None."""
        return None if self._cur == NONE else int(self._ids[self._cur])

    @property
    def next_cluster(self):
        """Id of the claimed next cluster, or None ('depot' / not chosen yet)."""
        return None if self._next == NONE else int(self._ids[self._next])

    @property
    def bid(self):
        """Bid for :attr:`next_cluster` (eq. 18), 0 if none."""
        return self._next_bid

    @property
    def arc_length(self):
        """``ℓ`` along the current trajectory (busy), else 0."""
        return self._ell

    @property
    def sensed(self):
        """Ids of the clusters known completed (frozenset)."""
        return frozenset(int(i) for i in self._ids[self._sensed])

    @property
    def taken(self):
        """``{cluster id: (owner, bid, busy, stamp)}`` of the claims known here."""
        idx = np.flatnonzero(self._owner >= 0)
        return {int(self._ids[c]): (int(self._owner[c]), float(self._bid[c]),
                                    bool(self._busy[c]), float(self._stamp[c])) for c in idx}

    @property
    def free(self):
        """Ids of the clusters neither claimed nor sensed here (frozenset)."""
        return frozenset(int(i) for i in self._ids[~self._sensed & (self._owner < 0)])

    @property
    def completed(self):
        """Ids of the clusters this robot declared completed, in order."""
        return tuple(self._declared)

    @property
    def finished(self):
        """Done at the depot and every cluster known sensed: nothing can change any more."""
        return self._phase == DONE and bool(self._sensed.all())

    @property
    def stats(self):
        """Counters: conflicts (auctions lost to a higher bid), lost_sensed, aborts (of which
        aborts_outbid: by a higher busy claim), releases, messages_in, ignored_out_of_range,
        rejected, rounds, starts."""
        return dict(self._stats)

    def pop_events(self):
        """Events since the last call (or the last :meth:`step`), oldest first."""
        ev, self._events = tuple(self._events), []
        return ev

    # ------------------------------------------------------------------ helpers
    def _event(self, kind, cluster=NONE, **kw):
        cid = int(self._ids[cluster]) if cluster != NONE else NONE
        self._events.append(AuctionEvent(kind, self._now, cid, **kw))

    def _check_time(self, now):
        try:
            now = float(now)
        except (TypeError, ValueError):
            raise AuctionError(f"now must be a number, got {now!r}") from None
        if not math.isfinite(now):
            raise AuctionError(f"now must be finite, got {now!r}")
        if now < self._now:
            raise AuctionError(f"time went backwards: {now} < {self._now}")
        self._now = now
        return now

    def _cluster_distances(self, point):
        """``min_{p ∈ ∂Z_c} ‖point - p‖`` for every cluster, shape ``(P,)``."""
        d = np.sqrt(((self._entries - point) ** 2).sum(axis=1))
        return np.minimum.reduceat(d, self._entry_start)

    def _entry_rows(self, c):
        return self._tasks[c].entry_points

    # ------------------------------------------------------------------ communication
    def communicate(self, now, inbox=()):
        """One communication round ``s``.

        Parameters
        ----------
        now : float
            Current time (non-decreasing across calls of both methods).
        inbox : iterable of AuctionMessage
            Messages received since the previous round (any order). Non-messages, messages
            of another dimension or naming unknown clusters are rejected (counted in
            ``stats["rejected"]``, logged); own echoes and senders at distance ``>= Δ`` are
            ignored.

        Returns
        -------
        list of AuctionMessage
            The broadcast of this round (one message).

        Raises
        ------
        AuctionError
            If ``now`` is not finite or goes backwards.
        """
        now = self._check_time(now)
        self._stats["rounds"] += 1
        own = self._owner == self._id
        self._stamp[own] = now
        self._merge(self._accept(inbox), now)
        self._reconcile()
        self._select()
        return [self._message()]

    def _accept(self, inbox):
        out = []
        for m in inbox:
            if not isinstance(m, AuctionMessage):
                self._reject(f"not an AuctionMessage: {type(m).__name__}")
            elif m.sender == self._id:
                continue
            elif m.position.size != self._dim:
                self._reject(f"robot {m.sender}: position has {m.position.size} coordinates")
            elif m.max_cluster_id >= self._lut.size:
                self._reject(f"robot {m.sender}: unknown cluster id {m.max_cluster_id}")
            else:
                out.append(m)
        if not out:
            return out
        d2 = ((np.array([m.position for m in out]) - self._pos) ** 2).sum(axis=1)
        near = d2 < self._range * self._range           # N_i: ||z_i - z_j|| < Δ
        if not near.all():
            self._stats["ignored_out_of_range"] += int((~near).sum())
            out = [m for m, ok in zip(out, near) if ok]
        if self._id_gaps:
            bad = [m for m in out if (m.claim_clusters.size and self._lut[m.claim_clusters].min() < 0)
                   or (m.sensed.size and self._lut[m.sensed].min() < 0)]
            for m in bad:
                self._reject(f"robot {m.sender}: unknown cluster id")
            out = [m for m in out if m not in bad]
        self._stats["messages_in"] += len(out)
        return out

    def _reject(self, reason):
        self._stats["rejected"] += 1
        logger.warning("robot %d: message rejected: %s", self._id, reason)

    def _merge(self, msgs, now):
        lut = self._lut
        sen = [m.sensed for m in msgs if m.sensed.size]
        if sen:
            self._sensed[lut[np.concatenate(sen)]] = True
        old_owner = self._owner.copy()
        self._merge_claims(msgs, now)
        gone = (old_owner >= 0) & (old_owner != self._id) & (self._owner < 0) & ~self._sensed
        for c in np.flatnonzero(gone):
            self._stats["releases"] += 1
            self._event("released", c, other=int(old_owner[c]))

    def _merge_claims(self, msgs, now):
        """Per cluster, the maximum claim (:func:`claim_key`) of the own table and the
        messages, after dropping expired claims, claims on sensed clusters and others'
        statements about this robot; its stamp is the newest of that same claim."""
        mine = np.flatnonzero(self._owner >= 0)
        parts = [(mine, claim_key(self._busy[mine], self._bid[mine], self._owner[mine]),
                  self._owner[mine], self._bid[mine], self._stamp[mine])]
        if msgs:
            tab = np.concatenate([m.claim_table for m in msgs], axis=1)
            tab = tab[:, tab[2] != self._id]         # own claims: only our own word counts
            parts.append((self._lut[tab[0]], tab[1], tab[2], tab[3].view(np.float64),
                          tab[4].view(np.float64)))
        cols, keys, owners, bids, stamps = (np.concatenate(x) for x in zip(*parts))
        ok = ((now - stamps) <= self._timeout) & ~self._sensed[cols]   # release rule
        cols, keys, bids, stamps = cols[ok], keys[ok], bids[ok], stamps[ok]
        best = np.full(self._P, -1, np.int64)
        np.maximum.at(best, cols, keys)
        win = keys == best[cols]
        stamp = np.full(self._P, -np.inf)
        np.maximum.at(stamp, cols[win], stamps[win])
        bid = np.zeros(self._P)
        bid[cols[win]] = bids[win]
        has = best >= 0
        self._owner = np.where(has, key_owner(best), NONE)
        self._busy = has & ((best >> 62) == 1)
        self._bid = bid
        self._stamp = stamp

    def _reconcile(self):
        if self._phase == BUSY:
            c = self._cur
            if self._sensed[c] or self._owner[c] != self._id:
                outbid = not self._sensed[c]
                self._stats["aborts"] += 1
                self._stats["aborts_outbid"] += int(outbid)
                self._event("aborted", c, other=int(self._owner[c]) if outbid else NONE,
                            entry_index=self._traj.entry_index,
                            detail="outbid" if outbid else "sensed")
                self._leave_cluster()
            elif self._path_done:
                self._sensed[c] = True
                self._owner[c], self._busy[c] = NONE, False
                self._declared.append(int(self._ids[c]))
                self._event("completed", c, entry_index=self._traj.entry_index)
                self._leave_cluster()
        if self._next != NONE:
            c = self._next
            if self._sensed[c] or self._owner[c] != self._id:
                if self._sensed[c]:
                    self._stats["lost_sensed"] += 1
                    self._event("lost", c, detail="sensed")
                else:
                    self._stats["conflicts"] += 1
                    self._event("lost", c, other=int(self._owner[c]), bid=self._next_bid,
                                detail="outbid")
                self._next, self._next_bid = NONE, 0.0
                if self._phase == WAIT:
                    self._phase = TRANSIT
        if self._phase == WAIT:
            self._waits += 1
            if self._waits >= self._start_rounds:
                self._start()

    def _leave_cluster(self):
        self._cur, self._traj, self._row, self._ell, self._next_wp = NONE, None, NONE, 0.0, 0
        self._path_done = False
        self._phase = TRANSIT

    def _start(self):
        c, row = self._next, self._wait_row
        self._cur, self._row = c, row
        self._traj = self._tasks[c].trajectories[row]
        self._ell, self._next_wp, self._path_done = 0.0, 0, False
        self._busy[c] = True
        self._next, self._next_bid, self._waits, self._wait_row = NONE, 0.0, 0, NONE
        self._phase = BUSY
        self._stats["starts"] += 1
        self._event("started", c, entry_index=self._traj.entry_index)

    def _select(self):
        if self._next != NONE:
            return
        free = ~self._sensed & (self._owner < 0)
        if not free.any():
            if self._phase == TRANSIT:
                self._phase = DEPOT
                self._event("depot")
            return
        if self._phase == BUSY:                       # eq. 16
            d = (self._traj.length - self._ell) + self._cluster_distances(self._traj.end_point)
        else:                                         # eq. 17
            d = self._cluster_distances(self._pos)
        d = np.where(free, d, np.inf)
        c = int(np.argmin(d))                         # ties: smallest cluster id
        bid = 1.0 / (1.0 + float(d[c]))               # eq. 18
        self._owner[c], self._bid[c], self._busy[c], self._stamp[c] = self._id, bid, False, self._now
        self._next, self._next_bid = c, bid
        self._event("selected", c, bid=bid)
        if self._phase in (DEPOT, DONE):
            self._phase = TRANSIT
            self._event("reactivated", c)

    def _message(self):
        idx = np.flatnonzero(self._owner >= 0)
        return AuctionMessage._trusted(
            self._id, self._now, self._pos.copy(), self._phase,
            int(self._ids[self._cur]) if self._cur != NONE else NONE,
            int(self._ids[self._next]) if self._next != NONE else NONE,
            self._next_bid, self._ids[idx], self._owner[idx], self._bid[idx], self._busy[idx],
            self._stamp[idx], self._ids[self._sensed])

    # ------------------------------------------------------------------ navigation
    def step(self, now, position, arc_length=None, path_finished=None, at_target=None):
        """One motion step ``k``: where to go next.

        Parameters
        ----------
        now : float
            Current time (non-decreasing).
        position : array_like, shape ``(d,)``
            The robot's position.
        arc_length : float, optional
            Busy: progress ``ℓ`` along the current trajectory; default: the ``ℓ`` commanded
            by the previous step (the robot reached its target).
        path_finished : bool, optional
            Busy: whether the robot has executed the whole trajectory, its observations
            included (a real robot's navigator says so). When given, the trajectory counts
            as done exactly when it is True, whatever ``arc_length`` says: a trajectory of
            zero length, or one whose last waypoints repeat its end point, is not done
            until its observations are. Default: done when ``arc_length`` reaches ``L``.
        at_target : bool, optional
            Transit / depot: the robot's navigator reports that it stopped at the target
            of the current command, or as close to it as it can get (a teammate standing
            on it). True counts as arrival at the closest entry point (or the depot)
            whatever the distance; otherwise arrival is geometric (within
            ``arrival_tolerance``). A navigator's tolerance and the position this robot
            sees can differ by more than that tolerance, and the robot, stopped, would
            wait for ever.

        Returns
        -------
        NavigationCommand

        Raises
        ------
        AuctionError
            If ``now``, ``position`` or ``arc_length`` is malformed (not finite, wrong
            shape, ``ℓ`` outside ``[0, L]``).
        """
        self._check_time(now)
        try:
            pos = np.array(position, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise AuctionError(f"position must be {self._dim} numbers, got {position!r}") from None
        if pos.size != self._dim or not np.all(np.isfinite(pos)):
            raise AuctionError(f"position must be {self._dim} finite numbers, got {position!r}")
        self._pos = pos
        if self._phase == BUSY:
            cmd = self._busy_step(arc_length, path_finished)
        elif self._phase in (TRANSIT, WAIT) and self._next != NONE:
            cmd = self._transit_step(bool(at_target))
        elif self._phase == DEPOT:
            cmd = self._depot_step(bool(at_target))
        else:
            cmd = dict(target=pos.copy(), cluster=NONE)
        ev, self._events = tuple(self._events), []
        return NavigationCommand(mode=_MODE[self._phase], phase=self._phase, events=ev, **cmd)

    def _busy_step(self, arc_length, path_finished=None):
        tr = self._traj
        ell = self._ell if arc_length is None else arc_length
        try:
            ell = float(ell)
        except (TypeError, ValueError):
            raise AuctionError(f"arc_length must be a number, got {arc_length!r}") from None
        tol = 1e-9 * max(1.0, tr.length)
        if not (math.isfinite(ell) and -tol <= ell <= tr.length + tol):
            raise AuctionError(f"arc_length {ell!r} outside [0, {tr.length}]")
        ell = min(max(ell, 0.0), tr.length)
        done = ell >= tr.length - tol if path_finished is None else bool(path_finished)
        if done:
            self._path_done = True
            new = tr.length
        else:
            new = min(ell + self._dl, tr.length)
        upto = tr.waypoint_count_upto(new)
        passed = range(self._next_wp, upto)
        self._next_wp = max(self._next_wp, upto)
        obs = tuple((i, int(tr.targets[i])) for i in passed if tr.observe[i])
        inner = [i for i in passed if ell < tr.cumulative[i] < new]
        self._ell = new
        return dict(target=tr.point_at(new), cluster=int(self._ids[self._cur]),
                    entry_index=tr.entry_index, arc_length=new, distance=new - ell,
                    via=tr.waypoints[inner], observations=obs)

    def _move_toward(self, goal):
        diff = goal - self._pos
        dist = float(np.sqrt(diff @ diff))
        if dist <= self._dl:
            return goal.copy(), dist
        return self._pos + (self._dl / dist) * diff, self._dl

    def _transit_step(self, at_target=False):
        c = self._next
        rows = self._entry_rows(c)
        cid = int(self._ids[c])
        if self._phase == WAIT:
            goal = rows[self._wait_row]
            diff = goal - self._pos
            return dict(target=goal.copy(), cluster=cid,
                        entry_index=self._tasks[c].trajectories[self._wait_row].entry_index,
                        distance=float(np.sqrt(diff @ diff)))
        d = np.sqrt(((rows - self._pos) ** 2).sum(axis=1))
        j = int(np.argmin(d))                          # eq. 14: closest entry point
        if d[j] <= self._tol or at_target:
            self._phase, self._waits, self._wait_row = WAIT, 0, j
            self._event("arrived", c, entry_index=self._tasks[c].trajectories[j].entry_index)
            return dict(target=rows[j].copy(), cluster=cid,
                        entry_index=self._tasks[c].trajectories[j].entry_index,
                        distance=float(d[j]))
        target, dist = self._move_toward(rows[j])
        return dict(target=target, cluster=cid, distance=dist)

    def _depot_step(self, at_target=False):
        diff = self._depot - self._pos
        if float(np.sqrt(diff @ diff)) <= self._tol or at_target:
            self._phase = DONE
            self._event("done")
            return dict(target=self._depot.copy(), cluster=NONE, distance=float(np.sqrt(diff @ diff)))
        target, dist = self._move_toward(self._depot)
        return dict(target=target, cluster=NONE, distance=dist)
