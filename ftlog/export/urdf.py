"""Write an identified robot as a copy of its URDF in which only ``<inertial>`` changes.

The model merges links rigidly fixed together into one body; identification gives the
body's parameters. They are written to the body's own link (the child of its moving joint)
after the nominal inertials of the other links of the body are taken off, so a tool or cover
keeps its own inertial; where that difference would not be physically consistent, the whole
body goes to its own link and the others' inertials are removed (the note says which).
Everything else in the document is kept byte for byte: the new elements are spliced into the
original text at the offsets the XML parser reports.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.parsers import expat

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics.consistency import is_consistent
from ftlog.dynamics.model import RobotModel
from ftlog.dynamics.regressor import N_PARAMS, inertial_params, params_to_inertial
from ftlog.dynamics.urdf import DTD_DECLARATION, Pose
from ftlog.errors import ExportError

F64 = NDArray[np.float64]


def _link_params(model: RobotModel, link: str, pose: Pose) -> F64:
    """A link's nominal parameters (10,) in its body's frame (zeros without an inertial)."""
    ine = model.urdf.links[link].inertial
    if ine is None or ine.mass <= 0:
        return np.zeros(N_PARAMS)
    r = pose.rotation
    return inertial_params(ine.mass, pose.apply(ine.com), r @ ine.inertia @ r.T)


def _fmt(x: float) -> str:
    return f"{x:.9g}"


def _inertial_xml(pi_link: F64, indent: str) -> str:
    m, c, i = params_to_inertial(pi_link)
    step = "  "
    return (
        f'<inertial>\n{indent}{step}<origin xyz="{" ".join(_fmt(v) for v in c)}" rpy="0 0 0"/>\n'
        f'{indent}{step}<mass value="{_fmt(m)}"/>\n'
        f'{indent}{step}<inertia ixx="{_fmt(i[0, 0])}" ixy="{_fmt(i[0, 1])}" '
        f'ixz="{_fmt(i[0, 2])}" iyy="{_fmt(i[1, 1])}" iyz="{_fmt(i[1, 2])}" '
        f'izz="{_fmt(i[2, 2])}"/>\n{indent}</inertial>'
    )


@dataclass
class _LinkSpan:
    """Where a top-level ``<link>`` and its ``<inertial>`` are in the document (bytes)."""

    start_tag_end: int  # just after the '>' of <link ...>
    indent: str  # the indentation of the link's children
    inertial: tuple[int, int] | None = None  # [start, end) of <inertial>…</inertial>


def _tag_end(data: bytes, i: int) -> int:
    """Index just after the '>' closing the tag that starts at ``i`` (quotes respected)."""
    quote = 0
    for k in range(i, len(data)):
        ch = data[k]
        if quote:
            if ch == quote:
                quote = 0
        elif ch in (0x22, 0x27):
            quote = ch
        elif ch == 0x3E:
            return k + 1
    raise ExportError("the URDF ends inside a tag")


def _line_indent(data: bytes, i: int) -> str:
    """The whitespace between the start of the line holding ``i`` and ``i`` (if only that)."""
    k = data.rfind(b"\n", 0, i) + 1
    pre = data[k:i]
    return pre.decode("utf-8") if not pre.strip() else ""


def _scan(data: bytes) -> dict[str, _LinkSpan]:
    """The byte spans of every top-level link's start tag and inertial element."""
    parser = expat.ParserCreate()
    spans: dict[str, _LinkSpan] = {}
    depth = 0
    cur: list[str] = []
    open_inertial: list[int] = []

    def start(tag: str, attrs: dict[str, str]) -> None:
        nonlocal depth
        depth += 1
        i = parser.CurrentByteIndex
        if depth == 2 and tag == "link":
            name = attrs.get("name", "")
            spans[name] = _LinkSpan(_tag_end(data, i), _line_indent(data, i) + "  ")
            cur.append(name)
        elif depth == 3 and tag == "inertial" and cur:
            open_inertial.append(i)
            spans[cur[-1]].indent = _line_indent(data, i) or spans[cur[-1]].indent

    def end(tag: str) -> None:
        nonlocal depth
        i = parser.CurrentByteIndex
        if depth == 3 and tag == "inertial" and cur and open_inertial:
            a = open_inertial.pop()
            # an empty element <inertial/> reports its end at its own start
            stop = _tag_end(data, a) if i == a else _tag_end(data, i)
            spans[cur[-1]].inertial = (a, stop)
        elif depth == 2 and tag == "link" and cur:
            cur.pop()
        depth -= 1

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(data, True)
    except expat.ExpatError as exc:
        raise ExportError(f"cannot re-read the nominal URDF ({exc})") from None
    return spans


