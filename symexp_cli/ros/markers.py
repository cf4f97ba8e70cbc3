"""visualization_msgs markers of an episode's bag (``ros.export``): frontier cubes, window and tube outlines,
and the people (issue 24) as cylinders of their radius, in the pictures' colours (``viz.pictures``)."""

from __future__ import annotations

from ..viz.pictures import PERSON_COLOUR
from .messages import message, pose, quaternion

MARKER, MARKERS = "visualization_msgs/msg/Marker", "visualization_msgs/msg/MarkerArray"
CYLINDER, LINE_LIST, CUBE_LIST, DELETEALL = 3, 5, 6, 3
PERSON_HEIGHT_M = 1.7


def rgba(ts, colour: str, alpha: float = 1.0):
    r, g, b = (int(colour[k:k + 2], 16) / 255.0 for k in (1, 3, 5))
    return message(ts, "std_msgs/msg/ColorRGBA", r=r, g=g, b=b, a=alpha)


def point(ts, x, y):
    return message(ts, "geometry_msgs/msg/Point", x=float(x), y=float(y))


def marker(ts, hdr, ns: str, k: int, kind: int, colour: str, width: float, points, alpha: float = 1.0):
    """A marker in ``hdr``'s frame: ``width`` is a line's width, or a cube's side."""
    scale = message(ts, "geometry_msgs/msg/Vector3", x=width, y=width, z=width)
    return message(ts, MARKER, header=hdr, ns=ns, id=k, type=kind, action=0, pose=pose(ts, 0.0, 0.0, 0.0),
                   scale=scale, color=rgba(ts, colour, alpha), points=points)


def box_segments(ts, boxes) -> list:
    """LINE_LIST points of the outlines of ``boxes`` ``(n, 4)`` (xmin, xmax, ymin, ymax)."""
    pts = []
    for x0, x1, y0, y1 in boxes:
        corners = ((x0, y0), (x1, y0), (x1, y1), (x0, y1))
        for a in range(4):
            pts += [point(ts, *corners[a]), point(ts, *corners[(a + 1) % 4])]
    return pts


def people_markers(ts, hdr, ids, centres, radii):
    """A MarkerArray: DELETEALL, then per person a cylinder of its radius, ``PERSON_HEIGHT_M`` high, at its
    centre (``ns`` its id)."""
    out = [message(ts, MARKER, header=hdr, action=DELETEALL)]
    for pid, c, r in zip(ids, centres, radii):
        size = message(ts, "geometry_msgs/msg/Vector3", x=2.0 * float(r), y=2.0 * float(r), z=PERSON_HEIGHT_M)
        out.append(message(ts, MARKER, header=hdr, ns=str(pid), id=0, type=CYLINDER, action=0,
                           pose=message(ts, "geometry_msgs/msg/Pose", orientation=quaternion(ts, 0.0),
                                        position=message(ts, "geometry_msgs/msg/Point", x=float(c[0]),
                                                         y=float(c[1]), z=0.5 * PERSON_HEIGHT_M)), scale=size,
                           color=rgba(ts, PERSON_COLOUR, 0.8)))
    return message(ts, MARKERS, markers=out)
