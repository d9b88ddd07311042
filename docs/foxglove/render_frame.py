"""Render one frame of an exported CAMS MCAP file as a PNG: the README's Foxglove picture.

Run: ``python docs/foxglove/render_frame.py RUN.mcap OUT.png [--at SECONDS]``.

It reads only the MCAP file (with the ``mcap`` reader and ``mcap-protobuf-support``),
never the recording, so the picture shows exactly what Foxglove gets: the
``/terrain`` grid seen from above, the newest ``/site`` and ``/robots`` scene
entities and ``/tf`` frames at the chosen simulated time, and the
``/alliance/...`` motivation series up to it, as the layout's 3-D view and plot.
"""

from __future__ import annotations

import argparse
import json
import math
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LightSource  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap_protobuf.decoder import DecoderFactory  # noqa: E402


def read(path: str, until_ns: int | None):
    """Newest grid, site, robot entities and frames up to ``until_ns``; motivation series."""
    grid, site, frames = None, None, {}
    entities: dict[str, object] = {}
    series: dict[str, list[tuple[float, float, float]]] = defaultdict(list)
    with open(path, "rb") as f:
        factory, decoders = DecoderFactory(), {}
        for schema, channel, message in make_reader(f).iter_messages():
            if until_ns is not None and message.log_time > until_ns:
                continue
            topic = channel.topic
            if channel.message_encoding == "protobuf":
                if channel.id not in decoders:
                    decoders[channel.id] = factory.decoder_for("protobuf", schema)
                decoded = decoders[channel.id](message.data)
            if topic == "/terrain":
                grid = decoded
            elif topic == "/site":
                site = decoded
            elif topic == "/robots":
                for e in decoded.entities:
                    entities[e.id] = e
            elif topic == "/tf":
                frames[decoded.child_frame_id] = decoded
            elif topic.startswith("/alliance/"):
                body = json.loads(message.data)
                series[topic[len("/alliance/") :]].append((body["t"], body["value"], body["theta"]))
    return grid, site, entities, frames, series


def rgba(c):
    """A Foxglove colour as a matplotlib RGBA tuple."""
    return (c.r, c.g, c.b, c.a)


def lines_of(entity):
    """(points (N, 2), colour, thickness) of each line of a scene entity."""
    for line in entity.lines:
        yield np.array([(p.x, p.y) for p in line.points]), rgba(line.color), line.thickness


def main() -> None:
    """Read the file, draw the top view and the motivation plot, save the PNG."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mcap")
    ap.add_argument("png")
    ap.add_argument("--at", type=float, default=None, help="simulated seconds (default: the end)")
    args = ap.parse_args()
    until = None if args.at is None else round(args.at * 1e9)
    grid, site, entities, frames, series = read(args.mcap, until)
    if grid is None:
        raise SystemExit(f"{args.mcap}: no /terrain grid")
    cols = grid.column_count
    z = np.frombuffer(grid.data, dtype="<f4").reshape(-1, cols)
    res = grid.cell_size.x
    x0, y0 = grid.pose.position.x, grid.pose.position.y
    extent = (x0, x0 + cols * res, y0, y0 + z.shape[0] * res)

    fig, (ax, mot) = plt.subplots(
        1, 2, figsize=(13, 6.5), gridspec_kw={"width_ratios": [1.1, 1]}, dpi=100
    )
    shade = LightSource(azdeg=315, altdeg=45).hillshade(z, vert_exag=3.0, dx=res, dy=res)
    ax.imshow(shade, cmap="gray", origin="lower", extent=extent, vmin=0, vmax=1)
    ax.imshow(z, cmap="copper", origin="lower", extent=extent, alpha=0.45)
    for e in site.entities if site else []:
        for xy, color, width in lines_of(e):
            ax.plot(xy[:, 0], xy[:, 1], color=color[:3], lw=width * 0.6)
        for c in e.cylinders:
            ax.plot(c.pose.position.x, c.pose.position.y, "o", color=rgba(c.color)[:3], ms=6)
        for t in e.texts:
            ax.annotate(t.text, (t.pose.position.x, t.pose.position.y), color="white", fontsize=8)
        for c in e.cubes:
            h = c.size.x / 2
            px, py = c.pose.position.x, c.pose.position.y
            ax.add_patch(
                Polygon(
                    [(px - h, py - h), (px + h, py - h), (px + h, py + h), (px - h, py + h)],
                    color=rgba(c.color)[:3],
                )
            )
    for ident, e in sorted(entities.items()):
        robot, part = ident.split("/", 1)
        for xy, color, width in lines_of(e):
            ax.plot(
                xy[:, 0],
                xy[:, 1],
                color=color[:3],
                lw=width * 0.6,
                ls="--" if part == "plan" else "-",
                label=f"{robot} {part}",
            )
        for s in e.spheres:
            ax.plot(
                s.pose.position.x,
                s.pose.position.y,
                "X",
                color=rgba(s.color)[:3],
                ms=8,
                mec="black",
            )
        if part == "model" and robot in frames:
            tf, box = frames[robot], e.cubes[0]
            yaw = 2 * math.atan2(tf.rotation.z, tf.rotation.w)
            hx, hy = box.size.x / 2, box.size.y / 2
            corners = np.array([(hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy), (hx * 1.6, 0)])
            rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
            pts = corners @ rot.T + (tf.translation.x, tf.translation.y)
            ax.add_patch(Polygon(pts[:4], color=rgba(box.color)[:3], ec="black"))
            ax.plot([tf.translation.x, pts[4, 0]], [tf.translation.y, pts[4, 1]], "k-", lw=1)
            ax.annotate(
                robot,
                (tf.translation.x, tf.translation.y + 1.0),
                color="white",
                fontsize=9,
                ha="center",
            )
    t_now = max(
        (f.timestamp.seconds + f.timestamp.nanos * 1e-9 for f in frames.values()), default=0.0
    )
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_title(
        f"3-D view from above: /terrain, /site, /robots, /tf at t = {t_now:.1f} s", fontsize=9
    )
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    for name, points in sorted(series.items()):
        data = np.array(points)
        mot.plot(data[:, 0], data[:, 1], lw=1.2, label=name)
    theta = max((p[2] for pts in series.values() for p in pts), default=None)
    if theta is not None:
        mot.axhline(theta, color="black", ls="--", lw=0.8, label="θ")
    mot.set_title("plot: /alliance/<robot>/<task>.value", fontsize=9)
    mot.set_xlabel("simulated time (s)")
    mot.set_ylabel("motivation")
    mot.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(args.png)
    print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
