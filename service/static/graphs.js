// x, y and z of one marker against the frame, a panel each (as in Vicon Nexus): measured frames
// in the axis colour, filled ones in orange, the review ranges and the selected range shaded.
const AXES = [["x", "#c62828"], ["y", "#2e7d32"], ["z", "#1565c0"]];
const PAD = { left: 56, right: 10, top: 6, bottom: 18 }; // CSS pixels

/** The frame under page position `clientX` on the graphs. */
export function frameAt(canvas, clientX, frames) {
  const box = canvas.getBoundingClientRect();
  const share = (clientX - box.left - PAD.left) / (box.width - PAD.left - PAD.right);
  return Math.max(0, Math.min(frames - 1, Math.round(share * (frames - 1))));
}

/**
 * Draw `values` (`[frame] -> [x, y, z] | null`, lab millimetres) of `label`; `filled` and `review`
 * are `[start, stop)` ranges, `range` the selected one, `frame` the cursor.
 */
export function drawGraphs(canvas, { label, values, filled, review, range, frame }) {
  const ratio = window.devicePixelRatio || 1;
  const width = (canvas.width = canvas.clientWidth * ratio);
  const height = (canvas.height = canvas.clientHeight * ratio);
  const g = canvas.getContext("2d");
  g.setTransform(ratio, 0, 0, ratio, 0, 0);
  const [w, hAll] = [width / ratio, height / ratio];
  g.fillStyle = "#fff";
  g.fillRect(0, 0, w, hAll);
  g.font = "11px system-ui, sans-serif";
  if (!values) {
    g.fillStyle = "#555";
    g.fillText("Choose a marker: click a point in the 3-D view or a row of the timeline.", PAD.left, hAll / 2);
    return;
  }
  const frames = values.length;
  const x = (f) => PAD.left + (f / Math.max(1, frames - 1)) * (w - PAD.left - PAD.right);
  const isFilled = (f) => filled.some(([a, b]) => a <= f && f < b);
  const panel = hAll / AXES.length;
  AXES.forEach(([axis, colour], i) => {
    const top = i * panel + PAD.top;
    const bottom = (i + 1) * panel - PAD.bottom;
    const seen = values.filter(Boolean).map((p) => p[i]);
    const low = Math.min(...seen);
    const high = Math.max(...seen);
    const span = Math.max(high - low, 1);
    const y = (v) => bottom - ((v - low) / span) * (bottom - top);
    const shade = (ranges, fill) => {
      g.fillStyle = fill;
      for (const [a, b] of ranges) g.fillRect(x(a), top, Math.max(1, x(b) - x(a)), bottom - top);
    };
    g.fillStyle = "#f7f7f7";
    g.fillRect(PAD.left, top, w - PAD.left - PAD.right, bottom - top);
    shade(review, "#eddcf3");
    if (range) shade([range], "rgba(11, 87, 208, 0.18)");
    for (const [paint, wanted] of [[colour, false], ["#e37400", true]]) {
      g.strokeStyle = paint;
      g.lineWidth = 1.5;
      g.beginPath();
      for (let f = 1; f < frames; f += 1) {
        if (!values[f] || !values[f - 1] || isFilled(f) !== wanted) continue;
        g.moveTo(x(f - 1), y(values[f - 1][i]));
        g.lineTo(x(f), y(values[f][i]));
      }
      g.stroke();
      g.fillStyle = paint; // samples without a neighbour, as dots
      values.forEach((p, f) => {
        if (p && !values[f - 1] && !values[f + 1] && isFilled(f) === wanted) g.fillRect(x(f) - 1.5, y(p[i]) - 1.5, 3, 3);
      });
    }
    g.fillStyle = "#1a1a1a";
    g.fillText(`${label} ${axis}`, 4, top + 11);
    if (seen.length) {
      g.fillText(`${high.toFixed(0)}`, 4, top + 24);
      g.fillText(`${low.toFixed(0)} mm`, 4, bottom);
    }
  });
  g.strokeStyle = "#000";
  g.lineWidth = 1.5;
  g.beginPath();
  g.moveTo(x(frame), 0);
  g.lineTo(x(frame), hAll);
  g.stroke();
  g.fillStyle = "#555";
  g.fillText("frame 0", PAD.left, hAll - 4);
  g.textAlign = "right";
  g.fillText(`${frames - 1}   (drag to choose frames; orange: filled; purple: worth a look)`, w - PAD.right, hAll - 4);
}
