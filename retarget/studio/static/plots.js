// Line plots on a canvas from JSON series: no library, no build step.
export const COLOURS = { linear: "#1e88e5", optimised: "#43a047", working: "#6d4c41",
  target: "#1e88e5", executed: "#fb8c00" };

function fit(canvas) {
  const w = canvas.clientWidth || 600;
  if (canvas.width !== w) canvas.width = w;
  return [canvas.width, canvas.height];
}

// series: [{label, times, values, colour, dash}]; opts: {title, unit, hline, hlineLabel, cursor, bands}
export function linePlot(canvas, series, opts = {}) {
  const [W, H] = fit(canvas);
  const g = canvas.getContext("2d");
  g.clearRect(0, 0, W, H);
  const L = 46, R = 8, T = 16, B = 18;
  let t0 = Infinity, t1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const s of series) {
    for (let i = 0; i < s.times.length; i++) {
      const v = s.values[i];
      if (v === null || v === undefined) continue;
      t0 = Math.min(t0, s.times[i]); t1 = Math.max(t1, s.times[i]);
      y0 = Math.min(y0, v); y1 = Math.max(y1, v);
    }
  }
  if (opts.hline !== undefined) { y0 = Math.min(y0, opts.hline); y1 = Math.max(y1, opts.hline); }
  g.fillStyle = "#333"; g.font = "11px sans-serif";
  g.fillText(opts.title || "", L, 11);
  let lx = L + g.measureText(opts.title || "").width + 16;
  if (!isFinite(t0) || !isFinite(y0)) { g.fillText("no data", L, H / 2); canvas._base = null; return; }
  if (t1 <= t0) t1 = t0 + 1;
  if (y1 - y0 < 1e-9) { y0 -= 1; y1 += 1; }
  const pad = 0.05 * (y1 - y0); y0 -= pad; y1 += pad;
  const X = (t) => L + (W - L - R) * (t - t0) / (t1 - t0);
  const Y = (v) => T + (H - T - B) * (1 - (v - y0) / (y1 - y0));
  for (const [a, b] of opts.bands || []) {
    g.fillStyle = "rgba(229,57,53,0.15)"; g.fillRect(X(a), T, Math.max(1, X(b) - X(a)), H - T - B);
  }
  g.strokeStyle = "#bbb"; g.strokeRect(L, T, W - L - R, H - T - B);
  g.fillStyle = "#555";
  g.fillText(y1.toFixed(2), 2, T + 8); g.fillText(y0.toFixed(2), 2, H - B);
  g.fillText(opts.unit || "", 2, (T + H - B) / 2);
  g.fillText(t0.toFixed(1) + " s", L, H - 4); g.fillText(t1.toFixed(1) + " s", W - R - 40, H - 4);
  if (opts.hline !== undefined) {
    g.strokeStyle = "#e53935"; g.setLineDash([5, 4]); g.beginPath();
    g.moveTo(L, Y(opts.hline)); g.lineTo(W - R, Y(opts.hline)); g.stroke(); g.setLineDash([]);
    g.fillStyle = "#e53935"; g.fillText(opts.hlineLabel || "", W - R - 60, Y(opts.hline) - 3);
  }
  for (const s of series) {
    g.strokeStyle = s.colour || "#333"; g.lineWidth = 1.3; g.setLineDash(s.dash ? [4, 3] : []);
    g.beginPath();
    let pen = false;
    for (let i = 0; i < s.times.length; i++) {
      const v = s.values[i];
      if (v === null || v === undefined) { pen = false; continue; }
      if (!pen) { g.moveTo(X(s.times[i]), Y(v)); pen = true; } else g.lineTo(X(s.times[i]), Y(v));
    }
    g.stroke(); g.setLineDash([]);
    g.fillStyle = s.colour || "#333"; g.fillText(s.label, lx, 11); lx += g.measureText(s.label).width + 14;
  }
  // keep the drawn plot: scrubbing then only restores it and draws the cursor
  canvas._base = g.getImageData(0, 0, W, H);
  canvas._cursorAt = (t) => { g.strokeStyle = "#000"; g.beginPath(); g.moveTo(X(t), T); g.lineTo(X(t), H - B); g.stroke(); };
  plotCursor(canvas, opts.cursor);
}

// Cursor only: the plot itself is restored from the last linePlot.
export function plotCursor(canvas, t) {
  if (!canvas._base) return;
  canvas.getContext("2d").putImageData(canvas._base, 0, 0);
  if (t !== undefined && t !== null && canvas._cursorAt) canvas._cursorAt(t);
}

// Timeline: duration axis, red collision intervals per row, blue selection, cursor.
export function drawTimeline(canvas, duration, rows, selection, cursor) {
  const [W, H] = fit(canvas);
  const g = canvas.getContext("2d");
  g.clearRect(0, 0, W, H);
  const X = (t) => (W - 2) * (duration > 0 ? t / duration : 0) + 1;
  if (selection) {
    g.fillStyle = "rgba(30,136,229,0.25)";
    g.fillRect(X(selection[0]), 0, Math.max(1, X(selection[1]) - X(selection[0])), H);
  }
  const n = Math.max(rows.length, 1), h = (H - 12) / n;
  rows.forEach((row, k) => {
    g.fillStyle = "#888"; g.font = "9px sans-serif"; g.fillText(row.label, 2, 9 + k * h);
    g.fillStyle = "#e53935";
    for (const [a, b] of row.intervals) g.fillRect(X(a), 10 + k * h, Math.max(2, X(b) - X(a)), h - 2);
  });
  g.fillStyle = "#555"; g.font = "9px sans-serif";
  for (let s = 0; s <= duration; s += Math.max(1, Math.round(duration / 10))) g.fillRect(X(s), H - 4, 1, 4);
  g.strokeStyle = "#000"; g.lineWidth = 2; g.beginPath(); g.moveTo(X(cursor), 0); g.lineTo(X(cursor), H); g.stroke();
  g.lineWidth = 1;
}
