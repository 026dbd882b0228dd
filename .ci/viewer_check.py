"""Hold a real viewer's report of a run file to what a user must see.

Reads the report that ../shared/viewer/run leaves (report.json and the
panel crops) for a run opened with samples/foxglove-layout.json, and fails
(exit 1, every reason printed) when:

- the viewer did not load the file, logged a console or page error, or
  showed an error badge in a plot legend;
- the Alerts tab holds anything but the one warning every 1 kHz run
  raises ("High frequency topics detected": the per-step channels are at
  the solver's step, 1 000 messages a second by default; `--record-every
  20` brings them under the viewer's 60 Hz and the alert goes);
- a panel waits for a message ("Waiting for next message…": a channel the
  viewer could not decode, or a path that matches nothing);
- a Plot panel has no drawn data: none of its series' colours (every path
  in the layout has one) covers 50 pixels of the crop right of its legend;
- the ride verdict or the summary lacks its text (figures in mg,
  P(exceed) with its interval, the truncation estimate).

Usage: viewer_check.py REPORT_DIR LAYOUT.json [--expect-montecarlo] [--expect-measured]
"""

import json
import os
import sys

import numpy as np
from PIL import Image

ALLOWED_ALERT = (
    "High frequency topics detected",
    "The current data source has one or more topics with message frequency higher than 60Hz",
)
TAB_CHROME = {"Panel", "Topics", "Alerts", "Layouts"}
# pixels of a series' colour (within the tolerance) that make a drawn line
MIN_PIXELS = 50
TOLERANCE = 32


def rgb(hex_colour):
    h = hex_colour.lstrip("#")
    return tuple(int(h[i : i + 2], 16) for i in (0, 2, 4))


def drawn_pixels(png, colour, left):
    image = np.asarray(Image.open(png).convert("RGB"), dtype=int)
    # skip the panel's title bar as well as the legend
    plot = image[30:, left:, :]
    close = np.abs(plot - np.array(colour)).max(axis=2) <= TOLERANCE
    return int(close.sum())


def main(out, layout_path, expect_montecarlo, expect_measured=False):
    report = json.load(open(os.path.join(out, "report.json")))
    layout = json.load(open(layout_path))["configById"]
    problems = []
    if not report.get("loaded"):
        problems.append("the viewer never finished loading the file")
    errors = [c["text"] for c in report["console"] if c["type"] == "error"]
    problems += [f"console error: {e[:200]}" for e in errors]
    problems += [f"page error: {e}" for e in report["page_errors"]]
    problems += [f"legend error badge: {b}" for b in report.get("error_badges", [])]
    for line in (report.get("alerts-left_text") or "").splitlines():
        line = line.strip()
        if not line or line in TAB_CHROME or line.isdigit():
            continue
        if any(line.startswith(a) for a in ALLOWED_ALERT):
            continue
        problems.append(f"alert: {line}")
    panels = report["panels"][2:]  # 0: the sidebar, 1: the whole layout
    for q in panels:
        if "Waiting for next message" in q["text"]:
            first = (q["text"].splitlines() or ["?"])[0]
            problems.append(f"panel {q['index']} ({first}) waits for a message")
    by_title = {(q["text"].splitlines() or [""])[0]: q for q in panels}
    for key, config in layout.items():
        if not key.startswith("Plot!"):
            continue
        title = config["lichtblickPanelTitle"]
        q = by_title.get(title)
        if q is None:
            problems.append(f"{key}: no panel titled {title!r}")
            continue
        left = config.get("sidebarDimension", 0) + 10
        counts = {
            p["label"]: drawn_pixels(q["screenshot"], rgb(p["color"]), left)
            for p in config["paths"]
        }
        print(f"{key}: pixels per series {counts}")
        if max(counts.values()) < MIN_PIXELS:
            problems.append(f"{key} ({title}) has no drawn data: {counts}")
        if key == "Plot!mc" and expect_montecarlo:
            for label in ("MC mean", "MC SD"):
                if counts.get(label, 0) < MIN_PIXELS:
                    problems.append(f"{key}: Monte Carlo series {label!r} not drawn: {counts}")
        if key == "Plot!band" and expect_measured and counts.get("measured y", 0) < MIN_PIXELS:
            problems.append(f"{key}: the measured ride is not drawn over the band: {counts}")
    text = "\n".join(q["text"] for q in panels)
    for needle, what in [
        ("RideQuality", "the ride verdict panel"),
        ("mg [P5", "ride figures in mg with P5/P95"),
        ("P(max pk-pk >", "P(exceed)"),
        ("(95 % Wilson)", "P(exceed)'s interval"),
        ("ResponseSummary", "the summary panel"),
        ("truncation estimate", "the truncation estimate"),
    ]:
        if needle not in text:
            problems.append(f"{what} not visible (no {needle!r} in any panel)")
    if expect_montecarlo and "Monte Carlo samples" not in text:
        problems.append("the Monte Carlo ride figures are not in the verdict")
    for p in problems:
        print(f"viewer check: {p}", file=sys.stderr)
    print(f"viewer check of {out}: {len(problems)} problems")
    return 1 if problems else 0


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    sys.exit(main(args[0], args[1], "--expect-montecarlo" in sys.argv, "--expect-measured" in sys.argv))
