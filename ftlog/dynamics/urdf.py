"""A safe, bounded URDF parser.

The URDF may come from inside a recording, so it is untrusted: a document type declaration
(and with it every entity, internal or external) is refused before the XML parser sees the
text, and the size is bounded. Mesh geometry is recorded by file name only and never opened.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from ftlog.errors import ModelError

__all__ = [
    "DTD_DECLARATION",
    "JOINT_TYPES",
    "MAX_LINKS",
    "MAX_URDF_BYTES",
    "Geometry",
    "Inertial",
    "Joint",
    "Link",
    "Pose",
    "Urdf",
    "load_urdf",
    "model_file",
    "parse_urdf",
    "rpy_to_matrix",
]

T = TypeVar("T")

#: The largest URDF text accepted (bytes). Real robot descriptions are far below this.
MAX_URDF_BYTES = 8 * 1024 * 1024
#: The most links (and joints) accepted.
MAX_LINKS = 2000

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")

#: A document type or entity declaration, refused in an untrusted description (an internal
#: entity can expand into gigabytes, an external one reads a local file).
DTD_DECLARATION = re.compile(rb"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)

Mat3 = NDArray[np.float64]
Vec3 = NDArray[np.float64]


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> Mat3:
    """Rotation matrix of URDF fixed-axis roll, pitch, yaw: ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``.

    Returns
    -------
    ndarray, shape (3, 3)
    """
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


@dataclass(frozen=True)
class Pose:
    """A rigid transform ``parent_T_child``: ``p_parent = rotation @ p_child + translation``."""

    rotation: Mat3 = field(default_factory=lambda: np.eye(3))
    translation: Vec3 = field(default_factory=lambda: np.zeros(3))

    def compose(self, other: Pose) -> Pose:
        """``self @ other`` (``a_T_b @ b_T_c = a_T_c``)."""
        return Pose(
            self.rotation @ other.rotation, self.rotation @ other.translation + self.translation
        )

    def apply(self, p: Vec3) -> Vec3:
        """Map a point of the child frame, shape (3,), into the parent frame."""
        return self.rotation @ p + self.translation


@dataclass(frozen=True)
class Inertial:
    """Mass properties of a link, in the link frame.

    Attributes
    ----------
    mass : float
        kg.
    com : ndarray, shape (3,)
        Centre of mass in the link frame, m.
    inertia : ndarray, shape (3, 3)
        Inertia tensor about the centre of mass, axes of the link frame, kg·m².
    """

    mass: float
    com: Vec3
    inertia: Mat3


@dataclass(frozen=True)
class Geometry:
    """A collision or visual shape of a link.

    ``kind`` is ``box`` (``size`` = full extents x, y, z), ``cylinder`` (``size`` = radius,
    length; axis along the shape's z), ``sphere`` (``size`` = radius) or ``mesh`` (``mesh`` = the
    file name, never opened; ``size`` = scale). ``link_T_geom`` places it in the link frame.
    """

    kind: str
    link_T_geom: Pose
    size: tuple[float, ...]
    mesh: str = ""


@dataclass(frozen=True)
class Link:
    """A URDF link: its mass properties (``None`` when the URDF gives none) and shapes."""

    name: str
    inertial: Inertial | None
    collisions: tuple[Geometry, ...] = ()
    visuals: tuple[Geometry, ...] = ()


@dataclass(frozen=True)
class Joint:
    """A URDF joint. ``parent_T_joint`` is its ``<origin>``; ``axis`` is a unit vector in the
    joint (= child link) frame; limits are SI (rad or m), ``-inf``/``inf`` when absent."""

    name: str
    type: str
    parent: str
    child: str
    parent_T_joint: Pose
    axis: Vec3
    lower: float = -math.inf
    upper: float = math.inf

    @property
    def moving(self) -> bool:
        """True for revolute, continuous and prismatic joints."""
        return self.type != "fixed"


@dataclass(frozen=True)
class Urdf:
    """A parsed robot description: links, joints by name, and the root link."""

    name: str
    links: dict[str, Link]
    joints: dict[str, Joint]
    root: str
    #: joint name by child link name
    parent_joint: dict[str, str]
    #: child joint names by parent link name, in document order
    child_joints: dict[str, list[str]]
    #: the document it was parsed from (UTF-8 text), for writing a modified copy
    text: str = field(default="", repr=False, compare=False)
    #: what is derived from the (frozen) description once and asked for again and again,
    #: by key (:func:`memo`); a copy made with ``dataclasses.replace`` starts empty
    derived: dict[Any, Any] = field(
        default_factory=dict, init=False, repr=False, compare=False, hash=False
    )

    def memo(self, key: Any, make: Callable[[], T]) -> T:
        """``make()``, made once per description and ``key`` (the description is frozen)."""
        try:
            out: T = self.derived[key]
        except KeyError:
            out = self.derived[key] = make()
        return out

    def moving_joints(self) -> list[str]:
        """Names of the non-fixed joints, pre-order from the root (document order)."""
        return [jn for jn in self.joints_preorder() if self.joints[jn].moving]

    def joints_preorder(self) -> list[str]:
        """Every joint name, parents before children, siblings in document order."""
        order: list[str] = []
        stack = list(reversed(self.child_joints.get(self.root, [])))
        while stack:
            jn = stack.pop()
            order.append(jn)
            stack.extend(reversed(self.child_joints.get(self.joints[jn].child, [])))
        return order

    def ancestors(self, link: str) -> list[str]:
        """Joint names from the root down to ``link`` (root first)."""
        chain: list[str] = []
        while link in self.parent_joint:
            jn = self.parent_joint[link]
            chain.append(jn)
            link = self.joints[jn].parent
        return chain[::-1]

    def descendants(self, link: str) -> list[str]:
        """Link names strictly below ``link``, pre-order."""
        out: list[str] = []
        stack = [self.joints[jn].child for jn in reversed(self.child_joints.get(link, []))]
        while stack:
            child = stack.pop()
            out.append(child)
            stack.extend(self.joints[jn].child for jn in reversed(self.child_joints.get(child, [])))
        return out


def _floats(text: str | None, n: int, what: str, default: tuple[float, ...]) -> tuple[float, ...]:
    if text is None:
        return default
    parts = text.split()
    if len(parts) != n:
        raise ModelError(f"URDF: {what} needs {n} numbers, got {text!r}")
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise ModelError(f"URDF: {what} is not numeric: {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise ModelError(f"URDF: {what} is not finite: {text!r}")
    return vals


def _attr_float(el: ET.Element, name: str, what: str, default: float | None = None) -> float:
    text = el.get(name)
    if text is None:
        if default is None:
            raise ModelError(f"URDF: {what} lacks attribute {name!r}")
        return default
    return _floats(text, 1, f"{what} {name}", (default or 0.0,))[0]


def _origin(el: ET.Element | None, what: str) -> Pose:
    if el is None:
        return Pose()
    xyz = _floats(el.get("xyz"), 3, f"{what} origin xyz", (0.0, 0.0, 0.0))
    rpy = _floats(el.get("rpy"), 3, f"{what} origin rpy", (0.0, 0.0, 0.0))
    return Pose(rpy_to_matrix(*rpy), np.array(xyz))


def _geometry(el: ET.Element, what: str) -> Geometry | None:
    pose = _origin(el.find("origin"), what)
    geom = el.find("geometry")
    if geom is None or len(geom) == 0:
        return None
    shape = geom[0]
    if shape.tag == "box":
        return Geometry("box", pose, _floats(shape.get("size"), 3, f"{what} box size", ()))
    if shape.tag == "cylinder":
        r = _attr_float(shape, "radius", f"{what} cylinder")
        length = _attr_float(shape, "length", f"{what} cylinder")
        return Geometry("cylinder", pose, (r, length))
    if shape.tag == "sphere":
        return Geometry("sphere", pose, (_attr_float(shape, "radius", f"{what} sphere"),))
    if shape.tag == "mesh":
        scale = _floats(shape.get("scale"), 3, f"{what} mesh scale", (1.0, 1.0, 1.0))
        return Geometry("mesh", pose, scale, mesh=shape.get("filename", ""))
    return None  # capsule and other extensions: not used for anything essential


def _inertial(el: ET.Element | None, link: str) -> Inertial | None:
    if el is None:
        return None
    pose = _origin(el.find("origin"), f"link {link!r} inertial")
    mass_el = el.find("mass")
    mass = 0.0 if mass_el is None else _attr_float(mass_el, "value", f"link {link!r} mass")
    if mass < 0:
        raise ModelError(f"URDF: link {link!r} has negative mass {mass}")
    i_el = el.find("inertia")
    inertia = np.zeros((3, 3))
    if i_el is not None:
        w = f"link {link!r} inertia"
        ixx, iyy, izz = (_attr_float(i_el, k, w, 0.0) for k in ("ixx", "iyy", "izz"))
        ixy, ixz, iyz = (_attr_float(i_el, k, w, 0.0) for k in ("ixy", "ixz", "iyz"))
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    r = pose.rotation
    return Inertial(mass, pose.translation.copy(), r @ inertia @ r.T)


def parse_urdf(text: str | bytes, source: str = "URDF") -> Urdf:
    """Parse a URDF document.

    Parameters
    ----------
    text : str or bytes
        The XML text. Refused when over :data:`MAX_URDF_BYTES`, when it declares a DTD or an
        entity, or when it is not a tree of links and joints.
    source : str
        Where it came from, for error messages.

    Returns
    -------
    Urdf

    Raises
    ------
    ModelError
        With one line that says what is wrong.
    """
    data = text.encode("utf-8") if isinstance(text, str) else bytes(text)
    if len(data) > MAX_URDF_BYTES:
        raise ModelError(f"{source}: {len(data)} bytes, more than the {MAX_URDF_BYTES} accepted")
    if DTD_DECLARATION.search(data):
        raise ModelError(f"{source}: a DOCTYPE or ENTITY declaration is not accepted in a URDF")
    try:
        root_el = ET.fromstring(data)
    except ET.ParseError as exc:
        raise ModelError(f"{source}: not well-formed XML ({exc})") from None
    if root_el.tag != "robot":
        raise ModelError(f"{source}: the root element is <{root_el.tag}>, not <robot>")
    links: dict[str, Link] = {}
    for el in root_el.iter("link"):
        name = el.get("name")
        if not name:
            raise ModelError(f"{source}: a <link> has no name")
        if name in links:
            raise ModelError(f"{source}: link {name!r} is defined twice")
        cols = tuple(
            g for c in el.findall("collision") if (g := _geometry(c, f"link {name!r}")) is not None
        )
        vis = tuple(
            g for c in el.findall("visual") if (g := _geometry(c, f"link {name!r}")) is not None
        )
        links[name] = Link(name, _inertial(el.find("inertial"), name), cols, vis)
        if len(links) > MAX_LINKS:
            raise ModelError(f"{source}: more than {MAX_LINKS} links")
    if not links:
        raise ModelError(f"{source}: no <link> element")
    joints: dict[str, Joint] = {}
    parent_joint: dict[str, str] = {}
    child_joints: dict[str, list[str]] = {}
    for el in root_el.findall("joint"):
        name = el.get("name")
        jtype = el.get("type", "")
        if not name:
            raise ModelError(f"{source}: a <joint> has no name")
        if name in joints:
            raise ModelError(f"{source}: joint {name!r} is defined twice")
        if jtype not in JOINT_TYPES:
            raise ModelError(
                f"{source}: joint {name!r} has type {jtype!r}; supported: {', '.join(JOINT_TYPES)}"
            )
        p_el, c_el = el.find("parent"), el.find("child")
        parent = p_el.get("link", "") if p_el is not None else ""
        child = c_el.get("link", "") if c_el is not None else ""
        for role, ln in (("parent", parent), ("child", child)):
            if ln not in links:
                raise ModelError(f"{source}: joint {name!r} names {role} link {ln!r}, not defined")
        if child in parent_joint:
            raise ModelError(f"{source}: link {child!r} is the child of two joints")
        axis = np.array(_floats(_get(el, "axis", "xyz"), 3, f"joint {name!r} axis", (1, 0, 0)))
        norm = float(np.linalg.norm(axis))
        if jtype != "fixed" and norm < 1e-12:
            raise ModelError(f"{source}: joint {name!r} has a zero axis")
        axis = axis / norm if norm > 0 else axis
        lower, upper = -math.inf, math.inf
        lim = el.find("limit")
        if lim is not None and jtype in ("revolute", "prismatic"):
            lower = _attr_float(lim, "lower", f"joint {name!r} limit", 0.0)
            upper = _attr_float(lim, "upper", f"joint {name!r} limit", 0.0)
        joints[name] = Joint(
            name,
            jtype,
            parent,
            child,
            _origin(el.find("origin"), f"joint {name!r}"),
            axis,
            lower,
            upper,
        )
        parent_joint[child] = name
        child_joints.setdefault(parent, []).append(name)
    roots = [ln for ln in links if ln not in parent_joint]
    if len(roots) != 1:
        raise ModelError(f"{source}: links must form one tree, found roots {roots[:5]}")
    urdf = Urdf(
        root_el.get("name", ""),
        links,
        joints,
        roots[0],
        parent_joint,
        child_joints,
        data.decode("utf-8", errors="replace"),
    )
    if len(urdf.descendants(roots[0])) != len(links) - 1:
        raise ModelError(f"{source}: the joints form a cycle")
    return urdf


def _get(el: ET.Element, tag: str, attr: str) -> str | None:
    sub = el.find(tag)
    return None if sub is None else sub.get(attr)


def model_file(urdf: str | Path) -> Path:
    """The local file of a robot model (URDF or xacro) given as a path or a URL: a URL's
    object is copied once per process into a local temporary folder
    (:func:`ftlog.storage.remote.local_copy`; one over :data:`MAX_URDF_BYTES` is refused
    before any of it is read), since the parsers read files."""
    from ftlog.storage.url import is_url

    if not is_url(urdf):
        return Path(urdf)
    from ftlog.storage.remote import local_copy

    return local_copy(str(urdf), MAX_URDF_BYTES)


def load_urdf(path: str | Path) -> Urdf:
    """Read and parse a URDF file (see :func:`parse_urdf`)."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_URDF_BYTES:
            raise ModelError(f"{p}: {size} bytes, more than the {MAX_URDF_BYTES} accepted")
        data = p.read_bytes()
    except OSError as exc:
        raise ModelError(f"cannot read URDF {p}: {exc.strerror or exc}") from None
    return parse_urdf(data, str(p))
