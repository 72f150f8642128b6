"""Which topics of a bag are one robot's inputs: namespace, topic mapping, robot choice.

A robot's topics are found under its namespace (``/<robot>/stereo/left/image_raw``) by
default; a lab's own recording may use other names, no namespace, or absolute topics
from another node (motion capture on ``/vrpn_client_node/r1/pose``). :class:`TopicMap`
holds one name per input kind: a relative name is resolved under the namespace, an
absolute one (leading ``/``) is used as it is. Images may be ``sensor_msgs/Image`` or
``sensor_msgs/CompressedImage``; for a raw image topic absent from the bag, its
``image_transport`` ``/compressed`` sub-topic is used when present.
"""
import collections
import dataclasses

from dhc_hardware.errors import HardwareConfigError

#: Default (relative) topic of each input kind.
DEFAULT_TOPICS = {
    "left": "stereo/left/image_raw",
    "right": "stereo/right/image_raw",
    "left_info": "stereo/left/camera_info",
    "right_info": "stereo/right/camera_info",
    "pose": "mocap/pose",
    "joints": "joint_states",
    "observations": "landmarks/observations",
    "estimates": "landmarks/estimates",
    "decisions": "landmarks/pair_decisions",
}
#: Kinds whose presence makes a namespace a robot that can be replayed.
_ROBOT_KINDS = ("left", "observations", "estimates")
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")


def normalize_namespace(namespace):
    """``"/r1"`` for ``r1``, ``/r1`` or ``/r1/``; ``""`` for no namespace."""
    ns = str(namespace).strip().strip("/")
    return f"/{ns}" if ns else ""


def resolve_topic(name, namespace):
    """Absolute topic of ``name`` (absolute names unchanged) under ``namespace``."""
    name = str(name).strip()
    if name.startswith("/"):
        return "/" + name.strip("/")
    return f"{normalize_namespace(namespace)}/{name.strip('/')}"


@dataclasses.dataclass(frozen=True)
class TopicMap:
    """Topic names of one robot's inputs (relative: under the namespace; absolute: as is)."""

    left: str = DEFAULT_TOPICS["left"]
    right: str = DEFAULT_TOPICS["right"]
    left_info: str = DEFAULT_TOPICS["left_info"]
    right_info: str = DEFAULT_TOPICS["right_info"]
    pose: str = DEFAULT_TOPICS["pose"]
    joints: str = DEFAULT_TOPICS["joints"]
    observations: str = DEFAULT_TOPICS["observations"]
    estimates: str = DEFAULT_TOPICS["estimates"]
    decisions: str = DEFAULT_TOPICS["decisions"]

    @classmethod
    def from_options(cls, **names):
        """A map with the non-empty ``names`` (kind -> topic) replacing the defaults."""
        unknown = set(names) - set(DEFAULT_TOPICS)
        if unknown:
            raise HardwareConfigError(f"topics: unknown input kind {sorted(unknown)[0]!r}")
        return cls(**{k: v for k, v in names.items() if v})

    def resolve(self, namespace):
        """``{kind: absolute topic}`` under ``namespace``."""
        return {kind: resolve_topic(getattr(self, kind), namespace) for kind in DEFAULT_TOPICS}

    def namespaces_in(self, topics):
        """Namespaces under which a bag's ``topics`` hold a robot's inputs (relative kinds only)."""
        found = set()
        for kind in _ROBOT_KINDS:
            name = getattr(self, kind)
            if name.startswith("/"):
                continue
            suffix = "/" + name.strip("/")
            for topic in topics:
                for t in (topic, topic[: -len("/compressed")] if topic.endswith("/compressed") else None):
                    if t is not None and t.endswith(suffix):
                        found.add(t[: -len(suffix)])
        return found


@dataclasses.dataclass
class RobotTopics:
    """The messages of one robot's inputs, by kind, in bag order (``(index, BagMessage)``)."""

    robot: str
    namespace: str
    topics: dict                       # kind -> topic actually read
    kinds: dict                        # kind -> list of (index, BagMessage)


def collect(reader):
    """``{topic: [(index, BagMessage), ...]}`` of every message of a bag, in bag order."""
    by_topic = collections.defaultdict(list)
    for index, msg in enumerate(reader.messages()):
        by_topic[msg.topic].append((index, msg))
    return by_topic


def select_robot(by_topic, robot=None, namespace=None, topic_map=None):
    """The robot to replay and its inputs.

    Parameters
    ----------
    by_topic : dict
        :func:`collect` of the bag.
    robot : str, optional
        Robot name (observer id, params file ``<robot>__triangulation_kf.yaml``); default:
        the last element of the namespace.
    namespace : str, optional
        Namespace of the robot's topics (``""``: none); default ``/<robot>``, or the only
        namespace of the bag that holds a robot's images, observations or estimates.
    topic_map : TopicMap, optional

    Returns
    -------
    RobotTopics

    Raises
    ------
    HardwareConfigError
        No robot, several robots and none chosen, or the chosen one has none of its
        inputs in the bag (the message lists the bag's topics that look like inputs).
    """
    tmap = topic_map or TopicMap()
    topics = set(by_topic)
    if namespace is None:
        if robot is not None:
            namespace = normalize_namespace(robot)
        else:
            found = sorted(tmap.namespaces_in(topics))
            if not found and all(getattr(tmap, k).startswith("/") for k in ("left", "right")):
                found = [""]
            if len(found) != 1:
                raise HardwareConfigError(
                    "robot: " + (f"the bag has robots under the namespaces {found}; choose one with --robot "
                                 f"or --namespace" if found else
                                 f"the bag has no robot: no topic ends in {tmap.left!r}, {tmap.observations!r} or "
                                 f"{tmap.estimates!r} (image-like topics: {_like(by_topic, IMAGE_TYPES) or 'none'}); "
                                 f"map the topics with --left-image/--right-image/--namespace"))
            namespace = found[0]
    namespace = normalize_namespace(namespace)
    if robot is None:
        robot = namespace.rsplit("/", 1)[-1] if namespace else ""
    resolved = tmap.resolve(namespace)
    for kind in ("left", "right"):
        if resolved[kind] not in by_topic and resolved[kind] + "/compressed" in by_topic:
            resolved[kind] += "/compressed"
    kinds = {kind: list(by_topic.get(topic, [])) for kind, topic in resolved.items()}
    if not any(kinds[k] for k in ("left", "right", "observations", "estimates")):
        raise HardwareConfigError(
            f"robot {robot or '(no namespace)'}: none of its inputs are in the bag (looked for "
            f"{resolved['left']}, {resolved['right']}, {resolved['observations']}, {resolved['estimates']}); "
            f"image topics in the bag: {_like(by_topic, IMAGE_TYPES) or 'none'}; robots found under the "
            f"default names: {sorted(tmap.namespaces_in(topics)) or 'none'}")
    return RobotTopics(robot, namespace, resolved, kinds)


def _like(by_topic, types):
    return sorted(t for t, rows in by_topic.items() if rows and rows[0][1].msgtype in types)


def topics_of_type(by_topic, msgtype):
    """Topics of the bag carrying ``msgtype`` (for error messages)."""
    return _like(by_topic, (msgtype,))
