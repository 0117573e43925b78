"""Which link the sensor is at, as its readings say: a check of the link the wrench's
``frame_id`` (or ``--sensor-frame``) names.

A driver's ``frame_id`` is often a default that names some other link (``base_link``, say,
for a sensor at the wrist), and the analysis then compensates for a load the sensor never
carried. A sensor at link L reads, besides its bias, the weight of what it carries turned
into L's frame: ``F_k = m R_L(q_k)ᵀ g + b``, linear in the mass ``m`` and the bias ``b``.
Fitted over the session's poses for every link whose orientation the motion turns, the
link whose fit leaves the least of the readings (and whose fitted mass is near what it
carries in the URDF) is where the sensor is.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ftlog.dynamics.model import G0, build_model
from ftlog.dynamics.rnea import link_poses
from ftlog.dynamics.urdf import Urdf
from ftlog.errors import FtlogError

__all__ = [
    "LOAD_MATCH",
    "MIN_ROWS",
    "MIN_TURN",
    "SENSORISH",
    "WORSE",
    "LinkFit",
    "better_links",
    "carried_mass",
    "likely_link",
    "link_fits",
]

F64 = NDArray[np.float64]

#: a link's orientation must turn gravity in its frame by this much (RMS, m/s²) to be told
#: from a bias
MIN_TURN = 0.1 * G0
#: frames the fits need at least
MIN_ROWS = 50
#: another link is named when the named one leaves this many times its residual (a wrist
#: sensor taken for a base one, its model identified on the session: 2.6 N against 1.3 N)
WORSE = 1.5
#: links fixed to one another fit alike; a name like these says which holds the sensor
SENSORISH = re.compile(r"(^|_)(ft|fts|sensor|wrench|force|ati|netft)(_|$)|sensor", re.I)


@dataclass(frozen=True)
class LinkFit:
    """One link's weight-and-bias fit: the mass fitted, the mass it carries in the URDF,
    and the RMS force the fit leaves (N)."""

    link: str
    mass_kg: float
    carried_kg: float
    residual_n: float


def carried_mass(urdf: Urdf, link: str) -> float:
    """The mass a sensor at ``link`` carries: the link's own and everything below it, kg."""
    total = 0.0
    for ln in [link, *urdf.descendants(link)]:
        inertial = urdf.links[ln].inertial
        if inertial is not None:
            total += inertial.mass
    return total


def link_fits(urdf: Urdf, joint_names: list[str], q: F64, force: F64) -> dict[str, LinkFit]:
    """The weight-and-bias fit of the measured ``force`` (N, 3) at joint positions ``q``
    (N, J; columns ``joint_names``) for every link the motion turns, by link."""
    if len(q) < MIN_ROWS:
        return {}
    try:
        root = build_model(urdf, urdf.root)
    except FtlogError:  # a description the root cannot be a sensor of: no fit to offer
        return {}
    cols = [joint_names.index(j) for j in root.joint_names if j in joint_names]
    if len(cols) != len(root.joint_names):
        return {}
    poses = link_poses(root, q[:, cols])  # root_T_link per frame
    g = np.array([0.0, 0.0, -G0])
    f = force - force.mean(axis=0)
    out: dict[str, LinkFit] = {}
    for ln, (r, _) in poses.items():
        g_l = np.einsum("nji,j->ni", r, g)  # gravity in the link's frame (N, 3)
        turn = g_l - g_l.mean(axis=0)
        if float(np.sqrt(np.mean(np.sum(turn**2, axis=1)))) < MIN_TURN:
            continue
        m = float(np.sum(turn * f) / np.sum(turn * turn))  # the bias is the mean
        res = float(np.sqrt(np.mean(np.sum((f - m * turn) ** 2, axis=1))))
        out[ln] = LinkFit(ln, m, carried_mass(urdf, ln), res)
    return out


def better_links(
    urdf: Urdf,
    sensor: str,
    joint_names: list[str],
    q: F64,
    force: F64,
    predicted: F64 | None = None,
) -> list[LinkFit]:
    """The links the readings fit :data:`WORSE` times better than at ``sensor`` (with a
    weight within half to twice what they carry, or any weight where the URDF gives them
    none: a tool it leaves without mass), the best first and those that fit as well (links
    fixed to one another) with it; empty when ``sensor`` fits as well. ``predicted`` (N, 3):
    the force the model predicts at ``sensor`` (its inertia too), whose RMS difference from
    the readings (less its mean) is what ``sensor`` leaves; by default, its own fit's."""
    fits = link_fits(urdf, joint_names, q, force)
    good = [
        f
        for f in fits.values()
        if (0.5 < f.mass_kg / f.carried_kg < 2.0 if f.carried_kg > 0 else f.mass_kg > 0)
    ]
    if not good:
        return []
    best = min(good, key=lambda f: f.residual_n)
    named = fits.get(sensor)
    if predicted is not None:
        d = force - predicted
        reference = float(np.sqrt(np.mean(np.sum((d - d.mean(axis=0)) ** 2, axis=1))))
    elif named is not None:
        reference = named.residual_n
    else:  # the named link never turns: the readings' own spread is what it leaves
        reference = float(np.sqrt(np.mean(np.sum((force - force.mean(axis=0)) ** 2, axis=1))))
    if reference < WORSE * best.residual_n:
        return []
    tied = [f for f in good if f.residual_n <= 1.01 * best.residual_n and f.link != sensor]
    return sorted(tied, key=lambda f: not SENSORISH.search(f.link))  # a sensor's name first


#: a still link's load matches the readings when within this share of their median force
LOAD_MATCH = 0.2


def likely_link(urdf: Urdf, joint_names: list[str], q: F64, force: F64) -> str | None:
    """A hint (one clause) of where a sensor that names no frame is, from its readings
    ``force`` (N, 3) at joint positions ``q`` (N, J): a link the motion does not turn whose
    load (what it carries, times g) is the readings' median force within
    :data:`LOAD_MATCH` (a base sensor: the robot's weight), else the link whose turning the
    readings follow (:func:`link_fits`, a sensor's name first among links fixed together);
    None when neither fits."""
    if len(force) < MIN_ROWS:
        return None
    load = float(np.median(np.linalg.norm(force, axis=1)))
    fits = link_fits(urdf, joint_names, q, force)
    carried = {ln: carried_mass(urdf, ln) for ln in urdf.links if ln not in fits}
    still = [
        (abs(m * G0 - load), not SENSORISH.search(ln), ln) for ln, m in carried.items() if m > 0
    ]
    near = [x for x in still if x[0] <= LOAD_MATCH * load]
    if near:
        _, _, ln = min(near)
        return (
            f"its readings look like a sensor at `{ln}` (a load of {load:.3g} N, what the "
            f"{carried[ln]:.3g} kg it carries weigh)"
        )
    good = [f for f in fits.values() if f.carried_kg > 0 and 0.5 < f.mass_kg / f.carried_kg < 2]
    if not good:
        return None
    best = min(good, key=lambda f: f.residual_n)
    tied = [f for f in good if f.residual_n <= 1.01 * best.residual_n]
    pick = sorted(tied, key=lambda f: not SENSORISH.search(f.link))[0]
    return (
        f"its readings look like a sensor at `{pick.link}` (the weight of {pick.mass_kg:.3g} kg "
        f"turning with it; the URDF: {pick.carried_kg:.3g} kg)"
    )