def identified_urdf(model: RobotModel, pi: F64, bodies: list[int]) -> tuple[str, list[str]]:
    """The URDF text of ``model.urdf`` with the bodies ``bodies`` given parameters ``pi``.

    Parameters
    ----------
    model : RobotModel
        The nominal model (its ``urdf.text`` is the document to copy).
    pi : ndarray, shape (10 B,)
        Every body's parameters, body frames.
    bodies : list of int
        The bodies to write (the others keep their inertials untouched).

    Returns
    -------
    text : str
    notes : list of str
        One line per body written in a way the reader should know about.
    """
    data = model.urdf.text.encode("utf-8")
    if not data or DTD_DECLARATION.search(data):
        raise ExportError("the nominal URDF's text is not available to write an identified copy")
    spans = _scan(data)
    edits: list[tuple[int, int, str]] = []  # [start, end) replaced by text
    notes: list[str] = []
    for b in bodies:
        body = model.bodies[b]
        links = [ln for ln in body.body_T_link if ln != model.sensor]
        if b == 0:
            withmass = [ln for ln in links if _link_params(model, ln, body.body_T_link[ln])[0] > 0]
            if not withmass:
                m, c, _ = params_to_inertial(pi[:N_PARAMS])
                notes.append(
                    f"what the sensor {model.sensor} carries rigidly has no link with an inertial "
                    f"to write to: identified {m:.4g} kg at ({', '.join(f'{x:.4g}' for x in c)}) m "
                    "(use --payload)"
                )
                continue
            target = max(withmass, key=lambda ln: _link_params(model, ln, body.body_T_link[ln])[0])
        else:
            target = body.frame
        others = [ln for ln in links if ln != target]
        pi_b = pi[N_PARAMS * b : N_PARAMS * (b + 1)]
        rest = sum(
            (_link_params(model, ln, body.body_T_link[ln]) for ln in others), np.zeros(N_PARAMS)
        )
        pi_t = pi_b - rest
        drop = False
        if not is_consistent(pi_t):
            pi_t, drop = (
                pi_b,
                any(_link_params(model, ln, body.body_T_link[ln])[0] > 0 for ln in others),
            )
        # into the target link's own frame
        pose = body.body_T_link[target]
        m, c_b, i_b = params_to_inertial(pi_t)
        r = pose.rotation
        pi_link = inertial_params(m, r.T @ (c_b - pose.translation), r.T @ i_b @ r)
        span = spans.get(target)
        if span is None:
            raise ExportError(f"the URDF has no top-level <link name={target!r}>")
        xml = _inertial_xml(pi_link, span.indent)
        if span.inertial is not None:
            edits.append((*span.inertial, xml))
        else:
            edits.append((span.start_tag_end, span.start_tag_end, "\n" + span.indent + xml))
        if drop:
            for ln in others:
                sp = spans.get(ln)
                if sp is not None and sp.inertial is not None:
                    edits.append((*sp.inertial, ""))
            notes.append(
                f"body {target}: the identified body minus its fixed links' nominal inertials is "
                f"not physically consistent; all of it is written to {target} and the inertials "
                f"of {', '.join(others)} are removed"
            )
    out = bytearray(data)
    for a, b, text in sorted(edits, reverse=True):
        out[a:b] = text.encode("utf-8")
    return out.decode("utf-8"), notes
