# One robot's broadcast per communication round of the distributed cluster auction
# (paper §V-A: current and next cluster, the bid of eq. 18 and the 'taken' list), plus
# what dhc's release rule needs: per-claim last-heard stamps and the 'sensed' list.
# Maps 1:1 onto planner_core.auction_messages.AuctionMessage, except 'completed' (a
# report for monitors, not read by the auction). Published on
# "auction/state"; teammates subscribe to /<robot>/auction/state.
std_msgs/Header header
string robot_id
# Numeric robot index of the auction (tie-break order; index in the team file).
int32 sender
# Sender's clock when the message was made, s (robots share NTP/chrony time).
float64 stamp_s
# Sender position in the map frame, m; receivers ignore senders beyond the comm range.
geometry_msgs/Point position
# Sender phase: transit, wait, busy, depot or done.
string mode
# Cluster being sensed (busy) or -1.
int32 current
# Claimed next cluster, or -1 (none / depot).
int32 next_cluster
# Bid for next_cluster (eq. 18), 1/(1 + distance), in (0, 1]; 0 if none.
float64 bid
# The sender's 'taken' list: cluster, winning robot, winning bid, whether the winner is
# already sensing it, and when the winner was last heard asserting the claim (s).
int32[] claim_clusters
int32[] claim_owners
float64[] claim_bids
bool[] claim_busy
float64[] claim_stamps
# Clusters the sender knows to be completed (never sensed again).
int32[] sensed
# Clusters the sender itself declared completed, in the order it declared them (the
# cumulative record monitors use to tell who sensed what; AuctionRobot.completed).
int32[] completed
